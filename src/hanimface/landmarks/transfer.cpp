#include "hanimface/landmarks/transfer.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/surface_index.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>
#include <tbb/parallel_for.h>
#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <nanoflann.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <optional>
#include <queue>
#include <set>

namespace hanimface {

Similarity fit_similarity(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, bool with_scale) {
  if (A.rows() != B.rows() || A.rows() < 3) throw Error("fit_similarity: needs at least 3 matching points");
  const Eigen::RowVector3d ma = A.colwise().mean(), mb = B.colwise().mean();
  const Eigen::MatrixXd a = A.rowwise() - ma, b = B.rowwise() - mb;
  const Eigen::Matrix3d cov = b.transpose() * a / static_cast<double>(A.rows());
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) S(2, 2) = -1;  // no reflections
  Similarity T;
  T.R = svd.matrixU() * S * svd.matrixV().transpose();
  const double var_a = a.squaredNorm() / static_cast<double>(A.rows());
  T.s = with_scale && var_a > 0 ? (svd.singularValues().asDiagonal() * S).trace() / var_a : 1.0;
  T.t = mb.transpose() - T.s * T.R * ma.transpose();
  return T;
}

namespace {

const std::set<std::string>& face_areas() {
  static const std::set<std::string> areas = {"eye", "eyebrow", "nose", "mouth", "forehead", "cheek", "chin", "temple"};
  return areas;
}

}  // namespace

Eigen::Vector3d closest_point_on_mesh(const Mesh& mesh, const Eigen::Vector3d& p, int* triangle) {
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d out = p;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f) {
    const Eigen::Vector3d q = closest_point_on_triangle(
        p, mesh.V.row(mesh.F(f, 0)).transpose(), mesh.V.row(mesh.F(f, 1)).transpose(), mesh.V.row(mesh.F(f, 2)).transpose());
    const double d = (q - p).squaredNorm();
    if (d < best) {
      best = d;
      out = q;
      if (triangle) *triangle = static_cast<int>(f);
    }
  }
  return out;
}

Eigen::Vector3d parse_axis(const std::string& text, const std::string& option) {
  std::string t;
  for (char c : text)
    if (c != ' ') t += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  double sign = 1.0;
  if (!t.empty() && (t[0] == '+' || t[0] == '-')) {
    sign = t[0] == '-' ? -1.0 : 1.0;
    t = t.substr(1);
  }
  if (t == "x") return sign * Eigen::Vector3d::UnitX();
  if (t == "y") return sign * Eigen::Vector3d::UnitY();
  if (t == "z") return sign * Eigen::Vector3d::UnitZ();
  throw Error(fmt::format("{} '{}': expected an axis +x, -x, +y, -y, +z or -z", option, text));
}

namespace {

using KdTree = nanoflann::KDTreeEigenMatrixAdaptor<Eigen::MatrixXd, 3, nanoflann::metric_L2_Simple>;

// Area-weighted vertex normals by winding.
Eigen::MatrixXd vertex_normals(const Mesh& m) {
  Eigen::MatrixXd N = Eigen::MatrixXd::Zero(m.V.rows(), 3);
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    const Eigen::RowVector3d n = (b - a).cross(c - a).transpose();
    for (int k = 0; k < 3; ++k) N.row(m.F(f, k)) += n;
  }
  N.rowwise().normalize();
  return N;
}

// The face of the source: located by the points (LOE 1 groups exist at every level), sized by it.
struct FaceFrame {
  Eigen::Vector3d centre, left, up, front;
  double size = 0.0;  // mid-point of the pupils to the chin
  Eigen::Matrix3d axes() const {
    Eigen::Matrix3d A;
    A << left, up, front;
    return A;
  }
};

std::optional<Eigen::Vector3d> group_mean(const FeaturePoints& points, const std::string& loe1_name) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int n = 0;
  for (int i = 0; i < points.size(); ++i) {
    const Region* r = find_region(points.loe, points.names[static_cast<size_t>(i)]);
    if (r && ancestor_at(*r, 1).name == loe1_name) {
      sum += points.positions.row(i).transpose();
      ++n;
    }
  }
  if (n == 0) return std::nullopt;
  return sum / n;
}

// The points say roughly where the eyes, the nose tip and the chin are; the mesh says exactly,
// the same whatever level the points are of: the eyes are the eyeball centres when the mesh has
// eyeballs, the chin is the skin's vertex furthest down and forward near the points' chin, the
// nose tip its frontmost vertex near the points' nose tip. The face size is 1.7 times the distance from the
// eyes' midpoint to the nose tip (about the pupils to the chin).
FaceFrame face_frame(const FeaturePoints& points, const Mesh& mesh, const Components& comps) {
  auto l = group_mean(points, "Left_pupil"), r = group_mean(points, "Right_pupil");
  const auto chin = group_mean(points, "Chin"), nose = group_mean(points, "Nasal_tip");
  if (!l || !r || !chin || !nose)
    throw Error("transfer: the source points need the pupils, the nasal tip and the chin (at any level) to locate the face");
  const std::vector<Eyeball> eyes = find_eyeballs(mesh);
  if (eyes.size() == 2) {
    l = eyes[0].centre;
    r = eyes[1].centre;
  }
  FaceFrame f;
  const Eigen::Vector3d mid = 0.5 * (*l + *r);
  if (!((*l - *r).norm() > 0)) throw Error("transfer: the source's pupils coincide: they cannot locate the face");
  f.left = (*l - *r).normalized();
  const double rough = (mid - *chin).norm();
  // The extreme vertex along `dir` on the skin component of `near`, within a third of the rough
  // face size of it: the nose tip (frontmost), the chin (lowest).
  const auto extreme = [&](const Eigen::Vector3d& near, const Eigen::Vector3d& dir) {
    Eigen::Index nearest = 0;
    (mesh.V.rowwise() - near.transpose()).rowwise().squaredNorm().minCoeff(&nearest);
    Eigen::Vector3d best = near;
    double most = -std::numeric_limits<double>::infinity();
    for (Eigen::Index v = 0; v < mesh.V.rows(); ++v) {
      const Eigen::Vector3d p = mesh.V.row(v).transpose();
      if (comps.label[v] != comps.label[nearest] || (p - near).norm() > rough / 3) continue;
      if (const double along = p.dot(dir); along > most) most = along, best = p;
    }
    return best;
  };
  // The chin's point furthest down and forward (the neck below it is further back): found again
  // with the axes it gives, until it stays.
  Eigen::Vector3d low = *chin;
  for (int round = 0; round < 4; ++round) {
    f.up = mid - low;
    f.up -= f.up.dot(f.left) * f.left;
    if (!(f.up.norm() > 0)) throw Error("transfer: the source's pupils and chin are in line: they cannot locate the face");
    f.up.normalize();
    f.front = f.left.cross(f.up);
    low = extreme(*chin, (f.front - f.up).normalized());
  }
  if ((*nose - mid).dot(f.front) < 0)
    throw Error(
        "transfer: the source's nose tip lies behind its face (the left points are on the face's right): the "
        "source points are mirrored");
  const Eigen::Vector3d tip = extreme(*nose, f.front);
  f.size = 1.7 * (tip - mid).norm();
  // Below the eyes, a third of the way to the chin: the middle of the eyes-to-mouth area.
  f.centre = mid - 0.35 * f.size * f.up;
  return f;
}

// Where a region lies: on the facial skin (every face has it), on the eyeball or the outer surface
// elsewhere (ears, scalp, neck: a face mask may lack them, or cover the eyes with skin), or
// inside (teeth, tongue, the mouth's lining, and any area the catalog adds beyond these).
enum class Placement { FaceSkin, Eyeball, OuterSkin, Interior };

Placement placement_of(const Region& r) {
  const Region& base = ancestor_at(r, 1);
  if (base.name == "Left_pupil" || base.name == "Right_pupil" || base.name == "Left_bulbar_conjunctiva" ||
      base.name == "Right_bulbar_conjunctiva")
    return Placement::Eyeball;  // seen in the eye opening
  if (face_areas().count(r.area) > 0) return Placement::FaceSkin;
  if (r.area == "ear" || r.area == "scalp" || r.area == "neck") return Placement::OuterSkin;
  return Placement::Interior;
}

Eigen::Matrix3d axis_angle(const Eigen::Vector3d& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

double rotation_angle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return std::acos(std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0));
}

struct Fit {
  Similarity T;
  double coverage = 0.0;
  bool plausible = true;  // the scale lies within the size hypotheses' range
  int against = 0;        // inliers whose normals point against the target's
};

// Samples (#S by 3, source coordinates) and their normals; the similarity is fitted by trimmed
// ICP on closest surface points, the coverage scored after.
struct IcpProblem {
  const Eigen::MatrixXd& S;
  const Eigen::MatrixXd& N;
  const SurfaceIndex& target;
  double face_size;  // source units
  bool with_scale = true;

  Fit run(Similarity T, int iterations) const {
    const Eigen::Index n = S.rows();
    Eigen::MatrixXd Q(n, 3), C(n, 3);
    Eigen::VectorXd d(n);
    for (int it = 0; it < iterations; ++it) {
      for (Eigen::Index i = 0; i < n; ++i) {
        Q.row(i) = T.apply(S.row(i).transpose()).transpose();
        C.row(i) = target.closest(Q.row(i).transpose()).position.transpose();
        d[i] = (C.row(i) - Q.row(i)).norm();
      }
      std::vector<double> sorted(d.data(), d.data() + n);
      std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(n / 2), sorted.end());
      const double cut = 2.5 * std::max(sorted[static_cast<size_t>(n / 2)], 1e-12 * T.s * face_size);
      std::vector<Eigen::Index> keep;
      for (Eigen::Index i = 0; i < n; ++i)
        if (d[i] <= cut) keep.push_back(i);
      if (keep.size() < 3) break;
      Eigen::MatrixXd A(static_cast<Eigen::Index>(keep.size()), 3), B(static_cast<Eigen::Index>(keep.size()), 3);
      for (size_t k = 0; k < keep.size(); ++k) {
        A.row(static_cast<Eigen::Index>(k)) = S.row(keep[k]);
        B.row(static_cast<Eigen::Index>(k)) = C.row(keep[k]);
      }
      Similarity next = fit_similarity(A * T.s, B, with_scale);
      next.s *= T.s;
      const bool settled = std::abs(next.s / T.s - 1.0) < 1e-5 && rotation_angle(next.R, T.R) < 1e-5 &&
                           (next.t - T.t).norm() < 1e-5 * T.s * face_size;
      T = next;
      if (settled) break;
    }
    return score(T);
  }

  Fit score(const Similarity& T) const {
    Fit f;
    f.T = T;
    int in = 0;
    const double tol = 0.05 * T.s * face_size;
    for (Eigen::Index i = 0; i < S.rows(); ++i) {
      const Eigen::Vector3d q = T.apply(S.row(i).transpose());
      int tri = -1;
      const SurfacePoint hit = target.closest(q);
      tri = hit.triangle;
      const Eigen::Vector3d c = hit.position;
      if ((c - q).norm() > tol) continue;
      const double dot = (T.R * N.row(i).transpose()).dot(target.normal(tri));
      if (std::abs(dot) < 0.5) continue;  // normals within 60 degrees, either winding
      ++in;
      if (dot < 0) ++f.against;
    }
    f.coverage = S.rows() ? static_cast<double>(in) / static_cast<double>(S.rows()) : 0.0;
    return f;
  }
};

struct Candidate {
  Similarity T;
  Fit fit;
};

// What a camera in front of the face sees of the skin component holding most face-area points,
// within 1.1 face sizes of the face centre and not further behind it than 0.4 (the ears are
// further): a depth buffer of cells 1/40 of the face size on the face's plane, filled with every
// vertex in the sphere (any component occludes: the lips hide the mouth's socket, the eyeballs
// the eyes').
std::vector<int> face_surface(const Mesh& source, const FaceFrame& frame, const Components& comps, const FeaturePoints& points,
                              const std::vector<char>& face_point) {
  std::vector<int> face_vertices;
  std::vector<int> votes(static_cast<size_t>(comps.count()), 0);
  for (int i = 0; i < points.size(); ++i)
    if (face_point[static_cast<size_t>(i)]) ++votes[static_cast<size_t>(comps.label[points.vertices[static_cast<size_t>(i)]])];
  const int face_comp = static_cast<int>(std::max_element(votes.begin(), votes.end()) - votes.begin());
  const double cell = frame.size / 40.0;
  const auto key = [&](const Eigen::Vector3d& d) {
    return std::pair<long, long>(std::lround(std::floor(d.dot(frame.left) / cell)),
                                 std::lround(std::floor(d.dot(frame.up) / cell)));
  };
  std::map<std::pair<long, long>, double> nearest;
  std::vector<int> candidates;
  for (int v = 0; v < source.num_vertices(); ++v) {
    const Eigen::Vector3d d = source.V.row(v).transpose() - frame.centre;
    if (d.norm() >= 1.1 * frame.size || d.dot(frame.front) <= -0.4 * frame.size) continue;
    auto [it, fresh] = nearest.emplace(key(d), d.dot(frame.front));
    if (!fresh) it->second = std::max(it->second, d.dot(frame.front));
    if (comps.label[v] == face_comp) candidates.push_back(v);
  }
  for (int v : candidates) {
    const Eigen::Vector3d d = source.V.row(v).transpose() - frame.centre;
    if (d.dot(frame.front) >= nearest.at(key(d)) - 0.03 * frame.size) face_vertices.push_back(v);
  }
  return face_vertices;
}

// The target's skin: the surface within one and a half sample spacings (along the mesh) of where
// the fitted face samples S land. Per target vertex.
std::vector<char> skin_of(const Mesh& target, const SurfaceIndex& index, const Eigen::MatrixXd& S) {
  std::vector<char> skin(static_cast<size_t>(target.num_vertices()), 0);
  std::vector<double> spacing(static_cast<size_t>(S.rows()));
  const KdTree samples(3, std::cref(S), 16);
  for (Eigen::Index i = 0; i < S.rows(); ++i) {
    Eigen::Index idx[2];
    double d2[2];
    nanoflann::KNNResultSet<double, Eigen::Index> rs(2);
    rs.init(idx, d2);
    samples.index->findNeighbors(rs, S.row(i).data(), nanoflann::SearchParams());
    spacing[static_cast<size_t>(i)] = rs.size() > 1 ? std::sqrt(d2[1]) : 0.0;
  }
  std::nth_element(spacing.begin(), spacing.begin() + static_cast<std::ptrdiff_t>(spacing.size() / 2), spacing.end());
  const double reach = 1.5 * spacing[spacing.size() / 2];
  const Adjacency adj = vertex_adjacency(target.F, target.num_vertices());
  std::vector<double> dist(static_cast<size_t>(target.num_vertices()), std::numeric_limits<double>::infinity());
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
  for (Eigen::Index i = 0; i < S.rows(); ++i) {
    int tri = -1;
    const SurfacePoint hit = index.closest(S.row(i).transpose());
    tri = hit.triangle;
    const Eigen::Vector3d c = hit.position;
    if (tri < 0) continue;
    for (int k = 0; k < 3; ++k) {
      const int v = target.F(tri, k);
      const double d = (target.V.row(v).transpose() - c).norm();
      if (d < dist[static_cast<size_t>(v)]) dist[static_cast<size_t>(v)] = d, queue.push({d, v});
    }
  }
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > dist[static_cast<size_t>(v)] || d > reach) continue;
    skin[static_cast<size_t>(v)] = 1;
    for (int w : adj.of(v)) {
      const double nd = d + (target.V.row(v) - target.V.row(w)).norm();
      if (nd < dist[static_cast<size_t>(w)]) dist[static_cast<size_t>(w)] = nd, queue.push({nd, w});
    }
  }
  return skin;
}

// The closest point to p on target triangles not all of whose corners are skin; infinite
// coordinates when there is none.
Eigen::Vector3d closest_off_skin(const Mesh& target, const std::vector<char>& skin, const Eigen::Vector3d& p) {
  double nearest = std::numeric_limits<double>::infinity();
  Eigen::Vector3d out = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  for (Eigen::Index f = 0; f < target.F.rows(); ++f) {
    if (skin[static_cast<size_t>(target.F(f, 0))] && skin[static_cast<size_t>(target.F(f, 1))] &&
        skin[static_cast<size_t>(target.F(f, 2))])
      continue;
    const Eigen::Vector3d c =
        closest_point_on_triangle(p, target.V.row(target.F(f, 0)).transpose(), target.V.row(target.F(f, 1)).transpose(),
                                  target.V.row(target.F(f, 2)).transpose());
    if (const double d = (c - p).squaredNorm(); d < nearest) nearest = d, out = c;
  }
  return out;
}

// Where the ray from `origin` through `p` leaves the target for the last time (its outermost
// crossing beyond the origin), or nothing when it never meets it.
std::optional<Eigen::Vector3d> outermost_crossing(const Mesh& target, const Eigen::Vector3d& origin, const Eigen::Vector3d& p) {
  const Eigen::Vector3d dir = p - origin;
  if (!(dir.squaredNorm() > 0.0)) return std::nullopt;
  double last = -1.0;
  for (Eigen::Index f = 0; f < target.F.rows(); ++f) {
    // Moller-Trumbore, both windings.
    const Eigen::Vector3d a = target.V.row(target.F(f, 0)).transpose();
    const Eigen::Vector3d e1 = target.V.row(target.F(f, 1)).transpose() - a;
    const Eigen::Vector3d e2 = target.V.row(target.F(f, 2)).transpose() - a;
    const Eigen::Vector3d h = dir.cross(e2);
    const double det = e1.dot(h);
    if (std::abs(det) < 1e-300) continue;
    const Eigen::Vector3d s = origin - a;
    const double u = s.dot(h) / det;
    if (u < 0.0 || u > 1.0) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = dir.dot(q) / det;
    if (v < 0.0 || u + v > 1.0) continue;
    const double t = e2.dot(q) / det;
    if (t > 0.0 && t > last) last = t;
  }
  if (last < 0.0) return std::nullopt;
  return origin + last * dir;
}

// Non-rigid: a Gaussian-smoothed field of the samples' offsets to the target surface, in rounds
// with a shrinking radius (from `smoothing` x `diagonal`), moves the samples S and the points P
// together.
void bend_onto(const SurfaceIndex& index, Eigen::MatrixXd& S, Eigen::MatrixXd& P, const TransferOptions& o, double diagonal) {
  for (int it = 0; it < o.nonrigid_iterations; ++it) {
    const double radius = o.smoothing * diagonal * std::pow(0.7, it);
    Eigen::MatrixXd R(S.rows(), 3);
    tbb::parallel_for(Eigen::Index{0}, S.rows(), [&](Eigen::Index i) {
      R.row(i) = (index.closest(S.row(i).transpose()).position - S.row(i).transpose()).transpose();
    });
    const auto field = [&](const Eigen::RowVector3d& x) {
      const Eigen::VectorXd w = (-(S.rowwise() - x).rowwise().squaredNorm() / (2 * radius * radius)).array().exp();
      const double sum = w.sum();
      return sum > 1e-12 ? Eigen::RowVector3d((w.transpose() * R) / sum) : Eigen::RowVector3d::Zero();
    };
    Eigen::MatrixXd dS(S.rows(), 3), dP(P.rows(), 3);
    tbb::parallel_for(Eigen::Index{0}, S.rows(), [&](Eigen::Index i) { dS.row(i) = field(S.row(i)); });
    for (Eigen::Index i = 0; i < P.rows(); ++i) dP.row(i) = field(P.row(i));
    S += dS;
    P += dP;
  }
}

// The orientation search (see the file comment): the best plausible fit and the coverage of the
// best refined fit more than 30 degrees away from it (0 when none).
std::pair<Fit, double> search_orientation(const Mesh& source, const Mesh& target, const FaceFrame& frame,
                                          const Eigen::MatrixXd& S, const IcpProblem& coarse, const IcpProblem& fine,
                                          const TransferOptions& o) {
  std::vector<Candidate> refined;
  double runner_up = 0.0;
  // The target's principal axes (right-handed) and size; the source's size as a whole mesh and
  // as a face.
  const Eigen::RowVector3d ct = target.V.colwise().mean();
  const Eigen::MatrixXd Xt = target.V.rowwise() - ct;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(Xt.transpose() * Xt);
  Eigen::Matrix3d Et = eig.eigenvectors();
  if (Et.determinant() < 0) Et.col(0) *= -1;
  const double rt = std::sqrt(Xt.rowwise().squaredNorm().mean());
  const Eigen::RowVector3d cs = source.V.colwise().mean(), cf = S.colwise().mean();
  const double rs = std::sqrt((source.V.rowwise() - cs).rowwise().squaredNorm().mean());
  const double rf = std::sqrt((S.rowwise() - cf).rowwise().squaredNorm().mean());
  const Eigen::Matrix3d A = frame.axes();

  // Two hypotheses: the target is a whole mesh like the source (its principal axes match the
  // source mesh's; scale and centre from both meshes), or it is a face (its principal axes are
  // the face's; scale and centre from the source's face surface).
  const Eigen::MatrixXd Xs = source.V.rowwise() - cs;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig_s(Xs.transpose() * Xs);
  Eigen::Matrix3d Es = eig_s.eigenvectors();
  if (Es.determinant() < 0) Es.col(0) *= -1;
  struct Hypothesis {
    Eigen::Matrix3d axes;
    double scale;
    Eigen::RowVector3d centre;
  };
  const Hypothesis hypotheses[2] = {{Es, rt / rs, cs}, {A, rt / rf, cf}};
  std::vector<std::pair<Eigen::Matrix3d, const Hypothesis*>> rotations;
  if (o.target_up && o.target_front) {
    Eigen::Matrix3d B;
    const Eigen::Vector3d up = o.target_up->normalized(), front = o.target_front->normalized();
    B << up.cross(front), up, front;
    for (const Hypothesis& h : hypotheses) rotations.emplace_back(B * A.transpose(), &h);
  }
  static const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const Hypothesis& h : hypotheses)
    for (const auto& perm : perms)
      for (int signs = 0; signs < 8; ++signs) {
        Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
        for (int c = 0; c < 3; ++c) P(perm[c], c) = (signs >> c) & 1 ? -1.0 : 1.0;
        if (P.determinant() < 0) continue;
        const Eigen::Matrix3d base = Et * P * h.axes.transpose();
        rotations.emplace_back(base, &h);
        // The left-right axis of a face is a principal axis (its symmetry plane's normal); the
        // other two may lie anywhere in that plane: tilts about it.
        for (double angle : {-M_PI / 6, -M_PI / 12, M_PI / 12, M_PI / 6})
          rotations.emplace_back(base * axis_angle(frame.left, angle), &h);
      }
  const double agree = std::cos(35.0 * M_PI / 180.0);
  std::vector<Candidate> tried;
  for (const auto& [R, h] : rotations) {
    if (o.target_up && (R * frame.up).dot(o.target_up->normalized()) < agree) continue;
    if (o.target_front && (R * frame.front).dot(o.target_front->normalized()) < agree) continue;
    Similarity T;
    T.R = R;
    T.s = h->scale;
    T.t = ct.transpose() - h->scale * R * h->centre.transpose();
    tried.push_back({T, {}});
  }
  if (tried.empty()) throw Error("transfer: no orientation agrees with the given --up and --front");
  // A fit that shrinks the face far below both size hypotheses (or grows it far beyond) has
  // settled into a corner of the target: not a candidate.
  const double s_lo = 0.75 * std::min(hypotheses[0].scale, hypotheses[1].scale);
  const double s_hi = 1.33 * std::max(hypotheses[0].scale, hypotheses[1].scale);
  const auto plausible = [&](Fit f) {
    f.plausible = f.T.s >= s_lo && f.T.s <= s_hi;
    return f;
  };
  const auto better = [](const Candidate& a, const Candidate& b) {
    return a.fit.plausible != b.fit.plausible ? a.fit.plausible : a.fit.coverage > b.fit.coverage;
  };
  tbb::parallel_for(size_t{0}, tried.size(), [&](size_t k) { tried[k].fit = plausible(coarse.run(tried[k].T, 12)); });
  std::sort(tried.begin(), tried.end(), better);
  // The best few distinct orientations are refined on all samples.
  for (const Candidate& c : tried) {
    if (refined.size() >= 4) break;
    const bool seen = std::any_of(refined.begin(), refined.end(),
                                  [&](const Candidate& r) { return rotation_angle(r.fit.T.R, c.fit.T.R) < 20.0 * M_PI / 180.0; });
    if (!seen) refined.push_back({c.fit.T, {}});
  }
  tbb::parallel_for(size_t{0}, refined.size(),
                    [&](size_t k) { refined[k].fit = plausible(fine.run(refined[k].T, o.icp_iterations)); });
  std::sort(refined.begin(), refined.end(), better);
  const Eigen::Matrix3d& best_R = refined.front().fit.T.R;
  // The runner-up among the refined fits only: a coarse start that had not settled yet is no
  // rival orientation.
  for (size_t k = 1; k < refined.size(); ++k)
    if (rotation_angle(refined[k].fit.T.R, best_R) > M_PI / 6) runner_up = std::max(runner_up, refined[k].fit.coverage);
  return {refined.front().fit, runner_up};
}

// Trimmed ICP with a free scale settles early on faces of other proportions (it shrinks the
// face into the target's: ICT-FaceKit onto the Jin face stops at 1.09 where 1.3 covers more).
// A line search over the scale, each step a rigid fit, keeps the best-covering one.
Fit search_scale(Fit chosen, const Eigen::MatrixXd& S, const IcpProblem& rigid, const TransferOptions& o) {
  const Eigen::RowVector3d c = S.colwise().mean();
  const Eigen::Vector3d centre = chosen.T.apply(c.transpose());
  const double s0 = chosen.T.s;
  std::vector<Fit> line(7);
  tbb::parallel_for(size_t{0}, line.size(), [&](size_t k) {
    Similarity T = chosen.T;
    T.s = s0 * (0.85 + 0.075 * static_cast<double>(k));
    T.t = centre - T.s * T.R * c.transpose();
    line[k] = rigid.run(T, std::max(1, o.icp_iterations / 2));
    line[k].plausible = chosen.plausible;
  });
  for (const Fit& f : line)
    if (f.coverage > chosen.coverage + 0.01) chosen = f;
  return chosen;
}

// Each point's catalog region, and whether it lies in a face area.
struct PointRegions {
  std::vector<const Region*> region;
  std::vector<char> face_point;
};

PointRegions point_regions(const FeaturePoints& points, int loe) {
  PointRegions pr;
  pr.region.resize(static_cast<size_t>(points.size()));
  pr.face_point.assign(static_cast<size_t>(points.size()), 0);
  for (int i = 0; i < points.size(); ++i) {
    pr.region[static_cast<size_t>(i)] = find_region(loe, points.names[static_cast<size_t>(i)]);
    if (!pr.region[static_cast<size_t>(i)])
      throw Error(fmt::format("transfer: '{}' is not a region of LOE {}", points.names[static_cast<size_t>(i)], loe));
    pr.face_point[static_cast<size_t>(i)] = face_areas().count(pr.region[static_cast<size_t>(i)]->area) > 0;
  }
  return pr;
}

// The source's face frame and samples of its face surface with their normals: S (fine, at least
// 30) and Sc (coarse, 300).
struct FaceSamples {
  FaceFrame frame;
  Eigen::MatrixXd S, SN, Sc, ScN;
};

// 1. The source's face surface: what a camera in front of the face sees of the skin component
// holding most face-area points, within 1.1 face sizes of the face centre and not further behind
// it than 0.4 (the ears are further). Seen from the front, so that the pockets of the skin
// (ICT-FaceKit's mouth and eye sockets belong to its face) stay out: behind the lips, the teeth
// and the eyeballs hide them.
FaceSamples sample_face(const Mesh& source, const FeaturePoints& points, const std::vector<char>& face_point,
                        const TransferOptions& o) {
  FaceSamples fs;
  const Components comps = connected_components(vertex_adjacency(source));
  fs.frame = face_frame(points, source, comps);
  const std::vector<int> face_vertices = face_surface(source, fs.frame, comps, points, face_point);
  if (face_vertices.size() < 30) throw Error("transfer: the source mesh has no face surface around its points");
  const Eigen::MatrixXd source_normals = vertex_normals(source);
  const auto sample = [&](size_t count, Eigen::MatrixXd& S, Eigen::MatrixXd& N) {
    const size_t step = std::max<size_t>(1, face_vertices.size() / std::max<size_t>(count, 1));
    std::vector<int> picked;
    for (size_t i = 0; i < face_vertices.size(); i += step) picked.push_back(face_vertices[i]);
    S.resize(static_cast<Eigen::Index>(picked.size()), 3);
    N.resize(static_cast<Eigen::Index>(picked.size()), 3);
    for (size_t i = 0; i < picked.size(); ++i) {
      S.row(static_cast<Eigen::Index>(i)) = source.V.row(picked[i]);
      N.row(static_cast<Eigen::Index>(i)) = source_normals.row(picked[i]);
    }
  };
  sample(static_cast<size_t>(std::max(o.samples, 30)), fs.S, fs.SN);
  sample(300, fs.Sc, fs.ScN);
  return fs;
}

// 2. The similarity: fitted to the anchors, or searched over orientations; then the scale
// searched. Returns the fit and the runner-up's coverage (0 with anchors).
std::pair<Fit, double> align(const Mesh& source, const Mesh& target, const FeaturePoints& points,
                             const std::optional<FeaturePoints>& target_anchors, const PointRegions& pr, const FaceSamples& fs,
                             const SurfaceIndex& index, const TransferOptions& o, TransferResult& result) {
  const int loe = points.loe;
  const IcpProblem fine{fs.S, fs.SN, index, fs.frame.size}, coarse{fs.Sc, fs.ScN, index, fs.frame.size};
  IcpProblem rigid_fine{fs.S, fs.SN, index, fs.frame.size};
  rigid_fine.with_scale = false;

  Fit best_fit;
  double runner_up = 0.0;
  if (target_anchors && target_anchors->size() > 0) {
    std::vector<std::pair<int, int>> pairs;
    for (int j = 0; j < target_anchors->size(); ++j)
      for (int i = 0; i < points.size(); ++i)
        if (pr.region[static_cast<size_t>(i)] == find_region(loe, target_anchors->names[static_cast<size_t>(j)]))
          pairs.emplace_back(i, j);
    if (pairs.size() < 3)
      throw Error(fmt::format("transfer: {} anchor regions match the source points; at least 3 are needed", pairs.size()));
    Eigen::MatrixXd A(static_cast<Eigen::Index>(pairs.size()), 3), B(static_cast<Eigen::Index>(pairs.size()), 3);
    for (size_t k = 0; k < pairs.size(); ++k) {
      A.row(static_cast<Eigen::Index>(k)) = points.positions.row(pairs[k].first);
      B.row(static_cast<Eigen::Index>(k)) = target_anchors->positions.row(pairs[k].second);
    }
    best_fit = fine.run(fit_similarity(A, B), o.icp_iterations);
    result.used_anchors = true;
  } else {
    std::tie(best_fit, runner_up) = search_orientation(source, target, fs.frame, fs.S, coarse, fine, o);
  }
  best_fit = search_scale(best_fit, fs.S, rigid_fine, o);
  return {best_fit, runner_up};
}

// The samples and the points moved onto the target: the similarity, then the non-rigid fit.
struct Fitted {
  Eigen::MatrixXd S, P;
  Eigen::MatrixXd head_centre;  // 1 by 3
  double face = 0.0;            // the face size in target units
};

// 3. Non-rigid; also the fitted coverage.
Fitted fit_onto(const Mesh& source, const FeaturePoints& points, FaceSamples& fs, const Similarity& total,
                const SurfaceIndex& index, const TransferOptions& o, TransferResult& result) {
  const auto apply = [](const Similarity& X, Eigen::MatrixXd& M) {
    M = ((X.s * X.R * M.transpose()).colwise() + X.t).transpose();
  };
  Fitted f;
  f.S = std::move(fs.S);
  f.P = points.positions;
  apply(total, f.S);
  apply(total, f.P);
  const BoundingBox source_box = bounding_box(source.V);
  f.head_centre = (0.5 * (source_box.min + source_box.max)).transpose();
  apply(total, f.head_centre);
  f.face = total.s * fs.frame.size;

  bend_onto(index, f.S, f.P, o, result.target_diagonal);
  {
    // How much of the face found the target surface once fitted: the same test as the orientation
    // score, on the deformed samples.
    Similarity none;
    const Eigen::MatrixXd rotated = fs.SN * total.R.transpose();
    const IcpProblem fitted{f.S, rotated, index, f.face};
    result.fitted_coverage = fitted.score(none).coverage;
  }
  return f;
}

// 4. Project the points, each to its own target vertex; leave out those of anatomy the target
// lacks.
// The median and largest residual of the face-area points.
void face_residual_range(TransferResult& result) {
  std::vector<double> sorted;
  for (const TransferredPoint& p : result.report)
    if (p.face_area) sorted.push_back(p.residual);
  if (sorted.empty()) return;
  std::sort(sorted.begin(), sorted.end());
  result.median_face_residual = sorted[sorted.size() / 2];
  result.max_face_residual = sorted.back();
}

void project_points(const Mesh& target, const SurfaceIndex& index, const FeaturePoints& points, const PointRegions& pr,
                    const Fitted& fit, const TransferOptions& o, TransferResult& result) {
  const std::vector<char> skin = skin_of(target, index, fit.S);
  const auto closest_interior = [&](const Eigen::Vector3d& p) { return closest_off_skin(target, skin, p); };
  const double face = fit.face;
  result.points.loe = points.loe;
  result.points.mesh_vertices = target.num_vertices();
  result.points.mesh_hash = position_hash_hex(target.V);
  std::vector<char> used(static_cast<size_t>(target.num_vertices()), 0);
  std::vector<Eigen::RowVector3d> kept;
  for (int i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d p = fit.P.row(i).transpose();
    const Placement where = placement_of(*pr.region[static_cast<size_t>(i)]);
    Eigen::Vector3d q = index.closest(p).position;
    if (where == Placement::Interior) {
      // Only surface the fitted face did not land on counts: on a face without a mouth cavity the
      // nearest surface to a tooth is the lips, skin.
      q = closest_interior(p);
    }
    double residual = (p - q).norm();
    bool outward = false;
    // Only the head's outer anatomy is looked for outwards: an eyeball point would find the
    // eyelid of a face without eyeballs.
    if (where == Placement::OuterSkin && o.outer_reach > 0 && !(residual <= o.absent_distance * face))
      if (const auto out = outermost_crossing(target, fit.head_centre.row(0).transpose(), p);
          out && (*out - p).norm() <= o.outer_reach * face) {
        q = *out;
        residual = (p - q).norm();
        outward = true;
      }
    if (where != Placement::FaceSkin && !outward && !(residual <= o.absent_distance * face)) {
      result.left_out.push_back({points.names[static_cast<size_t>(i)], residual});
      continue;
    }
    int best_v = -1;
    {
      Eigen::Index idx[32];
      double d2[32];
      const int n = index.nearest(q, 32, idx, d2);
      for (int k = 0; k < n && best_v < 0; ++k)
        if (!used[static_cast<size_t>(idx[k])]) best_v = static_cast<int>(idx[k]);
    }
    if (best_v < 0) {  // crowded: the nearest unused vertex of the surface anywhere
      double nearest = std::numeric_limits<double>::infinity();
      for (const Eigen::Index v : index.surface_vertices())
        if (const double d = (target.V.row(v).transpose() - q).squaredNorm(); !used[static_cast<size_t>(v)] && d < nearest)
          nearest = d, best_v = static_cast<int>(v);
    }
    if (best_v < 0) throw Error("transfer: the target has fewer vertices than there are points");
    used[static_cast<size_t>(best_v)] = 1;
    TransferredPoint tp;
    tp.region = points.names[static_cast<size_t>(i)];
    tp.vertex = best_v;
    tp.residual = residual;
    tp.face_area = pr.face_point[static_cast<size_t>(i)] != 0;
    tp.outward = outward;
    tp.confidence = 1.0 / (1.0 + std::pow(residual / (0.03 * face), 2));
    result.report.push_back(tp);
    result.points.names.push_back(tp.region);
    result.points.vertices.push_back(best_v);
    kept.push_back(target.V.row(best_v));
  }
  result.points.positions.resize(static_cast<Eigen::Index>(kept.size()), 3);
  for (size_t k = 0; k < kept.size(); ++k) result.points.positions.row(static_cast<Eigen::Index>(k)) = kept[k];
  face_residual_range(result);
}

// 4b. Which lip a lip point landed on. Where the lips nearly touch across a mouth opening, the
// closest vertex to an upper lip point may lie on the lower lip (Apple's ARKit face: its lips are
// 0.1 mm apart, and every upper vermilion point landed on the lower lip). The opening's boundary
// loop, split at its corners, has an upper and a lower half; along the surface, which cannot cross
// the opening, every vertex of the upper lip is nearer the upper half, however close the lower lip
// is in space. A lip point on the wrong side goes to the nearest unused vertex on its own. A face
// whose lips are joined has no such loop, and its points stay where they landed.
void keep_lips_on_their_side(const Mesh& target, const FeaturePoints& points, const Fitted& fit, const Eigen::Vector3d& left,
                             const Eigen::Vector3d& up, TransferResult& result) {
  const int loe = points.loe >= 1 && points.loe <= kMaxLoe ? points.loe : kMaxLoe;
  auto lip_of = [&](const std::string& name) {  // +1 upper lip, -1 lower lip, 0 neither
    const Region* r = find_region(loe, name);
    // The mouth's corners lie on both lips.
    if (!r || name.find("commissure") != std::string::npos) return 0;
    const std::string& base = ancestor_at(*r, 1).name;
    if (base == "Mid_upper_vermillion_lip" || base == "Left_upper_vermillion_lip" || base == "Right_upper_vermillion_lip")
      return 1;
    if (base == "Center_lower_vermillion_lip" || base == "Left_lower_vermillion_lip" || base == "Right_lower_vermillion_lip")
      return -1;
    return 0;
  };
  std::map<std::string, int> fitted_row;
  for (int i = 0; i < points.size(); ++i) fitted_row[points.names[static_cast<size_t>(i)]] = i;
  Eigen::Vector3d mouth = Eigen::Vector3d::Zero();
  int lips = 0;
  for (const auto& name : result.points.names)
    if (lip_of(name) != 0) mouth += fit.P.row(fitted_row.at(name)).transpose(), ++lips;
  if (lips == 0) return;
  mouth /= lips;
  // The opening: the boundary loop nearest the fitted lips, within a sixth of the face.
  const std::vector<std::vector<int>> loops = boundary_loops(target.F, target.num_vertices());
  const std::vector<int>* loop = nullptr;
  double nearest_loop = fit.face / 6;
  for (const auto& l : loops) {
    if (l.size() < 6) continue;
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int v : l) c += target.V.row(v).transpose();
    if (const double d = (c / static_cast<double>(l.size()) - mouth).norm(); d < nearest_loop) nearest_loop = d, loop = &l;
  }
  if (!loop) return;
  // Its corners: the extremes along the face's left; its halves between them. A hole narrower
  // than half the fitted lips (Jin's lips are joined but for a gap of 8 vertices) is no opening
  // between them.
  const std::vector<int>& L = *loop;
  size_t a = 0, b = 0;
  for (size_t i = 0; i < L.size(); ++i) {
    if (target.V.row(L[i]).dot(left) > target.V.row(L[a]).dot(left)) a = i;
    if (target.V.row(L[i]).dot(left) < target.V.row(L[b]).dot(left)) b = i;
  }
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& name : result.points.names)
    if (lip_of(name) != 0) {
      const double x = fit.P.row(fitted_row.at(name)).dot(left);
      lo = std::min(lo, x), hi = std::max(hi, x);
    }
  if ((target.V.row(L[a]) - target.V.row(L[b])).dot(left) < 0.5 * (hi - lo)) return;
  std::vector<int> half[2];
  for (size_t i = a;; i = (i + 1) % L.size()) {
    half[0].push_back(L[i]);
    if (i == b) break;
  }
  for (size_t i = b;; i = (i + 1) % L.size()) {
    half[1].push_back(L[i]);
    if (i == a) break;
  }
  // The upper half is the one whose neighbours off the loop lie higher.
  const Adjacency adj = vertex_adjacency(target);
  std::vector<char> on_loop(static_cast<size_t>(target.num_vertices()), 0);
  for (int v : L) on_loop[static_cast<size_t>(v)] = 1;
  double height[2] = {0, 0};
  for (int h = 0; h < 2; ++h) {
    int n = 0;
    for (int v : half[h])
      for (int u : adj.of(v))
        if (!on_loop[static_cast<size_t>(u)]) height[h] += target.V.row(u).dot(up), ++n;
    height[h] = n ? height[h] / n : 0.0;
  }
  const std::vector<int>& upper = height[0] > height[1] ? half[0] : half[1];
  const std::vector<int>& lower = height[0] > height[1] ? half[1] : half[0];
  auto along_surface = [&](const std::vector<int>& from) {
    std::vector<double> d(static_cast<size_t>(target.num_vertices()), std::numeric_limits<double>::infinity());
    using Item = std::pair<double, int>;
    std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
    for (int v : from) d[static_cast<size_t>(v)] = 0, queue.push({0.0, v});
    while (!queue.empty()) {
      const auto [dv, v] = queue.top();
      queue.pop();
      if (dv > d[static_cast<size_t>(v)]) continue;
      for (int u : adj.of(v))
        if (const double du = dv + (target.V.row(u) - target.V.row(v)).norm(); du < d[static_cast<size_t>(u)])
          d[static_cast<size_t>(u)] = du, queue.push({du, u});
    }
    return d;
  };
  const std::vector<double> du = along_surface(upper), dl = along_surface(lower);
  std::vector<char> used(static_cast<size_t>(target.num_vertices()), 0);
  for (int v : result.points.vertices) used[static_cast<size_t>(v)] = 1;
  for (int i = 0; i < result.points.size(); ++i) {
    const int side = lip_of(result.points.names[static_cast<size_t>(i)]);
    const auto on_side = [&](int u) {
      const double x = du[static_cast<size_t>(u)], y = dl[static_cast<size_t>(u)];
      return std::isfinite(x) && std::isfinite(y) && (side == 1 ? x < y : y < x);
    };
    const int v = result.points.vertices[static_cast<size_t>(i)];
    if (side == 0 || on_side(v)) continue;
    const Eigen::Vector3d p = fit.P.row(fitted_row.at(result.points.names[static_cast<size_t>(i)])).transpose();
    int best = -1;
    double nearest = std::numeric_limits<double>::infinity();
    for (int u = 0; u < target.num_vertices(); ++u)
      if (!used[static_cast<size_t>(u)] && on_side(u))
        if (const double d = (target.V.row(u).transpose() - p).squaredNorm(); d < nearest) nearest = d, best = u;
    if (best < 0) continue;
    used[static_cast<size_t>(v)] = 0;
    used[static_cast<size_t>(best)] = 1;
    result.points.vertices[static_cast<size_t>(i)] = best;
    result.points.positions.row(i) = target.V.row(best);
    TransferredPoint& r = result.report[static_cast<size_t>(i)];
    r.vertex = best;
    r.residual = std::sqrt(nearest);
    r.confidence = 1.0 / (1.0 + std::pow(r.residual / (0.03 * fit.face), 2));
  }
  face_residual_range(result);
}

// 5. Is it a fit? Mirror pairs must keep their sides along the fitted left axis.
void judge_fit(int loe, const Eigen::Vector3d& left, double runner_up, const TransferOptions& o, TransferResult& result) {
  std::vector<std::string> poor;
  {
    int pairs = 0, swapped = 0;
    for (int i = 0; i < result.points.size(); ++i) {
      const Region* r = find_region(loe, result.points.names[static_cast<size_t>(i)]);
      if (!r || r->side != Side::Left) continue;
      for (int j = 0; j < result.points.size(); ++j)
        if (find_region(loe, result.points.names[static_cast<size_t>(j)]) == mirror_of(*r)) {
          ++pairs;
          if ((result.points.positions.row(i) - result.points.positions.row(j)).dot(left) < 0) ++swapped;
        }
    }
    if (pairs >= 3 && 2 * swapped > pairs)
      poor.push_back(fmt::format("the result is mirrored: {} of {} left/right pairs have their left point on the face's right",
                                 swapped, pairs));
  }
  if (result.median_face_residual > o.max_median_residual * result.target_diagonal)
    poor.push_back(fmt::format("the median face-area residual is {:.3g} ({:.2f}% of the target diagonal, limit {:.2f}%)",
                               result.median_face_residual, 100 * result.median_face_residual / result.target_diagonal,
                               100 * o.max_median_residual));
  if (result.confidence < o.min_confidence)
    poor.push_back(
        fmt::format("the confidence is {:.2f} (limit {:.2f}): {:.0f}% of the fitted face lies on the target "
                    "surface; rigidly {:.0f}%, the best other orientation {:.0f}%",
                    result.confidence, o.min_confidence, 100 * result.fitted_coverage, 100 * result.coverage, 100 * runner_up));
  if (!poor.empty()) {
    std::string why;
    for (const auto& p : poor) why += (why.empty() ? "" : "; ") + p;
    if (!o.accept_poor)
      throw Error(
          fmt::format("transfer: poor fit: {}; give anchor points on the target (--anchors) or its axes (--up, "
                      "--front), or accept it (--accept-poor)",
                      why));
    result.poor = why;
  }
}

}  // namespace

TransferResult transfer_points(const Mesh& source_in, const FeaturePoints& points, const Mesh& target_in,
                               const std::optional<FeaturePoints>& target_anchors, const TransferOptions& o) {
  if (points.size() == 0) throw Error("transfer: no feature points to transfer");
  Mesh source = source_in, target = target_in;
  if (source.F.rows() == 0) triangulate(source);
  if (target.F.rows() == 0) triangulate(target);
  if (target.F.rows() == 0) throw Error("transfer: the target mesh has no triangles");
  if (source.F.rows() == 0) throw Error("transfer: the source mesh has no triangles");
  const int loe = points.loe;
  if (loe < 1 || loe > 3) throw Error(fmt::format("transfer: the points' level of expression is {}, expected 1, 2 or 3", loe));
  if (o.target_up && o.target_front && std::abs(o.target_up->normalized().dot(o.target_front->normalized())) > 1e-6)
    throw Error("transfer: the target's up and front axes are not perpendicular");
  TransferResult result;
  result.target_diagonal = bounding_box(target.V).diagonal();

  const PointRegions pr = point_regions(points, loe);
  FaceSamples fs = sample_face(source, points, pr.face_point, o);
  const SurfaceIndex index(target);
  const auto [best, runner_up] = align(source, target, points, target_anchors, pr, fs, index, o, result);
  const Similarity total = best.T;
  result.scale = total.s;
  result.rotation = total.R;
  result.coverage = best.coverage;
  result.runner_up_coverage = runner_up;
  result.flipped_winding = best.coverage > 0 && best.against > static_cast<int>(best.coverage * fs.S.rows()) / 2;
  // A runner-up at 3/4 of the best coverage or less leaves no doubt about the orientation.
  const double margin = best.coverage > 0 ? std::clamp(4.0 * (1.0 - runner_up / best.coverage), 0.0, 1.0) : 0.0;

  const Fitted fit = fit_onto(source, points, fs, total, index, o, result);
  // A rigid fit that puts less than 65% of the face on the target lowers the confidence in
  // proportion: bending anything onto anything can cover it afterwards.
  result.confidence = std::min({result.fitted_coverage, margin, best.coverage / 0.65});
  if (!best.plausible) result.confidence = 0.0;

  project_points(target, index, points, pr, fit, o, result);
  keep_lips_on_their_side(target, points, fit, total.R * fs.frame.left, total.R * fs.frame.up, result);
  judge_fit(loe, total.R * fs.frame.left, runner_up, o, result);
  return result;
}

}  // namespace hanimface
