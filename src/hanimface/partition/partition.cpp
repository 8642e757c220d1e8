#include "hanimface/partition/partition.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"

#include <Eigen/Eigenvalues>
#include <Spectra/MatOp/DenseSymMatProd.h>
#include <Spectra/SymEigsSolver.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <chrono>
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
    case PartitionMethod::Expand: return "expand";
    case PartitionMethod::Geodesic: return "geodesic";
    case PartitionMethod::ClusteredPca: return "cpca";
    case PartitionMethod::Hybrid: return "hybrid";
  }
  return "?";
}

Eigen::MatrixXd trajectory_matrix(const Animation& anim) {
  const Eigen::Index nv = anim.num_vertices(), nf = anim.num_frames();
  Eigen::MatrixXd A(nv, 3 * nf);
  for (Eigen::Index f = 0; f < nf; ++f) {
    const ConstFrameMap frame = anim.frame(static_cast<int>(f));
    A.middleCols(3 * f, 3) = frame.cast<double>();
  }
  for (int c = 0; c < 3; ++c) {
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(nv);
    for (Eigen::Index f = 0; f < nf; ++f) mean += A.col(3 * f + c);
    mean /= static_cast<double>(std::max<Eigen::Index>(nf, 1));
    for (Eigen::Index f = 0; f < nf; ++f) A.col(3 * f + c) -= mean;
  }
  return A;
}

namespace {

// A region's PCA model: mean row and k orthonormal basis rows, #dims each.
struct RegionBasis {
  Eigen::RowVectorXd mean;
  Eigen::MatrixXd basis;  // k by D
};

std::vector<std::vector<int>> members_of(const Eigen::VectorXi& labels, int num_regions) {
  std::vector<std::vector<int>> members(static_cast<size_t>(num_regions));
  for (Eigen::Index v = 0; v < labels.size(); ++v)
    if (labels[v] >= 0) members[static_cast<size_t>(labels[v])].push_back(static_cast<int>(v));
  return members;
}

// The k leading eigenvectors (columns, largest eigenvalue first) of a symmetric matrix. Only a
// few of ~160 are needed per region and iteration, so a Lanczos solve (Spectra) does the work of a
// full decomposition at a fraction of its cost; small or degenerate cases use the full solver.
Eigen::MatrixXd top_eigenvectors(const Eigen::MatrixXd& G, Eigen::Index k) {
  const Eigen::Index m = G.rows();
  if (m > 3 * k + 16 && G.squaredNorm() > 0) {
    Spectra::DenseSymMatProd<double> op(G);
    Spectra::SymEigsSolver<Spectra::DenseSymMatProd<double>> eigs(op, k, std::min<Eigen::Index>(m, std::max<Eigen::Index>(2 * k + 1, 20)));
    try {
      eigs.init();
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

RegionBasis fit_basis(const Eigen::MatrixXd& A, const std::vector<int>& rows, int k) {
  const Eigen::Index D = A.cols();
  RegionBasis b;
  b.mean = Eigen::RowVectorXd::Zero(D);
  if (rows.empty()) {
    b.basis.resize(0, D);
    return b;
  }
  Eigen::MatrixXd R(static_cast<Eigen::Index>(rows.size()), D);
  for (size_t i = 0; i < rows.size(); ++i) R.row(static_cast<Eigen::Index>(i)) = A.row(rows[i]);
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
  Eigen::RowVectorXd sum;   // D
  Eigen::MatrixXd outer;    // D by D, lower triangle used
  int count = 0;
};

RegionBasis basis_from_moments(const RegionMoments& m, int k) {
  const Eigen::Index D = m.sum.size();
  RegionBasis b;
  b.mean = m.count > 0 ? Eigen::RowVectorXd(m.sum / m.count) : Eigen::RowVectorXd::Zero(D);
  const Eigen::Index kk = std::min<Eigen::Index>(k, std::min<Eigen::Index>(m.count, D));
  b.basis.resize(kk, D);
  if (kk == 0) return b;
  Eigen::MatrixXd C = m.outer.selfadjointView<Eigen::Lower>();
  C.noalias() -= static_cast<double>(m.count) * b.mean.transpose() * b.mean;
  b.basis = top_eigenvectors(C, kk).transpose();
  return b;
}

double residual2(const Eigen::MatrixXd& A, int v, const RegionBasis& b) {
  const Eigen::RowVectorXd d = A.row(v) - b.mean;
  if (b.basis.rows() == 0) return d.squaredNorm();
  const Eigen::VectorXd c = b.basis * d.transpose();
  return std::max(0.0, d.squaredNorm() - c.squaredNorm());
}

std::vector<RegionBasis> fit_all(const Eigen::MatrixXd& A, const Eigen::VectorXi& labels, int num_regions, int k) {
  const auto members = members_of(labels, num_regions);
  std::vector<RegionBasis> bases(static_cast<size_t>(num_regions));
  tbb::parallel_for(0, num_regions, [&](int r) { bases[static_cast<size_t>(r)] = fit_basis(A, members[static_cast<size_t>(r)], k); });
  return bases;
}

double total_error(const Eigen::MatrixXd& A, const Eigen::VectorXi& labels, const std::vector<RegionBasis>& bases) {
  double e = 0;
  for (Eigen::Index v = 0; v < labels.size(); ++v)
    if (labels[v] >= 0) e += residual2(A, static_cast<int>(v), bases[static_cast<size_t>(labels[v])]);
  return e;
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
  for (int c = 0; c < comps.count(); ++c) {
    if (has_seed[static_cast<size_t>(c)]) continue;
    double best = std::numeric_limits<double>::infinity();
    int region = 0;
    for (int v : verts[static_cast<size_t>(c)])
      for (size_t r = 0; r < seeds.size(); ++r) {
        const double d = (mesh.V.row(v) - mesh.V.row(seeds[r])).squaredNorm();
        if (d < best) best = d, region = static_cast<int>(r);
      }
    for (int v : verts[static_cast<size_t>(c)]) label[v] = region;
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

// Removing v from its region keeps the region connected when v's edge neighbours in the region
// are connected to each other through the region's vertices of v's face ring (edges only, v
// excluded): any path through v can then go around it.
bool removable(const Adjacency& adj, const Adjacency& rings, const Eigen::VectorXi& label, int v) {
  const int r = label[v];
  std::vector<int> ring;
  for (int w : rings.of(v))
    if (label[w] == r) ring.push_back(w);
  if (ring.empty()) return false;
  std::vector<char> seen(ring.size(), 0);
  std::vector<size_t> stack{0};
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
    if (label[w] == r && !seen[static_cast<size_t>(std::lower_bound(ring.begin(), ring.end(), w) - ring.begin())])
      return false;
  return true;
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
  if (needs_anim && !anim)
    throw Error(fmt::format("partition: method '{}' needs an animation (--anim)", method_name(o.method)));
  if (anim) {
    if (anim->num_vertices() != mesh.num_vertices() || anim->frames.cols() != 3 * static_cast<Eigen::Index>(mesh.num_vertices()))
      throw Error(fmt::format("partition: the animation has {} vertices, the mesh {}", anim->frames.cols() / 3,
                              mesh.num_vertices()));
    if (needs_anim && anim->num_frames() < o.basis)
      throw Error(fmt::format("partition: {} frames are fewer than the basis size {}", anim->num_frames(), o.basis));
  }
  if (o.basis < 1) throw Error(fmt::format("partition: basis size {} must be at least 1", o.basis));
}

Eigen::VectorXi clustered_pca(const Eigen::MatrixXd& A, const std::vector<int>& seeds, const Eigen::VectorXi& active,
                              const PartitionOptions& o, std::vector<PartitionIteration>& history) {
  const Eigen::Index n = A.rows(), D = A.cols();
  const int K = static_cast<int>(seeds.size());
  // (a) centres: the feature points' trajectories, or k-means++.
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
    Eigen::VectorXd d2 = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(candidates.size()), std::numeric_limits<double>::infinity());
    for (int r = 1; r < K; ++r) {
      for (size_t i = 0; i < candidates.size(); ++i)
        d2[static_cast<Eigen::Index>(i)] = std::min(d2[static_cast<Eigen::Index>(i)], (A.row(candidates[i]) - centres.row(r - 1)).squaredNorm());
      std::discrete_distribution<size_t> weighted(d2.data(), d2.data() + d2.size());
      centres.row(r) = A.row(candidates[d2.sum() > 0 ? weighted(rng) : pick(rng)]);
    }
  }
  // (b) nearest centre.
  Eigen::VectorXi label = Eigen::VectorXi::Constant(n, -1);
  const Eigen::VectorXd cn = centres.rowwise().squaredNorm();
  constexpr Eigen::Index kBlock = 4096;
  for (Eigen::Index b0 = 0; b0 < n; b0 += kBlock) {
    const Eigen::Index bn = std::min(kBlock, n - b0);
    const Eigen::MatrixXd dots = A.middleRows(b0, bn) * centres.transpose();
    for (Eigen::Index i = 0; i < bn; ++i) {
      if (!active[b0 + i]) continue;
      Eigen::Index best;
      (cn.transpose() - 2.0 * dots.row(i)).minCoeff(&best);
      label[b0 + i] = static_cast<int>(best);
    }
  }
  for (int r = 0; r < K; ++r) label[seeds[static_cast<size_t>(r)]] = r;
  // (c)-(e): region means and bases, then reassignment by least reconstruction error, until no
  // vertex moves or the error settles.
  // The all-regions residual products dominate the cost; single precision halves it, and the
  // residuals themselves are formed in double from them.
  const Eigen::MatrixXf Af = A.cast<float>();
  double previous = std::numeric_limits<double>::infinity();
  Progress progress("clustered PCA", o.max_iterations, o.progress);
  for (int it = 0; it < o.max_iterations; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto bases = fit_all(A, label, K, o.basis);
    // residual(v, r) = |a - m_r|^2 - |B_r (a - m_r)|^2, evaluated for all regions by blocks of rows.
    const Eigen::Index k = o.basis;
    Eigen::MatrixXd M(K, D), B(K * k, D);
    Eigen::VectorXd mm(K), bm(K * k);  // |m_r|^2 and B_r m_r
    B.setZero();
    for (int r = 0; r < K; ++r) {
      const auto& b = bases[static_cast<size_t>(r)];
      M.row(r) = b.mean;
      mm[r] = b.mean.squaredNorm();
      if (b.basis.rows() > 0) B.middleRows(r * k, b.basis.rows()) = b.basis;
    }
    for (int r = 0; r < K; ++r) bm.segment(r * k, k) = B.middleRows(r * k, k) * M.row(r).transpose();
    Eigen::MatrixXf MB(K + K * k, D);
    MB.topRows(K) = M.cast<float>();
    MB.bottomRows(K * k) = B.cast<float>();
    int moved = 0;
    double error = 0;
    Eigen::VectorXi next = label;
    for (Eigen::Index b0 = 0; b0 < n; b0 += kBlock) {
      const Eigen::Index bn = std::min(kBlock, n - b0);
      const auto rows = A.middleRows(b0, bn);
      const Eigen::MatrixXf products = Af.middleRows(b0, bn) * MB.transpose();  // bn by K + K*k
      const auto am = products.leftCols(K);                                     // a . m_r
      const auto ab = products.rightCols(K * k);                                // B_r a
      for (Eigen::Index i = 0; i < bn; ++i) {
        const Eigen::Index v = b0 + i;
        if (!active[v]) continue;
        const double a2 = rows.row(i).squaredNorm();
        double best = std::numeric_limits<double>::infinity();
        int arg = label[v];
        for (int r = 0; r < K; ++r) {
          const double d2 = a2 - 2.0 * static_cast<double>(am(i, r)) + mm[r];
          const double c2 = (ab.row(i).segment(r * k, k).cast<double>() - bm.segment(r * k, k).transpose()).squaredNorm();
          const double e = d2 - c2;
          // Ties (within rounding) keep the earlier region, so equal fits cannot flip-flop.
          if (r == 0 || e < best - 1e-12 * (1.0 + std::abs(best))) best = e, arg = r;
        }
        next[v] = arg;
        error += std::max(0.0, best);
      }
    }
    // The feature points anchor their regions, so every region keeps a member.
    for (int r = 0; r < K; ++r) next[seeds[static_cast<size_t>(r)]] = r;
    for (Eigen::Index v = 0; v < n; ++v) moved += next[v] != label[v];
    label = next;
    history.push_back({error, moved, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
    progress.tick();
    if (moved == 0 || std::abs(previous - error) <= o.tolerance * std::max(error, 1e-300)) break;
    previous = error;
  }
  progress.done();
  return label;
}

void hybrid(const Mesh& mesh, const Adjacency& adj, const Eigen::MatrixXd& A, const std::vector<int>& seeds,
            const PartitionOptions& o, Eigen::VectorXi& label, std::vector<PartitionIteration>& history) {
  const int K = static_cast<int>(seeds.size());
  std::vector<char> is_seed(static_cast<size_t>(mesh.num_vertices()), 0);
  for (int s : seeds) is_seed[static_cast<size_t>(s)] = 1;
  const Adjacency rings = face_rings(mesh);
  const Eigen::Index D = A.cols();
  std::vector<RegionMoments> moments(static_cast<size_t>(K));
  {
    const auto members = members_of(label, K);
    tbb::parallel_for(0, K, [&](int r) {
      const auto& rows = members[static_cast<size_t>(r)];
      Eigen::MatrixXd R(static_cast<Eigen::Index>(rows.size()), D);
      for (size_t i = 0; i < rows.size(); ++i) R.row(static_cast<Eigen::Index>(i)) = A.row(rows[i]);
      auto& m = moments[static_cast<size_t>(r)];
      m.sum = R.colwise().sum();
      m.outer = Eigen::MatrixXd::Zero(D, D);
      m.outer.selfadjointView<Eigen::Lower>().rankUpdate(R.transpose());
      m.count = static_cast<int>(rows.size());
    });
  }
  std::vector<RegionBasis> bases(static_cast<size_t>(K));
  std::vector<char> dirty(static_cast<size_t>(K), 1);
  const auto move = [&](int v, int from, int to) {
    const Eigen::RowVectorXd a = A.row(v);
    for (auto [r, sign] : {std::pair{from, -1.0}, std::pair{to, 1.0}}) {
      auto& m = moments[static_cast<size_t>(r)];
      m.sum += sign * a;
      m.outer.selfadjointView<Eigen::Lower>().rankUpdate(a.transpose(), sign);
      m.count += static_cast<int>(sign);
      dirty[static_cast<size_t>(r)] = 1;
    }
  };
  double previous = std::numeric_limits<double>::infinity();
  Progress progress("hybrid", o.max_iterations, o.progress);
  for (int it = 0; it < o.max_iterations; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    tbb::parallel_for(0, K, [&](int r) {
      if (dirty[static_cast<size_t>(r)]) bases[static_cast<size_t>(r)] = basis_from_moments(moments[static_cast<size_t>(r)], o.basis);
    });
    std::fill(dirty.begin(), dirty.end(), 0);
    // Sweep the boundary with these bases until it settles: a vertex that moves exposes the next
    // one, and fitting bases costs far more than a sweep.
    int moved = 0;
    for (int sweep = 0; sweep < 16; ++sweep) {
      int swept = 0;
      for (int v = 0; v < mesh.num_vertices(); ++v) {
        const int r = label[v];
        if (r < 0 || is_seed[static_cast<size_t>(v)]) continue;
        // Only boundary vertices can move: candidates are the regions of v's neighbours.
        bool boundary = false;
        for (int w : adj.of(v)) boundary |= label[w] >= 0 && label[w] != r;
        if (!boundary) continue;
        const double own = residual2(A, v, bases[static_cast<size_t>(r)]);
        int best_region = r;
        double best = own;
        for (int w : adj.of(v)) {
          const int s = label[w];
          if (s < 0 || s == r || s == best_region) continue;
          const double e = residual2(A, v, bases[static_cast<size_t>(s)]);
          if (e < best) best = e, best_region = s;
        }
        // A relative margin keeps vertices with equal fits (e.g. still ones) where expansion put them.
        if (best_region != r && best < own * (1.0 - 1e-6) - 1e-15 && removable(adj, rings, label, v)) {
          move(v, r, best_region);
          label[v] = best_region;
          ++swept;
        }
      }
      moved += swept;
      if (swept == 0) break;
    }
    const double error = total_error(A, label, bases);  // this iteration's bases, after its moves
    history.push_back({error, moved, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
    progress.tick();
    if (moved == 0 || std::abs(previous - error) <= o.tolerance * std::max(error, 1e-300)) break;
    previous = error;
  }
  progress.done();
}

}  // namespace

double pca_recovery_rmse(const Eigen::MatrixXd& A, const Eigen::VectorXi& labels, int num_regions, int basis) {
  const auto bases = fit_all(A, labels, num_regions, basis);
  Eigen::Index count = 0;
  for (Eigen::Index v = 0; v < labels.size(); ++v) count += labels[v] >= 0;
  const double frames = static_cast<double>(A.cols() / 3);
  if (count == 0 || frames == 0) return 0.0;
  return std::sqrt(total_error(A, labels, bases) / (static_cast<double>(count) * frames));
}

Partition partition_mesh(const Mesh& mesh, const std::vector<int>& seeds, const Animation* anim,
                         const PartitionOptions& options) {
  check_inputs(mesh, seeds, anim, options);
  const Adjacency adj = vertex_adjacency(mesh);
  Partition out;
  out.feature_vertices = seeds;
  Eigen::MatrixXd A;
  if (anim) A = trajectory_matrix(*anim);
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
  if (anim && options.measure_recovery) out.recovery_rmse = pca_recovery_rmse(A, out.labels, K, options.basis);
  return out;
}

RegionGraph region_graph(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions) {
  const Adjacency adj = vertex_adjacency(mesh);
  RegionGraph g;
  g.neighbors.resize(static_cast<size_t>(num_regions));
  g.boundary_vertices.resize(static_cast<size_t>(num_regions));
  g.sizes.assign(static_cast<size_t>(num_regions), 0);
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    const int r = labels[v];
    if (r < 0) continue;
    ++g.sizes[static_cast<size_t>(r)];
    bool boundary = false;
    for (int w : adj.of(v)) {
      const int s = labels[w];
      if (s != r) {
        boundary = true;
        if (s >= 0) g.neighbors[static_cast<size_t>(r)].push_back(s);
      }
    }
    if (boundary) g.boundary_vertices[static_cast<size_t>(r)].push_back(v);
  }
  for (auto& n : g.neighbors) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return g;
}

bool regions_connected(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions) {
  const Adjacency adj = vertex_adjacency(mesh);
  std::vector<int> pieces(static_cast<size_t>(num_regions), 0);
  std::vector<char> seen(static_cast<size_t>(mesh.num_vertices()), 0);
  std::vector<int> stack;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    if (seen[static_cast<size_t>(v)] || labels[v] < 0) continue;
    ++pieces[static_cast<size_t>(labels[v])];
    seen[static_cast<size_t>(v)] = 1;
    stack.push_back(v);
    while (!stack.empty()) {
      const int u = stack.back();
      stack.pop_back();
      for (int w : adj.of(u))
        if (!seen[static_cast<size_t>(w)] && labels[w] == labels[v]) {
          seen[static_cast<size_t>(w)] = 1;
          stack.push_back(w);
        }
    }
  }
  return std::all_of(pieces.begin(), pieces.end(), [](int p) { return p == 1; });
}

void write_labels_json(const std::filesystem::path& path, const Mesh& mesh, const Eigen::VectorXi& labels,
                       const std::vector<std::string>& region_names, const std::vector<int>& feature_vertices, int loe,
                       const std::string& method) {
  const int K = static_cast<int>(region_names.size());
  if (labels.size() != mesh.num_vertices())
    throw Error(fmt::format("{}: {} labels for {} vertices", path.string(), labels.size(), mesh.num_vertices()));
  if (feature_vertices.size() != region_names.size())
    throw Error(fmt::format("{}: {} feature vertices for {} regions", path.string(), feature_vertices.size(), K));
  const RegionGraph g = region_graph(mesh, labels, K);
  nlohmann::json doc;
  doc["loe"] = loe;
  doc["method"] = method;
  doc["labels"] = std::vector<int>(labels.data(), labels.data() + labels.size());
  nlohmann::json regions = nlohmann::json::array();
  for (int r = 0; r < K; ++r)
    regions.push_back({{"name", region_names[static_cast<size_t>(r)]},
                       {"feature_vertex", feature_vertices[static_cast<size_t>(r)]},
                       {"size", g.sizes[static_cast<size_t>(r)]},
                       {"neighbors", g.neighbors[static_cast<size_t>(r)]},
                       {"boundary_vertices", g.boundary_vertices[static_cast<size_t>(r)]}});
  doc["regions"] = regions;
  const std::string text = doc.dump();
  write_file_atomic(path, [&](std::ostream& o) { o << text << '\n'; });
}

}  // namespace hanimface
