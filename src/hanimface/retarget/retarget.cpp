#include "hanimface/retarget/retarget.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/mesh/rigid.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/retarget/contact.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <set>

namespace hanimface {

RetargetMethod parse_retarget_method(const std::string& name) {
  if (name == "surface") return RetargetMethod::Surface;
  if (name == "deformation-transfer" || name == "dt") return RetargetMethod::DeformationTransfer;
  if (name == "rbf") return RetargetMethod::RbfWarp;
  throw Error(fmt::format("retarget method '{}': expected surface, deformation-transfer (dt) or rbf", name));
}

std::string retarget_method_name(RetargetMethod m) {
  switch (m) {
    case RetargetMethod::Surface:
      return "surface";
    case RetargetMethod::DeformationTransfer:
      return "deformation-transfer";
    case RetargetMethod::RbfWarp:
      return "rbf";
  }
  return "?";
}

namespace {

double mean_edge(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  double s = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) s += (V.row(F(f, k)) - V.row(F(f, (k + 1) % 3))).norm();
  return F.rows() > 0 ? s / (3.0 * static_cast<double>(F.rows())) : 0.0;
}

std::vector<int> vertices_of(const FaceAnatomy& a, Anatomy x) {
  std::vector<int> out;
  for (size_t v = 0; v < a.of_vertex.size(); ++v)
    if (a.of_vertex[v] == x) out.push_back(static_cast<int>(v));
  return out;
}

// The target vertices whose region is part of the chin at LOE 1: where the skin rides on the
// mandible most plainly.
std::vector<int> chin_vertices(const FaceAnatomy& a, const FeaturePoints& points) {
  std::vector<char> chin(static_cast<size_t>(points.size()), 0);
  for (int i = 0; i < points.size(); ++i)
    for (int loe = 1; loe <= kMaxLoe; ++loe)
      if (const Region* r = find_region(loe, points.names[static_cast<size_t>(i)]))
        if (ancestor_at(*r, 1).name == "Chin") chin[static_cast<size_t>(i)] = 1;
  std::vector<int> out;
  for (Eigen::Index v = 0; v < a.region.size(); ++v)
    if (a.region[v] >= 0 && chin[static_cast<size_t>(a.region[v])] && is_skin(a.of_vertex[static_cast<size_t>(v)]))
      out.push_back(static_cast<int>(v));
  return out;
}

// Per triangle, bit k: the edge opposite its corner k is on the mesh's open border; bit 3 + k:
// its corner k is a vertex of the border.
std::vector<unsigned char> border_flags_of(const Eigen::MatrixXi& F, int num_vertices) {
  std::set<std::pair<int, int>> edges;
  std::vector<char> on_border(static_cast<size_t>(num_vertices), 0);
  auto key = [](int a, int b) { return std::make_pair(std::min(a, b), std::max(a, b)); };
  for (const auto& loop : boundary_loops(F, num_vertices))
    for (size_t i = 0; i < loop.size(); ++i) {
      edges.insert(key(loop[i], loop[(i + 1) % loop.size()]));
      on_border[static_cast<size_t>(loop[i])] = 1;
    }
  std::vector<unsigned char> out(static_cast<size_t>(F.rows()), 0);
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      if (edges.count(key(F(f, (k + 1) % 3), F(f, (k + 2) % 3))))
        out[static_cast<size_t>(f)] |= static_cast<unsigned char>(1 << k);
      if (on_border[static_cast<size_t>(F(f, k))]) out[static_cast<size_t>(f)] |= static_cast<unsigned char>(8 << k);
    }
  return out;
}

}  // namespace

struct Retargeter::Impl {
  Mesh source, target;
  FeaturePoints target_points;
  RetargetOptions options;
  Correspondence c;
  Adjacency source_adjacency;
  int smoothing_rounds = 0;
  RbfInterpolator rbf;  // over the target's shared points
  std::optional<DeformationTransfer> dt;
  std::vector<int> target_chin;
  // The openings both faces have, with the target's weights of how much of a correction of the
  // opening each vertex takes (1 on the lids or lips, falling off around them).
  struct Contact {
    OpeningGap source, target;
    Eigen::VectorXd weight;
  };
  std::vector<Contact> contacts;
  // Per target vertex, the rotation from the warped source surface's normal there to the
  // target's own normal.

  void find_contacts(const FeaturePoints& source_points);
  void keep_contact(const Eigen::MatrixXd& d, Eigen::MatrixXd& out) const;
  Eigen::MatrixXd smooth_skin(const Eigen::MatrixXd& d, int rounds) const;
  Eigen::MatrixXd surface(const Eigen::MatrixXd& d) const;
  Eigen::MatrixXd rbf_warp(const Eigen::MatrixXd& d) const;
  double reach_weight(int v) const;
  std::vector<unsigned char> border;  // border_flags_of the source
  // The rigid motion of the source's vertices of anatomy x, carried to the target's (target
  // displacements written into `out` for the target's vertices of x); false when the source has none.
  bool rigid_part(const Eigen::MatrixXd& d, Anatomy x, Eigen::MatrixXd& out) const;
};

Retargeter::Retargeter(const Mesh& source, const FeaturePoints& source_points, const Mesh& target,
                       const FeaturePoints& target_points, const RetargetOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.source = source;
  m.target = target;
  if (m.source.F.rows() == 0) triangulate(m.source);
  if (m.target.F.rows() == 0) triangulate(m.target);
  m.target_points = target_points;
  m.options = options;
  m.c = correspond(m.source, source_points, m.target, target_points, options.correspondence);
  m.source_adjacency = vertex_adjacency(m.source);
  // Umbrella smoothing with weight 1/2 spreads a displacement by about half an edge squared of
  // variance a round: rounds = 4 (radius / source edge)^2 reach the radius. The source's own
  // sampling already spreads it by one source edge, so only the rest is added: a target as fine as
  // the source gets its motion unsmoothed.
  const double ht = mean_edge(m.target.V, m.target.F), hs = m.c.scale * mean_edge(m.source.V, m.source.F);
  if (options.smoothing > 0 && hs > 0) {
    const double extra = std::max(0.0, std::pow(options.smoothing * ht / hs, 2) - 1.0);
    m.smoothing_rounds = std::min(400, static_cast<int>(std::lround(4.0 * extra)));
  }
  m.rbf.fit(m.target.V, m.c.target_vertices);
  m.target_chin = chin_vertices(m.c.target, target_points);
  m.find_contacts(source_points);
  m.border = border_flags_of(m.source.F, m.source.num_vertices());
}

Retargeter::~Retargeter() = default;
Retargeter::Retargeter(Retargeter&&) noexcept = default;
Retargeter& Retargeter::operator=(Retargeter&&) noexcept = default;

const Correspondence& Retargeter::correspondence() const { return impl_->c; }

void Retargeter::Impl::find_contacts(const FeaturePoints& source_points) {
  for (Opening o : {Opening::LeftEye, Opening::RightEye, Opening::Mouth}) {
    const auto gs = find_opening(source, source_points, c.source.region, o);
    const auto gt = find_opening(target, target_points, c.target.region, o);
    if (!gs || !gt) continue;
    // A gap that is nearly shut at rest (lips that touch) has no share to close.
    if (!(gs->gap(source.V) > 0.05 * gs->width && gt->gap(target.V) > 0.05 * gt->width)) continue;
    Contact k{*gs, *gt, Eigen::VectorXd::Zero(target.num_vertices())};
    std::vector<char> part(static_cast<size_t>(target.num_vertices()), 0);
    for (const auto* p : {&gt->upper_part, &gt->lower_part})
      for (int v : *p) part[static_cast<size_t>(v)] = 1;
    const double sigma = 0.2 * gt->width;
    for (int v = 0; v < target.num_vertices(); ++v) {
      if (!is_skin(c.target.of_vertex[static_cast<size_t>(v)])) continue;
      if (part[static_cast<size_t>(v)]) {
        k.weight[v] = 1.0;
        continue;
      }
      double nearest = std::numeric_limits<double>::infinity();
      for (const auto* p : {&gt->upper_part, &gt->lower_part})
        for (int u : *p) nearest = std::min(nearest, (target.V.row(u) - target.V.row(v)).squaredNorm());
      const double w = std::exp(-nearest / (sigma * sigma));
      k.weight[v] = w > 1e-3 ? w : 0.0;
    }
    contacts.push_back(std::move(k));
  }
}

void Retargeter::Impl::keep_contact(const Eigen::MatrixXd& d, Eigen::MatrixXd& out) const {
  // Lids and lips that close most of their gap in the source close the same share of their own on
  // the target: the motion around the opening is scaled until its closure matches (a blink then
  // shuts the target's eyes whatever their opening).
  for (const Contact& k : contacts) {
    const double cs = closure(source, k.source, d), ct = closure(target, k.target, out);
    // Only shapes that nearly close the gap (ICT-FaceKit's blink: 0.88): how far a look down, up
    // or a wide eye moves the lids is the artist's choice, not the anatomy's (ICT's look down
    // closes half the gap, the ARKit face's a third).
    // And only a carried motion that already closes half the source's share: scaling corrects the
    // amplitude of a closing lid, not lids that do not meet (ARKit's mask onto ICT-FaceKit's
    // deeper lids closes 0.16 of the gap, and three times that motion is no blink either).
    if (!std::isfinite(cs) || !std::isfinite(ct) || cs < 0.7 || ct < 0.5 * cs) continue;
    const double f = std::clamp(cs / ct, 1.0 / 3.0, 3.0);
    for (int v = 0; v < target.num_vertices(); ++v)
      if (k.weight[v] > 0) out.row(v) *= 1.0 + (f - 1.0) * k.weight[v];
  }
}

Eigen::MatrixXd Retargeter::Impl::smooth_skin(const Eigen::MatrixXd& d, int rounds) const {
  Eigen::MatrixXd x = d, next = d;
  const auto& skin = c.source.of_vertex;
  for (int round = 0; round < rounds; ++round) {
    for (int v = 0; v < source.num_vertices(); ++v) {
      const Anatomy a = skin[static_cast<size_t>(v)];
      if (!is_skin(a)) continue;
      Eigen::RowVectorXd sum = Eigen::RowVectorXd::Zero(d.cols());
      int n = 0;
      // Across the lips' or the lids' meeting line the motions differ: never averaged together.
      for (int u : source_adjacency.of(v))
        if (const Anatomy b = skin[static_cast<size_t>(u)]; is_skin(b) && !opposite(a, b)) sum += x.row(u), ++n;
      if (n > 0) next.row(v) = 0.5 * x.row(v) + 0.5 * sum / n;
    }
    std::swap(x, next);
  }
  return x;
}

double Retargeter::Impl::reach_weight(int v) const {
  // Surface the source lacks (a whole head's scalp and neck under a face mask's motion) would
  // copy the motion of the source's nearest edge: it fades out instead, from full at `reach` of
  // the face size to none at twice that.
  const double r = options.reach * c.face_size;
  if (!(r > 0)) return 1.0;
  const SurfacePoint& p = c.of_target_vertex[static_cast<size_t>(v)];
  // Only a point on the source's open border can stand for surface the source lacks; inside, the
  // gap is the two faces' difference in shape and the motion is carried whole.
  // On the border: at a border vertex, or on a border edge (the closest point of a triangle lies
  // on a corner or an edge exactly, with the other barycentric coordinates 0).
  const unsigned flags = border[static_cast<size_t>(p.triangle)];
  bool at_border = false;
  for (int k = 0; k < 3; ++k) {
    if (p.bary[k] >= 1.0 - 1e-9 && (flags >> (3 + k) & 1)) at_border = true;
    if (p.bary[k] <= 1e-9 && (flags >> k & 1)) at_border = true;
  }
  if (!at_border) return 1.0;
  const double gap = (target.V.row(v) - c.of_target_vertex[static_cast<size_t>(v)].position.transpose()).norm();
  const double t = std::clamp(gap / r - 1.0, 0.0, 1.0);
  return 1.0 - t * t * (3.0 - 2.0 * t);
}

bool Retargeter::Impl::rigid_part(const Eigen::MatrixXd& d, Anatomy x, Eigen::MatrixXd& out) const {
  const std::vector<int> src = vertices_of(c.source, x), tgt = vertices_of(c.target, x);
  if (tgt.empty()) return true;
  if (src.size() < 3) return false;
  const Eigen::MatrixXd rest = source.V(src, Eigen::all);
  const RigidPose pose = kabsch(rest, rest + d(src, Eigen::all));
  const Eigen::Matrix3d Rb = pose.rotation.toRotationMatrix();
  const Eigen::Matrix3d Rt = c.rotation * Rb * c.rotation.transpose();
  if (x == Anatomy::LeftEye || x == Anatomy::RightEye) {
    // An eyeball turns about its own centre: the target's, whatever the warp says.
    const Eigen::Vector3d centre = c.target.eye_centre[x == Anatomy::LeftEye ? 0 : 1];
    for (int v : tgt)
      out.row(v) = (Rt * (target.V.row(v).transpose() - centre) + centre - target.V.row(v).transpose()).transpose();
    return true;
  }
  // y -> Sim(M(Sim^-1(y))) = Rt (y - t) + s R t_b + t.
  const Eigen::Vector3d shift = c.scale * c.rotation * pose.translation + c.translation;
  for (int v : tgt) {
    const Eigen::Vector3d y = target.V.row(v).transpose();
    out.row(v) = (Rt * (y - c.translation) + shift - y).transpose();
  }
  return true;
}

Eigen::MatrixXd Retargeter::Impl::surface(const Eigen::MatrixXd& d) const {
  const Eigen::MatrixXd ds = smooth_skin(d, smoothing_rounds);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(target.num_vertices(), 3);
  const Eigen::Matrix3d sR = c.scale * c.rotation;
  for (int v = 0; v < target.num_vertices(); ++v) {
    if (!is_skin(c.target.of_vertex[static_cast<size_t>(v)])) continue;
    const SurfacePoint& p = c.of_target_vertex[static_cast<size_t>(v)];
    if (p.triangle < 0) continue;
    Eigen::Vector3d s = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) s += p.bary[k] * ds.row(source.F(p.triangle, k)).transpose();
    out.row(v) = reach_weight(v) * (sR * s).transpose();
  }
  keep_contact(d, out);
  for (Anatomy x : {Anatomy::LeftEye, Anatomy::RightEye, Anatomy::UpperBone}) rigid_part(d, x, out);
  if (!rigid_part(d, Anatomy::LowerBone, out) && target_chin.size() >= 3) {
    // No lower teeth in the source: the target's ride on the rigid motion of its chin's skin.
    const Eigen::MatrixXd rest = target.V(target_chin, Eigen::all);
    const RigidPose pose = kabsch(rest, rest + out(target_chin, Eigen::all));
    for (int v : vertices_of(c.target, Anatomy::LowerBone))
      out.row(v) = (pose.apply(target.V.row(v).transpose()) - target.V.row(v).transpose()).transpose();
  }
  return out;
}

Eigen::MatrixXd Retargeter::Impl::rbf_warp(const Eigen::MatrixXd& d) const {
  const int K = static_cast<int>(c.source_vertices.size());
  MatrixXfR X(1, 3 * K);
  const Eigen::Matrix3d sR = c.scale * c.rotation;
  for (int k = 0; k < K; ++k) {
    const Eigen::Vector3d t = sR * d.row(c.source_vertices[static_cast<size_t>(k)]).transpose();
    for (int j = 0; j < 3; ++j) X(0, 3 * k + j) = static_cast<float>(t[j]);
  }
  const MatrixXfR Y = rbf.predict(X);
  Eigen::MatrixXd out(target.num_vertices(), 3);
  for (int v = 0; v < target.num_vertices(); ++v)
    for (int j = 0; j < 3; ++j) out(v, j) = Y(0, 3 * v + j);
  return out;
}

Eigen::MatrixXd Retargeter::carry(const Eigen::MatrixXd& d, RetargetMethod method) const {
  Impl& m = *impl_;
  if (d.rows() != m.source.num_vertices() || d.cols() != 3)
    throw Error(
        fmt::format("retarget: a shape of {} by {} for a source of {} vertices", d.rows(), d.cols(), m.source.num_vertices()));
  switch (method) {
    case RetargetMethod::Surface:
      return m.surface(d);
    case RetargetMethod::RbfWarp:
      return m.rbf_warp(d);
    case RetargetMethod::DeformationTransfer: {
      if (!m.dt) {
        std::vector<int> anchor(static_cast<size_t>(m.target.num_vertices()), -1);
        for (int v = 0; v < m.target.num_vertices(); ++v) {
          const SurfacePoint& p = m.c.of_target_vertex[static_cast<size_t>(v)];
          if (p.triangle < 0) continue;
          int k = 0;
          p.bary.maxCoeff(&k);
          anchor[static_cast<size_t>(v)] = m.source.F(p.triangle, k);
        }
        m.dt.emplace(m.target.V, m.target.F, m.source.V, m.source.F, m.c.of_target_triangle, std::move(anchor), m.c.rotation,
                     m.options.deformation_transfer);
      }
      return m.dt->transfer(d);
    }
  }
  return Eigen::MatrixXd::Zero(m.target.num_vertices(), 3);
}

std::vector<MissingMotion> Retargeter::missing(const Eigen::MatrixXd& d) const {
  const Impl& m = *impl_;
  std::array<double, kAnatomyCount> energy{};
  double total = 0;
  for (int v = 0; v < m.source.num_vertices(); ++v) {
    const double e = d.row(v).squaredNorm();
    energy[static_cast<size_t>(m.c.source.of_vertex[static_cast<size_t>(v)])] += e;
    total += e;
  }
  std::vector<MissingMotion> out;
  for (int x = 0; x < kAnatomyCount; ++x) {
    const double share = total > 0 ? energy[static_cast<size_t>(x)] / total : 0.0;
    // Skin of any kind finds skin on the target; only eyeballs and bones can be missing.
    if (!is_skin(static_cast<Anatomy>(x)) && !m.c.target.has(static_cast<Anatomy>(x)) && share > m.options.missing_share)
      out.push_back({static_cast<Anatomy>(x), share});
  }
  return out;
}

BlendshapeSet Retargeter::carry_all(const BlendshapeSet& source, RetargetMethod method, std::vector<std::string>* warnings,
                                    Progress* progress) const {
  const Impl& m = *impl_;
  const int nv = m.source.num_vertices();
  if (source.deltas.cols() != 3 * nv)
    throw Error(fmt::format("retarget: the shapes have {} vertices, the source mesh {}", source.deltas.cols() / 3, nv));
  BlendshapeSet out;
  out.neutral = m.target;
  out.names = source.names;
  out.deltas.resize(source.num_shapes(), 3 * m.target.num_vertices());
  for (int s = 0; s < source.num_shapes(); ++s) {
    Eigen::MatrixXd d(nv, 3);
    for (int v = 0; v < nv; ++v)
      for (int j = 0; j < 3; ++j) d(v, j) = source.deltas(s, 3 * v + j);
    const Eigen::MatrixXd t = carry(d, method);
    for (int v = 0; v < m.target.num_vertices(); ++v)
      for (int j = 0; j < 3; ++j) out.deltas(s, 3 * v + j) = static_cast<float>(t(v, j));
    if (warnings)
      for (const MissingMotion& lost : missing(d))
        warnings->push_back(
            fmt::format("shape '{}' moves the {} ({:.0f}% of its motion), which the target lacks: that motion is left out",
                        source.names[static_cast<size_t>(s)], anatomy_name(lost.anatomy), 100 * lost.share));
    if (progress) progress->tick();
  }
  return out;
}

}  // namespace hanimface
