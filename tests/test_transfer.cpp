#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "hanimface/procedural/head.hpp"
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

TEST(Transfer, ProceduralHeadToACoarserRemeshOfItself) {
  // Different topology, known answer: the recipes place the same anatomical points on both.
  const ProceduralHead fine = make_procedural_head();
  HeadOptions coarse_options;
  coarse_options.resolution = 72;
  const ProceduralHead coarse = make_procedural_head(coarse_options);
  const Mesh& a = fine.shapes.neutral;
  const Mesh& b = coarse.shapes.neutral;
  ASSERT_NE(a.num_vertices(), b.num_vertices());
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(fine));
  const FeaturePoints truth = make_feature_points(b, 3, place_procedural_head_loe3(coarse));
  const TransferResult r = transfer_points(a, pa, b);
  ASSERT_EQ(r.points.size(), truth.size());
  EXPECT_EQ(check_feature_points(r.points, b, 3, false, "transferred").errors, std::vector<std::string>{});
  std::vector<double> face;
  for (size_t i = 0; i < r.report.size(); ++i)
    if (r.report[i].face_area) face.push_back((r.points.positions.row(static_cast<Eigen::Index>(i)) - truth.positions.row(static_cast<Eigen::Index>(i))).norm());
  std::sort(face.begin(), face.end());
  ASSERT_GT(face.size(), 60u);
  // Documented in docs/landmarks.md: the median face-area point lands within 1 cm (2.8% of the
  // 36 cm diagonal) of where the recipes put it.
  EXPECT_LT(face[face.size() / 2], 1.0);
  EXPECT_LT(r.median_face_residual, 0.02 * r.target_diagonal);
}

TEST(Transfer, RefusesAPoorFit) {
  const ProceduralHead head = make_procedural_head();
  const Mesh& a = head.shapes.neutral;
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(head));
  // A flat plate is no face: the fitted face points stay far from it.
  constexpr int n = 30;
  Eigen::MatrixXd V((n + 1) * (n + 1), 3);
  Eigen::MatrixXi F(2 * n * n, 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) V.row(j * (n + 1) + i) << i - n / 2, j - n / 2, 0;
  for (int j = 0, f = 0; j < n; ++j)
    for (int i = 0; i < n; ++i, f += 2) {
      const int c = j * (n + 1) + i;
      F.row(f) << c, c + 1, c + n + 2;
      F.row(f + 1) << c, c + n + 2, c + n + 1;
    }
  const Mesh plate = mesh_from_triangles(V, F);
  TransferOptions o;
  o.max_median_residual = 0.001;
  EXPECT_THROW_MSG(transfer_points(a, pa, plate, std::nullopt, o), Error, "poor fit");
}
