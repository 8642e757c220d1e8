#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "test_support.hpp"

#include <Eigen/Geometry>

using namespace hanimface;

TEST(Transfer, SimilarityRecoversScaleRotationTranslation) {
  const Eigen::MatrixXd A = Eigen::MatrixXd::Random(20, 3);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.5, -2, 3);
  const Eigen::MatrixXd B = ((2.5 * R * A.transpose()).colwise() + t).transpose();
  const Similarity T = fit_similarity(A, B);
  EXPECT_NEAR(T.s, 2.5, 1e-12);
  EXPECT_LT((T.R - R).norm(), 1e-12);
  EXPECT_LT((T.t - t).norm(), 1e-12);
  const Similarity rigid = fit_similarity(A, ((R * A.transpose()).colwise() + t).transpose(), false);
  EXPECT_DOUBLE_EQ(rigid.s, 1.0);
  EXPECT_LT((rigid.R - R).norm(), 1e-12);
  // A mirror image is not a rotation: the fit keeps det R = +1.
  Eigen::MatrixXd M = A;
  M.col(0) *= -1;
  EXPECT_NEAR(fit_similarity(A, M).R.determinant(), 1.0, 1e-12);
}

TEST(Transfer, ClosestPointOnMesh) {
  Eigen::MatrixXd V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  const Mesh m = mesh_from_triangles(V, F);
  EXPECT_LT((closest_point_on_mesh(m, {0.2, 0.3, 5}) - Eigen::Vector3d(0.2, 0.3, 0)).norm(), 1e-15);
  EXPECT_LT((closest_point_on_mesh(m, {-1, -1, 0}) - Eigen::Vector3d(0, 0, 0)).norm(), 1e-15);
  EXPECT_LT((closest_point_on_mesh(m, {1, 1, 0}) - Eigen::Vector3d(0.5, 0.5, 0)).norm(), 1e-15);
  EXPECT_LT((closest_point_on_mesh(m, {0.5, -2, 1}) - Eigen::Vector3d(0.5, 0, 0)).norm(), 1e-15);
}
