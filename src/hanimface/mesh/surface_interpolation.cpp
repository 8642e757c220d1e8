#include "hanimface/mesh/surface_interpolation.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>

namespace hanimface {

Eigen::MatrixXf surface_biharmonic_weights(const Mesh& mesh, const std::vector<int>& anchors,
                                           const SurfaceInterpolationOptions& options) {
  const int nv = mesh.num_vertices();
  const int K = static_cast<int>(anchors.size());
  std::vector<int> anchor_of(static_cast<size_t>(nv), -1);
  for (int k = 0; k < K; ++k) {
    const int a = anchors[static_cast<size_t>(k)];
    if (a < 0 || a >= nv) throw Error(fmt::format("surface interpolation: anchor {} is vertex {}, outside [0, {})", k, a, nv));
    if (anchor_of[static_cast<size_t>(a)] >= 0)
      throw Error(fmt::format("surface interpolation: vertex {} is anchor {} and {}", a, anchor_of[static_cast<size_t>(a)], k));
    anchor_of[static_cast<size_t>(a)] = k;
  }
  // Cotangent Laplacian (positive semi-definite sign) and lumped areas.
  std::vector<Eigen::Triplet<double>> lt;
  lt.reserve(static_cast<size_t>(mesh.num_triangles()) * 12);
  Eigen::VectorXd area = Eigen::VectorXd::Zero(nv);
  for (int t = 0; t < mesh.num_triangles(); ++t) {
    const int idx[3] = {mesh.F(t, 0), mesh.F(t, 1), mesh.F(t, 2)};
    const Eigen::Vector3d p[3] = {mesh.V.row(idx[0]), mesh.V.row(idx[1]), mesh.V.row(idx[2])};
    const double a2 = (p[1] - p[0]).cross(p[2] - p[0]).norm();
    for (int k = 0; k < 3; ++k) area[idx[k]] += a2 / 6.0;
    if (!(a2 > 0.0)) continue;
    for (int k = 0; k < 3; ++k) {
      // The angle at corner k faces edge (i, j).
      const int i = (k + 1) % 3, j = (k + 2) % 3;
      const Eigen::Vector3d u = p[i] - p[k], w = p[j] - p[k];
      const double cot = std::clamp(u.dot(w) / a2, -options.max_cotangent, options.max_cotangent);
      const double h = 0.5 * cot;
      lt.emplace_back(idx[i], idx[j], -h);
      lt.emplace_back(idx[j], idx[i], -h);
      lt.emplace_back(idx[i], idx[i], h);
      lt.emplace_back(idx[j], idx[j], h);
    }
  }
  Eigen::SparseMatrix<double> L(nv, nv);
  L.setFromTriplets(lt.begin(), lt.end());
  const double mean_area = std::max(area.sum() / std::max(nv, 1), 1e-300);
  Eigen::VectorXd inv_area(nv);
  for (int v = 0; v < nv; ++v) inv_area[v] = 1.0 / std::max(area[v], 1e-8 * mean_area);
  const Eigen::SparseMatrix<double> Q = L.transpose() * inv_area.asDiagonal() * L;

  // Free unknowns: vertices of components that hold an anchor, other than the anchors.
  const Components comp = connected_components(vertex_adjacency(mesh.F, nv));
  std::vector<char> anchored(static_cast<size_t>(comp.count()), 0);
  for (int a : anchors) anchored[static_cast<size_t>(comp.label[a])] = 1;
  std::vector<int> free_index(static_cast<size_t>(nv), -1), free_vertices;
  for (int v = 0; v < nv; ++v)
    if (anchor_of[static_cast<size_t>(v)] < 0 && anchored[static_cast<size_t>(comp.label[v])]) {
      free_index[static_cast<size_t>(v)] = static_cast<int>(free_vertices.size());
      free_vertices.push_back(v);
    }
  const int nf = static_cast<int>(free_vertices.size());
  std::vector<Eigen::Triplet<double>> qff, qfc;
  for (int c = 0; c < Q.outerSize(); ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(Q, c); it; ++it) {
      const int r = static_cast<int>(it.row()), col = static_cast<int>(it.col());
      const int fr = free_index[static_cast<size_t>(r)];
      if (fr < 0) continue;
      if (free_index[static_cast<size_t>(col)] >= 0) qff.emplace_back(fr, free_index[static_cast<size_t>(col)], it.value());
      else if (anchor_of[static_cast<size_t>(col)] >= 0) qfc.emplace_back(fr, anchor_of[static_cast<size_t>(col)], it.value());
    }
  Eigen::MatrixXf W = Eigen::MatrixXf::Zero(nv, K);
  for (int k = 0; k < K; ++k) W(anchors[static_cast<size_t>(k)], k) = 1.0f;
  if (nf == 0) return W;
  Eigen::SparseMatrix<double> Qff(nf, nf), Qfc(nf, K);
  Qff.setFromTriplets(qff.begin(), qff.end());
  Qfc.setFromTriplets(qfc.begin(), qfc.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(Qff);
  if (ldlt.info() != Eigen::Success)
    throw Error("surface interpolation: the biharmonic system could not be factorised (degenerate mesh?)");
  const Eigen::MatrixXd rhs = -Eigen::MatrixXd(Qfc);
  const Eigen::MatrixXd X = ldlt.solve(rhs);
  if (ldlt.info() != Eigen::Success || !X.allFinite())
    throw Error("surface interpolation: the biharmonic solve failed (degenerate mesh?)");
  for (int i = 0; i < nf; ++i) W.row(free_vertices[static_cast<size_t>(i)]) = X.row(i).cast<float>();
  return W;
}

}  // namespace hanimface
