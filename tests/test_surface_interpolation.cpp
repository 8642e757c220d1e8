#include "hanimface/core/error.hpp"
#include "hanimface/mesh/surface_interpolation.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace hanimface {
namespace {

/// A strip of n by m vertices bent into a U (two sheets one `gap` apart, joined at one end), plus
/// a separate triangle far away. Vertex (i, j): i along the strip, j across.
Mesh folded_strip(int n, int m, double gap, std::vector<int>* triangle = nullptr) {
  std::vector<Eigen::Vector3d> pts;
  const double half = 0.5 * (n - 1);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < m; ++j) {
      const double s = static_cast<double>(i);
      Eigen::Vector3d p;
      if (s <= half - 2) p = {half - 2 - s, static_cast<double>(j), gap / 2};        // top sheet, running to x = 0
      else if (s >= half + 2) p = {s - half - 2, static_cast<double>(j), -gap / 2};  // bottom sheet, back out
      else {
        const double a = M_PI * (s - (half - 2)) / 4.0;  // the bend, a half circle of radius gap/2
        p = {-gap / 2 * std::sin(a), static_cast<double>(j), gap / 2 * std::cos(a)};
      }
      pts.push_back(p);
    }
  std::vector<Eigen::Vector3i> tris;
  for (int i = 0; i + 1 < n; ++i)
    for (int j = 0; j + 1 < m; ++j) {
      const int a = i * m + j, b = a + 1, c = a + m, d = c + 1;
      tris.emplace_back(a, c, b);
      tris.emplace_back(b, c, d);
    }
  const int t0 = static_cast<int>(pts.size());
  pts.emplace_back(100, 0, 0);
  pts.emplace_back(101, 0, 0);
  pts.emplace_back(100, 1, 0);
  tris.emplace_back(t0, t0 + 1, t0 + 2);
  if (triangle) *triangle = {t0, t0 + 1, t0 + 2};
  Eigen::MatrixXd V(static_cast<int>(pts.size()), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(static_cast<int>(i)) = pts[i].transpose();
  Eigen::MatrixXi F(static_cast<int>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) F.row(static_cast<int>(t)) = tris[t].transpose();
  return mesh_from_triangles(V, F);
}

TEST(SurfaceInterpolation, InterpolatesTheAnchorsAndReproducesConstants) {
  std::vector<int> tri;
  const Mesh m = folded_strip(25, 5, 0.5, &tri);
  const int mid = 2;
  const std::vector<int> anchors = {0 * 5 + mid, 12 * 5 + mid, 24 * 5 + mid};
  const Eigen::MatrixXf W = surface_biharmonic_weights(m, anchors);
  ASSERT_EQ(W.rows(), m.num_vertices());
  ASSERT_EQ(W.cols(), 3);
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j) EXPECT_EQ(W(anchors[static_cast<size_t>(k)], j), k == j ? 1.0f : 0.0f);
  for (int v = 0; v < 25 * 5; ++v) EXPECT_NEAR(W.row(v).sum(), 1.0f, 1e-4f) << v;
  // the separate triangle holds no anchor: it does not move
  for (int v : tri) EXPECT_EQ(W.row(v).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(SurfaceInterpolation, FollowsTheSurfaceNotTheSpace) {
  // Two anchors at the open ends of the U, 0.2 apart in space but 25 apart along the strip (like
  // the upper and the lower lip across the mouth opening): a vertex on the top sheet next to the
  // bottom anchor follows the top anchor on the surface.
  const Mesh m = folded_strip(31, 5, 0.2);
  const int top = 0 * 5 + 2, bottom = 30 * 5 + 2;
  ASSERT_LT((m.V.row(top) - m.V.row(bottom)).norm(), 0.25);
  const Eigen::MatrixXf W = surface_biharmonic_weights(m, {top, bottom});
  const int near_top = 2 * 5 + 2;  // two steps from the top anchor along the strip
  ASSERT_LT((m.V.row(near_top) - m.V.row(bottom)).norm(), 2.1);
  EXPECT_GT(W(near_top, 0), 0.8f);
  EXPECT_LT(W(near_top, 1), 0.2f);
  // and the weights are symmetric under the strip's mirror (i -> 30 - i), up to the triangle
  // diagonals, which the mirror flips
  for (int i = 0; i <= 30; ++i)
    for (int j = 0; j < 5; ++j) EXPECT_NEAR(W(i * 5 + j, 0), W((30 - i) * 5 + j, 1), 1e-2f) << i << " " << j;
}

TEST(SurfaceInterpolation, RejectsBadAnchors) {
  const Mesh m = folded_strip(9, 3, 0.5);
  EXPECT_THROW_MSG(surface_biharmonic_weights(m, {0, m.num_vertices()}), Error, "anchor 1", "outside");
  EXPECT_THROW_MSG(surface_biharmonic_weights(m, {4, 4}), Error, "vertex 4 is anchor 0 and 1");
}

}  // namespace
}  // namespace hanimface
