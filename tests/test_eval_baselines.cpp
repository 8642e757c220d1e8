#include "hanimface/eval/baselines.hpp"

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <random>

using namespace hanimface;

namespace {

Eigen::MatrixXd random_points(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd P(n, 3);
  for (int i = 0; i < n; ++i)
    for (int d = 0; d < 3; ++d) P(i, d) = u(rng);
  return P;
}

MatrixXfR random_matrix(int rows, int cols, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  MatrixXfR M(rows, cols);
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) M(i, j) = g(rng);
  return M;
}

MatrixXfR with_rest(MatrixXfR D, const Eigen::MatrixXd& rest) {
  add_rest(D, rest);
  return D;
}

}  // namespace

TEST(EvalBaselines, FeatureDisplacementsReadTheFeatureVertices) {
  const Eigen::MatrixXd rest = random_points(5, 1);
  MatrixXfR D = MatrixXfR::Zero(2, 15);
  D(1, 3 * 4 + 2) = 0.25f;
  const MatrixXfR X = feature_displacements(with_rest(D, rest), rest, {4, 0});
  ASSERT_EQ(X.cols(), 6);
  EXPECT_NEAR(X(1, 2), 0.25f, 1e-6);
  EXPECT_NEAR(X.cwiseAbs().sum(), 0.25f, 1e-5);
  EXPECT_THROW_MSG(feature_displacements(D, rest, {5}), Error, "vertex 5", "5 vertices");
}

TEST(EvalBaselines, RidgeRecoversAnExactlyLinearMap) {
  const int V = 30, K = 5, F = 40;
  const Eigen::MatrixXd rest = random_points(V, 2);
  std::vector<int> features{3, 7, 11, 19, 28};
  MatrixXfR W = random_matrix(3 * K, 3 * V, 3);
  // The map must return the feature displacements at the feature vertices themselves.
  for (int k = 0; k < K; ++k) {
    W.middleCols(3 * features[k], 3).setZero();
    W.block(3 * k, 3 * features[k], 3, 3).setIdentity();
  }
  const MatrixXfR Xtrain = random_matrix(F, 3 * K, 4);
  RidgeOptions o;
  o.relative = 1e-10;
  o.floor = 1e-8;
  RidgeRegression ridge;
  ridge.fit(rest, features, with_rest(Xtrain * W, rest), o);
  const MatrixXfR Xtest = random_matrix(6, 3 * K, 5);
  const MatrixXfR Y = ridge.predict(Xtest);
  const MatrixXfR expected = Xtest * W;
  EXPECT_LT((Y - expected).cwiseAbs().maxCoeff(), 1e-3 * expected.cwiseAbs().maxCoeff());
  EXPECT_EQ(ridge.model_bytes(), 4u * std::min<size_t>(15 * 90, 15 * 40 + 40 * 90));
}

TEST(EvalBaselines, RidgeFloorKeepsUnseenDirectionsBounded) {
  // Training moves feature 0 along x by noise only (1e-7); a test frame moves it by 1.
  const int V = 12, K = 4, F = 40;  // more frames than feature coordinates: x0 is not spanned by the others
  Eigen::MatrixXd rest = random_points(V, 6);
  rest.row(0).setZero();  // keeps the 1e-7 motion representable in float32 positions
  std::vector<int> features{0, 1, 2, 3};
  MatrixXfR D = random_matrix(F, 3 * V, 7);
  for (int f = 0; f < F; ++f) D(f, 0) = 1e-7f * static_cast<float>(f % 2 ? 1 : -1);
  MatrixXfR Xtest = MatrixXfR::Zero(1, 3 * K);
  Xtest(0, 0) = 1.0f;

  RidgeOptions unfloored;
  unfloored.relative = 1e-12;
  unfloored.floor = 0;
  RidgeRegression bad;
  bad.fit(rest, features, with_rest(D, rest), unfloored);
  EXPECT_GT(bad.predict(Xtest).cwiseAbs().maxCoeff(), 100.0f);  // the trap the floor avoids

  RidgeRegression good;
  good.fit(rest, features, with_rest(D, rest), RidgeOptions{});
  EXPECT_LT(good.predict(Xtest).cwiseAbs().maxCoeff(), 1.0f);

  // With the RBF prior the unseen direction falls back to the geometric interpolation.
  RidgeOptions prior;
  prior.prior = RidgePrior::Rbf;
  RidgeRegression shrunk;
  shrunk.fit(rest, features, with_rest(D, rest), prior);
  RbfInterpolator rbf;
  rbf.fit(rest, features);
  const MatrixXfR a = shrunk.predict(Xtest), b = rbf.predict(Xtest);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-3);
}

class EvalRbf : public ::testing::TestWithParam<RbfKernel> {};

TEST_P(EvalRbf, ReproducesAffineFieldsExactly) {
  const Eigen::MatrixXd rest = random_points(60, 8);
  const std::vector<int> features{0, 5, 9, 14, 22, 31, 40, 47, 55, 59};
  Eigen::Matrix3d A;
  A << 0.1, -0.2, 0.05, 0.3, 0.0, -0.1, 0.02, 0.04, 0.2;
  const Eigen::RowVector3d t(0.5, -0.25, 1.0);
  const Eigen::MatrixXd field = (rest * A.transpose()).rowwise() + t;
  MatrixXfR X(1, 3 * features.size());
  for (size_t k = 0; k < features.size(); ++k)
    for (int d = 0; d < 3; ++d) X(0, 3 * k + d) = static_cast<float>(field(features[k], d));
  RbfInterpolator rbf;
  RbfOptions o;
  o.kernel = GetParam();
  rbf.fit(rest, features, o);
  const MatrixXfR Y = rbf.predict(X);
  for (int v = 0; v < 60; ++v)
    for (int d = 0; d < 3; ++d) EXPECT_NEAR(Y(0, 3 * v + d), field(v, d), 1e-4) << "vertex " << v;
}

TEST_P(EvalRbf, InterpolatesAtTheCentres) {
  const Eigen::MatrixXd rest = random_points(40, 9);
  const std::vector<int> features{1, 4, 8, 13, 21, 34, 39};
  const MatrixXfR X = random_matrix(3, 3 * static_cast<int>(features.size()), 10);
  RbfInterpolator rbf;
  RbfOptions o;
  o.kernel = GetParam();
  rbf.fit(rest, features, o);
  const MatrixXfR Y = rbf.predict(X);
  for (int f = 0; f < 3; ++f)
    for (size_t k = 0; k < features.size(); ++k)
      for (int d = 0; d < 3; ++d) EXPECT_NEAR(Y(f, 3 * features[k] + d), X(f, 3 * k + d), 1e-4);
  // Elsewhere it does not just copy: vertex 0 moves, by something other than any single centre.
  EXPECT_GT(Y.row(0).segment(0, 3).norm(), 0.0f);
}

INSTANTIATE_TEST_SUITE_P(Kernels, EvalRbf, ::testing::Values(RbfKernel::Biharmonic, RbfKernel::ThinPlate));

TEST(EvalBaselines, RbfRejectsDegenerateCentres) {
  Eigen::MatrixXd rest = random_points(10, 11);
  rest.col(2).setZero();  // every centre in the plane z = 0: the affine part is undetermined
  RbfInterpolator rbf;
  EXPECT_THROW_MSG(rbf.fit(rest, {0, 1, 2, 3, 4}), Error, "singular");
  EXPECT_THROW_MSG(rbf.fit(rest, {0, 1, 2}), Error, "at least 4");
}

TEST(EvalBaselines, PcaIsExactWhenKReachesTheRank) {
  const int D = 30;
  const MatrixXfR basis = random_matrix(3, D, 12);
  const Eigen::RowVectorXf mean = random_matrix(1, D, 13);
  const MatrixXfR train = (random_matrix(10, 3, 14) * basis).rowwise() + mean;
  const MatrixXfR test = (random_matrix(5, 3, 15) * basis).rowwise() + mean;
  PcaCodec pca;
  pca.fit(train, 5);
  EXPECT_EQ(pca.components(), 3);  // limited by the rank
  EXPECT_LT((pca.decode(pca.encode(test)) - test).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_EQ(pca.model_bytes(), 4u * 30 * 4);
  EXPECT_EQ(pca.stream_bytes_per_frame(), 12.0);
  PcaCodec small;
  small.fit(train, 2);
  EXPECT_GT((small.decode(small.encode(test)) - test).cwiseAbs().maxCoeff(), 1e-2);
}

TEST(EvalBaselines, PcaBudget) {
  // mean 30 floats + k (30 + 10) floats.
  EXPECT_EQ(PcaCodec::components_for_budget(4 * (30 + 3 * 40), 30, 10), 3);
  EXPECT_EQ(PcaCodec::components_for_budget(4 * (30 + 3 * 40) - 1, 30, 10), 2);
  EXPECT_EQ(PcaCodec::components_for_budget(10, 30, 10), 0);
  // 10 vertices, 2 clusters, 5 frames: means 30 floats + k (30 + 2*5) floats.
  EXPECT_EQ(ClusteredPcaCodec::components_for_budget(4 * (30 + 2 * 40), 10, 2, 5), 2);
}

TEST(EvalBaselines, ClusteredPcaIsExactOnTwoPatches) {
  // Two patches of 10 vertices, each moving along its own direction with its own coefficient:
  // rank 1 per patch, rank 2 overall.
  const int V = 20, F = 12;
  const MatrixXfR a = random_matrix(1, 30, 16), b = random_matrix(1, 30, 17);
  const MatrixXfR coeff = random_matrix(F + 4, 2, 18);
  MatrixXfR frames = MatrixXfR::Zero(F + 4, 3 * V);
  frames.leftCols(30) = coeff.col(0) * a;
  frames.rightCols(30) = coeff.col(1) * b;
  const MatrixXfR train = frames.topRows(F), test = frames.bottomRows(4);
  Eigen::VectorXi labels(V);
  labels.head(10).setZero();
  labels.tail(10).setOnes();
  ClusteredPcaCodec cpca;
  cpca.fit(train, labels, 2, 1);
  EXPECT_EQ(cpca.total_components(), 2);
  EXPECT_EQ(cpca.stream_bytes_per_frame(), 8.0);
  EXPECT_EQ(cpca.model_bytes(), 4u * (30 * 2 + 30 * 2));
  EXPECT_LT((cpca.decode(cpca.encode(test)) - test).cwiseAbs().maxCoeff(), 1e-4);
  // Global PCA with the same two coefficients per frame is exact too, with one it is not.
  PcaCodec one;
  one.fit(train, 1);
  EXPECT_GT((one.decode(one.encode(test)) - test).cwiseAbs().maxCoeff(), 1e-2);
  EXPECT_THROW_MSG(cpca.fit(train, labels, 1, 1), Error, "label 1", "outside");
}
