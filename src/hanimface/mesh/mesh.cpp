#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Geometry>

#include <cmath>
#include <cstring>

namespace hanimface {

void Mesh::add_polygon(std::span<const int> vertices, std::span<const int> uv, std::span<const int> normal) {
  poly_vertices.insert(poly_vertices.end(), vertices.begin(), vertices.end());
  if (!uv.empty()) poly_uv.insert(poly_uv.end(), uv.begin(), uv.end());
  if (!normal.empty()) poly_normal.insert(poly_normal.end(), normal.begin(), normal.end());
  poly_offsets.push_back(static_cast<int>(poly_vertices.size()));
}

void triangulate(Mesh& mesh) {
  const int np = mesh.num_polygons();
  Eigen::Index nt = 0;
  for (int p = 0; p < np; ++p) nt += std::max(0, mesh.poly_offsets[p + 1] - mesh.poly_offsets[p] - 2);
  mesh.F.resize(nt, 3);
  mesh.F_polygon.resize(nt);
  Eigen::Index t = 0;
  for (int p = 0; p < np; ++p) {
    auto poly = mesh.polygon(p);
    for (size_t k = 2; k < poly.size(); ++k, ++t) {
      mesh.F.row(t) << poly[0], poly[k - 1], poly[k];
      mesh.F_polygon[t] = p;
    }
  }
}

Mesh mesh_from_triangles(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  Mesh m;
  m.V = V;
  m.poly_vertices.reserve(static_cast<size_t>(F.size()));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int tri[3] = {F(f, 0), F(f, 1), F(f, 2)};
    m.add_polygon(tri);
  }
  triangulate(m);
  return m;
}

BoundingBox bounding_box(const Eigen::MatrixXd& V) {
  BoundingBox b;
  if (V.rows() == 0) return b;
  b.min = V.colwise().minCoeff().transpose();
  b.max = V.colwise().maxCoeff().transpose();
  return b;
}

std::uint64_t position_hash(const Eigen::MatrixXd& V) {
  const double step = std::max(bounding_box(V).diagonal(), 1e-12) * 1e-6;
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&h](std::int64_t x) {
    unsigned char bytes[8];
    std::memcpy(bytes, &x, 8);
    for (unsigned char b : bytes) {
      h ^= b;
      h *= 1099511628211ull;
    }
  };
  mix(V.rows());
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    for (int c = 0; c < 3; ++c) mix(static_cast<std::int64_t>(std::llround(V(i, c) / step)));
  return h;
}

Eigen::MatrixXd vertex_normals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  Eigen::MatrixXd N = Eigen::MatrixXd::Zero(V.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    const Eigen::RowVector3d n = (b - a).cross(c - a).transpose();  // length = 2 * area: area weighting
    for (int k = 0; k < 3; ++k) N.row(F(f, k)) += n;
  }
  for (Eigen::Index v = 0; v < N.rows(); ++v) {
    const double len = N.row(v).norm();
    if (len > 0) N.row(v) /= len;
  }
  return N;
}

}  // namespace hanimface
