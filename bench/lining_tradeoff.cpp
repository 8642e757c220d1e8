// Why the mouth's lining decides issue 5's last target, and why no setting of its rows wins on both
// splits (docs/codec.md, "What the lining trades"). ICT-FaceKit LOE 3, the eval's leave-out:mouth
// and combos splits (expansion regions of the training frames, seed 1). The default model is
// fitted once per split; then only the rows of its lining vertices (JawBinding::lining) are refitted
// here, outside the codec, in the ways listed below, and every other vertex keeps the model's
// decode. The first refit uses the codec's own settings and must give back the model's error: it
// checks that this program refits what the codec fits.
// Run: build/lining_tradeoff  (prints a Markdown table; about 15 s)
#include "bench_support.hpp"
#include "hanimface/eval/baselines.hpp"
#include "hanimface/eval/metrics.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/jaw.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/mesh/surface_interpolation.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>
#include <Eigen/Cholesky>

#include <algorithm>
#include <filesystem>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

/// Everything one split's refits share.
struct SplitFit {
  SplitFit(const Mesh& m, const FeaturePoints& p) : mesh(m), points(p) {}
  const Mesh& mesh;
  const FeaturePoints& points;
  MatrixXfR test;             ///< test frames (positions)
  MatrixXfR train_d, test_d;  ///< vertex displacements
  MatrixXfR train_x, test_x;  ///< feature displacements
  MatrixXfR train_decoded, test_decoded;
  std::vector<int> lining;      ///< lining vertices that the model decodes
  std::vector<int> drivers_of;  ///< per vertex: its block, -1 static
  FaceModel model;
  CodecOptions options;
  JawBinding jaw;
  const Eigen::MatrixXf* rbf = nullptr;  ///< #V by K
  double floor = 0.0;                    ///< the codec's absolute ridge floor
};

/// The eval's moving RMSE of test displacements `approx`.
double moving_rmse(const SplitFit& s, MatrixXfR approx) {
  add_rest(approx, s.mesh.V);
  return compare_frames(s.test, approx, s.mesh.V).moving_rmse;
}

/// A lining row's prior: the codec's (the share of the RBF interpolant its drivers carry), or a
/// displacement per frame given beside the drivers (train and test, #F by 3#V). The refit solves
/// the codec's isotropic ridge towards it: (G + lambda I) m = X^T (y - prior_train) + lambda p,
/// p the RBF share or zero, and decodes prior_test + m X.
struct Prior {
  bool rbf_share = true;
  MatrixXfR train, test;
};

MatrixXfR refit(const SplitFit& s, const Prior& prior, int extra_drivers, double ridge_factor) {
  MatrixXfR out = s.test_decoded;
  const int F = static_cast<int>(s.train_x.rows()), T = static_cast<int>(s.test_x.rows());
  const int K = static_cast<int>(s.points.vertices.size());
  for (int v : s.lining) {
    std::vector<int> drivers = s.model.blocks[static_cast<size_t>(s.drivers_of[static_cast<size_t>(v)])].drivers;
    if (extra_drivers > 0) {
      std::vector<std::pair<double, int>> by_distance;
      for (int k = 0; k < K; ++k)
        by_distance.emplace_back((s.mesh.V.row(v) - s.mesh.V.row(s.points.vertices[static_cast<size_t>(k)])).norm(), k);
      std::sort(by_distance.begin(), by_distance.end());
      int added = 0;
      for (const auto& [d, k] : by_distance) {
        if (added == extra_drivers) break;
        if (std::find(drivers.begin(), drivers.end(), k) == drivers.end()) drivers.push_back(k), ++added;
      }
    }
    const int d = static_cast<int>(drivers.size());
    Eigen::MatrixXd X(3 * F, d);
    Eigen::VectorXd y(3 * F), p = Eigen::VectorXd::Zero(d);
    if (prior.rbf_share)
      for (int j = 0; j < d; ++j) p[j] = (*s.rbf)(v, drivers[static_cast<size_t>(j)]);
    for (int k = 0; k < F; ++k)
      for (int c = 0; c < 3; ++c) {
        y[3 * k + c] = s.train_d(k, 3 * v + c) - (prior.rbf_share ? 0.0f : prior.train(k, 3 * v + c));
        for (int j = 0; j < d; ++j) X(3 * k + c, j) = s.train_x(k, 3 * drivers[static_cast<size_t>(j)] + c);
      }
    Eigen::MatrixXd G = X.transpose() * X;
    const double lambda = ridge_factor * s.options.boundary_ridge * G.trace() / d + s.floor;
    G.diagonal().array() += lambda;
    const Eigen::VectorXd m = G.ldlt().solve(X.transpose() * y + lambda * p);
    for (int k = 0; k < T; ++k)
      for (int c = 0; c < 3; ++c) {
        double x = prior.rbf_share ? 0.0 : prior.test(k, 3 * v + c);
        for (int j = 0; j < d; ++j) x += m[j] * s.test_x(k, 3 * drivers[static_cast<size_t>(j)] + c);
        out(k, 3 * v + c) = static_cast<float>(x);
      }
  }
  return out;
}

/// The surface prior: the lining's displacement interpolated over the surface (least biharmonic
/// energy, mesh/surface_interpolation.hpp) from the model's decode of its surroundings, with no
/// training. The submesh is every triangle touching the lining; its vertices off the lining (the
/// inner lips on ICT) take their decoded motion, and so do lining vertices within a fifth of the
/// submesh's mean edge length of a bone-bound vertex, from that vertex (where the socket meets the
/// gums). Linear in the decoded frames, so it is a decoder row too. `from_truth`: from the true
/// motion of the surroundings instead (an oracle: what the prior could do with perfect lips and gums).
Prior surface_prior(const SplitFit& s, double touch_edges, bool from_truth = false) {
  const Mesh& mesh = s.mesh;
  const auto nv = static_cast<int>(mesh.V.rows());
  std::vector<int> bound;
  for (int v = 0; v < nv; ++v)
    if (s.jaw.bone[static_cast<size_t>(v)] != Bone::None) bound.push_back(v);
  std::vector<int> sub_of(static_cast<size_t>(nv), -1), vertices;
  std::vector<Eigen::Vector3i> triangles;
  double edge = 0.0;
  for (Eigen::Index t = 0; t < mesh.F.rows(); ++t) {
    if (!s.jaw.lining[static_cast<size_t>(mesh.F(t, 0))] && !s.jaw.lining[static_cast<size_t>(mesh.F(t, 1))] &&
        !s.jaw.lining[static_cast<size_t>(mesh.F(t, 2))])
      continue;
    Eigen::Vector3i tri;
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.F(t, c);
      if (sub_of[static_cast<size_t>(v)] < 0)
        sub_of[static_cast<size_t>(v)] = static_cast<int>(vertices.size()), vertices.push_back(v);
      tri[c] = sub_of[static_cast<size_t>(v)];
      edge += (mesh.V.row(v) - mesh.V.row(mesh.F(t, (c + 1) % 3))).norm();
    }
    triangles.push_back(tri);
  }
  edge /= 3.0 * static_cast<double>(triangles.size());
  Mesh sub;
  sub.V.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  sub.F.resize(static_cast<Eigen::Index>(triangles.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) sub.V.row(static_cast<Eigen::Index>(i)) = mesh.V.row(vertices[i]);
  for (size_t t = 0; t < triangles.size(); ++t) sub.F.row(static_cast<Eigen::Index>(t)) = triangles[t].transpose();
  std::vector<int> anchors, source;
  for (size_t i = 0; i < vertices.size(); ++i) {
    const int v = vertices[i];
    if (!s.jaw.lining[static_cast<size_t>(v)]) {
      anchors.push_back(static_cast<int>(i)), source.push_back(v);
      continue;
    }
    double best = touch_edges * edge;
    int nearest = -1;
    for (int u : bound)
      if (const double d = (mesh.V.row(u) - mesh.V.row(v)).norm(); d < best) best = d, nearest = u;
    if (nearest >= 0) anchors.push_back(static_cast<int>(i)), source.push_back(nearest);
  }
  const Eigen::MatrixXf W = surface_biharmonic_weights(sub, anchors);
  Prior prior;
  prior.rbf_share = false;
  prior.train = MatrixXfR::Zero(s.train_x.rows(), 3 * nv);
  prior.test = MatrixXfR::Zero(s.test_x.rows(), 3 * nv);
  for (size_t i = 0; i < vertices.size(); ++i) {
    const int v = vertices[i];
    if (!s.jaw.lining[static_cast<size_t>(v)]) continue;
    for (size_t a = 0; a < anchors.size(); ++a) {
      const float w = W(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(a));
      if (w == 0.0f) continue;
      prior.train.middleCols(3 * v, 3) += w * (from_truth ? s.train_d : s.train_decoded).middleCols(3 * source[a], 3);
      prior.test.middleCols(3 * v, 3) += w * (from_truth ? s.test_d : s.test_decoded).middleCols(3 * source[a], 3);
    }
  }
  fmt::print(stderr, "surface prior: {} submesh vertices, {} anchors ({} at the bones), mean edge {:.3f}\n", vertices.size(),
             anchors.size(),
             anchors.size() - static_cast<size_t>(std::count_if(vertices.begin(), vertices.end(),
                                                                [&](int v) { return !s.jaw.lining[static_cast<size_t>(v)]; })),
             edge);
  return prior;
}

SplitFit fit_split(const Mesh& mesh, const FeaturePoints& points, const Eigen::MatrixXf& rbf, const Split& split) {
  SplitFit s(mesh, points);
  s.test = split.test;
  s.train_d = frame_displacements(split.train, mesh.V);
  s.test_d = frame_displacements(split.test, mesh.V);
  s.train_x = feature_displacements(split.train, mesh.V, points.vertices);
  s.test_x = feature_displacements(split.test, mesh.V, points.vertices);
  const Eigen::VectorXi labels = bench::training_regions(mesh, points.vertices, split);
  s.options.remove_rigid = false;  // as in hanimface eval: the frames carry no head motion
  s.model = fit_face_model(mesh, split.train, points.vertices, labels, points.names, 3, s.options);
  decode_displacements(s.model, s.train_x, s.train_decoded);
  decode_displacements(s.model, s.test_x, s.test_decoded);
  s.jaw = bind_jaw(mesh, vertex_adjacency(mesh), labels, points.vertices, points.names, 3);
  s.rbf = &rbf;
  s.drivers_of.assign(static_cast<size_t>(mesh.V.rows()), -1);
  for (size_t b = 0; b < s.model.blocks.size(); ++b)
    for (int v : s.model.blocks[b].vertices) s.drivers_of[static_cast<size_t>(v)] = static_cast<int>(b);
  for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
    if (s.jaw.lining[static_cast<size_t>(v)] && s.drivers_of[static_cast<size_t>(v)] >= 0)
      s.lining.push_back(static_cast<int>(v));
  const double diag = bounding_box(mesh.V).diagonal();
  s.floor = std::max<double>(1.0, static_cast<double>(split.train.rows())) * std::pow(s.options.ridge_floor * diag, 2);
  return s;
}

}  // namespace

int main() {
  const auto [set, mesh, points] = bench::ict_loe3_or_exit();
  RbfInterpolator rbf;
  rbf.fit(mesh.V, points.vertices);
  const SplitFit leave = fit_split(mesh, points, rbf.operator_matrix(), leave_out_split(set, "mouth"));
  const SplitFit combos = fit_split(mesh, points, rbf.operator_matrix(), combination_split(set));
  fmt::print("ICT-FaceKit LOE 3: {} lining vertices of {} (leave-out), {} (combos); moving RMSE, cm\n\n", leave.lining.size(),
             mesh.V.rows(), combos.lining.size());
  // Which shapes move the lining: the training shapes of leave-out:mouth move it too.
  {
    std::vector<std::pair<double, std::string>> by_motion;
    for (Eigen::Index k = 0; k < set.deltas.rows(); ++k) {
      double sq = 0.0;
      for (int v : leave.lining) sq += set.deltas.block(k, 3 * v, 1, 3).squaredNorm();
      const std::string& name = set.names[static_cast<size_t>(k)];
      const bool trained = expression_group(name) != "mouth";
      by_motion.emplace_back(std::sqrt(sq / static_cast<double>(leave.lining.size())), name + (trained ? " (trained on)" : ""));
    }
    std::sort(by_motion.rbegin(), by_motion.rend());
    std::string top = "Shapes by RMS motion of the lining (cm), leave-out:mouth's training shapes marked:";
    for (size_t i = 0; i < by_motion.size() && i < 20; ++i)
      top += fmt::format(" {} {:.2f},", by_motion[i].second, by_motion[i].first);
    top.back() = '\n';
    fmt::print("{}\n", top);
  }
  fmt::print("| lining rows | leave-out:mouth | combos |\n|---|---|---|\n");
  auto line = [](const std::string& name, double a, double b) { fmt::print("| {} | {:.4f} | {:.4f} |\n", name, a, b); };
  line("RBF baseline (all vertices)", moving_rmse(leave, rbf.predict(leave.test_x)),
       moving_rmse(combos, rbf.predict(combos.test_x)));
  line("the model as fitted (default)", moving_rmse(leave, leave.test_decoded), moving_rmse(combos, combos.test_decoded));
  const Prior share;
  line("refit as the codec does (check: same as above)", moving_rmse(leave, refit(leave, share, 0, 1.0)),
       moving_rmse(combos, refit(combos, share, 0, 1.0)));
  for (double factor : {10.0, 100.0})
    line(fmt::format("RBF share prior, ridge x{}", factor), moving_rmse(leave, refit(leave, share, 0, factor)),
         moving_rmse(combos, refit(combos, share, 0, factor)));
  for (int extra : {8, 32})
    line(fmt::format("RBF share prior, +{} nearest feature points as drivers", extra),
         moving_rmse(leave, refit(leave, share, extra, 1.0)), moving_rmse(combos, refit(combos, share, extra, 1.0)));
  const Prior leave_surface = surface_prior(leave, 0.2), combos_surface = surface_prior(combos, 0.2);
  auto alone = [](const SplitFit& s, const Prior& prior) {
    MatrixXfR out = s.test_decoded;
    for (int v : s.lining) out.middleCols(3 * v, 3) = prior.test.middleCols(3 * v, 3);
    return out;
  };
  line("surface prior alone (no training)", moving_rmse(leave, alone(leave, leave_surface)),
       moving_rmse(combos, alone(combos, combos_surface)));
  line("oracle: surface prior alone from the true motion around the lining",
       moving_rmse(leave, alone(leave, surface_prior(leave, 0.2, true))),
       moving_rmse(combos, alone(combos, surface_prior(combos, 0.2, true))));
  // The best any lining row over its drivers can do: fitted on the test frames themselves.
  auto on_test = [](SplitFit s) {
    s.train_x = s.test_x;
    s.train_d = s.test_d;
    return s;
  };
  const SplitFit leave_oracle = on_test(leave), combos_oracle = on_test(combos);
  line("oracle: rows fitted on the test frames (RBF share prior, ridge x1)",
       moving_rmse(leave, refit(leave_oracle, share, 0, 1.0)), moving_rmse(combos, refit(combos_oracle, share, 0, 1.0)));
  for (double factor : {1.0, 100.0})
    line(fmt::format("surface prior, residual ridge x{}", factor), moving_rmse(leave, refit(leave, leave_surface, 0, factor)),
         moving_rmse(combos, refit(combos, combos_surface, 0, factor)));
}
