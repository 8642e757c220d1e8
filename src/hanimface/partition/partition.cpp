#include "hanimface/partition/partition.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"

#include <Spectra/MatOp/DenseSymMatProd.h>
#include <Spectra/SymEigsSolver.h>
#include <fmt/format.h>
#include <tbb/parallel_for.h>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <limits>
#include <ostream>
#include <queue>
#include <random>

namespace hanimface {

PartitionMethod parse_partition_method(const std::string& name) {
  if (name == "expand") return PartitionMethod::Expand;
  if (name == "geodesic") return PartitionMethod::Geodesic;
  if (name == "cpca") return PartitionMethod::ClusteredPca;
  if (name == "hybrid") return PartitionMethod::Hybrid;
  throw Error(fmt::format("unknown partition method '{}' (expected expand, geodesic, cpca or hybrid)", name));
}

std::string method_name(PartitionMethod method) {
  switch (method) {
    case PartitionMethod::Expand:
      return "expand";
    case PartitionMethod::Geodesic:
      return "geodesic";
    case PartitionMethod::ClusteredPca:
      return "cpca";
    case PartitionMethod::Hybrid:
      return "hybrid";
  }
  return "?";
}

namespace {

// Row-major, so that one vertex's trajectory is contiguous: the methods read rows one at a time
// (residuals, moving vertices) and gather them by region.
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

RowMatrixXd trajectory_rows(const Animation& anim) {
  const Eigen::Index nv = anim.num_vertices(), nf = anim.num_frames();
  RowMatrixXd A(nv, 3 * nf);
  const double frames = static_cast<double>(std::max<Eigen::Index>(nf, 1));
  // A transpose of the frames, by blocks of vertices so that both sides stay in cache.
  constexpr Eigen::Index kBlock = 64;
  for (Eigen::Index v0 = 0; v0 < nv; v0 += kBlock) {
    const Eigen::Index v1 = std::min(nv, v0 + kBlock);
    for (Eigen::Index f = 0; f < nf; ++f) {
      const float* frame = anim.frames.row(f).data();
      for (Eigen::Index v = v0; v < v1; ++v)
        for (Eigen::Index c = 0; c < 3; ++c) A(v, 3 * f + c) = static_cast<double>(frame[3 * v + c]);
    }
    for (Eigen::Index v = v0; v < v1; ++v)
      for (Eigen::Index c = 0; c < 3; ++c) {
        double mean = 0;
        for (Eigen::Index f = 0; f < nf; ++f) mean += A(v, 3 * f + c);
        mean /= frames;
        for (Eigen::Index f = 0; f < nf; ++f) A(v, 3 * f + c) -= mean;
      }
  }
  return A;
}

}  // namespace

Eigen::MatrixXd trajectory_matrix(const Animation& anim) { return trajectory_rows(anim); }

namespace {

// A region's PCA model: mean row and k orthonormal basis rows, #dims each.
struct RegionBasis {
  Eigen::RowVectorXd mean;
  RowMatrixXd basis;  // k by D
};

std::vector<std::vector<int>> members_of(const Eigen::VectorXi& labels, int num_regions) {
  std::vector<std::vector<int>> members(static_cast<size_t>(num_regions));
  for (Eigen::Index v = 0; v < labels.size(); ++v)
    if (labels[v] >= 0) members[static_cast<size_t>(labels[v])].push_back(static_cast<int>(v));
  return members;
}

RowMatrixXd gather(const RowMatrixXd& A, const std::vector<int>& rows) {
  RowMatrixXd R(static_cast<Eigen::Index>(rows.size()), A.cols());
  for (size_t i = 0; i < rows.size(); ++i) R.row(static_cast<Eigen::Index>(i)) = A.row(rows[i]);
  return R;
}

// The k leading eigenvectors (columns, largest eigenvalue first) of a symmetric matrix. Only a
// few of ~160 are needed per region and iteration, so a Lanczos solve (Spectra) does the work of a
// full decomposition at a fraction of its cost; small or degenerate cases use the full solver.
Eigen::MatrixXd top_eigenvectors(const Eigen::MatrixXd& G, Eigen::Index k, const RowMatrixXd* warm = nullptr) {
  const Eigen::Index m = G.rows();
  if (m > 3 * k + 16 && G.squaredNorm() > 0) {
    Spectra::DenseSymMatProd<double> op(G);
    Spectra::SymEigsSolver<Spectra::DenseSymMatProd<double>> eigs(
        op, k, std::min<Eigen::Index>(m, std::max<Eigen::Index>(2 * k + 1, 20)));
    try {
      // A region that changed by a few vertices has nearly the eigenvectors it had: starting the
      // Krylov space from their sum (weighted, plus a fixed spread over all coordinates so that no
      // direction is missed) saves restarts. The answer is held to the same test either way.
      if (warm && warm->rows() == k && warm->cols() == m) {
        Eigen::VectorXd start = Eigen::VectorXd::Constant(m, 1e-3 / std::sqrt(static_cast<double>(m)));
        for (Eigen::Index i = 0; i < k; ++i) start += static_cast<double>(i + 1) * warm->row(i).transpose();
        eigs.init(start.data());
      } else {
        eigs.init();
      }
      eigs.compute(Spectra::SortRule::LargestAlge, 1000, 1e-10);
      if (eigs.info() == Spectra::CompInfo::Successful) {
        // Lanczos can report success with junk on numerically low-rank matrices (seen here: an
        // eigenvalue of 1e6 for a covariance whose trace is 42), so accept only true eigenpairs of
        // a positive semi-definite matrix.
        const Eigen::MatrixXd V = eigs.eigenvectors();
        const Eigen::VectorXd values = eigs.eigenvalues();
        const double trace = G.trace();
        const double residual = (G * V - V * values.asDiagonal()).norm();
        if (values.maxCoeff() <= trace * (1 + 1e-9) && residual <= 1e-8 * std::max(trace, 1e-300)) return V;
      }
    } catch (const std::runtime_error&) {
      // Spectra gives up on some rank-deficient matrices; the full solver below does not.
    }
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(G);
  return es.eigenvectors().rightCols(k).rowwise().reverse();
}

RegionBasis fit_basis(const RowMatrixXd& A, const std::vector<int>& rows, int k) {
  const Eigen::Index D = A.cols();
  RegionBasis b;
  b.mean = Eigen::RowVectorXd::Zero(D);
  if (rows.empty()) {
    b.basis.resize(0, D);
    return b;
  }
  RowMatrixXd R = gather(A, rows);
  b.mean = R.colwise().mean();
  R.rowwise() -= b.mean;
  const Eigen::Index n = R.rows();
  const Eigen::Index kk = std::min<Eigen::Index>(k, std::min(n, D));
  b.basis.resize(kk, D);
  if (kk == 0) return b;
  // Decompose the smaller of the two Gram matrices: D by D covariance, or n by n for small regions.
  const bool gram = n < D;
  const Eigen::MatrixXd G = gram ? Eigen::MatrixXd(R * R.transpose()) : Eigen::MatrixXd(R.transpose() * R);
  const Eigen::MatrixXd top = top_eigenvectors(G, kk);
  for (Eigen::Index i = 0; i < kk; ++i) {
    if (!gram) {
      b.basis.row(i) = top.col(i).transpose();
      continue;
    }
    Eigen::RowVectorXd dir = top.col(i).transpose() * R;
    const double norm = dir.norm();
    b.basis.row(i) = norm > 1e-12 ? Eigen::RowVectorXd(dir / norm) : Eigen::RowVectorXd::Zero(D);
  }
  return b;
}

// Per-region first and second moments of the trajectory rows, kept up to date as vertices move so
// that a region's basis is refitted from D by D sums instead of from all its rows.
struct RegionMoments {
  Eigen::RowVectorXd sum;  // D
  Eigen::MatrixXd outer;   // D by D, lower triangle used
  int count = 0;
};

RegionMoments moments_of(const RowMatrixXd& A, const std::vector<int>& rows) {
  const RowMatrixXd R = gather(A, rows);
  RegionMoments m;
  m.sum = R.colwise().sum();
  m.outer = Eigen::MatrixXd::Zero(A.cols(), A.cols());
  if (R.rows() > 0) m.outer.selfadjointView<Eigen::Lower>().rankUpdate(R.transpose());
  m.count = static_cast<int>(rows.size());
  return m;
}

// Moves the vertices whose label differs between `before` and `after` in the moments: rank
// updates with the rows that left and entered, or a fresh sum where most of a region changed
// (fewer operations, and no rounding carried along). Returns which regions changed.
std::vector<char> update_moments(const RowMatrixXd& A, const Eigen::VectorXi& before, const Eigen::VectorXi& after,
                                 std::vector<RegionMoments>& moments) {
  const int K = static_cast<int>(moments.size());
  std::vector<std::vector<int>> in(static_cast<size_t>(K)), out(static_cast<size_t>(K));
  for (Eigen::Index v = 0; v < before.size(); ++v) {
    if (before[v] == after[v]) continue;
    if (before[v] >= 0) out[static_cast<size_t>(before[v])].push_back(static_cast<int>(v));
    if (after[v] >= 0) in[static_cast<size_t>(after[v])].push_back(static_cast<int>(v));
  }
  std::vector<char> changed(static_cast<size_t>(K), 0);
  std::vector<char> fresh(static_cast<size_t>(K), 0);
  bool any_fresh = false;
  for (int r = 0; r < K; ++r) {
    const size_t moves = in[static_cast<size_t>(r)].size() + out[static_cast<size_t>(r)].size();
    changed[static_cast<size_t>(r)] = moves > 0;
    const int count = moments[static_cast<size_t>(r)].count + static_cast<int>(in[static_cast<size_t>(r)].size()) -
                      static_cast<int>(out[static_cast<size_t>(r)].size());
    fresh[static_cast<size_t>(r)] = moves > 0 && 2 * moves >= static_cast<size_t>(count);
    any_fresh |= fresh[static_cast<size_t>(r)] != 0;
  }
  std::vector<std::vector<int>> members;
  if (any_fresh) members = members_of(after, K);
  tbb::parallel_for(0, K, [&](int r) {
    const auto ur = static_cast<size_t>(r);
    if (!changed[ur]) return;
    if (fresh[ur]) {
      moments[ur] = moments_of(A, members[ur]);
      return;
    }
    auto& m = moments[ur];
    for (auto [rows, sign] : {std::pair{&in[ur], 1.0}, std::pair{&out[ur], -1.0}}) {
      if (rows->empty()) continue;
      const RowMatrixXd R = gather(A, *rows);
      m.sum += sign * R.colwise().sum();
      m.outer.selfadjointView<Eigen::Lower>().rankUpdate(R.transpose(), sign);
      m.count += static_cast<int>(sign) * static_cast<int>(rows->size());
    }
  });
  return changed;
}

RegionBasis basis_from_moments(const RegionMoments& m, int k, const RowMatrixXd* warm = nullptr) {
  const Eigen::Index D = m.sum.size();
  RegionBasis b;
  b.mean = m.count > 0 ? Eigen::RowVectorXd(m.sum / m.count) : Eigen::RowVectorXd::Zero(D);
  const Eigen::Index kk = std::min<Eigen::Index>(k, std::min<Eigen::Index>(m.count, D));
  b.basis.resize(kk, D);
  if (kk == 0) return b;
  Eigen::MatrixXd C = m.outer.selfadjointView<Eigen::Lower>();
  C.noalias() -= static_cast<double>(m.count) * b.mean.transpose() * b.mean;
  b.basis = top_eigenvectors(C, kk, warm).transpose();
  // A region of few vertices has fewer directions of variance than k; the eigenvectors beyond them
  // are arbitrary null-space directions (rounding picks them) that would "reconstruct" unrelated
  // rows, so they become zero rows, as fit_basis makes them.
  const double floor = 1e-12 * std::max(C.trace(), 0.0);
  for (Eigen::Index i = 0; i < kk; ++i)
    if (b.basis.row(i) * C * b.basis.row(i).transpose() <= floor) b.basis.row(i).setZero();
  return b;
}

// |a - m|^2 - |B (a - m)|^2 for row v, without temporaries.
double residual2(const RowMatrixXd& A, int v, const RegionBasis& b) {
  const auto d = A.row(v) - b.mean;
  double e = d.squaredNorm();
  for (Eigen::Index i = 0; i < b.basis.rows(); ++i) {
    const double c = d.dot(b.basis.row(i));
    e -= c * c;
  }
  return std::max(0.0, e);
}

// Sum over a region's rows of the residual in basis b, from the region's moments alone:
// sum |a - m|^2 - sum |B (a - m)|^2 with the sums expanded (count, sum, outer products).
double moments_residual(const RegionMoments& g, const RegionBasis& b) {
  if (g.count == 0) return 0.0;
  const auto O = g.outer.selfadjointView<Eigen::Lower>();
  const double n = g.count;
  double e = g.outer.trace() - 2.0 * g.sum.dot(b.mean) + n * b.mean.squaredNorm();
  for (Eigen::Index q = 0; q < b.basis.rows(); ++q) {
    const Eigen::VectorXd bq = b.basis.row(q).transpose();
    const double bm = bq.dot(b.mean.transpose()), bs = g.sum.dot(b.basis.row(q));
    e -= bq.dot(O * bq) - 2.0 * bs * bm + n * bm * bm;
  }
  return std::max(0.0, e);
}

std::vector<RegionBasis> fit_all(const RowMatrixXd& A, const Eigen::VectorXi& labels, int num_regions, int k) {
  const auto members = members_of(labels, num_regions);
  std::vector<RegionBasis> bases(static_cast<size_t>(num_regions));
  tbb::parallel_for(0, num_regions,
                    [&](int r) { bases[static_cast<size_t>(r)] = fit_basis(A, members[static_cast<size_t>(r)], k); });
  return bases;
}

double total_error(const RowMatrixXd& A, const Eigen::VectorXi& labels, const std::vector<RegionBasis>& bases) {
  double e = 0;
  for (Eigen::Index v = 0; v < labels.size(); ++v)
    if (labels[v] >= 0) e += residual2(A, static_cast<int>(v), bases[static_cast<size_t>(labels[v])]);
  return e;
}

double recovery_rmse(const RowMatrixXd& A, const Eigen::VectorXi& labels, int num_regions, int basis) {
  const auto bases = fit_all(A, labels, num_regions, basis);
  Eigen::Index count = 0;
  for (Eigen::Index v = 0; v < labels.size(); ++v) count += labels[v] >= 0;
  const double frames = static_cast<double>(A.cols() / 3);
  if (count == 0 || frames == 0) return 0.0;
  return std::sqrt(total_error(A, labels, bases) / (static_cast<double>(count) * frames));
}

// Multi-source growth. By rounds: a vertex reached in round t joins the smallest region index
// among its neighbours labelled before round t. By distance: Dijkstra over edge lengths, ties to
// the smaller region index.
Eigen::VectorXi grow(const Mesh& mesh, const Adjacency& adj, const std::vector<int>& seeds, bool geodesic) {
  const int n = mesh.num_vertices();
  Eigen::VectorXi label = Eigen::VectorXi::Constant(n, -1);
  if (!geodesic) {
    std::vector<int> frontier;
    for (size_t r = 0; r < seeds.size(); ++r) {
      label[seeds[r]] = static_cast<int>(r);
      frontier.push_back(seeds[r]);
    }
    std::vector<int> next;
    while (!frontier.empty()) {
      next.clear();
      for (int v : frontier)
        for (int w : adj.of(v))
          if (label[w] < 0) next.push_back(w);
      std::sort(next.begin(), next.end());
      next.erase(std::unique(next.begin(), next.end()), next.end());
      // Decide the whole round from the labels before it, so growth order cannot matter.
      std::vector<int> chosen(next.size(), std::numeric_limits<int>::max());
      for (size_t i = 0; i < next.size(); ++i)
        for (int w : adj.of(next[i]))
          if (label[w] >= 0) chosen[i] = std::min(chosen[i], label[w]);
      for (size_t i = 0; i < next.size(); ++i) label[next[i]] = chosen[i];
      frontier.swap(next);
    }
    return label;
  }
  std::vector<double> dist(static_cast<size_t>(n), std::numeric_limits<double>::infinity());
  using Item = std::tuple<double, int, int>;  // distance, region, vertex
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  for (size_t r = 0; r < seeds.size(); ++r) {
    dist[static_cast<size_t>(seeds[r])] = 0;
    queue.emplace(0.0, static_cast<int>(r), seeds[r]);
  }
  while (!queue.empty()) {
    auto [d, r, v] = queue.top();
    queue.pop();
    if (label[v] >= 0) continue;
    label[v] = r;
    for (int w : adj.of(v)) {
      if (label[w] >= 0) continue;
      const double nd = d + (mesh.V.row(v) - mesh.V.row(w)).norm();
      if (nd <= dist[static_cast<size_t>(w)]) {
        dist[static_cast<size_t>(w)] = nd;
        queue.emplace(nd, r, w);
      }
    }
  }
  return label;
}

void label_orphans(const Mesh& mesh, const Adjacency& adj, const std::vector<int>& seeds, OrphanRule rule,
                   Eigen::VectorXi& label) {
  const Components comps = connected_components(adj);
  std::vector<char> has_seed(static_cast<size_t>(comps.count()), 0);
  for (int s : seeds) has_seed[static_cast<size_t>(comps.label[s])] = 1;
  if (rule == OrphanRule::Static) return;  // unreached vertices keep -1
  std::vector<std::vector<int>> verts(static_cast<size_t>(comps.count()));
  for (int v = 0; v < mesh.num_vertices(); ++v) verts[static_cast<size_t>(comps.label[v])].push_back(v);
  // The part a component lies in wholly, or -1 (no parts, or polygons of several parts).
  std::vector<int> comp_part(static_cast<size_t>(comps.count()), -2);
  if (static_cast<int>(mesh.poly_part.size()) == mesh.num_polygons())
    for (int p = 0; p < mesh.num_polygons(); ++p) {
      auto poly = mesh.polygon(p);
      if (poly.empty()) continue;
      int& cp = comp_part[static_cast<size_t>(comps.label[poly[0]])];
      const int pp = mesh.poly_part[static_cast<size_t>(p)];
      cp = cp == -2 || cp == pp ? pp : -1;
    }
  // Two seeded teeth cannot tell the arches or sides apart (the coarse levels have one point per
  // arch): the part rule needs at least three seeded components of the part.
  constexpr int kMinSeededComponents = 3;
  std::vector<int> seeded_in_part(mesh.parts.size(), 0);
  for (int c = 0; c < comps.count(); ++c)
    if (has_seed[static_cast<size_t>(c)] && comp_part[static_cast<size_t>(c)] >= 0)
      ++seeded_in_part[static_cast<size_t>(comp_part[static_cast<size_t>(c)])];
  std::vector<Eigen::Vector3d> centroid(static_cast<size_t>(comps.count()), Eigen::Vector3d::Zero());
  for (int c = 0; c < comps.count(); ++c) {
    for (int v : verts[static_cast<size_t>(c)]) centroid[static_cast<size_t>(c)] += mesh.V.row(v).transpose();
    centroid[static_cast<size_t>(c)] /= static_cast<double>(std::max<size_t>(1, verts[static_cast<size_t>(c)].size()));
  }
  for (int c = 0; c < comps.count(); ++c) {
    if (has_seed[static_cast<size_t>(c)]) continue;
    const auto& vc = verts[static_cast<size_t>(c)];
    // A component lying wholly in a part (OBJ object, group and material) whose other components
    // hold feature points and lie wholly in it too, such as a tooth without a point of its own
    // among the teeth, joins the seeded component of that part whose centroid is nearest to its
    // own (so a lower tooth stays with the lower teeth however few points the teeth have), and
    // there the seed nearest to its centroid.
    // Nearness to any feature point alone puts such teeth in lip or gum regions: they sit in the
    // gums and almost touch the lips.
    const int own = comp_part[static_cast<size_t>(c)];
    int best_comp = -1;
    double best = std::numeric_limits<double>::infinity();
    if (own >= 0 && seeded_in_part[static_cast<size_t>(own)] >= kMinSeededComponents)
      for (int s : seeds)
        if (comp_part[static_cast<size_t>(comps.label[s])] == own) {
          const int sc = comps.label[s];
          const double d = (centroid[static_cast<size_t>(sc)] - centroid[static_cast<size_t>(c)]).squaredNorm();
          if (d < best) best = d, best_comp = sc;
        }
    int region = 0;
    best = std::numeric_limits<double>::infinity();
    if (best_comp >= 0) {
      for (size_t r = 0; r < seeds.size(); ++r)
        if (comps.label[seeds[r]] == best_comp) {
          const double d = (mesh.V.row(seeds[r]).transpose() - centroid[static_cast<size_t>(c)]).squaredNorm();
          if (d < best) best = d, region = static_cast<int>(r);
        }
    } else {
      for (int v : vc)
        for (size_t r = 0; r < seeds.size(); ++r) {
          const double d = (mesh.V.row(v) - mesh.V.row(seeds[r])).squaredNorm();
          if (d < best) best = d, region = static_cast<int>(r);
        }
    }
    for (int v : vc) label[v] = region;
  }
}

// The vertices sharing a polygon with v (its face ring), in compressed rows like Adjacency.
Adjacency face_rings(const Mesh& mesh) {
  std::vector<std::pair<int, int>> pairs;
  for (int p = 0; p < mesh.num_polygons(); ++p) {
    auto poly = mesh.polygon(p);
    for (int a : poly)
      for (int b : poly)
        if (a != b) pairs.emplace_back(a, b);
  }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  Adjacency ring;
  ring.offsets.assign(static_cast<size_t>(mesh.num_vertices()) + 1, 0);
  for (auto [a, b] : pairs) ++ring.offsets[static_cast<size_t>(a) + 1];
  for (int v = 0; v < mesh.num_vertices(); ++v) ring.offsets[static_cast<size_t>(v) + 1] += ring.offsets[static_cast<size_t>(v)];
  ring.neighbors.reserve(pairs.size());
  for (auto [a, b] : pairs) ring.neighbors.push_back(b);
  return ring;
}

void check_inputs(const Mesh& mesh, const std::vector<int>& seeds, const Animation* anim, const PartitionOptions& o) {
  if (seeds.empty()) throw Error("partition: no feature points");
  std::vector<int> seen(static_cast<size_t>(mesh.num_vertices()), -1);
  for (size_t r = 0; r < seeds.size(); ++r) {
    const int v = seeds[r];
    if (v < 0 || v >= mesh.num_vertices())
      throw Error(fmt::format("partition: feature point {} is vertex {}, outside 0..{}", r, v, mesh.num_vertices() - 1));
    if (seen[static_cast<size_t>(v)] >= 0)
      throw Error(fmt::format("partition: feature points {} and {} are both on vertex {}", seen[static_cast<size_t>(v)], r, v));
    seen[static_cast<size_t>(v)] = static_cast<int>(r);
  }
  const bool needs_anim = o.method == PartitionMethod::ClusteredPca || o.method == PartitionMethod::Hybrid;
  if (needs_anim && !anim) throw Error(fmt::format("partition: method '{}' needs an animation (--anim)", method_name(o.method)));
  if (anim) {
    if (anim->num_vertices() != mesh.num_vertices() || anim->frames.cols() != 3 * static_cast<Eigen::Index>(mesh.num_vertices()))
      throw Error(
          fmt::format("partition: the animation has {} vertices, the mesh {}", anim->frames.cols() / 3, mesh.num_vertices()));
    if (needs_anim && anim->num_frames() < o.basis)
      throw Error(fmt::format("partition: {} frames are fewer than the basis size {}", anim->num_frames(), o.basis));
  }
  if (o.basis < 1) throw Error(fmt::format("partition: basis size {} must be at least 1", o.basis));
}

// Rows per block product of the residuals.
constexpr Eigen::Index kRowBlock = 2048;

// (a) centres: the feature points' trajectories, or k-means++.
Eigen::MatrixXd initial_centres(const RowMatrixXd& A, const std::vector<int>& seeds, const Eigen::VectorXi& active,
                                const PartitionOptions& o) {
  const Eigen::Index n = A.rows(), D = A.cols();
  const int K = static_cast<int>(seeds.size());
  Eigen::MatrixXd centres(K, D);
  if (!o.kmeans_plus_plus) {
    for (int r = 0; r < K; ++r) centres.row(r) = A.row(seeds[static_cast<size_t>(r)]);
  } else {
    std::mt19937_64 rng(o.seed);
    std::vector<int> candidates;
    for (Eigen::Index v = 0; v < n; ++v)
      if (active[v]) candidates.push_back(static_cast<int>(v));
    std::uniform_int_distribution<size_t> pick(0, candidates.size() - 1);
    centres.row(0) = A.row(candidates[pick(rng)]);
    Eigen::VectorXd d2 =
        Eigen::VectorXd::Constant(static_cast<Eigen::Index>(candidates.size()), std::numeric_limits<double>::infinity());
    for (int r = 1; r < K; ++r) {
      for (size_t i = 0; i < candidates.size(); ++i)
        d2[static_cast<Eigen::Index>(i)] =
            std::min(d2[static_cast<Eigen::Index>(i)], (A.row(candidates[i]) - centres.row(r - 1)).squaredNorm());
      std::discrete_distribution<size_t> weighted(d2.data(), d2.data() + d2.size());
      centres.row(r) = A.row(candidates[d2.sum() > 0 ? weighted(rng) : pick(rng)]);
    }
  }
  return centres;
}

// (b) nearest centre.
Eigen::VectorXi nearest_centre(const RowMatrixXd& A, const Eigen::MatrixXd& centres, const std::vector<int>& seeds,
                               const Eigen::VectorXi& active) {
  const Eigen::Index n = A.rows();
  const int K = static_cast<int>(seeds.size());
  Eigen::VectorXi label = Eigen::VectorXi::Constant(n, -1);
  const Eigen::VectorXd cn = centres.rowwise().squaredNorm();
  for (Eigen::Index b0 = 0; b0 < n; b0 += kRowBlock) {
    const Eigen::Index bn = std::min(kRowBlock, n - b0);
    const Eigen::MatrixXd dots = A.middleRows(b0, bn) * centres.transpose();
    for (Eigen::Index i = 0; i < bn; ++i) {
      if (!active[b0 + i]) continue;
      Eigen::Index best;
      (cn.transpose() - 2.0 * dots.row(i)).minCoeff(&best);
      label[b0 + i] = static_cast<int>(best);
    }
  }
  for (int r = 0; r < K; ++r) label[seeds[static_cast<size_t>(r)]] = r;
  return label;
}

// (c)-(e): region means and bases, then reassignment by least reconstruction error, until no
// vertex moves or the error settles.
//
// What makes this affordable: the moments of each region are updated with the vertices that
// moved instead of being summed again, and only regions that a vertex entered or left get a new
// basis. A region that kept its basis keeps its residuals. For a changed region, most residuals
// need not be computed either: a lower bound (how far the region's subspace moved since the
// residual was last computed) shows that the region cannot be the vertex's least, and only the
// residuals the bound cannot rule out are computed. Regions that moved much, and all of them in
// the first iteration, get all their residuals from block products instead.
//
// The residual products dominate the cost; single precision halves it, and the residuals
// themselves are formed in double from them.
struct ClusteredPca {
  const RowMatrixXd& A;
  const PartitionOptions& o;
  const Eigen::Index n, D;
  const int K;
  const Eigen::Index k;
  const RowMatrixXf Af;
  const Eigen::VectorXd a2;
  // Per vertex and region: E the residual when it was last computed, valid whether that was with
  // the region's current basis, and for the others a lower bound L on the residual's square root
  // and an upper bound U on the distance to the region's mean (see the pruning below).
  // Row-major: the assignment reads a vertex's row of every region.
  RowMatrixXd E;
  RowMatrixXf L, U;
  Eigen::Matrix<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> valid;
  std::vector<RegionMoments> moments;
  std::vector<RegionBasis> bases;
  // The products of a row with a region's model, in single precision like the block products:
  // mean first, then the k basis rows (zero rows past the region's rank), plus |m|^2 and B m.
  RowMatrixXf models;
  Eigen::VectorXd mm, bm;
  std::vector<char> changed;
  std::vector<float> drift_angle, drift_mean;

  ClusteredPca(const RowMatrixXd& rows, const Eigen::VectorXi& label, int num_regions, const PartitionOptions& options)
      : A(rows),
        o(options),
        n(rows.rows()),
        D(rows.cols()),
        K(num_regions),
        k(options.basis),
        Af(rows.cast<float>()),
        a2(rows.rowwise().squaredNorm()),
        E(n, K),
        L(n, K),
        U(n, K),
        valid(n, K),
        moments(static_cast<size_t>(K)),
        bases(static_cast<size_t>(K)),
        models(RowMatrixXf::Zero(K * (1 + k), D)),
        mm(Eigen::VectorXd::Zero(K)),
        bm(Eigen::VectorXd::Zero(K * k)),
        changed(static_cast<size_t>(K), 1),
        drift_angle(static_cast<size_t>(K), 1.0f),
        drift_mean(static_cast<size_t>(K), 0.0f) {
    const auto members = members_of(label, K);
    tbb::parallel_for(0, K, [&](int r) { moments[static_cast<size_t>(r)] = moments_of(A, members[static_cast<size_t>(r)]); });
  }

  double exact(Eigen::Index v, int r) {
    const auto row = Af.row(v);
    const auto model = models.middleRows(r * (1 + k), 1 + k);
    double e = a2[v] - 2.0 * static_cast<double>(row.dot(model.row(0))) + mm[r];
    const double d2 = e;
    for (Eigen::Index q = 0; q < k; ++q) {
      const double c = static_cast<double>(row.dot(model.row(1 + q))) - bm[r * k + q];
      e -= c * c;
    }
    E(v, r) = e;
    L(v, r) = static_cast<float>(std::sqrt(std::max(0.0, e)));
    U(v, r) = static_cast<float>(std::sqrt(std::max(0.0, d2)));
    valid(v, r) = 1;
    return e;
  }

  // New bases for the changed regions, and how far each moved; returns those regions.
  std::vector<int> refit_bases(int it) {
    std::vector<int> dirty;
    for (int r = 0; r < K; ++r)
      if (changed[static_cast<size_t>(r)]) dirty.push_back(r);
    tbb::parallel_for(size_t{0}, dirty.size(), [&](size_t j) {
      const auto r = static_cast<size_t>(dirty[j]);
      RegionBasis b = basis_from_moments(moments[r], o.basis, it > 0 && o.warm_start ? &bases[r].basis : nullptr);
      if (it > 0) {
        // How far the region's affine subspace moved: the mean by |m' - m|, the directions by the
        // sine of the largest angle between the old and new spans, |P' - P| (1 when the rank
        // changed). A little slack covers basis rows that are orthonormal only to rounding.
        const auto rank = [](const RowMatrixXd& B) { return (B.rowwise().squaredNorm().array() > 0.5).count(); };
        double angle = 1.0;
        const auto r0 = rank(bases[r].basis), r1 = rank(b.basis);
        if (r0 == r1 && r0 == 0) angle = 0.0;
        else if (r0 == r1 && r0 == b.basis.rows() && r0 == bases[r].basis.rows()) {
          const Eigen::MatrixXd overlap = bases[r].basis * b.basis.transpose();
          const double smin = Eigen::JacobiSVD<Eigen::MatrixXd>(overlap).singularValues().minCoeff();
          angle = std::min(1.0, std::sqrt(std::max(0.0, 1.0 - smin * smin)) + 1e-6);
        }
        drift_angle[r] = static_cast<float>(angle);
        drift_mean[r] = static_cast<float>((b.mean - bases[r].mean).norm() * (1 + 1e-6) + 1e-12);
      }
      bases[r] = std::move(b);
      const auto& nb = bases[r];
      const auto ri = static_cast<Eigen::Index>(r);
      models.middleRows(ri * (1 + k), 1 + k).setZero();
      models.row(ri * (1 + k)) = nb.mean.cast<float>();
      mm[ri] = nb.mean.squaredNorm();
      bm.segment(ri * k, k).setZero();
      for (Eigen::Index q = 0; q < nb.basis.rows(); ++q) {
        models.row(ri * (1 + k) + 1 + q) = nb.basis.row(q).cast<float>();
        bm[ri * k + q] = nb.basis.row(q).dot(nb.mean);
      }
    });
    return dirty;
  }

  // dist(a, S') >= dist(a, S) - |P' - P| |a - m| - |m' - m| for the old and new subspaces S, S',
  // and |a - m'| <= |a - m| + |m' - m|.
  void loosen_bounds(const std::vector<int>& bounded) {
    for (Eigen::Index v = 0; v < n; ++v)
      for (int r : bounded) {
        const auto ur = static_cast<size_t>(r);
        const float lower = valid(v, r) ? static_cast<float>(std::sqrt(std::max(0.0, E(v, r)))) : L(v, r);
        L(v, r) = lower - drift_angle[ur] * U(v, r) - drift_mean[ur];
        U(v, r) += drift_mean[ur];
        valid(v, r) = 0;
      }
  }

  // residual(v, r) = |a - m_r|^2 - |B_r (a - m_r)|^2 for those regions, by blocks of rows.
  void full_residuals(const std::vector<int>& full) {
    const auto nfull = static_cast<Eigen::Index>(full.size());
    if (nfull > 0) {
      RowMatrixXf MB(nfull * (1 + k), D);
      for (Eigen::Index j = 0; j < nfull; ++j)
        MB.middleRows(j * (1 + k), 1 + k) = models.middleRows(full[static_cast<size_t>(j)] * (1 + k), 1 + k);
      for (Eigen::Index b0 = 0; b0 < n; b0 += kRowBlock) {
        const Eigen::Index bn = std::min(kRowBlock, n - b0);
        const Eigen::MatrixXf P = Af.middleRows(b0, bn) * MB.transpose();  // bn by nfull (1 + k)
        for (Eigen::Index j = 0; j < nfull; ++j) {
          const int r = full[static_cast<size_t>(j)];
          auto e = E.col(r).segment(b0, bn).array();
          e = a2.segment(b0, bn).array() - 2.0 * P.col(j * (1 + k)).cast<double>().array() + mm[r];
          U.col(r).segment(b0, bn) = e.max(0.0).sqrt().cast<float>();
          for (Eigen::Index q = 0; q < k; ++q) e -= (P.col(j * (1 + k) + 1 + q).cast<double>().array() - bm[r * k + q]).square();
          L.col(r).segment(b0, bn) = e.max(0.0).sqrt().cast<float>();
          valid.col(r).segment(b0, bn).setOnes();
        }
      }
    }
  }

  // Every active vertex to the region of least residual (next); returns the total error.
  double reassign(const Eigen::VectorXi& label, const Eigen::VectorXi& active, Eigen::VectorXi& next) {
    double error = 0;
    Eigen::VectorXd value(K);
    for (Eigen::Index v = 0; v < n; ++v) {
      if (!active[v]) continue;
      // Pruning: a region whose residual provably exceeds the vertex's residual in its own region
      // cannot be the least, so it is not computed. The bound is exact; the margin covers the
      // single-precision products, so the choice is the one of computing every residual.
      const int own = label[v];
      double least = valid(v, own) ? E(v, own) : exact(v, own);
      for (int r = 0; r < K; ++r)
        if (valid(v, r)) least = std::min(least, E(v, r));
      const double margin = least + 1e-5 * a2[v];
      for (int r = 0; r < K; ++r) {
        if (valid(v, r)) value[r] = E(v, r);
        else if (L(v, r) > 0 && static_cast<double>(L(v, r)) * L(v, r) > margin + 1e-5 * mm[r])
          value[r] = std::numeric_limits<double>::infinity();
        else value[r] = exact(v, r);
      }
      double best = std::numeric_limits<double>::infinity();
      int arg = -1;
      for (int r = 0; r < K; ++r) {
        const double e = value[r];
        if (!(e < std::numeric_limits<double>::infinity())) continue;
        // Ties (within rounding) keep the earlier region, so equal fits cannot flip-flop.
        if (arg < 0 || e < best - 1e-12 * (1.0 + std::abs(best))) best = e, arg = r;
      }
      next[v] = arg;
      error += std::max(0.0, best);
    }
    return error;
  }
};

Eigen::VectorXi clustered_pca(const RowMatrixXd& A, const std::vector<int>& seeds, const Eigen::VectorXi& active,
                              const PartitionOptions& o, std::vector<PartitionIteration>& history) {
  const Eigen::Index n = A.rows();
  const int K = static_cast<int>(seeds.size());
  Eigen::VectorXi label = nearest_centre(A, initial_centres(A, seeds, active, o), seeds, active);
  ClusteredPca cpca(A, label, K, o);
  double previous = std::numeric_limits<double>::infinity();
  Progress progress("clustered PCA", o.max_iterations, o.progress);
  for (int it = 0; it < o.max_iterations; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<int> dirty = cpca.refit_bases(it);
    // Which changed regions get a whole new column of residuals from block products (all of
    // them at first, and those that moved much), and which only the residuals a bound cannot rule out.
    std::vector<int> full, bounded;
    for (int r : dirty) {
      if (!o.prune || it == 0 || cpca.drift_angle[static_cast<size_t>(r)] > 0.5f) full.push_back(r);
      else bounded.push_back(r);
    }
    cpca.loosen_bounds(bounded);
    cpca.full_residuals(full);
    int moved = 0;
    Eigen::VectorXi next = label;
    const double error = cpca.reassign(label, active, next);
    // The feature points anchor their regions, so every region keeps a member.
    for (int r = 0; r < K; ++r) next[seeds[static_cast<size_t>(r)]] = r;
    for (Eigen::Index v = 0; v < n; ++v) moved += next[v] != label[v];
    cpca.changed = update_moments(A, label, next, cpca.moments);
    label = next;
    history.push_back({error, moved, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
    progress.tick();
    if (moved == 0 || std::abs(previous - error) <= o.tolerance * std::max(error, 1e-300)) break;
    previous = error;
  }
  progress.done();
  return label;
}

// Removing v from its region keeps the region connected when v's edge neighbours in the region
// are connected to each other through the region's vertices of v's face ring (edges only, v
// excluded): any path through v can then go around it.
bool removable(const Adjacency& adj, const Adjacency& rings, const Eigen::VectorXi& label, int v) {
  const int r = label[v];
  thread_local std::vector<int> ring;
  thread_local std::vector<char> seen;
  thread_local std::vector<size_t> stack;
  ring.clear();
  for (int w : rings.of(v))
    if (label[w] == r) ring.push_back(w);
  if (ring.empty()) return false;
  seen.assign(ring.size(), 0);
  stack.assign(1, 0);
  seen[0] = 1;
  while (!stack.empty()) {
    const size_t i = stack.back();
    stack.pop_back();
    auto nb = adj.of(ring[i]);
    for (size_t j = 0; j < ring.size(); ++j)
      if (!seen[j] && std::binary_search(nb.begin(), nb.end(), ring[j])) {
        seen[j] = 1;
        stack.push_back(j);
      }
  }
  for (int w : adj.of(v))
    if (label[w] == r && !seen[static_cast<size_t>(std::lower_bound(ring.begin(), ring.end(), w) - ring.begin())]) return false;
  return true;
}

void hybrid(const Mesh& mesh, const Adjacency& adj, const RowMatrixXd& A, const std::vector<int>& seeds,
            const PartitionOptions& o, Eigen::VectorXi& label, std::vector<PartitionIteration>& history) {
  const int K = static_cast<int>(seeds.size());
  const int nv = mesh.num_vertices();
  std::vector<char> is_seed(static_cast<size_t>(nv), 0);
  for (int s : seeds) is_seed[static_cast<size_t>(s)] = 1;
  const Adjacency rings = face_rings(mesh);
  std::vector<RegionMoments> moments(static_cast<size_t>(K));
  {
    const auto members = members_of(label, K);
    tbb::parallel_for(0, K, [&](int r) { moments[static_cast<size_t>(r)] = moments_of(A, members[static_cast<size_t>(r)]); });
  }
  std::vector<RegionBasis> bases(static_cast<size_t>(K));
  std::vector<char> changed(static_cast<size_t>(K), 1);
  // Residuals of boundary vertices in their own and neighbouring regions, computed when a sweep
  // first needs them in an iteration (the bases are fixed within one) and looked up afterwards; a
  // few slots per vertex cover almost every case. Interior vertices never need theirs: the total
  // error comes from the region moments.
  constexpr int kSlots = 4;
  std::vector<std::array<std::pair<int, double>, kSlots>> cache(static_cast<size_t>(nv));
  std::vector<int> cached(static_cast<size_t>(nv), 0), stamp(static_cast<size_t>(nv), -1);
  const auto residual_in = [&](int v, int s, int it) {
    const auto uv = static_cast<size_t>(v);
    if (stamp[uv] != it) stamp[uv] = it, cached[uv] = 0;
    for (int i = 0; i < cached[uv]; ++i)
      if (cache[uv][static_cast<size_t>(i)].first == s) return cache[uv][static_cast<size_t>(i)].second;
    const double e = residual2(A, v, bases[static_cast<size_t>(s)]);
    if (cached[uv] < kSlots) cache[uv][static_cast<size_t>(cached[uv]++)] = {s, e};
    return e;
  };
  // A vertex's decision depends only on the bases (fixed within an iteration) and the labels of its
  // face ring, so a sweep needs to look again only at vertices whose ring changed since their last
  // visit; the moves are exactly those of sweeping every vertex.
  std::vector<char> pending(static_cast<size_t>(nv), 0);
  double previous = std::numeric_limits<double>::infinity();
  Progress progress("hybrid", o.max_iterations, o.progress);
  for (int it = 0; it < o.max_iterations; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    tbb::parallel_for(0, K, [&](int r) {
      const auto ur = static_cast<size_t>(r);
      if (changed[ur]) bases[ur] = basis_from_moments(moments[ur], o.basis, it > 0 && o.warm_start ? &bases[ur].basis : nullptr);
    });
    const Eigen::VectorXi start = label;
    std::fill(pending.begin(), pending.end(), 1);
    // Sweep the boundary with these bases until it settles: a vertex that moves exposes the next
    // one, and fitting bases costs far more than a sweep.
    int moved = 0;
    for (int sweep = 0; sweep < 16; ++sweep) {
      int swept = 0;
      for (int v = 0; v < nv; ++v) {
        if (!pending[static_cast<size_t>(v)]) continue;
        pending[static_cast<size_t>(v)] = 0;
        const int r = label[v];
        if (r < 0 || is_seed[static_cast<size_t>(v)]) continue;
        // Only boundary vertices can move: candidates are the regions of v's neighbours.
        bool boundary = false;
        for (int w : adj.of(v)) boundary |= label[w] >= 0 && label[w] != r;
        if (!boundary) continue;
        const double mine = residual_in(v, r, it);
        int best_region = r;
        double best = mine;
        for (int w : adj.of(v)) {
          const int s = label[w];
          if (s < 0 || s == r || s == best_region) continue;
          const double e = residual_in(v, s, it);
          if (e < best) best = e, best_region = s;
        }
        // A relative margin keeps vertices with equal fits (e.g. still ones) where expansion put them.
        if (best_region != r && best < mine * (1.0 - 1e-6) - 1e-15 && removable(adj, rings, label, v)) {
          label[v] = best_region;
          pending[static_cast<size_t>(v)] = 1;
          for (int w : rings.of(v)) pending[static_cast<size_t>(w)] = 1;
          ++swept;
        }
      }
      moved += swept;
      if (swept == 0) break;
    }
    changed = update_moments(A, start, label, moments);
    // This iteration's bases, after its moves.
    std::vector<double> region_error(static_cast<size_t>(K));
    tbb::parallel_for(0, K, [&](int r) {
      region_error[static_cast<size_t>(r)] = moments_residual(moments[static_cast<size_t>(r)], bases[static_cast<size_t>(r)]);
    });
    double error = 0;
    for (double e : region_error) error += e;
    history.push_back({error, moved, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
    progress.tick();
    if (moved == 0 || std::abs(previous - error) <= o.tolerance * std::max(error, 1e-300)) break;
    previous = error;
  }
  progress.done();
}

}  // namespace

double pca_recovery_rmse(const Eigen::MatrixXd& A, const Eigen::VectorXi& labels, int num_regions, int basis) {
  return recovery_rmse(RowMatrixXd(A), labels, num_regions, basis);
}

Partition partition_mesh(const Mesh& mesh, const std::vector<int>& seeds, const Animation* anim,
                         const PartitionOptions& options) {
  check_inputs(mesh, seeds, anim, options);
  const Adjacency adj = vertex_adjacency(mesh);
  Partition out;
  out.feature_vertices = seeds;
  RowMatrixXd A;
  if (anim) A = trajectory_rows(*anim);
  const int K = static_cast<int>(seeds.size());
  switch (options.method) {
    case PartitionMethod::Expand:
    case PartitionMethod::Geodesic:
    case PartitionMethod::Hybrid:
      out.labels = grow(mesh, adj, seeds, options.method == PartitionMethod::Geodesic);
      label_orphans(mesh, adj, seeds, options.orphans, out.labels);
      if (options.method == PartitionMethod::Hybrid) hybrid(mesh, adj, A, seeds, options, out.labels, out.history);
      break;
    case PartitionMethod::ClusteredPca: {
      // Static components take no part; everything else is clustered by motion alone.
      Eigen::VectorXi reach = grow(mesh, adj, seeds, false);
      label_orphans(mesh, adj, seeds, options.orphans, reach);
      Eigen::VectorXi active = (reach.array() >= 0).cast<int>();
      out.labels = clustered_pca(A, seeds, active, options, out.history);
      break;
    }
  }
  if (anim && options.measure_recovery) out.recovery_rmse = recovery_rmse(A, out.labels, K, options.basis);
  return out;
}

}  // namespace hanimface
