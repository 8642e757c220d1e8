#include "hanimface/tracking/tracker_fill.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/expression/missing_points.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <unordered_map>

namespace hanimface {

namespace {

// The feature points not in `observed`; Error on out-of-range, repeated or descending indices.
std::vector<int> missing_of(int K, const std::vector<int>& observed) {
  std::vector<char> seen(static_cast<size_t>(K), 0);
  for (size_t i = 0; i < observed.size(); ++i) {
    const int k = observed[i];
    if (k < 0 || k >= K) throw Error(fmt::format("missing points: observed index {} outside 0..{}", k, K - 1));
    if (seen[static_cast<size_t>(k)]) throw Error(fmt::format("missing points: feature point {} observed twice", k));
    if (i > 0 && k < observed[i - 1]) throw Error("missing points: observed indices must ascend");
    seen[static_cast<size_t>(k)] = 1;
  }
  std::vector<int> missing;
  for (int k = 0; k < K; ++k)
    if (!seen[static_cast<size_t>(k)]) missing.push_back(k);
  return missing;
}

}  // namespace

MissingPointFill MissingPointFill::from_maps(int K, const std::vector<int>& observed, Eigen::MatrixXd map,
                                             Eigen::MatrixXd observed_map, bool trained) {
  MissingPointFill f;
  f.K_ = K;
  f.missing_ = missing_of(K, observed);
  f.observed_ = observed;
  const Eigen::Index O = static_cast<Eigen::Index>(observed.size()), M = static_cast<Eigen::Index>(f.missing_.size());
  if (map.rows() != 3 * M || map.cols() != 3 * O)
    throw Error(fmt::format("missing points: the map is {} by {}, expected {} by {}", map.rows(), map.cols(), 3 * M, 3 * O));
  if (observed_map.rows() != 3 * O || observed_map.cols() != 3 * O)
    throw Error(fmt::format("missing points: the observed map is {} by {}, expected {} by {}", observed_map.rows(),
                            observed_map.cols(), 3 * O, 3 * O));
  f.W_ = std::move(map);
  f.Wobs_ = std::move(observed_map);
  f.trained_ = trained;
  return f;
}

void MissingPointFill::fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const std::vector<int>& observed,
                           const MatrixXfR* training, const MissingPointOptions& options, const MatrixXfR* measured) {
  K_ = static_cast<int>(features.size());
  missing_ = missing_of(K_, observed);
  observed_ = observed;
  const Eigen::Index O = static_cast<Eigen::Index>(observed_.size()), M = static_cast<Eigen::Index>(missing_.size());
  W_ = Eigen::MatrixXd::Zero(3 * M, 3 * O);
  Wobs_ = Eigen::MatrixXd::Identity(3 * O, 3 * O);
  trained_ = false;
  if (M == 0 && !measured) return;
  // Geometry: the RBF through the observed points, evaluated at the missing points' rest positions.
  std::vector<int> obs_vertices;
  for (int k : observed_) obs_vertices.push_back(features[static_cast<size_t>(k)]);
  if (M > 0) {
    RbfInterpolator rbf;
    rbf.fit(rest, obs_vertices, options.rbf);
    const Eigen::MatrixXf& B = rbf.operator_matrix();  // #V by O
    for (Eigen::Index m = 0; m < M; ++m)
      for (Eigen::Index o = 0; o < O; ++o)
        for (int c = 0; c < 3; ++c)
          W_(3 * m + c, 3 * o + c) = B(features[static_cast<size_t>(missing_[static_cast<size_t>(m)])], o);
  }
  if (!training || training->rows() == 0) {
    if (measured) throw Error("missing points: measured displacements need the training frames they were measured on");
    return;
  }
  if (training->cols() != 3 * K_)
    throw Error(fmt::format("missing points: training has {} columns, expected 3 x {} feature points", training->cols(), K_));
  const Eigen::Index F = training->rows();
  if (measured && (measured->rows() != F || measured->cols() != 3 * O))
    throw Error(fmt::format("missing points: measured displacements are {} by {}, expected {} by {}", measured->rows(),
                            measured->cols(), F, 3 * O));
  // With measurements, the observed points are targets too: the rows [observed; missing].
  const Eigen::Index T = measured ? O + M : M;
  Eigen::MatrixXd X(F, 3 * O), Y(F, 3 * T), W0(3 * T, 3 * O);
  for (Eigen::Index o = 0; o < O; ++o)
    X.middleCols(3 * o, 3) = measured ? measured->middleCols(3 * o, 3).cast<double>()
                                      : training->middleCols(3 * observed_[static_cast<size_t>(o)], 3).cast<double>();
  Eigen::Index row = 0;
  if (measured) {
    for (Eigen::Index o = 0; o < O; ++o)
      Y.middleCols(3 * o, 3) = training->middleCols(3 * observed_[static_cast<size_t>(o)], 3).cast<double>();
    W0.topRows(3 * O) = Wobs_;
    row = O;
  }
  for (Eigen::Index m = 0; m < M; ++m)
    Y.middleCols(3 * (row + m), 3) = training->middleCols(3 * missing_[static_cast<size_t>(m)], 3).cast<double>();
  W0.bottomRows(3 * M) = W_;
  const double diag = (rest.colwise().maxCoeff() - rest.colwise().minCoeff()).norm();
  const double floor = options.ridge_floor * diag;
  const double lambda =
      std::max(options.ridge_relative * X.squaredNorm() / static_cast<double>(3 * O), floor * floor * static_cast<double>(F));
  const Eigen::MatrixXd W = ridge_towards(X, Y, W0, lambda);
  if (measured) Wobs_ = W.topRows(3 * O);
  W_ = W.bottomRows(3 * M);
  trained_ = true;
}

MatrixXfR MissingPointFill::fill(const MatrixXfR& obs) const {
  const Eigen::Index O = static_cast<Eigen::Index>(observed_.size()), M = static_cast<Eigen::Index>(missing_.size());
  if (obs.cols() != 3 * O)
    throw Error(fmt::format("missing points: {} columns given, {} observed points expected", obs.cols(), O));
  MatrixXfR out(obs.rows(), 3 * K_);
  const Eigen::MatrixXd seen = obs.cast<double>() * Wobs_.transpose();
  for (Eigen::Index o = 0; o < O; ++o)
    out.middleCols(3 * observed_[static_cast<size_t>(o)], 3) = seen.middleCols(3 * o, 3).cast<float>();
  if (M > 0) {
    const Eigen::MatrixXd filled = obs.cast<double>() * W_.transpose();
    for (Eigen::Index m = 0; m < M; ++m)
      out.middleCols(3 * missing_[static_cast<size_t>(m)], 3) = filled.middleCols(3 * m, 3).cast<float>();
  }
  return out;
}

std::vector<int> observed_regions(const FaceModel& model, const std::vector<std::string>& names) {
  std::unordered_map<std::string, int> index;
  for (size_t k = 0; k < model.region_names.size(); ++k) index.emplace(model.region_names[k], static_cast<int>(k));
  std::vector<int> out;
  for (const auto& n : names) {
    const auto it = index.find(n);
    if (it == index.end())
      throw Error(fmt::format("tracks: region '{}' is not one of the model's {} regions", n, model.region_names.size()));
    out.push_back(it->second);
  }
  std::vector<int> sorted = out;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) throw Error("tracks: a region is listed twice");
  return out;
}

Tracks complete_tracks(const FaceModel& model, const Tracks& partial, const MissingPointFill& fill) {
  const std::vector<int> regions = observed_regions(model, partial.names);
  std::vector<int> sorted = regions;
  std::sort(sorted.begin(), sorted.end());
  if (sorted != fill.observed()) throw Error("tracks: the missing-point fill was fitted for other observed regions");
  if (partial.positions.cols() != 3 * static_cast<Eigen::Index>(regions.size()))
    throw Error("tracks: positions and names differ in count");
  if (!partial.poses.empty() && static_cast<int>(partial.poses.size()) != partial.num_frames())
    throw Error("tracks: the poses and positions differ in frame count");
  // Observed displacements in the head frame, in the fill's (ascending) order.
  const Eigen::Index F = partial.num_frames(), O = static_cast<Eigen::Index>(regions.size());
  std::vector<Eigen::Index> column(static_cast<size_t>(model.num_features()), -1);
  for (Eigen::Index i = 0; i < O; ++i) column[static_cast<size_t>(regions[static_cast<size_t>(i)])] = i;
  MatrixXfR obs(F, 3 * O);
  for (Eigen::Index f = 0; f < F; ++f)
    for (Eigen::Index o = 0; o < O; ++o) {
      const int k = fill.observed()[static_cast<size_t>(o)];
      Eigen::Vector3d p = partial.positions.block(f, 3 * column[static_cast<size_t>(k)], 1, 3).transpose().cast<double>();
      if (!partial.poses.empty()) p = partial.poses[static_cast<size_t>(f)].unapply(p);
      obs.block(f, 3 * o, 1, 3) =
          (p - model.mesh.V.row(model.feature_vertices[static_cast<size_t>(k)]).transpose()).transpose().cast<float>();
    }
  const MatrixXfR dr = fill.fill(obs);
  Tracks t;
  t.names = model.region_names;
  t.poses = partial.poses;
  t.frames = partial.frames;
  t.positions.resize(F, 3 * model.num_features());
  for (Eigen::Index f = 0; f < F; ++f)
    for (int k = 0; k < model.num_features(); ++k) {
      Eigen::Vector3d p = model.mesh.V.row(model.feature_vertices[static_cast<size_t>(k)]).transpose() +
                          dr.block(f, 3 * k, 1, 3).transpose().cast<double>();
      if (!partial.poses.empty()) p = partial.poses[static_cast<size_t>(f)].apply(p);
      t.positions.block(f, 3 * k, 1, 3) = p.transpose().cast<float>();
    }
  return t;
}

}  // namespace hanimface
