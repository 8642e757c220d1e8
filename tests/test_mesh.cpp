#include <random>
#include "hanimface/io/obj.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/mesh/weld.hpp"
#include "test_support.hpp"

using namespace hanimface;

namespace {
// An n by n grid of quads in the z=0 plane, vertices offset by `first`.
void add_grid(Mesh& m, int n, double x0, int group_part = -1) {
  const int first = m.num_vertices();
  Eigen::MatrixXd V(m.V.rows() + (n + 1) * (n + 1), 3);
  V.topRows(m.V.rows()) = m.V;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) V.row(first + j * (n + 1) + i) << x0 + i, j, 0;
  m.V = V;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = first + j * (n + 1) + i;
      const int q[4] = {a, a + 1, a + n + 2, a + n + 1};
      m.add_polygon(q);
      if (group_part >= 0) m.poly_part.push_back(group_part);
    }
  triangulate(m);
}
}  // namespace

TEST(Topology, AdjacencyUsesPolygonEdges) {
  Mesh m;
  add_grid(m, 1, 0);
  const Adjacency a = vertex_adjacency(m);
  EXPECT_EQ(a.degree(0), 2);  // not the quad's diagonal
  EXPECT_EQ(vertex_adjacency(m.F, 4).degree(0), 3);
}

TEST(Topology, ComponentsAndBoundaryLoops) {
  Mesh m;
  add_grid(m, 3, 0);
  add_grid(m, 2, 10);
  const Components c = connected_components(vertex_adjacency(m));
  ASSERT_EQ(c.count(), 2);
  EXPECT_EQ(c.sizes[0], 16);
  EXPECT_EQ(c.sizes[1], 9);
  auto loops = boundary_loops(m.F, m.num_vertices());
  ASSERT_EQ(loops.size(), 2u);
  std::vector<size_t> lens{loops[0].size(), loops[1].size()};
  std::sort(lens.begin(), lens.end());
  EXPECT_EQ(lens, (std::vector<size_t>{8, 12}));
  // Consecutive loop vertices are mesh neighbours.
  const Adjacency a = vertex_adjacency(m);
  for (const auto& loop : loops)
    for (size_t k = 0; k < loop.size(); ++k) {
      auto nb = a.of(loop[k]);
      EXPECT_TRUE(std::find(nb.begin(), nb.end(), loop[(k + 1) % loop.size()]) != nb.end());
    }
}

TEST(Topology, HoleGivesASecondLoop) {
  // A 3x3 grid with the centre quad removed: outer loop of 12, inner of 4.
  Mesh full;
  add_grid(full, 3, 0);
  Mesh m;
  m.V = full.V;
  for (int p = 0; p < full.num_polygons(); ++p)
    if (p != 4) m.add_polygon(full.polygon(p));
  triangulate(m);
  auto loops = boundary_loops(m.F, m.num_vertices());
  ASSERT_EQ(loops.size(), 2u);
  EXPECT_EQ(loops[0].size() + loops[1].size(), 16u);
}

TEST(Weld, MergesSplitPatchesAndKeepsMaps) {
  // Two grids sharing the column x = 2: a split mesh as the Web3D files store regions.
  Mesh m;
  add_grid(m, 2, 0);
  add_grid(m, 2, 2);
  m.V(9, 1) += 1e-9;  // not bit-identical, as exported files are not
  const WeldResult w = weld(m, {});
  EXPECT_EQ(w.mesh.num_vertices(), 18 - 3);
  EXPECT_EQ(w.mesh.num_polygons(), 8);
  EXPECT_EQ(connected_components(vertex_adjacency(w.mesh)).count(), 1);
  EXPECT_EQ(boundary_loops(w.mesh.F, w.mesh.num_vertices()).size(), 1u);
  for (int v = 0; v < m.num_vertices(); ++v) {
    const int n = w.old_to_new[v];
    EXPECT_LT((w.mesh.V.row(n) - m.V.row(v)).norm(), 1e-8);
    const auto begin = w.new_to_old.begin() + w.new_to_old_offsets[static_cast<size_t>(n)];
    const auto end = w.new_to_old.begin() + w.new_to_old_offsets[static_cast<size_t>(n) + 1];
    EXPECT_NE(std::find(begin, end, v), end);
  }
  EXPECT_EQ(w.new_to_old.size(), 18u);
}

TEST(Weld, GroupsAndBordersConstrainMerging) {
  Mesh m;
  add_grid(m, 2, 0);
  add_grid(m, 2, 2);
  // A tolerance of 1.5 grid cells would merge everything without constraints.
  WeldOptions loose;
  loose.relative_tolerance = 0.3;
  EXPECT_LT(weld(m, loose).mesh.num_vertices(), 8);
  WeldOptions grouped = loose;
  grouped.groups = Eigen::VectorXi::Zero(18);
  grouped.groups.tail(9).setOnes();
  grouped.relative_tolerance = 1e-6;
  EXPECT_EQ(weld(m, grouped).mesh.num_vertices(), 15);
  // Two vertices of one group never merge, even when they coincide.
  Mesh dup;
  add_grid(dup, 1, 0);
  dup.V.row(1) = dup.V.row(0);
  WeldOptions g2;
  g2.groups = Eigen::VectorXi::Zero(4);
  EXPECT_EQ(weld(dup, g2).mesh.num_vertices(), 4);
  EXPECT_EQ(weld(dup, {}).mesh.num_vertices(), 3);
  EXPECT_EQ(weld(dup, {}).mesh.num_polygons(), 1);
  // Borders only: an interior vertex on top of another stays apart.
  Mesh inner;
  add_grid(inner, 2, 0);
  add_grid(inner, 2, 0.0);
  WeldOptions borders;
  borders.borders_only = true;
  EXPECT_EQ(weld(inner, borders).mesh.num_vertices(), 9 + 1);
}

TEST(Mesh, PositionHashIgnoresTinyNoiseButNotMotion) {
  // A row of points 1e6 long: the hash's quantum (1e-6 of the diagonal) is then 1, and integer
  // coordinates lie in the middle of their cells, so noise of up to 0.05 quanta on every interior
  // coordinate must not change the hash, while moving one point by one quantum must.
  Eigen::MatrixXd V = Eigen::MatrixXd::Zero(50, 3);
  for (int i = 1; i < 49; ++i) V(i, 0) = 1000.0 * i + 7;
  V(49, 0) = 1e6;
  const auto h = position_hash(V);
  Eigen::MatrixXd noisy = V;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> noise(-0.05, 0.05);
  for (int i = 1; i < 49; ++i)
    for (int c = 0; c < 3; ++c) noisy(i, c) += noise(rng);
  ASSERT_NE(noisy, V);
  EXPECT_EQ(position_hash(noisy), h);
  Eigen::MatrixXd moved = V;
  moved(3, 1) += 1.0;
  EXPECT_NE(position_hash(moved), h);
  EXPECT_EQ(position_hash(V), h);
}
