#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"
#include "test_support.hpp"

#include <Eigen/Eigenvalues>

#include <cmath>
#include <limits>

using namespace hanimface;

namespace {

constexpr int kCols = 20, kRows = 8;
int vid(int i, int j) { return j * (kCols + 1) + i; }

// A (kCols x kRows) quad strip. Columns x < 10 bend in z with sin(t), columns x >= 10 shear in x
// with cos(2t): two patches whose motions need different bases.
struct TwoPatches {
  Mesh mesh;
  Animation anim;
};

TwoPatches two_patches(int frames = 12, bool with_island = false) {
  TwoPatches t;
  const int nv = (kCols + 1) * (kRows + 1) + (with_island ? 3 : 0);
  t.mesh.V.resize(nv, 3);
  for (int j = 0; j <= kRows; ++j)
    for (int i = 0; i <= kCols; ++i) t.mesh.V.row(vid(i, j)) << i, j, 0;
  for (int j = 0; j < kRows; ++j)
    for (int i = 0; i < kCols; ++i) {
      const int q[4] = {vid(i, j), vid(i + 1, j), vid(i + 1, j + 1), vid(i, j + 1)};
      t.mesh.add_polygon(q);
    }
  if (with_island) {
    const int base = (kCols + 1) * (kRows + 1);
    t.mesh.V.row(base) << 30, 0, 0;
    t.mesh.V.row(base + 1) << 31, 0, 0;
    t.mesh.V.row(base + 2) << 30, 1, 0;
    const int tri[3] = {base, base + 1, base + 2};
    t.mesh.add_polygon(tri);
  }
  triangulate(t.mesh);
  t.anim.rest = t.mesh.V;
  t.anim.frames.resize(frames, nv * 3);
  for (int f = 0; f < frames; ++f) {
    const double s = std::sin(0.7 * f), c = std::cos(1.4 * f);
    for (int v = 0; v < nv; ++v) {
      Eigen::Vector3d p = t.mesh.V.row(v).transpose();
      const double x = p.x(), y = p.y();
      if (x < 9.5) p.z() += 0.1 * (x + 1) * s;
      else if (x < 25) p.x() += 0.1 * (y + 1) * c;
      for (int k = 0; k < 3; ++k) t.anim.frames(f, v * 3 + k) = static_cast<float>(p[k]);
    }
  }
  return t;
}

// Two patches with a small deterministic jitter per vertex and frame: no two vertices move alike,
// so clustered PCA takes several iterations to settle and ties cannot hide a wrong residual.
TwoPatches jittered_patches() {
  TwoPatches t = two_patches(16);
  for (int f = 0; f < t.anim.num_frames(); ++f)
    for (Eigen::Index c = 0; c < t.anim.frames.cols(); ++c)
      t.anim.frames(f, c) += 0.02f * static_cast<float>(std::sin(12.9898 * static_cast<double>(c) + 78.233 * f));
  return t;
}

// Sattler et al.'s iteration written the plain way: every region's mean and basis from its rows,
// every vertex against every region, each iteration. The library keeps moments and residuals
// from one iteration to the next; it must make the same choices.
struct ReferenceCpca {
  Eigen::VectorXi labels;
  std::vector<double> errors;
  std::vector<int> moved;
};

ReferenceCpca reference_cpca(const Eigen::MatrixXd& A, const std::vector<int>& seeds, int k, double tolerance) {
  const Eigen::Index n = A.rows(), D = A.cols();
  const int K = static_cast<int>(seeds.size());
  ReferenceCpca out;
  out.labels.resize(n);
  for (Eigen::Index v = 0; v < n; ++v) {
    double best = std::numeric_limits<double>::infinity();
    for (int r = 0; r < K; ++r) {
      const double d = (A.row(v) - A.row(seeds[static_cast<size_t>(r)])).squaredNorm();
      if (d < best) best = d, out.labels[v] = r;
    }
  }
  for (int r = 0; r < K; ++r) out.labels[seeds[static_cast<size_t>(r)]] = r;
  double previous = std::numeric_limits<double>::infinity();
  for (int it = 0; it < 50; ++it) {
    std::vector<Eigen::RowVectorXd> means(static_cast<size_t>(K));
    std::vector<Eigen::MatrixXd> bases(static_cast<size_t>(K));  // D by k, zero columns past the rank
    for (int r = 0; r < K; ++r) {
      std::vector<Eigen::Index> rows;
      for (Eigen::Index v = 0; v < n; ++v)
        if (out.labels[v] == r) rows.push_back(v);
      Eigen::MatrixXd R(static_cast<Eigen::Index>(rows.size()), D);
      for (size_t i = 0; i < rows.size(); ++i) R.row(static_cast<Eigen::Index>(i)) = A.row(rows[i]);
      means[static_cast<size_t>(r)] = R.colwise().mean();
      R.rowwise() -= means[static_cast<size_t>(r)];
      const Eigen::MatrixXd C = R.transpose() * R;
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(C);
      Eigen::MatrixXd B = es.eigenvectors().rightCols(k);
      for (int q = 0; q < k; ++q)
        if (es.eigenvalues()[D - k + q] <= 1e-12 * C.trace()) B.col(q).setZero();
      bases[static_cast<size_t>(r)] = B;
    }
    Eigen::VectorXi next = out.labels;
    double error = 0;
    for (Eigen::Index v = 0; v < n; ++v) {
      double best = std::numeric_limits<double>::infinity();
      for (int r = 0; r < K; ++r) {
        const Eigen::RowVectorXd d = A.row(v) - means[static_cast<size_t>(r)];
        const double e = d.squaredNorm() - (d * bases[static_cast<size_t>(r)]).squaredNorm();
        if (r == 0 || e < best - 1e-12 * (1.0 + std::abs(best))) best = e, next[v] = r;
      }
      error += std::max(0.0, best);
    }
    for (int r = 0; r < K; ++r) next[seeds[static_cast<size_t>(r)]] = r;
    out.moved.push_back(static_cast<int>((next.array() != out.labels.array()).count()));
    out.errors.push_back(error);
    out.labels = next;
    if (out.moved.back() == 0 || std::abs(previous - error) <= tolerance * error) break;
    previous = error;
  }
  return out;
}

// The true split: columns x < 10 are region 0 (feature point on the left), the rest region 1.
int wrongly_split(const Partition& p) {
  int wrong = 0;
  for (int j = 0; j <= kRows; ++j)
    for (int i = 0; i <= kCols; ++i) wrong += p.labels[vid(i, j)] != (i < 10 ? 0 : 1);
  return wrong;
}

// Off-centre feature points: plain expansion draws the border at column 7, not 10.
const std::vector<int> kSeeds = {vid(2, 4), vid(12, 4)};

}  // namespace

TEST(Partition, ExpansionLabelsEveryVertexInConnectedRegions) {
  const TwoPatches t = two_patches();
  for (auto m : {PartitionMethod::Expand, PartitionMethod::Geodesic}) {
    PartitionOptions o;
    o.method = m;
    const Partition p = partition_mesh(t.mesh, kSeeds, nullptr, o);
    EXPECT_EQ((p.labels.array() < 0).count(), 0);
    EXPECT_TRUE(regions_connected(t.mesh, p.labels, 2));
    // Round-based growth meets halfway between the seeds (columns 2 and 12).
    EXPECT_EQ(p.labels[vid(7, 4)], 0);
    EXPECT_EQ(p.labels[vid(8, 4)], 1);
    EXPECT_GT(wrongly_split(p), 0);  // it ignores motion
  }
}

TEST(Partition, GeodesicExpansionFollowsEdgeLengthsNotRounds) {
  // A strip of quads whose left ten columns are 1 apart and right ten 0.1 apart, seeds at both
  // ends: rounds meet at column 10, edge-length distance halfway along (between columns 5 and 6).
  Eigen::MatrixXd V(42, 3);
  for (int i = 0; i <= 20; ++i)
    for (int j = 0; j < 2; ++j) V.row(2 * i + j) << (i <= 10 ? i : 10 + 0.1 * (i - 10)), 0.05 * j, 0.0;
  Eigen::MatrixXi F(40, 3);
  for (int i = 0; i < 20; ++i) {
    F.row(2 * i) << 2 * i, 2 * i + 2, 2 * i + 1;
    F.row(2 * i + 1) << 2 * i + 1, 2 * i + 2, 2 * i + 3;
  }
  const Mesh strip = mesh_from_triangles(V, F);
  PartitionOptions o;
  o.method = PartitionMethod::Expand;
  const Partition rounds = partition_mesh(strip, {0, 40}, nullptr, o);
  o.method = PartitionMethod::Geodesic;
  const Partition geodesic = partition_mesh(strip, {0, 40}, nullptr, o);
  EXPECT_EQ(rounds.labels[2 * 8], 0);
  EXPECT_EQ(rounds.labels[2 * 12], 1);
  EXPECT_EQ(geodesic.labels[2 * 5], 0);
  EXPECT_EQ(geodesic.labels[2 * 6], 1);
  EXPECT_EQ(geodesic.labels[2 * 8], 1);
  EXPECT_TRUE(regions_connected(strip, geodesic.labels, 2));
}

TEST(Partition, ExpansionIsRoundBasedWithDeterministicTies) {
  // Seeds two apart on a line of quads: the middle column is reached by both in the same round
  // and goes to the smaller region index.
  const TwoPatches t = two_patches();
  PartitionOptions o;
  const Partition p = partition_mesh(t.mesh, {vid(4, 4), vid(6, 4)}, nullptr, o);
  EXPECT_EQ(p.labels[vid(5, 4)], 0);
  const Partition q = partition_mesh(t.mesh, {vid(6, 4), vid(4, 4)}, nullptr, o);
  EXPECT_EQ(q.labels[vid(5, 4)], 0);  // now the seed at column 6 is region 0
  EXPECT_EQ(q.labels[vid(4, 4)], 1);
}

TEST(Partition, ClusteredPcaAndHybridFindTheMotionSplit) {
  const TwoPatches t = two_patches();
  PartitionOptions o;
  o.basis = 1;
  o.progress = false;
  o.method = PartitionMethod::Expand;
  const double expand_error = partition_mesh(t.mesh, kSeeds, &t.anim, o).recovery_rmse;
  for (auto m : {PartitionMethod::ClusteredPca, PartitionMethod::Hybrid}) {
    o.method = m;
    const Partition p = partition_mesh(t.mesh, kSeeds, &t.anim, o);
    EXPECT_EQ(wrongly_split(p), 0) << method_name(m);
    EXPECT_LT(p.recovery_rmse, 1e-6) << method_name(m);
    EXPECT_GT(expand_error, 1e-3);
    ASSERT_FALSE(p.history.empty());
    EXPECT_EQ(p.history.back().moved, 0) << method_name(m);
  }
  o.method = PartitionMethod::Hybrid;
  const Partition h = partition_mesh(t.mesh, kSeeds, &t.anim, o);
  EXPECT_TRUE(regions_connected(t.mesh, h.labels, 2));
  EXPECT_EQ(h.labels[kSeeds[0]], 0);
  EXPECT_EQ(h.labels[kSeeds[1]], 1);
}

TEST(Partition, DeterministicForASeed) {
  const TwoPatches t = two_patches();
  PartitionOptions o;
  o.method = PartitionMethod::ClusteredPca;
  o.kmeans_plus_plus = true;
  o.seed = 5;
  o.progress = false;
  EXPECT_EQ(partition_mesh(t.mesh, kSeeds, &t.anim, o).labels, partition_mesh(t.mesh, kSeeds, &t.anim, o).labels);
}

TEST(Partition, FramesWithoutMotion) {
  TwoPatches t = two_patches();
  for (int f = 0; f < t.anim.num_frames(); ++f) t.anim.frame(f) = t.mesh.V.cast<float>();
  PartitionOptions o;
  o.progress = false;
  for (auto m : {PartitionMethod::ClusteredPca, PartitionMethod::Hybrid}) {
    o.method = m;
    const Partition p = partition_mesh(t.mesh, kSeeds, &t.anim, o);
    EXPECT_EQ((p.labels.array() < 0).count(), 0);
    EXPECT_EQ(p.recovery_rmse, 0.0);
  }
}

TEST(Partition, ComponentsWithoutFeaturePoints) {
  const TwoPatches t = two_patches(12, true);
  PartitionOptions o;
  const int island = (kCols + 1) * (kRows + 1);
  const Partition nearest = partition_mesh(t.mesh, kSeeds, nullptr, o);
  EXPECT_EQ(nearest.labels[island], 1);  // nearer to the seed at column 12
  EXPECT_EQ(nearest.labels[island + 2], 1);
  o.orphans = OrphanRule::Static;
  const Partition still = partition_mesh(t.mesh, kSeeds, nullptr, o);
  EXPECT_EQ(still.labels[island], -1);
  EXPECT_EQ((still.labels.array() < 0).count(), 3);
  o.method = PartitionMethod::Hybrid;
  o.progress = false;
  const Partition h = partition_mesh(t.mesh, kSeeds, &t.anim, o);
  EXPECT_EQ(h.labels[island], -1);
}

TEST(Partition, RegionGraphNeighboursAndBoundaries) {
  const TwoPatches t = two_patches();
  const Partition p = partition_mesh(t.mesh, kSeeds, nullptr, {});
  const RegionGraph g = region_graph(t.mesh, p.labels, 2);
  EXPECT_EQ(g.neighbors[0], std::vector<int>{1});
  EXPECT_EQ(g.boundary_vertices[0].size(), static_cast<size_t>(kRows + 1));
  EXPECT_EQ(g.sizes[0] + g.sizes[1], t.mesh.num_vertices());
}

TEST(Partition, BadInputs) {
  const TwoPatches t = two_patches(3);
  PartitionOptions o;
  EXPECT_THROW_MSG(partition_mesh(t.mesh, {}, nullptr, o), Error, "no feature points");
  EXPECT_THROW_MSG(partition_mesh(t.mesh, {0, 100000}, nullptr, o), Error, "vertex 100000", "outside");
  EXPECT_THROW_MSG(partition_mesh(t.mesh, {5, 5}, nullptr, o), Error, "both on vertex 5");
  o.method = PartitionMethod::ClusteredPca;
  EXPECT_THROW_MSG(partition_mesh(t.mesh, kSeeds, nullptr, o), Error, "needs an animation");
  o.basis = 4;
  EXPECT_THROW_MSG(partition_mesh(t.mesh, kSeeds, &t.anim, o), Error, "3 frames are fewer than the basis size 4");
  Animation wrong = t.anim;
  wrong.frames.conservativeResize(3, 30);
  wrong.rest.conservativeResize(10, 3);
  o.basis = 1;
  EXPECT_THROW_MSG(partition_mesh(t.mesh, kSeeds, &wrong, o), Error, "10 vertices");
  EXPECT_THROW_MSG(parse_partition_method("kmeans"), Error, "expand, geodesic, cpca or hybrid");
}

TEST(Partition, ClusteredPcaMatchesThePlainIteration) {
  const TwoPatches t = jittered_patches();
  const std::vector<int> seeds = {vid(2, 4), vid(12, 4), vid(5, 1), vid(17, 7), vid(9, 6)};
  PartitionOptions o;
  o.method = PartitionMethod::ClusteredPca;
  o.basis = 2;
  o.progress = false;
  o.tolerance = 0;  // to the end: until no vertex moves
  const Partition p = partition_mesh(t.mesh, seeds, &t.anim, o);
  const ReferenceCpca ref = reference_cpca(trajectory_matrix(t.anim), seeds, o.basis, o.tolerance);
  ASSERT_GE(ref.moved.size(), 3u);  // several iterations, so the kept moments and residuals are used
  ASSERT_EQ(p.history.size(), ref.moved.size());
  for (size_t i = 0; i < ref.moved.size(); ++i) {
    EXPECT_EQ(p.history[i].moved, ref.moved[i]) << "iteration " << i;
    // The library forms residuals from single-precision products, the reference in double.
    EXPECT_NEAR(p.history[i].error, ref.errors[i], 1e-3 * ref.errors[i]) << "iteration " << i;
  }
  EXPECT_EQ(p.labels, ref.labels);
}

// The basis size is what clustered PCA fits: on the jittered two patches more vectors per region
// reconstruct strictly better, in the iteration's own error and in the recovery error, and one
// vector against four changes the result.
TEST(Partition, ClusteredPcaUsesTheBasisSizeItIsGiven) {
  const TwoPatches t = jittered_patches();
  const std::vector<int> seeds = {vid(2, 4), vid(12, 4), vid(5, 1), vid(17, 7), vid(9, 6)};
  PartitionOptions o;
  o.method = PartitionMethod::ClusteredPca;
  o.progress = false;
  std::vector<Partition> by_k;
  for (int k : {1, 2, 4}) {
    o.basis = k;
    by_k.push_back(partition_mesh(t.mesh, seeds, &t.anim, o));
    ASSERT_FALSE(by_k.back().history.empty());
  }
  for (size_t i = 1; i < by_k.size(); ++i) {
    EXPECT_LT(by_k[i].recovery_rmse, by_k[i - 1].recovery_rmse) << i;
    EXPECT_LT(by_k[i].history.back().error, by_k[i - 1].history.back().error) << i;
  }
  EXPECT_TRUE(by_k[0].labels != by_k[2].labels || by_k[0].recovery_rmse != by_k[2].recovery_rmse);
}

TEST(Partition, PruningAndWarmStartsChangeNoChoice) {
  // The bound-based skipping of residuals and the warm-started eigen-solves are shortcuts: with
  // them off, every residual is computed and every basis solved from scratch, to the same answer.
  const TwoPatches t = jittered_patches();
  const std::vector<int> seeds = {vid(2, 4), vid(12, 4), vid(5, 1), vid(17, 7), vid(9, 6)};
  for (auto m : {PartitionMethod::ClusteredPca, PartitionMethod::Hybrid}) {
    PartitionOptions o;
    o.method = m;
    o.basis = 2;
    o.progress = false;
    o.tolerance = 0;
    const Partition fast = partition_mesh(t.mesh, seeds, &t.anim, o);
    o.prune = false;
    o.warm_start = false;
    const Partition full = partition_mesh(t.mesh, seeds, &t.anim, o);
    EXPECT_EQ(fast.labels, full.labels) << method_name(m);
    ASSERT_EQ(fast.history.size(), full.history.size()) << method_name(m);
    ASSERT_GE(full.history.size(), 2u) << method_name(m);
    for (size_t i = 0; i < full.history.size(); ++i) {
      EXPECT_EQ(fast.history[i].moved, full.history[i].moved) << method_name(m) << " iteration " << i;
      // Residuals from block products and one at a time differ in single-precision rounding.
      EXPECT_NEAR(fast.history[i].error, full.history[i].error, 1e-3 * full.history[i].error) << method_name(m);
    }
  }
}

TEST(Partition, ClusteredPcaTwoPatchesSameWithAndWithoutPruning) {
  const TwoPatches t = two_patches();
  PartitionOptions o;
  o.method = PartitionMethod::ClusteredPca;
  o.basis = 1;
  o.progress = false;
  const Partition fast = partition_mesh(t.mesh, kSeeds, &t.anim, o);
  o.prune = false;
  const Partition full = partition_mesh(t.mesh, kSeeds, &t.anim, o);
  EXPECT_EQ(fast.labels, full.labels);
  EXPECT_EQ(wrongly_split(fast), 0);
}
