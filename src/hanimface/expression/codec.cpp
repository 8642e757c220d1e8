#include "hanimface/expression/codec.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/expression/jaw.hpp"
#include "hanimface/expression/missing_points.hpp"
#include "hanimface/expression/mvc.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>
#include <tbb/parallel_for.h>
#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <mutex>
#include <optional>
#include <set>
#include <type_traits>
#include <unordered_map>
#include <unordered_set>

namespace hanimface {

CodecVariant parse_codec_variant(const std::string& name) {
  if (name == "paper") return CodecVariant::Paper;
  if (name == "region") return CodecVariant::Region;
  throw Error(fmt::format("unknown codec variant '{}' (expected paper or region)", name));
}

std::string variant_name(CodecVariant variant) { return variant == CodecVariant::Paper ? "paper" : "region"; }

namespace {

/// Isotropic weights smaller than this are stored as zero, so that the decoder's chunks skip them
/// (index_blocks): ridge rows of vertices that hardly move in training (the upper teeth, say) come
/// out at 1e-7 and below, and such a weight moves a vertex by less than float32 resolves on a
/// face-sized position. On ICT-FaceKit LOE 3 (with the bones, before the lining): 32,311 chunk
/// entries without it, 29,011 with it, the same leave-out and combination errors to 4 digits
/// (bench/mouth_parts, codec_design).
constexpr double kNegligibleWeight = 1e-6;

/// Solve (G + lambda I) X = B for symmetric positive semi-definite G.
Eigen::MatrixXd ridge_solve(const Eigen::MatrixXd& G, double lambda, const Eigen::MatrixXd& B) {
  Eigen::MatrixXd M = G;
  M.diagonal().array() += lambda;
  return Eigen::LDLT<Eigen::MatrixXd>(M).solve(B);
}

struct RegionInput {
  const Mesh& mesh;
  const Adjacency& adj;
  const Eigen::VectorXi& labels;
  const std::vector<int>& features;
  const Eigen::MatrixXd& X;  ///< #F by 3#K feature displacements (head frame)
  const MatrixXfR& D;        ///< #F by 3#V vertex displacements (head frame)
  const std::vector<std::vector<int>>& region_neighbors;
  const std::vector<std::vector<int>>& mesh_neighbors;  ///< regions sharing a mesh edge (the local RBF's centres)
  const std::vector<std::vector<int>>& region_triangles;
  const CodecOptions& options;
  double floor;                ///< absolute ridge floor (units: squared length times frames)
  const JawBinding& jaw;       ///< inactive unless the improved variant binds the mouth interior
  const Eigen::MatrixXf* rbf;  ///< RBF operator (#V by K), the prior of the mouth's lining, or null
};

/// One region's fit (fit_region): its vertices split into boundary and interior, its drivers'
/// training displacements, and the operator A (3n by 3d) that the stages fill row by row.
struct RegionFit {
  const RegionInput& in;
  const Eigen::MatrixXd& V;
  const int r, rep;
  RegionBlock block;
  int d = 0;
  std::vector<int> slot_of;
  bool improved = false, local_rbf = false, iso = false;
  const std::vector<int>& tris;
  std::unordered_set<int> component;
  std::vector<std::vector<int>> loops;
  std::set<int> loop_set;
  std::vector<int> interior;
  int n = 0;
  Eigen::MatrixXd A;
  std::unordered_map<int, int> row_of;
  int F = 0;
  Eigen::MatrixXd Xr, G, Xi, Gi;
  std::vector<int> rbf_slots;
  Eigen::MatrixXd rbf_centres;
  Eigen::PartialPivLU<Eigen::MatrixXd> rbf_lu;

  RegionFit(const RegionInput& input, int region)
      : in(input),
        V(input.mesh.V),
        r(region),
        rep(input.features[static_cast<size_t>(region)]),
        tris(input.region_triangles[static_cast<size_t>(region)]) {
    block.region = r;
    block.drivers.push_back(r);
    for (int nb : in.region_neighbors[static_cast<size_t>(r)]) block.drivers.push_back(nb);
    d = static_cast<int>(block.drivers.size());
    slot_of.assign(in.features.size(), -1);
    for (int j = 0; j < d; ++j) slot_of[static_cast<size_t>(block.drivers[static_cast<size_t>(j)])] = j;
    improved = in.options.variant == CodecVariant::Region;
    local_rbf = improved && in.options.skin_prior == CodecOptions::SkinPrior::LocalRbf;
  }

  Bone bone_of(int v) const { return in.jaw.active() ? in.jaw.bone[static_cast<size_t>(v)] : Bone::None; }
  bool lines_mouth(int v) const { return in.rbf && in.jaw.lining[static_cast<size_t>(v)]; }

  // Cage loops: the border of the triangles lying wholly inside the region (region borders and
  // mesh openings such as the eyes and the mouth alike).
  void find_cage() {
    Eigen::MatrixXi subF(static_cast<int>(tris.size()), 3);
    for (size_t t = 0; t < tris.size(); ++t) subF.row(static_cast<int>(t)) = in.mesh.F.row(tris[t]);
    // Only the part of the region connected to its representative vertex gets a cage; other
    // components that joined the region (teeth, eyelashes) are interpolated by distance below.
    component = {rep};
    {
      std::vector<int> stack{rep};
      while (!stack.empty()) {
        const int v = stack.back();
        stack.pop_back();
        for (int u : in.adj.of(v))
          if (in.labels[u] == r && component.insert(u).second) stack.push_back(u);
      }
    }
    if (!tris.empty())
      for (auto& l : boundary_loops(subF, static_cast<int>(V.rows())))
        if (l.size() >= 3 && component.count(l.front())) loops.push_back(std::move(l));
    for (const auto& l : loops)
      if (l.size() >= 3) loop_set.insert(l.begin(), l.end());
  }

  // Boundary: on a cage loop, or next to another region, or outside every inner triangle.
  void split_vertices(const std::vector<int>& members) {
    std::vector<int> boundary;
    std::set<int> tri_vertices;
    for (int t : tris)
      for (int k = 0; k < 3; ++k) tri_vertices.insert(in.mesh.F(t, k));
    for (int v : members) {
      if (v == rep) continue;
      // Vertices on a bone, and the mouth's lining, get ridge rows of their own towards their own
      // priors (below) instead of the cage's interpolation.
      bool is_boundary =
          local_rbf || loop_set.count(v) > 0 || tri_vertices.count(v) == 0 || bone_of(v) != Bone::None || lines_mouth(v);
      if (!is_boundary)
        for (int u : in.adj.of(v))
          if (in.labels[u] != r) {
            is_boundary = true;
            break;
          }
      (is_boundary ? boundary : interior).push_back(v);
    }
    block.vertices.push_back(rep);
    block.vertices.insert(block.vertices.end(), boundary.begin(), boundary.end());
    block.vertices.insert(block.vertices.end(), interior.begin(), interior.end());
    block.num_boundary = 1 + static_cast<int>(boundary.size());
    n = static_cast<int>(block.vertices.size());
    A = Eigen::MatrixXd::Zero(3 * n, 3 * d);
    for (int i = 0; i < n; ++i) row_of[block.vertices[static_cast<size_t>(i)]] = i;
  }

  // Driver displacements and their Gram matrix over the training frames.
  void gather_training() {
    F = static_cast<int>(in.X.rows());
    Xr.resize(F, 3 * d);
    for (int j = 0; j < d; ++j) Xr.middleCols(3 * j, 3) = in.X.middleCols(3 * block.drivers[static_cast<size_t>(j)], 3);
    G = Xr.transpose() * Xr;
    // Isotropic fits treat the three coordinates of a frame as three samples of one scalar weight
    // per driver: Xi (3F by d), Gi = Xi^T Xi.
    iso = improved && in.options.isotropic;
    Xi.resize(3 * F, d);
    for (int k = 0; k < F; ++k)
      for (int c = 0; c < 3; ++c)
        for (int j = 0; j < d; ++j) Xi(3 * k + c, j) = Xr(k, 3 * j + c);
    Gi = Xi.transpose() * Xi;
  }

  Eigen::MatrixXd stacked(const Eigen::MatrixXd& Y) const {  // F by 3m -> 3F by m
    Eigen::MatrixXd S(3 * F, Y.cols() / 3);
    for (int k = 0; k < F; ++k)
      for (int c = 0; c < 3; ++c)
        for (Eigen::Index m = 0; m < S.cols(); ++m) S(3 * k + c, m) = Y(k, 3 * m + c);
    return S;
  }

  Eigen::MatrixXd targets(int v) const {
    Eigen::MatrixXd Y(F, 3);
    for (int k = 0; k < F; ++k)
      for (int c = 0; c < 3; ++c) Y(k, c) = in.D(k, 3 * v + c);
    return Y;
  }

  // The local RBF through the representatives of this region and its mesh neighbours: the (c+1)
  // system [Phi 1; 1^T 0] is factored once per region.
  void factor_local_rbf() {
    rbf_slots.push_back(0);
    for (int nb : in.mesh_neighbors[static_cast<size_t>(r)])
      if (slot_of[static_cast<size_t>(nb)] >= 0) rbf_slots.push_back(slot_of[static_cast<size_t>(nb)]);
    const int c = static_cast<int>(rbf_slots.size());
    rbf_centres.resize(c, 3);
    for (int a = 0; a < c; ++a)
      rbf_centres.row(a) =
          V.row(in.features[static_cast<size_t>(block.drivers[static_cast<size_t>(rbf_slots[static_cast<size_t>(a)])])]);
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(c + 1, c + 1);
    for (int a = 0; a < c; ++a) {
      for (int b = 0; b < c; ++b) M(a, b) = (rbf_centres.row(a) - rbf_centres.row(b)).norm();
      M(a, c) = M(c, a) = 1.0;
    }
    rbf_lu.compute(M);
  }

  // The prior a boundary row is shrunk towards (3s by 3, over its slots).
  Eigen::MatrixXd boundary_prior(int v, const std::vector<int>& touched, const std::vector<int>& slots) const {
    const int s = static_cast<int>(slots.size());
    Eigen::MatrixXd prior = Eigen::MatrixXd::Zero(3 * s, 3);
    if (lines_mouth(v)) {
      // The lining: the share of the RBF interpolant that this row's drivers carry, not
      // renormalised. It moves less than its lips where teeth and tongue points hold the RBF back.
      for (int a = 0; a < s; ++a)
        prior.block(3 * a, 0, 3, 3) =
            Eigen::Matrix3d::Identity() *
            static_cast<double>((*in.rbf)(v, block.drivers[static_cast<size_t>(slots[static_cast<size_t>(a)])]));
    } else if (const Bone bone = bone_of(v); bone != Bone::None) {
      // The skull does not move in the head frame (prior zero; a row that never moves in training
      // fits to exactly zero). The mandible moves as its fitted rigid motion.
      if (bone == Bone::Jaw) {
        const Eigen::VectorXd w = in.jaw.weights_at(V.row(v).transpose());
        for (size_t j = 0; j < in.jaw.jaw_features.size(); ++j) {
          const int slot = slot_of[static_cast<size_t>(in.jaw.jaw_features[j])];
          const int pos = static_cast<int>(std::find(slots.begin(), slots.end(), slot) - slots.begin());
          prior.block(3 * pos, 0, 3, 3) += Eigen::Matrix3d::Identity() * w[static_cast<Eigen::Index>(j)];
        }
      }
    } else if (local_rbf) {
      const int c = static_cast<int>(rbf_slots.size());
      Eigen::VectorXd rhs(c + 1);
      for (int a = 0; a < c; ++a) rhs[a] = (V.row(v) - rbf_centres.row(a)).norm();
      rhs[c] = 1.0;
      const Eigen::VectorXd w = rbf_lu.solve(rhs);
      for (int a = 0; a < c; ++a) {
        const int pos =
            static_cast<int>(std::find(slots.begin(), slots.end(), rbf_slots[static_cast<size_t>(a)]) - slots.begin());
        prior.block(3 * pos, 0, 3, 3) += Eigen::Matrix3d::Identity() * w[a];
      }
    } else {
      double wsum = 0.0;
      std::vector<double> w(touched.size());
      for (size_t t = 0; t < touched.size(); ++t) {
        const int f = in.features[static_cast<size_t>(block.drivers[static_cast<size_t>(touched[t])])];
        w[t] = 1.0 / std::max((V.row(v) - V.row(f)).norm(), 1e-12);
        wsum += w[t];
      }
      for (size_t t = 0; t < touched.size(); ++t) {
        const int pos = static_cast<int>(std::find(slots.begin(), slots.end(), touched[t]) - slots.begin());
        prior.block(3 * pos, 0, 3, 3) = Eigen::Matrix3d::Identity() * (w[t] / wsum);
      }
    }
    return prior;
  }

  // Boundary vertices: ridge regression onto their drivers, shrunk towards an inverse-distance blend
  // of the touched regions' representative motion (LocalRbf: every vertex, towards the local RBF).
  void fit_boundary_row(int i) {
    const int v = block.vertices[static_cast<size_t>(i)];
    std::vector<int> touched{0};
    for (int u : in.adj.of(v)) {
      const int l = in.labels[u];
      if (l >= 0 && l != r && slot_of[static_cast<size_t>(l)] >= 0 &&
          std::find(touched.begin(), touched.end(), slot_of[static_cast<size_t>(l)]) == touched.end())
        touched.push_back(slot_of[static_cast<size_t>(l)]);
    }
    std::vector<int> slots;
    if (in.options.variant == CodecVariant::Paper) {
      slots = touched;
    } else {
      for (int j = 0; j < d; ++j) slots.push_back(j);
    }
    const int s = static_cast<int>(slots.size());
    const Eigen::MatrixXd prior = boundary_prior(v, touched, slots);
    if (iso) {
      Eigen::MatrixXd Gs(s, s), Xs(3 * F, s);
      Eigen::VectorXd p(s);
      for (int a = 0; a < s; ++a) {
        Xs.col(a) = Xi.col(slots[static_cast<size_t>(a)]);
        p[a] = prior(3 * a, 0);
        for (int b = 0; b < s; ++b) Gs(a, b) = Gi(slots[static_cast<size_t>(a)], slots[static_cast<size_t>(b)]);
      }
      const bool skin = local_rbf && !lines_mouth(v) && bone_of(v) == Bone::None;
      const double lambda = (skin ? in.options.skin_ridge : in.options.boundary_ridge) * Gs.trace() / s + in.floor;
      const Eigen::VectorXd m = ridge_solve(Gs, lambda, Xs.transpose() * stacked(targets(v)) + lambda * p);
      for (int a = 0; a < s; ++a) A.block(3 * i, 3 * slots[static_cast<size_t>(a)], 3, 3) = m[a] * Eigen::Matrix3d::Identity();
      return;
    }
    Eigen::MatrixXd Gs(3 * s, 3 * s), Xs(F, 3 * s);
    for (int a = 0; a < s; ++a) {
      Xs.middleCols(3 * a, 3) = Xr.middleCols(3 * slots[static_cast<size_t>(a)], 3);
      for (int b = 0; b < s; ++b)
        Gs.block(3 * a, 3 * b, 3, 3) = G.block(3 * slots[static_cast<size_t>(a)], 3 * slots[static_cast<size_t>(b)], 3, 3);
    }
    const double lambda = in.options.boundary_ridge * Gs.trace() / (3 * s) + in.floor;
    const Eigen::MatrixXd M = ridge_solve(Gs, lambda, Xs.transpose() * targets(v) + lambda * prior);  // 3s by 3
    for (int a = 0; a < s; ++a) A.block(3 * i, 3 * slots[static_cast<size_t>(a)], 3, 3) = M.block(3 * a, 0, 3, 3).transpose();
  }

  // Interior vertices: mean value coordinates on the closed cage over the loops and the
  // representative vertex; their rows are the same blend of the cage vertices' rows.
  void interpolate_interior() {
    // Region normal (area-weighted over its inner triangles) and radius (farthest loop vertex).
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    for (int t : tris) {
      const Eigen::Vector3d a = V.row(in.mesh.F(t, 0)), b = V.row(in.mesh.F(t, 1)), c = V.row(in.mesh.F(t, 2));
      normal += (b - a).cross(c - a);
    }
    double radius = 0.0;
    for (int v : loop_set) radius = std::max(radius, (V.row(v) - V.row(rep)).norm());
    // Lift away from the loops' centroid: above a bulging patch, below a hollow one (an eye socket),
    // so the patch lies between the cone and the caps.
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int v : loop_set) centroid += V.row(v).transpose();
    if (!loop_set.empty()) centroid /= static_cast<double>(loop_set.size());
    Eigen::Vector3d apex = V.row(rep).transpose();
    if (normal.norm() > 0) {
      normal.normalize();
      if ((apex - centroid).dot(normal) < 0) normal = -normal;
      apex += in.options.apex_lift * radius * normal;
    }
    const RegionCage cage = make_region_cage(V, loops, apex);
    std::vector<int> cage_row(cage.loop_vertices.size() + 1);
    for (size_t j = 0; j < cage.loop_vertices.size(); ++j) cage_row[j] = row_of.at(cage.loop_vertices[j]);
    cage_row.back() = 0;  // the apex is the representative vertex
    const bool have_cage = !cage.loop_vertices.empty();
    for (int i = block.num_boundary; i < n; ++i) {
      const int v = block.vertices[static_cast<size_t>(i)];
      if (!have_cage) {
        // A closed region (an eyeball, a tooth) moves with its representative; the improved
        // variant's correction adds what the training shows.
        A.block(3 * i, 0, 3, 3).setIdentity();
        continue;
      }
      Eigen::VectorXd w;
      if (component.count(v)) w = cage.fold * mean_value_coordinates(V.row(v).transpose(), cage.V, cage.F);
      // Mean value coordinates go wild where the cage folds over itself (a region wrapping into the
      // mouth); there, and off the representative's component, inverse-square distance weights over
      // the same cage vertices stay bounded and positive.
      if (w.size() == 0 || !w.allFinite() || w.cwiseAbs().sum() > in.options.mvc_bound) {
        ++block.mvc_fallbacks;
        w.resize(cage.apex() + 1);
        for (int j = 0; j <= cage.apex(); ++j) {
          const int u = j < cage.apex() ? cage.loop_vertices[static_cast<size_t>(j)] : rep;
          w[j] = 1.0 / std::max((V.row(v) - V.row(u)).squaredNorm(), 1e-24);
        }
        w /= w.sum();
      }
      for (Eigen::Index j = 0; j < w.size(); ++j)
        if (w[j] != 0.0) A.middleRows(3 * i, 3) += w[j] * A.middleRows(3 * cage_row[static_cast<size_t>(j)], 3);
    }
  }

  // Interior correction: what the cage interpolation misses in training, regressed on the drivers.
  void correct_interior() {
    const int ni = n - block.num_boundary;
    Eigen::MatrixXd R(F, 3 * ni);
    for (int i = 0; i < ni; ++i) R.middleCols(3 * i, 3) = targets(block.vertices[static_cast<size_t>(block.num_boundary + i)]);
    R -= Xr * A.bottomRows(3 * ni).transpose();
    if (iso) {
      const double lambda = in.options.interior_ridge * Gi.trace() / d + in.floor;
      const Eigen::MatrixXd C = ridge_solve(Gi, lambda, Xi.transpose() * stacked(R));  // d by ni
      for (int i = 0; i < ni; ++i)
        for (int j = 0; j < d; ++j) A.block(3 * (block.num_boundary + i), 3 * j, 3, 3) += C(j, i) * Eigen::Matrix3d::Identity();
    } else {
      const double lambda = in.options.interior_ridge * G.trace() / (3 * d) + in.floor;
      const Eigen::MatrixXd C = ridge_solve(G, lambda, Xr.transpose() * R);  // 3d by 3ni
      A.bottomRows(3 * ni) += C.transpose();
    }
  }

  // The operator in the block's storage.
  void store() {
    block.isotropic = iso;
    if (iso) {
      // Every 3 by 3 block is a multiple of the identity: keep one number per vertex and driver.
      block.A.resize(n, d);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < d; ++j)
          block.A(i, j) = std::abs(A(3 * i, 3 * j)) < kNegligibleWeight ? 0.0f : static_cast<float>(A(3 * i, 3 * j));
    } else {
      block.A = A.cast<float>();
    }
  }
};

RegionBlock fit_region(const RegionInput& in, int r, const std::vector<int>& members) {
  RegionFit f(in, r);
  f.find_cage();
  f.split_vertices(members);
  f.gather_training();
  // The representative vertex moves with its feature point by definition.
  f.A.block(0, 0, 3, 3).setIdentity();
  if (f.local_rbf) f.factor_local_rbf();
  for (int i = 1; i < f.block.num_boundary; ++i) f.fit_boundary_row(i);
  if (!f.interior.empty()) {
    f.interpolate_interior();
    if (f.improved && f.F > 0) f.correct_interior();
  }
  f.store();
  return std::move(f.block);
}

/// The in-span correction from the training frames: X #F by 3K feature and Y #F by 3#V vertex
/// displacements (head frame), the region operator already fitted.
SpanCorrection fit_span_correction(const FaceModel& model, const Eigen::MatrixXd& X, const MatrixXfR& Y,
                                   const CodecOptions& options) {
  SpanCorrection out;
  const int F = static_cast<int>(X.rows()), nv = model.num_vertices(), K3 = static_cast<int>(X.cols());
  out.G.resize(0, K3);
  if (F == 0) return out;
  const double diag = bounding_box(model.mesh.V).diagonal();
  const double tol = options.correction_tolerance * diag;
  // What the region operator misses on every training frame.
  MatrixXfR E;
  decode_displacements(model, X.cast<float>(), E, DecodeOptions{options.parallel, 8});
  E = Y - E;
  // Frames that move fewest vertices first, so that a single shape comes before the mixes that
  // contain it. "Vertices moved" is the participation ratio (sum |d|)^2 / sum |d|^2 of the vertex
  // displacements: a count that tiny motion spread over the whole mesh does not inflate.
  std::vector<std::pair<double, int>> order;
  for (int f = 0; f < F; ++f) {
    double l1 = 0.0, l2 = 0.0;
    for (int v = 0; v < nv; ++v) {
      const double d = Eigen::Vector3d(Y(f, 3 * v), Y(f, 3 * v + 1), Y(f, 3 * v + 2)).norm();
      l1 += d;
      l2 += d * d;
    }
    order.emplace_back(l2 > 0.0 ? l1 * l1 / l2 : 0.0, f);
  }
  std::stable_sort(order.begin(), order.end());
  // Greedy basis: a frame's feature displacements join the basis when the basis does not explain
  // them. With a shape set among the frames this gives one mode per shape.
  // Xb keeps each chosen frame's part orthogonal to the frames before it (the ridge below then
  // damps directions that only small differences between frames show); L records the frame in
  // that basis (x = r + sum c_i r_i), to turn the weights back into the frames' own at the end.
  // The rows are orthogonal, so projecting on them is a dot product per row (modified
  // Gram-Schmidt), not a solve.
  std::vector<int> source;
  const int cap = std::min(F, K3);
  Eigen::MatrixXd Xb(cap, K3), L = Eigen::MatrixXd::Zero(cap, cap);
  Eigen::VectorXd norm2(cap);
  int m = 0;
  for (const auto& [moved, f] : order) {
    (void)moved;
    const Eigen::VectorXd x = X.row(f).transpose();
    const double nx = x.norm();
    // Frames whose feature points stay within a millionth of the diagonal (the rest pose, noise of
    // the rigid fit) carry no direction to correct.
    if (!(nx > 1e-6 * diag)) continue;
    Eigen::VectorXd r = x, c(m);
    for (int i = 0; i < m; ++i) {
      c[i] = Xb.row(i).dot(r) / norm2[i];
      r -= c[i] * Xb.row(i).transpose();
    }
    if (r.norm() <= options.correction_basis_tolerance * nx) continue;
    source.push_back(f);
    Xb.row(m) = r.transpose();
    norm2[m] = r.squaredNorm();
    L.block(m, 0, 1, m) = c.transpose();
    L(m, m) = 1.0;
    if (++m >= cap) break;
  }
  if (m == 0) return out;
  Xb.conservativeResize(m, K3);
  L.conservativeResize(m, m);
  // Weights: ridge least squares of the feature displacements on the basis.
  Eigen::MatrixXd Gram = Xb * Xb.transpose();
  Gram.diagonal().array() += options.correction_ridge * Gram.trace() / m;
  const Eigen::MatrixXd G = Gram.ldlt().solve(Xb);
  // Modes: least squares of every training frame's residual on its weights. For frames that are
  // exact mixes of the basis frames these are the basis frames' residuals; where frames disagree
  // (two shapes that move the feature points alike) they are the compromise a ridge fit would make.
  const Eigen::MatrixXd W = X * G.transpose();  // #F by m
  Eigen::MatrixXd WtW = W.transpose() * W;
  WtW.diagonal().array() += options.correction_ridge * WtW.trace() / m + 1e-12;
  const Eigen::MatrixXd Bo = WtW.ldlt().solve(W.transpose() * E.cast<double>());  // m by 3#V
  // The same correction, Bo^T G x = (L Bo)^T (L^-T G) x, with the weights of the basis frames
  // themselves: a frame of a shape set gets its shape weights (near [0, 1]), which players keep
  // (Blender clamps shape keys at +-10); orthogonalised weights of a shape close to an earlier one
  // would be large.
  // Only where those weights stay moderate on the training frames: for frames that are mixes of
  // one another (a performance) the frames' own weights cancel in large sums, which float32 and
  // the sparsification below cannot carry; the orthogonalised weights are kept then.
  const Eigen::MatrixXd Gf = L.transpose().triangularView<Eigen::Upper>().solve(G);
  const bool frame_weights = (X * Gf.transpose()).cwiseAbs().maxCoeff() <= 10.0;
  out.G = (frame_weights ? Gf : G).cast<float>();
  const Eigen::MatrixXf B = (frame_weights ? Eigen::MatrixXd(L * Bo) : Bo).cast<float>();
  const bool named = options.frame_names && static_cast<int>(options.frame_names->size()) == F;
  // Vertices in no region stay still whatever the training did, as the region operator keeps them.
  std::vector<bool> in_region(static_cast<size_t>(nv), false);
  for (const RegionBlock& b : model.blocks)
    for (int v : b.vertices) in_region[static_cast<size_t>(v)] = true;
  for (int j = 0; j < m; ++j) {
    CorrectionMode mode;
    const int f = source[static_cast<size_t>(j)];
    mode.name = "correction_" + (named ? (*options.frame_names)[static_cast<size_t>(f)] : fmt::format("frame{}", f));
    for (int v = 0; v < nv; ++v)
      if (in_region[static_cast<size_t>(v)] && B.row(j).segment(3 * v, 3).norm() > tol) mode.vertices.push_back(v);
    mode.displacements.resize(static_cast<Eigen::Index>(mode.vertices.size()), 3);
    for (size_t i = 0; i < mode.vertices.size(); ++i)
      mode.displacements.row(static_cast<Eigen::Index>(i)) = B.row(j).segment(3 * mode.vertices[i], 3);
    out.modes.push_back(std::move(mode));
  }
  return out;
}

void check_encode_inputs(const Mesh& mesh, const MatrixXfR& frames, const std::vector<int>& feature_vertices,
                         const Eigen::VectorXi& labels, const std::vector<std::string>& region_names) {
  const int nv = static_cast<int>(mesh.V.rows());
  const int K = static_cast<int>(feature_vertices.size());
  if (labels.size() != nv) throw Error(fmt::format("encode: {} labels for a mesh of {} vertices", labels.size(), nv));
  if (frames.cols() != 3 * nv) throw Error(fmt::format("encode: animation has {} vertices, the mesh {}", frames.cols() / 3, nv));
  if (region_names.size() != feature_vertices.size())
    throw Error(fmt::format("encode: {} region names for {} feature points", region_names.size(), K));
  if (K == 0) throw Error("encode: no feature points");
  for (int k = 0; k < K; ++k) {
    const int f = feature_vertices[static_cast<size_t>(k)];
    if (f < 0 || f >= nv)
      throw Error(fmt::format("encode: feature point {} ({}) vertex {} out of range [0, {})", k,
                              region_names[static_cast<size_t>(k)], f, nv));
    if (labels[f] != k)
      throw Error(fmt::format("encode: feature point {} ({}) lies on vertex {} labelled {}, not in its own region", k,
                              region_names[static_cast<size_t>(k)], f, labels[f]));
  }
  for (int v = 0; v < nv; ++v)
    if (labels[v] < -1 || labels[v] >= K)
      throw Error(fmt::format("encode: label {} of vertex {} outside [-1, {})", labels[v], v, K));
}

/// Head frame: the rigid pose of every training frame removed (rigid_vertices receives the
/// vertices it is fitted on), then the rest positions: #F by 3#V vertex displacements.
MatrixXfR training_displacements(const Mesh& mesh, const MatrixXfR& frames, const CodecOptions& options,
                                 std::vector<int>& rigid_vertices) {
  const int nv = static_cast<int>(mesh.V.rows());
  MatrixXfR D = frames;
  if (options.remove_rigid && frames.rows() > 0) {
    rigid_vertices = choose_rigid_vertices(mesh.V, frames, options.rigid);
    for (int k = 0; k < frames.rows(); ++k) {
      const ConstFrameMap f(frames.row(k).data(), nv, 3);
      const RigidPose pose = fit_rigid_pose(mesh.V, f, rigid_vertices);
      FrameMap out(D.row(k).data(), nv, 3);
      for (int v = 0; v < nv; ++v) out.row(v) = pose.unapply(f.row(v).transpose().cast<double>()).transpose().cast<float>();
    }
  }
  for (int k = 0; k < D.rows(); ++k) {
    FrameMap out(D.row(k).data(), nv, 3);
    out -= mesh.V.cast<float>();
  }
  return D;
}

/// The regions on the triangulated mesh: members, inner triangles, and the regions driving each
/// (its mesh neighbours, and for the improved variant nearby ones up to min_drivers).
struct DriverGraph {
  Mesh tri;
  Adjacency adj;
  std::vector<std::vector<int>> members, region_triangles;
  std::vector<std::vector<int>> region_neighbors, mesh_neighbors;
};

DriverGraph driver_graph(const Mesh& mesh, const std::vector<int>& feature_vertices, const Eigen::VectorXi& labels,
                         const CodecOptions& options) {
  const int nv = static_cast<int>(mesh.V.rows());
  const int K = static_cast<int>(feature_vertices.size());
  DriverGraph g;
  g.tri = mesh;
  if (g.tri.F.rows() == 0 && g.tri.num_polygons() > 0) triangulate(g.tri);
  g.adj = vertex_adjacency(g.tri);
  g.members.resize(static_cast<size_t>(K));
  g.region_triangles.resize(static_cast<size_t>(K));
  std::vector<std::set<int>> neighbor_sets(static_cast<size_t>(K));
  for (int v = 0; v < nv; ++v) {
    if (labels[v] < 0) continue;
    g.members[static_cast<size_t>(labels[v])].push_back(v);
    for (int u : g.adj.of(v))
      if (labels[u] >= 0 && labels[u] != labels[v]) neighbor_sets[static_cast<size_t>(labels[v])].insert(labels[u]);
  }
  for (Eigen::Index t = 0; t < g.tri.F.rows(); ++t) {
    const int l = labels[g.tri.F(t, 0)];
    if (l >= 0 && labels[g.tri.F(t, 1)] == l && labels[g.tri.F(t, 2)] == l)
      g.region_triangles[static_cast<size_t>(l)].push_back(static_cast<int>(t));
  }
  g.region_neighbors.resize(static_cast<size_t>(K));
  g.mesh_neighbors.resize(static_cast<size_t>(K));
  for (int k = 0; k < K; ++k) {
    auto& nb = g.region_neighbors[static_cast<size_t>(k)];
    nb.assign(neighbor_sets[static_cast<size_t>(k)].begin(), neighbor_sets[static_cast<size_t>(k)].end());
    g.mesh_neighbors[static_cast<size_t>(k)] = nb;
    // Regions with few mesh neighbours (a tooth, an eyeball) also take the nearest representative
    // vertices in space, so that their motion can follow a rotation.
    if (options.variant == CodecVariant::Region && static_cast<int>(nb.size()) + 1 < options.min_drivers) {
      std::vector<std::pair<double, int>> by_distance;
      for (int j = 0; j < K; ++j)
        if (j != k && std::find(nb.begin(), nb.end(), j) == nb.end())
          by_distance.emplace_back(
              (mesh.V.row(feature_vertices[static_cast<size_t>(j)]) - mesh.V.row(feature_vertices[static_cast<size_t>(k)]))
                  .norm(),
              j);
      std::sort(by_distance.begin(), by_distance.end());
      for (size_t i = 0; i < by_distance.size() && static_cast<int>(nb.size()) + 1 < options.min_drivers; ++i)
        nb.push_back(by_distance[i].second);
    }
  }
  return g;
}

/// The mouth on its bones (the improved variant with jaw_prior; inactive otherwise).
JawBinding bind_mouth(DriverGraph& g, const Eigen::VectorXi& labels, const std::vector<int>& feature_vertices,
                      const std::vector<std::string>& region_names, int loe, const CodecOptions& options) {
  const int K = static_cast<int>(feature_vertices.size());
  JawBinding jaw;
  if (options.variant == CodecVariant::Region && options.jaw_prior) {
    jaw = bind_jaw(g.tri, g.adj, labels, feature_vertices, region_names, loe);
    // A region holding a jaw-bound vertex is driven by every jaw feature point too; one that lies
    // wholly on the bones only by them.
    if (jaw.active())
      for (int k = 0; k < K; ++k) {
        const auto& mk = g.members[static_cast<size_t>(k)];
        const bool has_jaw =
            std::any_of(mk.begin(), mk.end(), [&](int v) { return jaw.bone[static_cast<size_t>(v)] == Bone::Jaw; });
        if (!has_jaw) continue;
        const bool all_bound =
            std::all_of(mk.begin(), mk.end(), [&](int v) { return jaw.bone[static_cast<size_t>(v)] != Bone::None; });
        auto& nb = g.region_neighbors[static_cast<size_t>(k)];
        if (all_bound) nb.clear();
        for (int j : jaw.jaw_features)
          if (j != k && std::find(nb.begin(), nb.end(), j) == nb.end()) nb.push_back(j);
      }
  }
  return jaw;
}

}  // namespace

FaceModel fit_face_model(const Mesh& mesh, const MatrixXfR& frames, const std::vector<int>& feature_vertices,
                         const Eigen::VectorXi& labels, const std::vector<std::string>& region_names, int loe,
                         const CodecOptions& options) {
  check_encode_inputs(mesh, frames, feature_vertices, labels, region_names);
  const int K = static_cast<int>(feature_vertices.size());

  FaceModel model;
  model.loe = loe;
  model.variant = options.variant;
  model.mesh = mesh;
  model.region_names = region_names;
  model.feature_vertices = feature_vertices;

  const MatrixXfR D = training_displacements(mesh, frames, options, model.rigid_vertices);
  Eigen::MatrixXd X(D.rows(), 3 * K);
  // Without training frames D has no storage, and even an empty column of it is an offset from null.
  if (D.rows() > 0)
    for (int k = 0; k < K; ++k)
      for (int c = 0; c < 3; ++c) X.col(3 * k + c) = D.col(3 * feature_vertices[static_cast<size_t>(k)] + c).cast<double>();

  DriverGraph g = driver_graph(mesh, feature_vertices, labels, options);
  const JawBinding jaw = bind_mouth(g, labels, feature_vertices, region_names, loe, options);

  std::optional<Eigen::MatrixXf> rbf;
  if (jaw.active() && std::find(jaw.lining.begin(), jaw.lining.end(), 1) != jaw.lining.end()) {
    RbfInterpolator interpolator;
    interpolator.fit(mesh.V, feature_vertices);
    rbf = interpolator.operator_matrix();
  }

  const double diag = bounding_box(mesh.V).diagonal();
  const double floor = std::max<double>(1.0, static_cast<double>(D.rows())) * std::pow(options.ridge_floor * diag, 2);
  const RegionInput in{
      g.tri,   g.adj, labels, feature_vertices,     X, D, g.region_neighbors, g.mesh_neighbors, g.region_triangles,
      options, floor, jaw,    rbf ? &*rbf : nullptr};

  model.blocks.resize(static_cast<size_t>(K));
  std::mutex progress_mutex;
  auto one = [&](int k) {
    model.blocks[static_cast<size_t>(k)] = fit_region(in, k, g.members[static_cast<size_t>(k)]);
    if (options.progress) {
      std::lock_guard lock(progress_mutex);
      options.progress->tick();
    }
  };
  if (options.parallel) tbb::parallel_for(0, K, one);
  else
    for (int k = 0; k < K; ++k) one(k);
  index_blocks(model);
  model.feature_motion = feature_motion_basis(X);
  if (options.variant == CodecVariant::Region && options.span_correction && D.rows() > 0) {
    model.correction = fit_span_correction(model, X, D, options);
    index_blocks(model);
  }
  return model;
}

void index_blocks(FaceModel& model) {
  constexpr int L = kDecodeLanes;
  model.chunk_begin.clear();
  model.entry_driver.clear();
  model.entry_weights.clear();
  model.mode_begin.clear();
  model.mode_entry.clear();
  model.mode_weights.clear();
  if (!std::all_of(model.blocks.begin(), model.blocks.end(), [](const RegionBlock& b) { return b.isotropic; })) return;
  const int nv = model.num_vertices();
  // Each vertex's block and row in it (-1: static).
  std::vector<int> block_of(static_cast<size_t>(nv), -1), row_of(static_cast<size_t>(nv), -1);
  for (size_t b = 0; b < model.blocks.size(); ++b)
    for (size_t i = 0; i < model.blocks[b].vertices.size(); ++i) {
      const auto v = static_cast<size_t>(model.blocks[b].vertices[i]);
      block_of[v] = static_cast<int>(b);
      row_of[v] = static_cast<int>(i);
    }
  std::vector<int> drivers;
  for (int v0 = 0; v0 < nv; v0 += L) {
    model.chunk_begin.push_back(static_cast<int>(model.entry_driver.size()));
    drivers.clear();
    for (int v = v0; v < std::min(nv, v0 + L); ++v)
      if (block_of[static_cast<size_t>(v)] >= 0) {
        const auto& d = model.blocks[static_cast<size_t>(block_of[static_cast<size_t>(v)])].drivers;
        drivers.insert(drivers.end(), d.begin(), d.end());
      }
    std::sort(drivers.begin(), drivers.end());
    drivers.erase(std::unique(drivers.begin(), drivers.end()), drivers.end());
    const size_t first = model.entry_weights.size();
    model.entry_weights.resize(first + drivers.size() * L, 0.0f);
    for (int v = v0; v < std::min(nv, v0 + L); ++v) {
      const int b = block_of[static_cast<size_t>(v)];
      if (b < 0) continue;
      const RegionBlock& blk = model.blocks[static_cast<size_t>(b)];
      for (size_t j = 0; j < blk.drivers.size(); ++j) {
        const size_t e = static_cast<size_t>(std::lower_bound(drivers.begin(), drivers.end(), blk.drivers[j]) - drivers.begin());
        // += : a driver listed twice in a block adds up, as in decoder_operator
        model.entry_weights[first + e * L + static_cast<size_t>(v - v0)] +=
            blk.A(row_of[static_cast<size_t>(v)], static_cast<Eigen::Index>(j));
      }
    }
    // Entries whose 8 weights are all zero (rows of vertices on the skull, say) would cost a
    // multiply-add per lane for nothing: keep only the others.
    size_t kept = 0;
    for (size_t e = 0; e < drivers.size(); ++e) {
      const auto lanes = model.entry_weights.begin() + static_cast<std::ptrdiff_t>(first + e * L);
      if (std::all_of(lanes, lanes + L, [](float w) { return w == 0.0f; })) continue;
      if (kept != e) std::copy(lanes, lanes + L, model.entry_weights.begin() + static_cast<std::ptrdiff_t>(first + kept * L));
      model.entry_driver.push_back(drivers[e]);
      ++kept;
    }
    model.entry_weights.resize(first + kept * L);
  }
  model.chunk_begin.push_back(static_cast<int>(model.entry_driver.size()));
  // The drivers as their first column in a displacement row.
  for (int& d : model.entry_driver) d *= 3;

  // The correction's modes in the same chunks: one entry per chunk and mode that moves any of the
  // chunk's vertices, its 8 x, 8 y and 8 z displacements (zero for the vertices it does not move).
  const int chunks = static_cast<int>(model.chunk_begin.size()) - 1;
  std::vector<std::vector<std::pair<int, int>>> in_chunk(static_cast<size_t>(chunks));  // (mode, row)
  for (int m = 0; m < model.correction.num_modes(); ++m) {
    const auto& verts = model.correction.modes[static_cast<size_t>(m)].vertices;
    for (size_t i = 0; i < verts.size(); ++i) in_chunk[static_cast<size_t>(verts[i] / L)].emplace_back(m, static_cast<int>(i));
  }
  for (int c = 0; c < chunks; ++c) {
    model.mode_begin.push_back(static_cast<int>(model.mode_entry.size()));
    int last = -1;
    for (const auto& [m, i] : in_chunk[static_cast<size_t>(c)]) {
      if (m != last) {
        model.mode_entry.push_back(m);
        model.mode_weights.resize(model.mode_weights.size() + 3 * L, 0.0f);
        last = m;
      }
      const CorrectionMode& mode = model.correction.modes[static_cast<size_t>(m)];
      const int lane = mode.vertices[static_cast<size_t>(i)] - c * L;
      float* w = model.mode_weights.data() + model.mode_weights.size() - 3 * L;
      for (int k = 0; k < 3; ++k) w[k * L + lane] = mode.displacements(i, k);
    }
  }
  model.mode_begin.push_back(static_cast<int>(model.mode_entry.size()));
}

Tracks tracks_from_frames(const FaceModel& model, const MatrixXfR& frames, double start_frame, double frame_step) {
  const int nv = model.num_vertices();
  const int K = model.num_features();
  if (frames.cols() != 3 * nv)
    throw Error(fmt::format("tracks: the frames have {} vertices, the model {}", frames.cols() / 3, nv));
  Tracks t;
  t.names = model.region_names;
  t.positions.resize(frames.rows(), 3 * K);
  for (int k = 0; k < frames.rows(); ++k) {
    for (int j = 0; j < K; ++j)
      t.positions.block(k, 3 * j, 1, 3) = frames.block(k, 3 * model.feature_vertices[static_cast<size_t>(j)], 1, 3);
    t.frames.push_back(start_frame + k * frame_step);
  }
  if (!model.rigid_vertices.empty()) {
    t.poses.resize(static_cast<size_t>(frames.rows()));
    tbb::parallel_for(0, static_cast<int>(frames.rows()), [&](int k) {
      t.poses[static_cast<size_t>(k)] =
          fit_rigid_pose(model.mesh.V, ConstFrameMap(frames.row(k).data(), nv, 3), model.rigid_vertices);
    });
  }
  return t;
}

MatrixXfR feature_displacements(const FaceModel& model, const Tracks& tracks) {
  const int K = model.num_features();
  if (tracks.positions.cols() != 3 * K)
    throw Error(fmt::format("decode: the tracks have {} feature points, the model {}", tracks.positions.cols() / 3, K));
  if (!tracks.poses.empty() && static_cast<int>(tracks.poses.size()) != tracks.num_frames())
    throw Error("decode: the tracks' poses and positions differ in frame count");
  if (!tracks.observed.empty() && static_cast<int>(tracks.observed.size()) != K)
    throw Error(
        fmt::format("decode: the tracks flag {} feature points as observed or not, the model has {}", tracks.observed.size(), K));
  MatrixXfR dr(tracks.num_frames(), 3 * K);
  for (int k = 0; k < tracks.num_frames(); ++k)
    for (int j = 0; j < K; ++j) {
      Eigen::Vector3d p = tracks.positions.block(k, 3 * j, 1, 3).transpose().cast<double>();
      if (!tracks.poses.empty()) p = tracks.poses[static_cast<size_t>(k)].unapply(p);
      dr.block(k, 3 * j, 1, 3) =
          (p - model.mesh.V.row(model.feature_vertices[static_cast<size_t>(j)]).transpose()).transpose().cast<float>();
    }
  if (!tracks.observes_all()) fill_missing_points(model, tracks.observed, dr);
  return dr;
}

WeightCurves tracks_as_weights(const FaceModel& model, const Tracks& tracks, double fps) {
  if (const int k = first_moving_pose(tracks.poses, bounding_box(model.mesh.V).diagonal()); k >= 0)
    throw Error(
        fmt::format("the tracks carry head motion (frame {}), which displacers cannot express; export tracks without it", k));
  WeightCurves c;
  c.fps = fps;
  const MatrixXfR dr = feature_displacements(model, tracks);
  const int K3 = static_cast<int>(dr.cols()), M = model.correction.num_modes();
  c.W.resize(dr.rows(), K3 + M);
  c.W.leftCols(K3) = dr;
  if (M) c.W.rightCols(M) = dr * model.correction.G.transpose();
  for (int k = 0; k < model.num_features(); ++k)
    for (const char* axis : {"_x", "_y", "_z"}) c.names.push_back(model.region_names[static_cast<size_t>(k)] + axis);
  for (const auto& mode : model.correction.modes) c.names.push_back(mode.name);
  const double t0 = tracks.frames.empty() ? 0.0 : tracks.frames.front();
  for (int k = 0; k < tracks.num_frames(); ++k)
    c.times.push_back(((k < static_cast<int>(tracks.frames.size()) ? tracks.frames[static_cast<size_t>(k)] : k) - t0) / fps);
  return c;
}

}  // namespace hanimface
