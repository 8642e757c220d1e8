#include "hanimface/eval/baselines.hpp"

#include "hanimface/core/error.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace hanimface {

namespace {

void check_frames(const MatrixXfR& frames, const Eigen::MatrixXd& rest, const char* what) {
  if (rest.cols() != 3 || frames.cols() != 3 * rest.rows())
    throw Error(fmt::format("{}: frames have {} columns, rest {} vertices: expected 3 columns per vertex", what, frames.cols(),
                            rest.rows()));
}

void check_features(const std::vector<int>& features, Eigen::Index vertices, const char* what) {
  for (size_t i = 0; i < features.size(); ++i)
    if (features[i] < 0 || features[i] >= vertices)
      throw Error(
          fmt::format("{}: feature point {} is vertex {}, outside the mesh's {} vertices", what, i, features[i], vertices));
}

}  // namespace

MatrixXfR feature_displacements(const MatrixXfR& frames, const Eigen::MatrixXd& rest, const std::vector<int>& features) {
  check_frames(frames, rest, "feature_displacements");
  check_features(features, rest.rows(), "feature_displacements");
  const Eigen::Index K = static_cast<Eigen::Index>(features.size());
  MatrixXfR X(frames.rows(), 3 * K);
  for (Eigen::Index f = 0; f < frames.rows(); ++f)
    for (Eigen::Index k = 0; k < K; ++k)
      for (int d = 0; d < 3; ++d) X(f, 3 * k + d) = static_cast<float>(frames(f, 3 * features[k] + d) - rest(features[k], d));
  return X;
}

MatrixXfR frame_displacements(const MatrixXfR& frames, const Eigen::MatrixXd& rest) {
  check_frames(frames, rest, "frame_displacements");
  MatrixXfR D = frames;
  for (Eigen::Index f = 0; f < D.rows(); ++f)
    for (Eigen::Index v = 0; v < rest.rows(); ++v)
      for (int d = 0; d < 3; ++d) D(f, 3 * v + d) = static_cast<float>(D(f, 3 * v + d) - rest(v, d));
  return D;
}

void add_rest(MatrixXfR& D, const Eigen::MatrixXd& rest) {
  check_frames(D, rest, "add_rest");
  for (Eigen::Index f = 0; f < D.rows(); ++f)
    for (Eigen::Index v = 0; v < rest.rows(); ++v)
      for (int d = 0; d < 3; ++d) D(f, 3 * v + d) = static_cast<float>(D(f, 3 * v + d) + rest(v, d));
}

// ---------------------------------------------------------------------------------------------

void RidgeRegression::fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const MatrixXfR& train,
                          const RidgeOptions& o) {
  check_frames(train, rest, "ridge regression");
  if (train.rows() < 1) throw Error("ridge regression: no training frames");
  if (features.empty()) throw Error("ridge regression: no feature points");
  vertices_ = static_cast<int>(rest.rows());
  const MatrixXfR X = feature_displacements(train, rest, features);
  MatrixXfR R = frame_displacements(train, rest);
  has_prior_ = o.prior == RidgePrior::Rbf;
  if (has_prior_) {
    prior_.fit(rest, features, o.rbf);
    R -= prior_.predict(X);  // the regression explains only what the geometry prior does not
  }
  const Eigen::MatrixXd Xd = X.cast<double>();
  Eigen::MatrixXd A = Xd.transpose() * Xd;
  const double diag = bounding_box(rest).diagonal();
  lambda_ = std::max(o.relative * A.trace() / double(A.rows()), std::pow(o.floor * diag, 2));
  if (!(lambda_ > 0)) lambda_ = 1e-12;
  A.diagonal().array() += lambda_;
  // W - W0 = (X^T X + lambda I)^-1 X^T R = C R, with C small (3K by #F).
  Eigen::LDLT<Eigen::MatrixXd> ldlt(A);
  C_ = ldlt.solve(Xd.transpose()).cast<float>();
  R_ = std::move(R);
}

MatrixXfR RidgeRegression::predict(const MatrixXfR& X) const {
  if (X.cols() != C_.rows()) throw Error(fmt::format("ridge regression: {} feature columns, expected {}", X.cols(), C_.rows()));
  const Eigen::MatrixXf coeff = X * C_;  // #F by #F_train
  MatrixXfR Y(X.rows(), R_.cols());
  Y.noalias() = coeff * R_;
  if (has_prior_) Y += prior_.predict(X);
  return Y;
}

std::size_t RidgeRegression::model_bytes() const {
  const std::size_t k3 = C_.rows(), f = C_.cols(), v3 = R_.cols();
  return 4 * std::min(k3 * v3, k3 * f + f * v3);
}

// ---------------------------------------------------------------------------------------------

void PcaCodec::fit(const MatrixXfR& frames, int k) {
  if (frames.rows() < 1) throw Error("PCA: no frames to fit");
  if (k < 0) throw Error(fmt::format("PCA: {} components, expected 0 or more", k));
  mean_ = frames.colwise().mean();
  const Eigen::MatrixXd Xc = (frames.rowwise() - mean_).cast<double>();
  // Gram matrix (#F by #F): the frames are far fewer than the coordinates.
  const Eigen::MatrixXd G = Xc * Xc.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(G);
  const Eigen::VectorXd& ev = es.eigenvalues();  // ascending
  const double top = ev.size() ? ev[ev.size() - 1] : 0.0;
  int rank = 0;
  for (Eigen::Index i = ev.size() - 1; i >= 0; --i)
    if (ev[i] > 1e-10 * top && ev[i] > 0) ++rank;
  const int keep = std::min(k, rank);
  basis_.resize(keep, frames.cols());
  for (int i = 0; i < keep; ++i) {
    const Eigen::Index j = ev.size() - 1 - i;
    basis_.row(i) = ((es.eigenvectors().col(j).transpose() * Xc) / std::sqrt(ev[j])).cast<float>();
  }
}

MatrixXfR PcaCodec::encode(const MatrixXfR& frames) const {
  if (frames.cols() != mean_.size())
    throw Error(fmt::format("PCA: frames have {} columns, the codec {}", frames.cols(), mean_.size()));
  MatrixXfR c(frames.rows(), basis_.rows());
  c.noalias() = (frames.rowwise() - mean_) * basis_.transpose();
  return c;
}

MatrixXfR PcaCodec::decode(const MatrixXfR& c) const {
  if (c.cols() != basis_.rows())
    throw Error(fmt::format("PCA: {} coefficients per frame, the codec has {} components", c.cols(), basis_.rows()));
  MatrixXfR out(c.rows(), mean_.size());
  out.noalias() = c * basis_;
  out.rowwise() += mean_;
  return out;
}

int PcaCodec::components_for_budget(double total_bytes, int dimension, int frames) {
  const double per_component = 4.0 * dimension + 4.0 * frames;
  const double left = total_bytes - 4.0 * dimension;
  if (left < 0 || per_component <= 0) return 0;
  return static_cast<int>(std::floor(left / per_component));
}

// ---------------------------------------------------------------------------------------------

void ClusteredPcaCodec::fit(const MatrixXfR& frames, const Eigen::VectorXi& labels, int num_clusters, int k) {
  if (frames.cols() != 3 * labels.size())
    throw Error(fmt::format("clustered PCA: {} labels for frames of {} columns", labels.size(), frames.cols()));
  if (num_clusters < 0) throw Error(fmt::format("clustered PCA: {} clusters", num_clusters));
  vertices_ = static_cast<int>(labels.size());
  std::vector<std::vector<int>> members(static_cast<size_t>(num_clusters) + 1);
  for (Eigen::Index v = 0; v < labels.size(); ++v) {
    const int l = labels[v];
    if (l < -1 || l >= num_clusters)
      throw Error(fmt::format("clustered PCA: label {} of vertex {} is outside [-1, {}]", l, v, num_clusters - 1));
    members[static_cast<size_t>(l < 0 ? num_clusters : l)].push_back(static_cast<int>(v));
  }
  members_.clear();
  codecs_.clear();
  for (auto& m : members) {
    if (m.empty()) continue;
    MatrixXfR sub(frames.rows(), 3 * static_cast<Eigen::Index>(m.size()));
    for (size_t i = 0; i < m.size(); ++i) sub.middleCols(3 * i, 3) = frames.middleCols(3 * m[i], 3);
    PcaCodec codec;
    codec.fit(sub, k);
    codecs_.push_back(std::move(codec));
    members_.push_back(std::move(m));
  }
}

int ClusteredPcaCodec::total_components() const {
  int n = 0;
  for (const auto& c : codecs_) n += c.components();
  return n;
}

std::size_t ClusteredPcaCodec::model_bytes() const {
  std::size_t n = 0;
  for (const auto& c : codecs_) n += c.model_bytes();
  return n;
}

MatrixXfR ClusteredPcaCodec::encode(const MatrixXfR& frames) const {
  if (frames.cols() != 3 * vertices_)
    throw Error(fmt::format("clustered PCA: frames have {} columns, expected {}", frames.cols(), 3 * vertices_));
  MatrixXfR out(frames.rows(), total_components());
  Eigen::Index col = 0;
  for (size_t c = 0; c < codecs_.size(); ++c) {
    const auto& m = members_[c];
    MatrixXfR sub(frames.rows(), 3 * static_cast<Eigen::Index>(m.size()));
    for (size_t i = 0; i < m.size(); ++i) sub.middleCols(3 * i, 3) = frames.middleCols(3 * m[i], 3);
    const int nc = codecs_[c].components();
    out.middleCols(col, nc) = codecs_[c].encode(sub);
    col += nc;
  }
  return out;
}

MatrixXfR ClusteredPcaCodec::decode(const MatrixXfR& coeff) const {
  if (coeff.cols() != total_components())
    throw Error(fmt::format("clustered PCA: {} coefficients per frame, expected {}", coeff.cols(), total_components()));
  MatrixXfR out(coeff.rows(), 3 * static_cast<Eigen::Index>(vertices_));
  Eigen::Index col = 0;
  for (size_t c = 0; c < codecs_.size(); ++c) {
    const auto& m = members_[c];
    const int nc = codecs_[c].components();
    const MatrixXfR sub = codecs_[c].decode(coeff.middleCols(col, nc));
    for (size_t i = 0; i < m.size(); ++i) out.middleCols(3 * m[i], 3) = sub.middleCols(3 * i, 3);
    col += nc;
  }
  return out;
}

int ClusteredPcaCodec::components_for_budget(double total_bytes, int vertices, int clusters, int frames) {
  const double per_k = 4.0 * 3.0 * vertices + 4.0 * double(clusters) * frames;
  const double left = total_bytes - 4.0 * 3.0 * vertices;
  if (left < 0 || per_k <= 0) return 0;
  return static_cast<int>(std::floor(left / per_k));
}

}  // namespace hanimface
