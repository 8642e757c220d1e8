#include "hanimface/mesh/blendshapes.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>
#include <Eigen/Dense>
#include <Eigen/Geometry>

#include <algorithm>
#include <cctype>
#include <cmath>

namespace hanimface {

int BlendshapeSet::find(const std::string& name) const {
  auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}

Eigen::Vector3d head_pivot(const Mesh& mesh) {
  const BoundingBox box = bounding_box(mesh.V);
  return {0.5 * (box.min.x() + box.max.x()), box.min.y(), 0.5 * (box.min.z() + box.max.z())};
}

Eigen::Matrix3d yaw_pitch_roll(double yaw, double pitch, double roll) {
  return (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()))
      .toRotationMatrix();
}

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Side of an eyeball part name: +1 left, -1 right, 0 not an eyeball.
int eyeball_part_side(const PolygonPart& part) {
  for (const std::string& raw : {part.group, part.object, part.material}) {
    const std::string n = lower(raw);
    if (n.find("eyeball") == std::string::npos && n.find("sclera") == std::string::npos && n.find("iris") == std::string::npos &&
        n.find("cornea") == std::string::npos)
      continue;
    if (n.find("left") != std::string::npos || n.rfind("l_", 0) == 0 || n.find("_l") == n.size() - 2) return 1;
    if (n.find("right") != std::string::npos || n.rfind("r_", 0) == 0 || n.find("_r") == n.size() - 2) return -1;
  }
  return 0;
}

// Least-squares sphere through the points: |x|^2 = 2 c.x + d, r^2 = d + |c|^2.
bool fit_sphere(const Eigen::MatrixXd& V, const std::vector<int>& idx, Eigen::Vector3d& centre, double& radius) {
  if (idx.size() < 10) return false;
  Eigen::MatrixXd A(static_cast<Eigen::Index>(idx.size()), 4);
  Eigen::VectorXd b(static_cast<Eigen::Index>(idx.size()));
  for (size_t i = 0; i < idx.size(); ++i) {
    const Eigen::RowVector3d p = V.row(idx[i]);
    A.row(static_cast<Eigen::Index>(i)) << 2 * p, 1.0;
    b[static_cast<Eigen::Index>(i)] = p.squaredNorm();
  }
  const Eigen::Vector4d x = A.colPivHouseholderQr().solve(b);
  centre = x.head<3>();
  const double r2 = x[3] + centre.squaredNorm();
  if (!(r2 > 0)) return false;
  radius = std::sqrt(r2);
  return true;
}

Eyeball make_eyeball(const Eigen::MatrixXd& V, std::vector<int> vertices) {
  Eyeball e;
  e.vertices = std::move(vertices);
  if (!fit_sphere(V, e.vertices, e.centre, e.radius)) {
    for (int v : e.vertices) e.centre += V.row(v).transpose();
    e.centre /= static_cast<double>(std::max<size_t>(e.vertices.size(), 1));
  }
  return e;
}

}  // namespace

std::vector<Eyeball> find_eyeballs(const Mesh& mesh) {
  const Eigen::MatrixXd& V = mesh.V;
  if (V.rows() == 0) return {};
  // Named parts first: the author said which polygons are eyeballs.
  if (!mesh.parts.empty() && mesh.poly_part.size() == static_cast<size_t>(mesh.num_polygons())) {
    std::vector<std::vector<char>> member(2, std::vector<char>(static_cast<size_t>(V.rows()), 0));
    bool any[2] = {false, false};
    for (int p = 0; p < mesh.num_polygons(); ++p) {
      const int side = eyeball_part_side(mesh.parts[static_cast<size_t>(mesh.poly_part[static_cast<size_t>(p)])]);
      if (side == 0) continue;
      const int k = side > 0 ? 0 : 1;
      any[k] = true;
      for (int v : mesh.polygon(p)) member[static_cast<size_t>(k)][static_cast<size_t>(v)] = 1;
    }
    if (any[0] && any[1]) {
      std::vector<Eyeball> out;
      for (int k = 0; k < 2; ++k) {
        std::vector<int> vs;
        for (Eigen::Index v = 0; v < V.rows(); ++v)
          if (member[static_cast<size_t>(k)][static_cast<size_t>(v)]) vs.push_back(static_cast<int>(v));
        out.push_back(make_eyeball(V, std::move(vs)));
      }
      return out;
    }
  }
  // Else spheres among the connected components.
  Mesh tri = mesh;
  if (tri.F.rows() == 0) triangulate(tri);
  const Components comps = connected_components(vertex_adjacency(tri.F, static_cast<int>(V.rows())));
  std::vector<std::vector<int>> members(static_cast<size_t>(comps.count()));
  for (Eigen::Index v = 0; v < V.rows(); ++v) members[static_cast<size_t>(comps.label[v])].push_back(static_cast<int>(v));
  const double diagonal = bounding_box(V).diagonal();
  struct Sphere {
    Eigen::Vector3d centre;
    double radius;
    std::vector<int> vertices;
  };
  std::vector<Sphere> spheres;
  for (const auto& vs : members) {
    Eigen::Vector3d c;
    double r = 0;
    if (vs.size() < 20 || !fit_sphere(V, vs, c, r) || r > 0.1 * diagonal) continue;
    double sq = 0;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (int v : vs) {
      const double d = (V.row(v).transpose() - c).norm() - r;
      sq += d * d;
      mean += V.row(v).transpose();
    }
    mean /= static_cast<double>(vs.size());
    // On the sphere, and all around it: a cap (an eyelid, a cornea bulge) has its mean far off centre.
    if (std::sqrt(sq / static_cast<double>(vs.size())) > 0.05 * r || (mean - c).norm() > 0.35 * r) continue;
    spheres.push_back({c, r, vs});
  }
  // Concentric spheres are one eye (ICT-FaceKit: the sclera and the iris inside it): merged,
  // with the outer sphere's centre and radius.
  std::sort(spheres.begin(), spheres.end(), [](const Sphere& a, const Sphere& b) { return a.radius > b.radius; });
  std::vector<Sphere> merged;
  for (const Sphere& s : spheres) {
    auto it = std::find_if(merged.begin(), merged.end(),
                           [&](const Sphere& m) { return (m.centre - s.centre).norm() < 0.5 * m.radius; });
    if (it == merged.end()) merged.push_back(s);
    else it->vertices.insert(it->vertices.end(), s.vertices.begin(), s.vertices.end());
  }
  if (merged.size() < 2) return {};
  std::sort(merged.begin(), merged.end(), [](const Sphere& a, const Sphere& b) { return a.vertices.size() > b.vertices.size(); });
  const double mid_x = 0.5 * (bounding_box(V).min.x() + bounding_box(V).max.x());
  const Sphere* left = nullptr;
  const Sphere* right = nullptr;
  for (const Sphere& s : merged) {
    if (s.centre.x() > mid_x && !left) left = &s;
    if (s.centre.x() < mid_x && !right) right = &s;
  }
  if (!left || !right || std::abs(left->radius - right->radius) > 0.2 * std::max(left->radius, right->radius)) return {};
  std::vector<Eyeball> out;
  for (const Sphere* s : {left, right}) {
    std::vector<int> vs = s->vertices;
    // Components inside the sphere (an iris, a pupil) turn with it.
    std::vector<char> in(static_cast<size_t>(V.rows()), 0);
    for (int v : vs) in[static_cast<size_t>(v)] = 1;
    for (const auto& other : members) {
      if (other.empty() || in[static_cast<size_t>(other[0])]) continue;
      const bool inside = std::all_of(other.begin(), other.end(),
                                      [&](int v) { return (V.row(v).transpose() - s->centre).norm() <= 1.001 * s->radius; });
      if (inside) vs.insert(vs.end(), other.begin(), other.end());
    }
    std::sort(vs.begin(), vs.end());
    Eyeball e;
    e.vertices = std::move(vs);
    e.centre = s->centre;
    e.radius = s->radius;
    out.push_back(std::move(e));
  }
  return out;
}

Animation evaluate_blendshapes(const BlendshapeSet& set, const WeightCurves& curves) {
  const Eigen::Index nf = curves.W.rows();
  // Map curve columns to shape rows once, then one dense product evaluates every frame.
  MatrixXfR W = MatrixXfR::Zero(nf, set.num_shapes());
  for (size_t c = 0; c < curves.names.size(); ++c) {
    const int s = set.find(curves.names[c]);
    if (s < 0) throw Error(fmt::format("weight curve '{}' names no shape of the blendshape set", curves.names[c]));
    W.col(s) += curves.W.col(static_cast<Eigen::Index>(c));
  }
  if (curves.head_rotation.size() != 0 && curves.head_rotation.rows() != nf)
    throw Error(fmt::format("weight curves: {} head rotations for {} frames", curves.head_rotation.rows(), nf));
  if (curves.eye_rotation.size() != 0 && curves.eye_rotation.rows() != nf)
    throw Error(fmt::format("weight curves: {} eye rotations for {} frames", curves.eye_rotation.rows(), nf));
  Animation anim;
  anim.rest = set.neutral.V;
  anim.fps = curves.fps;
  anim.shape_names = set.names;
  anim.weights = W;
  Eigen::RowVectorXf rest(set.neutral.V.rows() * 3);
  for (Eigen::Index v = 0; v < set.neutral.V.rows(); ++v)
    for (int c = 0; c < 3; ++c) rest[v * 3 + c] = static_cast<float>(set.neutral.V(v, c));
  anim.frames = (W * set.deltas).rowwise() + rest;

  if (curves.eye_rotation.size() != 0 && curves.eye_rotation.cwiseAbs().maxCoeff() > 0) {
    const std::vector<Eyeball> eyes = find_eyeballs(set.neutral);
    if (eyes.size() != 2) {
      warn(
          "the weight curves turn the eyes, but the mesh has no pair of eyeballs (spheres, or parts named "
          "eyeball): eye rotations skipped");
    } else {
      // A shape that already moves an eyeball (ICT-FaceKit's eyeLook shapes) turns it: rotating
      // again would double the gaze.
      const double floor = 1e-6 * bounding_box(set.neutral.V).diagonal();
      std::string movers;
      for (int s = 0; s < set.num_shapes(); ++s) {
        if (W.col(s).cwiseAbs().maxCoeff() == 0) continue;
        bool moves = false;
        for (const Eyeball& e : eyes)
          for (int v : e.vertices)
            for (int c = 0; c < 3 && !moves; ++c) moves = std::abs(set.deltas(s, 3 * v + c)) > floor;
        if (moves) movers += (movers.empty() ? "" : ", ") + set.names[static_cast<size_t>(s)];
      }
      if (!movers.empty()) {
        warn(
            fmt::format("the weight curves turn the eyes, but shapes they drive already move the eyeballs ({}): "
                        "eye rotations skipped",
                        movers));
      } else {
        for (Eigen::Index k = 0; k < nf; ++k) {
          FrameMap f = anim.frame(static_cast<int>(k));
          for (int side = 0; side < 2; ++side) {
            const Eyeball& e = eyes[static_cast<size_t>(side)];
            const Eigen::Matrix3d R = yaw_pitch_roll(curves.eye_rotation(k, 3 * side), curves.eye_rotation(k, 3 * side + 1),
                                                     curves.eye_rotation(k, 3 * side + 2));
            for (int v : e.vertices) {
              const Eigen::Vector3d p = f.row(v).transpose().cast<double>();
              f.row(v) = (R * (p - e.centre) + e.centre).transpose().cast<float>();
            }
          }
        }
      }
    }
  }
  if (curves.head_rotation.size() != 0) {
    const Eigen::Vector3d pivot = head_pivot(set.neutral);
    for (Eigen::Index k = 0; k < nf; ++k) {
      const Eigen::Matrix3d R =
          yaw_pitch_roll(curves.head_rotation(k, 0), curves.head_rotation(k, 1), curves.head_rotation(k, 2));
      if (R.isIdentity(0)) continue;
      FrameMap f = anim.frame(static_cast<int>(k));
      const Eigen::Matrix3f Rf = R.cast<float>();
      const Eigen::RowVector3f p = pivot.transpose().cast<float>();
      for (Eigen::Index v = 0; v < f.rows(); ++v) f.row(v) = (f.row(v) - p) * Rf.transpose() + p;
    }
  }
  return anim;
}

Animation shapes_as_frames(const BlendshapeSet& set) {
  WeightCurves curves;
  curves.names = set.names;
  curves.W = MatrixXfR::Identity(set.num_shapes(), set.num_shapes());
  curves.fps = 1.0;
  Animation anim = evaluate_blendshapes(set, curves);
  anim.frame_names = set.names;
  return anim;
}

}  // namespace hanimface
