#include "hanimface/mesh/surface_index.hpp"

#include <Eigen/Geometry>
#include <nanoflann.hpp>

#include <algorithm>
#include <functional>
#include <limits>

namespace hanimface {

Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c, Eigen::Vector3d* bary) {
  auto weights = [&](double u, double v, double w) {
    if (bary) *bary = Eigen::Vector3d(u, v, w);
  };
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return weights(1, 0, 0), a;
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return weights(0, 1, 0), b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return weights(1 - v, v, 0), Eigen::Vector3d(a + ab * v);
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return weights(0, 0, 1), c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return weights(1 - w, 0, w), Eigen::Vector3d(a + ac * w);
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return weights(0, 1 - w, w), Eigen::Vector3d(b + (c - b) * w);
  }
  const double denom = 1.0 / (va + vb + vc);
  weights(1 - vb * denom - vc * denom, vb * denom, vc * denom);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

namespace {

using KdTree = nanoflann::KDTreeEigenMatrixAdaptor<Eigen::MatrixXd, 3, nanoflann::metric_L2_Simple>;

}  // namespace

struct SurfaceIndex::Impl {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  std::vector<char> surface;            // per triangle
  std::vector<Eigen::Index> vertex_of;  // tree row -> vertex
  Eigen::MatrixXd points;
  std::unique_ptr<KdTree> tree;
  std::vector<int> offsets, around;  // surface triangles around each vertex
};

SurfaceIndex::SurfaceIndex(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const std::vector<char>& triangles)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.V = V;
  m.F = F;
  m.surface.assign(static_cast<size_t>(F.rows()), 1);
  if (!triangles.empty())
    for (Eigen::Index f = 0; f < F.rows(); ++f) m.surface[static_cast<size_t>(f)] = triangles[static_cast<size_t>(f)] != 0;
  // A loose vertex is no surface (an OBJ may carry stray ones), and a point must not land on it;
  // a mesh without triangles at all keeps every vertex.
  std::vector<char> used(static_cast<size_t>(V.rows()), 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    if (m.surface[static_cast<size_t>(f)])
      for (int k = 0; k < 3; ++k) used[static_cast<size_t>(F(f, k))] = 1;
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (used[static_cast<size_t>(v)] || F.rows() == 0) m.vertex_of.push_back(v);
  m.points.resize(static_cast<Eigen::Index>(m.vertex_of.size()), 3);
  for (size_t i = 0; i < m.vertex_of.size(); ++i) m.points.row(static_cast<Eigen::Index>(i)) = V.row(m.vertex_of[i]);
  if (!m.vertex_of.empty()) m.tree = std::make_unique<KdTree>(3, std::cref(m.points), 16);
  m.offsets.assign(static_cast<size_t>(V.rows()) + 1, 0);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    if (m.surface[static_cast<size_t>(f)])
      for (int k = 0; k < 3; ++k) ++m.offsets[static_cast<size_t>(F(f, k)) + 1];
  for (Eigen::Index v = 0; v < V.rows(); ++v) m.offsets[static_cast<size_t>(v) + 1] += m.offsets[static_cast<size_t>(v)];
  m.around.resize(static_cast<size_t>(m.offsets.back()));
  std::vector<int> fill(m.offsets.begin(), m.offsets.end() - 1);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    if (m.surface[static_cast<size_t>(f)])
      for (int k = 0; k < 3; ++k) m.around[static_cast<size_t>(fill[static_cast<size_t>(F(f, k))]++)] = static_cast<int>(f);
}

SurfaceIndex::~SurfaceIndex() = default;
SurfaceIndex::SurfaceIndex(SurfaceIndex&&) noexcept = default;
SurfaceIndex& SurfaceIndex::operator=(SurfaceIndex&&) noexcept = default;

const std::vector<Eigen::Index>& SurfaceIndex::surface_vertices() const { return impl_->vertex_of; }
const Eigen::MatrixXd& SurfaceIndex::positions() const { return impl_->V; }
const Eigen::MatrixXi& SurfaceIndex::triangles() const { return impl_->F; }

int SurfaceIndex::nearest(const Eigen::Vector3d& p, int k, Eigen::Index* out, double* d2) const {
  const Impl& m = *impl_;
  if (!m.tree || k <= 0) return 0;
  const size_t n = std::min<size_t>(static_cast<size_t>(k), m.vertex_of.size());
  nanoflann::KNNResultSet<double, Eigen::Index> rs(n);
  rs.init(out, d2);
  m.tree->index->findNeighbors(rs, p.data(), nanoflann::SearchParams());
  for (size_t i = 0; i < rs.size(); ++i) out[i] = m.vertex_of[static_cast<size_t>(out[i])];
  return static_cast<int>(rs.size());
}

SurfacePoint SurfaceIndex::closest(const Eigen::Vector3d& p) const {
  const Impl& m = *impl_;
  Eigen::Index idx[4];
  double d2[4];
  const int n = nearest(p, 4, idx, d2);
  SurfacePoint best;
  if (n == 0) return best;
  best.position = m.V.row(idx[0]).transpose();
  double best_d = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i)
    for (int k = m.offsets[static_cast<size_t>(idx[i])]; k < m.offsets[static_cast<size_t>(idx[i]) + 1]; ++k) {
      const int f = m.around[static_cast<size_t>(k)];
      Eigen::Vector3d bary;
      const Eigen::Vector3d q = closest_point_on_triangle(p, m.V.row(m.F(f, 0)).transpose(), m.V.row(m.F(f, 1)).transpose(),
                                                          m.V.row(m.F(f, 2)).transpose(), &bary);
      if (const double d = (q - p).squaredNorm(); d < best_d) {
        best_d = d;
        best.position = q;
        best.triangle = f;
        best.bary = bary;
      }
    }
  return best;
}

Eigen::Vector3d SurfaceIndex::normal(int f) const {
  const Impl& m = *impl_;
  if (f < 0) return Eigen::Vector3d::Zero();
  const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double len = n.norm();
  return len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero();
}

}  // namespace hanimface
