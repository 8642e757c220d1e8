#include "hanimface/expression/jaw.hpp"

#include "hanimface/catalog/catalog.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <algorithm>
#include <limits>
#include <optional>

namespace hanimface {

Eigen::VectorXd JawBinding::weights_at(const Eigen::Vector3d& x) const {
  Eigen::Vector4d basis;
  basis << 1.0, x - center;
  return affine.transpose() * basis;
}

namespace {

/// Per region: its bone (from the LOE 1 ancestor's H-Anim feature) and whether it is teeth.
struct RegionBones {
  std::vector<Bone> bone;
  std::vector<char> is_teeth;
  std::vector<int> jaw;  ///< the regions on the mandible
};

RegionBones region_bones(const std::vector<std::string>& region_names, int loe, int K) {
  RegionBones rb;
  rb.bone.assign(static_cast<size_t>(K), Bone::None);
  rb.is_teeth.assign(static_cast<size_t>(K), 0);
  for (int k = 0; k < K; ++k) {
    const Region* r = find_region(loe, region_names[static_cast<size_t>(k)]);
    if (!r) continue;
    const Region& root = ancestor_at(*r, 1);
    if (root.area != "teeth" && root.area != "tongue") continue;
    rb.bone[static_cast<size_t>(k)] = root.hanim_feature == "jaw" ? Bone::Jaw : Bone::Skull;
    if (rb.bone[static_cast<size_t>(k)] == Bone::Jaw) rb.jaw.push_back(k);
    if (root.area == "teeth") rb.is_teeth[static_cast<size_t>(k)] = 1;
  }
  return rb;
}

struct Tooth {
  std::vector<int> vertices;
  Eigen::Vector3d centroid;
  Bone bone = Bone::None;
};

// Teeth: connected components labelled only with teeth regions. One holding a teeth feature
// point takes that region's bone.
std::vector<Tooth> find_teeth(const Mesh& mesh, const Adjacency& adjacency, const Eigen::VectorXi& labels,
                              const std::vector<int>& feature_vertices, const RegionBones& rb) {
  const int nv = static_cast<int>(mesh.V.rows());
  std::vector<int> component(static_cast<size_t>(nv), -1);
  std::vector<char> is_feature(static_cast<size_t>(nv), 0);
  for (int f : feature_vertices) is_feature[static_cast<size_t>(f)] = 1;
  std::vector<Tooth> teeth;
  for (int seed = 0; seed < nv; ++seed) {
    if (component[static_cast<size_t>(seed)] >= 0) continue;
    Tooth t;
    t.vertices = {seed};
    std::vector<int> stack{seed};
    component[static_cast<size_t>(seed)] = seed;
    bool all_teeth = true;
    while (!stack.empty()) {
      const int v = stack.back();
      stack.pop_back();
      if (labels[v] < 0 || !rb.is_teeth[static_cast<size_t>(labels[v])]) all_teeth = false;
      else if (is_feature[static_cast<size_t>(v)] && feature_vertices[static_cast<size_t>(labels[v])] == v)
        t.bone = rb.bone[static_cast<size_t>(labels[v])];
      for (int u : adjacency.of(v))
        if (component[static_cast<size_t>(u)] < 0) {
          component[static_cast<size_t>(u)] = seed;
          t.vertices.push_back(u);
          stack.push_back(u);
        }
    }
    if (!all_teeth) continue;
    t.centroid = Eigen::Vector3d::Zero();
    for (int v : t.vertices) t.centroid += mesh.V.row(v).transpose();
    t.centroid /= static_cast<double>(t.vertices.size());
    teeth.push_back(std::move(t));
  }
  return teeth;
}

// A tooth without a feature point (the orphan rule may have put it in the other jaw's region)
// goes by the side of the occlusal plane its centroid lies on: the plane halfway between the
// centroids of the teeth that hold feature points, normal from the lower to the upper ones.
// Writes every tooth's bone to `bone` and returns the tooth vertices; nullopt (bone untouched)
// without teeth on both bones.
std::optional<std::vector<int>> bind_teeth(std::vector<Tooth>& teeth, std::vector<Bone>& bone) {
  Eigen::Vector3d upper = Eigen::Vector3d::Zero(), lower = Eigen::Vector3d::Zero();
  int nu = 0, nl = 0;
  for (const Tooth& t : teeth) {
    if (t.bone == Bone::Skull) upper += t.centroid, ++nu;
    if (t.bone == Bone::Jaw) lower += t.centroid, ++nl;
  }
  if (nu == 0 || nl == 0) return std::nullopt;
  upper /= nu;
  lower /= nl;
  const Eigen::Vector3d normal = upper - lower, middle = 0.5 * (upper + lower);
  std::vector<int> tooth_vertices;
  for (Tooth& t : teeth) {
    if (t.bone == Bone::None) t.bone = (t.centroid - middle).dot(normal) >= 0.0 ? Bone::Skull : Bone::Jaw;
    for (int v : t.vertices) bone[static_cast<size_t>(v)] = t.bone;
    tooth_vertices.insert(tooth_vertices.end(), t.vertices.begin(), t.vertices.end());
  }
  return tooth_vertices;
}

// Every other vertex of a teeth or tongue region: the bone of the nearest tooth vertex.
void bind_rest_of_mouth(const Mesh& mesh, const Eigen::VectorXi& labels, const std::vector<int>& feature_vertices,
                        const RegionBones& rb, const std::vector<int>& tooth_vertices, std::vector<Bone>& bone) {
  const int nv = static_cast<int>(mesh.V.rows());
  for (int v = 0; v < nv; ++v) {
    if (labels[v] < 0 || rb.bone[static_cast<size_t>(labels[v])] == Bone::None || bone[static_cast<size_t>(v)] != Bone::None)
      continue;
    double best = std::numeric_limits<double>::infinity();
    int nearest = tooth_vertices.front();
    for (int u : tooth_vertices) {
      const double d = (mesh.V.row(u) - mesh.V.row(v)).squaredNorm();
      if (d < best) best = d, nearest = u;
    }
    bone[static_cast<size_t>(v)] = bone[static_cast<size_t>(nearest)];
    // A tongue vertex nearer to its region's point than to any tooth is on the tongue's body, which
    // rides on the mandible even where it lies under the palate, nearer to an upper tooth.
    const int l = labels[v];
    if (!rb.is_teeth[static_cast<size_t>(l)] && rb.bone[static_cast<size_t>(l)] == Bone::Jaw &&
        (mesh.V.row(v) - mesh.V.row(feature_vertices[static_cast<size_t>(l)])).squaredNorm() < best)
      bone[static_cast<size_t>(v)] = Bone::Jaw;
  }
}

std::vector<char> mouth_lining(const Mesh& mesh, const Eigen::VectorXi& labels, const std::vector<int>& feature_vertices,
                               const std::vector<Bone>& bone, const JawBindingOptions& options) {
  const int nv = static_cast<int>(mesh.V.rows());
  std::vector<char> lining(static_cast<size_t>(nv), 0);
  std::vector<int> bound;
  for (int v = 0; v < nv; ++v)
    if (bone[static_cast<size_t>(v)] != Bone::None) bound.push_back(v);
  Eigen::AlignedBox3d box;
  for (int u : bound) box.extend(mesh.V.row(u).transpose());
  for (int v = 0; v < nv; ++v) {
    if (labels[v] < 0 || bone[static_cast<size_t>(v)] != Bone::None) continue;
    const double to_rep = options.lining_factor * options.lining_factor *
                          (mesh.V.row(v) - mesh.V.row(feature_vertices[static_cast<size_t>(labels[v])])).squaredNorm();
    if (box.squaredExteriorDistance(mesh.V.row(v).transpose()) >= to_rep) continue;  // no bound vertex is nearer
    lining[static_cast<size_t>(v)] =
        std::any_of(bound.begin(), bound.end(), [&](int u) { return (mesh.V.row(u) - mesh.V.row(v)).squaredNorm() < to_rep; });
  }
  return lining;
}

}  // namespace

JawBinding bind_jaw(const Mesh& mesh, const Adjacency& adjacency, const Eigen::VectorXi& labels,
                    const std::vector<int>& feature_vertices, const std::vector<std::string>& region_names, int loe,
                    const JawBindingOptions& options) {
  const int nv = static_cast<int>(mesh.V.rows());
  const int K = static_cast<int>(feature_vertices.size());
  JawBinding out;
  out.bone.assign(static_cast<size_t>(nv), Bone::None);
  if (loe < 1 || loe > kMaxLoe || labels.size() != nv) return out;

  RegionBones rb = region_bones(region_names, loe, K);
  if (rb.jaw.size() < 4) return out;

  // The jaw features must span 3D for the affine fit.
  const int J = static_cast<int>(rb.jaw.size());
  Eigen::MatrixXd P(J, 3);
  for (int j = 0; j < J; ++j) P.row(j) = mesh.V.row(feature_vertices[static_cast<size_t>(rb.jaw[static_cast<size_t>(j)])]);
  const Eigen::Vector3d center = P.colwise().mean().transpose();
  const Eigen::MatrixXd Pc = P.rowwise() - center.transpose();
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::MatrixXd>(Pc).singularValues();
  if (!(sv[2] >= options.min_spread * sv[0]) || sv[0] <= 0.0) return out;

  std::vector<Tooth> teeth = find_teeth(mesh, adjacency, labels, feature_vertices, rb);
  const std::optional<std::vector<int>> tooth_vertices = bind_teeth(teeth, out.bone);
  if (!tooth_vertices) return out;
  bind_rest_of_mouth(mesh, labels, feature_vertices, rb, *tooth_vertices, out.bone);
  out.lining = mouth_lining(mesh, labels, feature_vertices, out.bone, options);

  // Least squares for [a0; A] in d(x) = a0 + A^T (x - c) over the jaw features: (B^T B)^-1 B^T.
  Eigen::MatrixXd B(J, 4);
  B.col(0).setOnes();
  B.rightCols(3) = Pc;
  out.affine = (B.transpose() * B).ldlt().solve(B.transpose());
  out.center = center;
  out.jaw_features = std::move(rb.jaw);
  return out;
}

}  // namespace hanimface
