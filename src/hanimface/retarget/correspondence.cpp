#include "hanimface/retarget/correspondence.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/expression/jaw.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>

namespace hanimface {

const char* anatomy_name(Anatomy a) {
  switch (a) {
    case Anatomy::Skin:
      return "skin";
    case Anatomy::LeftEye:
      return "left eyeball";
    case Anatomy::RightEye:
      return "right eyeball";
    case Anatomy::UpperBone:
      return "upper teeth";
    case Anatomy::LowerBone:
      return "lower teeth and tongue";
  }
  return "?";
}

namespace {

// The level whose catalog has every name (the finest such), else 3.
int level_of(const FeaturePoints& points) {
  if (points.loe >= 1 && points.loe <= kMaxLoe) return points.loe;
  for (int loe = kMaxLoe; loe >= 1; --loe) {
    bool all = true;
    for (const auto& n : points.names) all = all && find_region(loe, n) != nullptr;
    if (all) return loe;
  }
  return kMaxLoe;
}

bool is_eyeball_point(const std::string& name, int loe) {
  const Region* r = find_region(loe, name);
  return r && r->hanim_feature.find("eyeball") != std::string::npos;
}

}  // namespace

FaceAnatomy face_anatomy(const Mesh& mesh, const FeaturePoints& points) {
  const int nv = mesh.num_vertices();
  if (points.size() < 1) throw Error("anatomy: no feature points");
  for (int v : points.vertices)
    if (v < 0 || v >= nv) throw Error(fmt::format("anatomy: feature vertex {} is outside the mesh's {} vertices", v, nv));
  FaceAnatomy a;
  a.of_vertex.assign(static_cast<size_t>(nv), Anatomy::Skin);
  // Regions grown from the points; two points on one vertex grow one region (the first's).
  std::vector<int> seeds, seed_point;
  std::vector<char> taken(static_cast<size_t>(nv), 0);
  for (int i = 0; i < points.size(); ++i) {
    const int v = points.vertices[static_cast<size_t>(i)];
    if (taken[static_cast<size_t>(v)]) continue;
    taken[static_cast<size_t>(v)] = 1;
    seeds.push_back(v);
    seed_point.push_back(i);
  }
  PartitionOptions po;
  po.method = PartitionMethod::Expand;
  po.progress = false;
  const Partition part = partition_mesh(mesh, seeds, nullptr, po);
  a.region.resize(nv);
  for (int v = 0; v < nv; ++v) a.region[v] = part.labels[v] < 0 ? -1 : seed_point[static_cast<size_t>(part.labels[v])];
  // Lips and eyelids: the skin of regions under those LOE 1 regions (the mouth's corners lie on
  // both lips and stay plain skin).
  std::vector<Anatomy> skin_of_point(static_cast<size_t>(points.size()), Anatomy::Skin);
  const int level = level_of(points);
  for (int i = 0; i < points.size(); ++i) {
    const std::string& n = points.names[static_cast<size_t>(i)];
    const Region* r = find_region(level, n);
    if (!r || n.find("commissure") != std::string::npos) continue;
    const std::string& base = ancestor_at(*r, 1).name;
    if (base.find("upper_vermillion_lip") != std::string::npos) skin_of_point[static_cast<size_t>(i)] = Anatomy::UpperLip;
    if (base.find("lower_vermillion_lip") != std::string::npos) skin_of_point[static_cast<size_t>(i)] = Anatomy::LowerLip;
    if (base.find("upper_eyelid") != std::string::npos) skin_of_point[static_cast<size_t>(i)] = Anatomy::UpperLid;
    if (base.find("lower_eyelid") != std::string::npos) skin_of_point[static_cast<size_t>(i)] = Anatomy::LowerLid;
  }
  for (int v = 0; v < nv; ++v)
    if (a.region[v] >= 0) a.of_vertex[static_cast<size_t>(v)] = skin_of_point[static_cast<size_t>(a.region[v])];
  // Bones: the codec's binding, over the grown regions named by their points.
  std::vector<std::string> names;
  for (int i : seed_point) names.push_back(points.names[static_cast<size_t>(i)]);
  const JawBinding jaw = bind_jaw(mesh, vertex_adjacency(mesh), part.labels, seeds, names, level_of(points));
  if (jaw.active())
    for (int v = 0; v < nv; ++v) {
      const Bone b = jaw.bone[static_cast<size_t>(v)];
      if (b == Bone::Skull) a.of_vertex[static_cast<size_t>(v)] = Anatomy::UpperBone;
      if (b == Bone::Jaw) a.of_vertex[static_cast<size_t>(v)] = Anatomy::LowerBone;
    }
  const std::vector<Eyeball> eyes = find_eyeballs(mesh);
  for (size_t e = 0; e < eyes.size() && e < 2; ++e) {
    for (int v : eyes[e].vertices) a.of_vertex[static_cast<size_t>(v)] = e == 0 ? Anatomy::LeftEye : Anatomy::RightEye;
    a.eye_centre[e] = eyes[e].centre;
  }
  for (Anatomy x : a.of_vertex) ++a.count[static_cast<size_t>(x)];
  return a;
}

namespace {

// The triangles all of whose corners are of anatomy `x`.
std::vector<char> triangles_of(const Mesh& mesh, const FaceAnatomy& a, Anatomy x) {
  std::vector<char> out(static_cast<size_t>(mesh.F.rows()), 0);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    bool all = true;
    for (int k = 0; k < 3; ++k) all = all && a.of_vertex[static_cast<size_t>(mesh.F(f, k))] == x;
    out[static_cast<size_t>(f)] = all;
  }
  return out;
}

// The triangles all of whose corners are skin, lips or eyelids.
std::vector<char> skin_triangles(const Mesh& mesh, const FaceAnatomy& a) {
  std::vector<char> out(static_cast<size_t>(mesh.F.rows()), 0);
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    bool all = true;
    for (int k = 0; k < 3; ++k) all = all && is_skin(a.of_vertex[static_cast<size_t>(mesh.F(f, k))]);
    out[static_cast<size_t>(f)] = all;
  }
  return out;
}

// `count` of the vertices, spread by farthest-point sampling from the one nearest their centroid:
// the choice follows the positions, not the vertex order.
std::vector<int> spread_sample(const Eigen::MatrixXd& V, const std::vector<int>& vertices, int count) {
  std::vector<int> out;
  if (vertices.empty() || count <= 0) return out;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int v : vertices) c += V.row(v).transpose();
  c /= static_cast<double>(vertices.size());
  std::vector<double> d(vertices.size());
  size_t first = 0;
  for (size_t i = 0; i < vertices.size(); ++i)
    if ((V.row(vertices[i]).transpose() - c).squaredNorm() < (V.row(vertices[first]).transpose() - c).squaredNorm()) first = i;
  for (size_t i = 0; i < vertices.size(); ++i) d[i] = (V.row(vertices[i]) - V.row(vertices[first])).squaredNorm();
  out.push_back(vertices[first]);
  while (static_cast<int>(out.size()) < std::min<int>(count, static_cast<int>(vertices.size()))) {
    const size_t far = static_cast<size_t>(std::max_element(d.begin(), d.end()) - d.begin());
    out.push_back(vertices[far]);
    for (size_t i = 0; i < vertices.size(); ++i) d[i] = std::min(d[i], (V.row(vertices[i]) - V.row(vertices[far])).squaredNorm());
  }
  return out;
}

struct Warp {
  Similarity sim;
  RbfField field;  // residual offsets, in target units, over source positions
  Eigen::MatrixXd operator()(const Eigen::MatrixXd& X) const {
    Eigen::MatrixXd Y = ((sim.s * sim.R * X.transpose()).colwise() + sim.t).transpose();
    if (!field.empty()) Y += field(X);
    return Y;
  }
};

// The shared feature points the warp can use, and why the others are left out.
void share_points(const FeaturePoints& sp, const FeaturePoints& tp, bool eyes_on_both, Correspondence& c) {
  const int loe = level_of(tp);
  std::map<std::string, int> in_target;
  for (int i = 0; i < tp.size(); ++i) in_target.emplace(tp.names[static_cast<size_t>(i)], tp.vertices[static_cast<size_t>(i)]);
  for (int i = 0; i < sp.size(); ++i) {
    const std::string& n = sp.names[static_cast<size_t>(i)];
    const auto it = in_target.find(n);
    if (it == in_target.end()) continue;
    if (!eyes_on_both && is_eyeball_point(n, loe)) {
      c.dropped.push_back(n + " (an eyeball point, and one of the faces has no eyeballs)");
      continue;
    }
    c.names.push_back(n);
    c.source_vertices.push_back(sp.vertices[static_cast<size_t>(i)]);
    c.target_vertices.push_back(it->second);
  }
  if (c.names.size() < 6)
    throw Error(fmt::format("correspondence: the faces share {} usable feature points, at least 6 are needed", c.names.size()));
}

// The field's kernel (phi = r) is over source positions: its smoothing is a source distance,
// whatever units the target is in (metres against centimetres is a factor of 100).
double source_unit(const Correspondence& c, const Warp& warp) { return c.face_size / warp.sim.s; }

// The bend that carries the similarity's residuals at the shared points (P on the source, Q on
// the target), softly.
void fit_points(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q, const Correspondence& c, const CorrespondenceOptions& o,
                Warp& warp) {
  const Eigen::MatrixXd Psim = ((warp.sim.s * warp.sim.R * P.transpose()).colwise() + warp.sim.t).transpose();
  const Eigen::VectorXd soft = Eigen::VectorXd::Constant(P.rows(), o.point_smoothing * source_unit(c, warp));
  warp.field.fit(P, Q - Psim, {}, &soft);
}

// Rounds of pulling a spread sample of the source's skin onto the target's skin: each round the
// warped sample's closest target skin points (normals agreeing) become soft centres of the field,
// beside the shared points'.
void pull_onto_target(const Mesh& source, const Mesh& target, const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q,
                      const CorrespondenceOptions& o, Correspondence& c, Warp& warp) {
  const SurfaceIndex target_skin(target.V, target.F, skin_triangles(target, c.target));
  // The samples: skin vertices off the source's open border (whose closest target point, past a
  // mask's edge or across an eye hole, says nothing of where the border belongs) and off the
  // feature points (which the points' own terms hold).
  std::vector<char> excluded(static_cast<size_t>(source.num_vertices()), 0);
  for (const auto& loop : boundary_loops(source.F, source.num_vertices()))
    for (int v : loop) excluded[static_cast<size_t>(v)] = 1;
  for (int v : c.source_vertices) excluded[static_cast<size_t>(v)] = 1;
  std::vector<int> skin;
  for (int v = 0; v < source.num_vertices(); ++v)
    if (is_skin(c.source.of_vertex[static_cast<size_t>(v)]) && !excluded[static_cast<size_t>(v)]) skin.push_back(v);
  const std::vector<int> sample = spread_sample(source.V, skin, o.samples);
  const Eigen::MatrixXd S = source.V(sample, Eigen::all);
  const Eigen::MatrixXd source_normals = vertex_normals(source.V, source.F);
  const Eigen::MatrixXd Psim = ((warp.sim.s * warp.sim.R * P.transpose()).colwise() + warp.sim.t).transpose();
  const Eigen::MatrixXd Ssim = ((warp.sim.s * warp.sim.R * S.transpose()).colwise() + warp.sim.t).transpose();
  const double unit = c.face_size, source_scale = source_unit(c, warp);
  for (int round = 0; round < o.rounds && !target_skin.empty(); ++round) {
    const Eigen::MatrixXd W = warp(S);
    std::vector<Eigen::Index> keep;
    std::vector<Eigen::Vector3d> goal;
    for (Eigen::Index i = 0; i < W.rows(); ++i) {
      const SurfacePoint q = target_skin.closest(W.row(i).transpose());
      if (q.triangle < 0 || (q.position - W.row(i).transpose()).norm() > o.max_distance * unit) continue;
      const Eigen::Vector3d n = warp.sim.R * source_normals.row(sample[static_cast<size_t>(i)]).transpose();
      if (n.dot(target_skin.normal(q.triangle)) < 0.5) continue;
      keep.push_back(i);
      goal.push_back(q.position);
    }
    const Eigen::Index K = P.rows(), M = static_cast<Eigen::Index>(keep.size());
    Eigen::MatrixXd centres(K + M, 3), values(K + M, 3);
    Eigen::VectorXd soft(K + M);
    centres.topRows(K) = P;
    values.topRows(K) = Q - Psim;
    soft.head(K).setConstant(o.point_smoothing * source_scale);
    for (Eigen::Index j = 0; j < M; ++j) {
      centres.row(K + j) = S.row(keep[static_cast<size_t>(j)]);
      values.row(K + j) = goal[static_cast<size_t>(j)].transpose() - Ssim.row(keep[static_cast<size_t>(j)]);
      soft[K + j] = o.sample_smoothing * source_scale;
    }
    warp.field.fit(centres, values, {}, &soft);
    c.pulling_samples = static_cast<int>(M);
  }
}

// Per target vertex and triangle, the closest warped source surface of the same anatomy; a lip
// or eyelid the source does not mark takes the source's skin of any kind.
void map_target(const Mesh& source, const Mesh& target, Correspondence& c) {
  std::array<std::unique_ptr<SurfaceIndex>, kAnatomyCount> index;
  const auto any_skin = std::make_shared<SurfaceIndex>(c.fitted_source, source.F, skin_triangles(source, c.source));
  std::array<const SurfaceIndex*, kAnatomyCount> use{};
  for (int x = 0; x < kAnatomyCount; ++x) {
    const Anatomy a = static_cast<Anatomy>(x);
    if (!c.target.has(a)) continue;
    if (c.source.has(a)) {
      index[static_cast<size_t>(x)] =
          std::make_unique<SurfaceIndex>(c.fitted_source, source.F, triangles_of(source, c.source, a));
      if (!index[static_cast<size_t>(x)]->empty()) use[static_cast<size_t>(x)] = index[static_cast<size_t>(x)].get();
    }
    if (!use[static_cast<size_t>(x)] && is_skin(a) && !any_skin->empty()) use[static_cast<size_t>(x)] = any_skin.get();
  }
  c.of_target_vertex.assign(static_cast<size_t>(target.num_vertices()), SurfacePoint{});
  std::vector<double> gaps;
  for (int v = 0; v < target.num_vertices(); ++v) {
    const SurfaceIndex* idx = use[static_cast<size_t>(c.target.of_vertex[static_cast<size_t>(v)])];
    if (!idx) continue;
    c.of_target_vertex[static_cast<size_t>(v)] = idx->closest(target.V.row(v).transpose());
    if (is_skin(c.target.of_vertex[static_cast<size_t>(v)]))
      gaps.push_back((c.of_target_vertex[static_cast<size_t>(v)].position - target.V.row(v).transpose()).norm());
  }
  if (!gaps.empty()) {
    std::nth_element(gaps.begin(), gaps.begin() + static_cast<std::ptrdiff_t>(gaps.size() / 2), gaps.end());
    c.median_gap = gaps[gaps.size() / 2] / c.face_size;
  }
  c.of_target_triangle.assign(static_cast<size_t>(target.F.rows()), -1);
  for (Eigen::Index f = 0; f < target.F.rows(); ++f) {
    const SurfaceIndex* idx = use[static_cast<size_t>(c.target.of_vertex[static_cast<size_t>(target.F(f, 0))])];
    if (!idx) continue;
    const Eigen::Vector3d centroid =
        (target.V.row(target.F(f, 0)) + target.V.row(target.F(f, 1)) + target.V.row(target.F(f, 2))).transpose() / 3.0;
    c.of_target_triangle[static_cast<size_t>(f)] = idx->closest(centroid).triangle;
  }
}

}  // namespace

Correspondence correspond(const Mesh& source, const FeaturePoints& source_points, const Mesh& target,
                          const FeaturePoints& target_points, const CorrespondenceOptions& o) {
  if (source.F.rows() == 0 || target.F.rows() == 0) throw Error("correspondence: both meshes need triangles");
  Correspondence c;
  c.source = face_anatomy(source, source_points);
  c.target = face_anatomy(target, target_points);
  const bool eyes = c.source.has(Anatomy::LeftEye) && c.target.has(Anatomy::LeftEye);
  share_points(source_points, target_points, eyes, c);
  const Eigen::MatrixXd P = source.V(c.source_vertices, Eigen::all), Q = target.V(c.target_vertices, Eigen::all);
  Warp warp;
  warp.sim = fit_similarity(P, Q, true);
  c.scale = warp.sim.s;
  c.rotation = warp.sim.R;
  c.translation = warp.sim.t;
  c.face_size = std::sqrt((Q.rowwise() - Q.colwise().mean()).squaredNorm() / static_cast<double>(Q.rows()));
  fit_points(P, Q, c, o, warp);
  if (o.rounds > 0) pull_onto_target(source, target, P, Q, o, c, warp);
  c.fitted_source = warp(source.V);
  map_target(source, target, c);
  return c;
}

}  // namespace hanimface
