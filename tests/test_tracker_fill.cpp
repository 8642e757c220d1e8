// The tracker-side fill of feature points (tracking/tracker_fill.hpp).
#include "test_support.hpp"

#include "hanimface/expression/codec.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/tracking/tracker_fill.hpp"

#include <fmt/format.h>

#include <cmath>
#include <random>

using namespace hanimface;

namespace {

// A curved grid patch, n by n vertices (a cylinder section), triangulated.
Mesh patch(int n) {
  Mesh m;
  m.V.resize(n * n, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double a = 1.2 * (static_cast<double>(i) / (n - 1) - 0.5);
      m.V.row(i * n + j) << std::sin(a), static_cast<double>(j) / (n - 1) - 0.5, std::cos(a);
    }
  m.F.resize(2 * (n - 1) * (n - 1), 3);
  int f = 0;
  for (int i = 0; i + 1 < n; ++i)
    for (int j = 0; j + 1 < n; ++j) {
      const int a = i * n + j, b = a + 1, c = a + n, d = c + 1;
      m.F.row(f++) << a, c, b;
      m.F.row(f++) << b, c, d;
    }
  return m;
}

// Three smooth motions mixed by W (#F by 3).
MatrixXfR mixes(const Mesh& mesh, const Eigen::MatrixXd& W) {
  MatrixXfR out(W.rows(), 3 * mesh.num_vertices());
  for (Eigen::Index f = 0; f < W.rows(); ++f)
    for (int v = 0; v < mesh.num_vertices(); ++v) {
      const Eigen::Vector3d p = mesh.V.row(v);
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d.z() += W(f, 0) * 0.05 * std::exp(-8 * (p.x() * p.x() + p.y() * p.y()));
      d.y() += W(f, 1) * 0.04 * std::max(0.0, p.x());
      d.x() += W(f, 2) * 0.03 * std::sin(3 * p.y());
      out.block(f, 3 * v, 1, 3) = (p + d).transpose().cast<float>();
    }
  return out;
}

Eigen::MatrixXd random_weights(int rows, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> U(-1, 1);
  Eigen::MatrixXd W(rows, 3);
  for (Eigen::Index i = 0; i < W.size(); ++i) W.data()[i] = U(rng);
  return W;
}

struct Fixture {
  Mesh mesh;
  std::vector<int> features;
  std::vector<std::string> names;
  Eigen::VectorXi labels;
  MatrixXfR train;
};

Fixture fixture() {
  const int n = 21;
  Fixture fx;
  fx.mesh = patch(n);
  fx.features = {2 * n + 2, 2 * n + 10, 2 * n + 18, 10 * n + 2, 10 * n + 10, 10 * n + 18, 18 * n + 2, 18 * n + 10, 18 * n + 18};
  for (size_t k = 0; k < fx.features.size(); ++k) fx.names.push_back(fmt::format("p{}", k));
  fx.labels = partition_mesh(fx.mesh, fx.features, nullptr).labels;
  fx.train = mixes(fx.mesh, random_weights(30, 5));
  return fx;
}

MatrixXfR feature_dr(const Fixture& fx, const MatrixXfR& frames) {
  MatrixXfR dr(frames.rows(), 3 * static_cast<Eigen::Index>(fx.features.size()));
  for (Eigen::Index f = 0; f < frames.rows(); ++f)
    for (size_t k = 0; k < fx.features.size(); ++k)
      for (int c = 0; c < 3; ++c)
        dr(f, 3 * static_cast<Eigen::Index>(k) + c) =
            frames(f, 3 * fx.features[k] + c) - static_cast<float>(fx.mesh.V(fx.features[k], c));
  return dr;
}

// Tracks of only the `observed` feature points of `frames`.
Tracks partial_tracks(const Fixture& fx, const MatrixXfR& frames, const std::vector<int>& observed) {
  Tracks t;
  t.positions.resize(frames.rows(), 3 * static_cast<Eigen::Index>(observed.size()));
  for (size_t i = 0; i < observed.size(); ++i) {
    t.names.push_back(fx.names[static_cast<size_t>(observed[i])]);
    t.positions.middleCols(3 * static_cast<Eigen::Index>(i), 3) =
        frames.middleCols(3 * fx.features[static_cast<size_t>(observed[i])], 3);
  }
  for (Eigen::Index f = 0; f < frames.rows(); ++f) t.frames.push_back(static_cast<double>(f));
  return t;
}

}  // namespace

// Training spans three motions; the observed points see all three, so the missing points'
// motion is a linear function of what is observed: the partial decode equals the full decode.
TEST(TrackerFill, DecodeReproducesTheFullDecodeWhereTrainingDeterminesTheMissingPoints) {
  const Fixture fx = fixture();
  const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1);
  const MatrixXfR test = mixes(fx.mesh, random_weights(12, 9));
  Tracks full;
  full.names = fx.names;
  full.positions.resize(test.rows(), 3 * static_cast<Eigen::Index>(fx.features.size()));
  for (size_t k = 0; k < fx.features.size(); ++k)
    full.positions.middleCols(3 * static_cast<Eigen::Index>(k), 3) = test.middleCols(3 * fx.features[k], 3);
  const std::vector<int> observed = {0, 2, 4, 6, 8};
  const MatrixXfR train_dr = feature_dr(fx, fx.train);
  MissingPointOptions o;
  o.ridge_relative = 1e-9;
  o.ridge_floor = 0.0;
  MissingPointFill fill;
  fill.fit(fx.mesh.V, fx.features, observed, &train_dr, o);
  EXPECT_TRUE(fill.trained());
  EXPECT_EQ(fill.missing(), (std::vector<int>{1, 3, 5, 7}));
  const Tracks completed = complete_tracks(model, partial_tracks(fx, test, observed), fill);
  EXPECT_LT((completed.positions - full.positions).cwiseAbs().maxCoeff(), 1e-5);
  const MatrixXfR a = decode(model, full), b = decode(model, completed);
  const double scale = (a - mixes(fx.mesh, Eigen::MatrixXd::Zero(test.rows(), 3))).cwiseAbs().maxCoeff();
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-4 * scale);
  // Geometry alone cannot know the puff's shape: it does worse on these frames than training.
  MissingPointFill geo;
  geo.fit(fx.mesh.V, fx.features, observed, nullptr, o);
  EXPECT_FALSE(geo.trained());
  const MatrixXfR c = decode(model, complete_tracks(model, partial_tracks(fx, test, observed), geo));
  EXPECT_GT((a - c).cwiseAbs().maxCoeff(), 10 * (a - b).cwiseAbs().maxCoeff());
}

// The geometric fill carries an affine displacement field exactly (the RBF's affine part).
TEST(TrackerFill, GeometricFillReproducesAffineMotion) {
  const Fixture fx = fixture();
  const std::vector<int> observed = {0, 2, 4, 6, 7};
  MissingPointFill fill;
  fill.fit(fx.mesh.V, fx.features, observed);
  Eigen::Matrix3d A;
  A << 0.01, -0.02, 0.005, 0.0, 0.015, 0.01, -0.01, 0.0, 0.02;
  const Eigen::Vector3d t(0.01, 0.02, -0.03);
  MatrixXfR obs(1, 3 * 5), all(1, 3 * 9);
  for (size_t k = 0; k < fx.features.size(); ++k)
    all.block(0, 3 * static_cast<Eigen::Index>(k), 1, 3) =
        (A * fx.mesh.V.row(fx.features[k]).transpose() + t).transpose().cast<float>();
  for (size_t i = 0; i < observed.size(); ++i)
    obs.block(0, 3 * static_cast<Eigen::Index>(i), 1, 3) = all.block(0, 3 * observed[i], 1, 3);
  EXPECT_LT((fill.fill(obs) - all).cwiseAbs().maxCoeff(), 1e-6);
}

// Where training never moved the points, the regression falls back to geometry, not to zero.
TEST(TrackerFill, UntrainedDirectionsFallBackToGeometry) {
  const Fixture fx = fixture();
  const std::vector<int> observed = {0, 2, 4, 6, 8};
  const MatrixXfR still = MatrixXfR::Zero(10, 3 * 9);
  MissingPointFill geo, trained;
  geo.fit(fx.mesh.V, fx.features, observed);
  trained.fit(fx.mesh.V, fx.features, observed, &still);
  EXPECT_TRUE(trained.trained());
  EXPECT_LT((geo.map() - trained.map()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_GT(geo.map().cwiseAbs().maxCoeff(), 0.1);
}

TEST(TrackerFill, RejectsBadIndicesAndUnknownRegions) {
  const Fixture fx = fixture();
  MissingPointFill fill;
  EXPECT_THROW_MSG(fill.fit(fx.mesh.V, fx.features, {0, 9}), Error, "outside 0..8");
  EXPECT_THROW_MSG(fill.fit(fx.mesh.V, fx.features, {1, 1, 2, 3}), Error, "twice");
  EXPECT_THROW_MSG(fill.fit(fx.mesh.V, fx.features, {3, 1, 2, 0}), Error, "ascend");
  const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1);
  EXPECT_THROW_MSG(observed_regions(model, {"p0", "nose"}), Error, "'nose'");
  EXPECT_THROW_MSG(observed_regions(model, {"p0", "p0"}), Error, "twice");
  fill.fit(fx.mesh.V, fx.features, {0, 1, 3, 4, 8});
  Tracks t = partial_tracks(fx, fx.train, {0, 1, 3, 4, 6});
  EXPECT_THROW_MSG(complete_tracks(model, t, fill), Error, "other observed regions");
}
