#include "hanimface/expression/mvc.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace hanimface {

Eigen::VectorXd mean_value_coordinates(const Eigen::Vector3d& x, const Eigen::MatrixXd& cage_V, const Eigen::MatrixXi& cage_F) {
  const int n = static_cast<int>(cage_V.rows());
  Eigen::VectorXd w = Eigen::VectorXd::Zero(n);
  if (n == 0) return w;
  // Scale-free tolerances: the cage may be in millimetres or metres.
  const double scale = (cage_V.colwise().maxCoeff() - cage_V.colwise().minCoeff()).norm();
  const double eps_d = 1e-12 * std::max(scale, 1e-300);
  constexpr double eps = 1e-10;

  Eigen::VectorXd d(n);
  Eigen::MatrixXd u(n, 3);
  for (int j = 0; j < n; ++j) {
    const Eigen::Vector3d r = cage_V.row(j).transpose() - x;
    d[j] = r.norm();
    if (d[j] < eps_d) {
      w[j] = 1.0;
      return w;
    }
    u.row(j) = r.transpose() / d[j];
  }

  for (int t = 0; t < cage_F.rows(); ++t) {
    const int id[3] = {cage_F(t, 0), cage_F(t, 1), cage_F(t, 2)};
    double theta[3], l[3];
    for (int i = 0; i < 3; ++i) {
      l[i] = (u.row(id[(i + 1) % 3]) - u.row(id[(i + 2) % 3])).norm();
      theta[i] = 2.0 * std::asin(std::min(1.0, l[i] / 2.0));
    }
    const double h = (theta[0] + theta[1] + theta[2]) / 2.0;
    if (std::numbers::pi - h < eps) {
      // x lies on this triangle: mean value coordinates degenerate to barycentric ones there.
      w.setZero();
      for (int i = 0; i < 3; ++i) w[id[i]] = std::sin(theta[i]) * d[id[(i + 2) % 3]] * d[id[(i + 1) % 3]];
      return w / w.sum();
    }
    double c[3], s[3];
    const Eigen::Vector3d u0 = u.row(id[0]), u1 = u.row(id[1]), u2 = u.row(id[2]);
    const double sign = u0.dot(u1.cross(u2)) < 0 ? -1.0 : 1.0;
    bool coplanar = false;
    for (int i = 0; i < 3; ++i) {
      c[i] = 2.0 * std::sin(h) * std::sin(h - theta[i]) / (std::sin(theta[(i + 1) % 3]) * std::sin(theta[(i + 2) % 3])) - 1.0;
      c[i] = std::clamp(c[i], -1.0, 1.0);
      s[i] = sign * std::sqrt(1.0 - c[i] * c[i]);
      if (std::abs(s[i]) <= eps || !std::isfinite(c[i])) coplanar = true;
    }
    // In the triangle's plane but outside it: the triangle subtends no solid angle.
    if (coplanar) continue;
    for (int i = 0; i < 3; ++i) {
      const int ip = (i + 1) % 3, im = (i + 2) % 3;
      w[id[i]] += (theta[i] - c[ip] * theta[im] - c[im] * theta[ip]) / (d[id[i]] * std::sin(theta[ip]) * s[im]);
    }
  }
  const double sum = w.sum();
  if (sum != 0.0 && std::isfinite(sum)) w /= sum;
  return w;
}

RegionCage make_region_cage(const Eigen::MatrixXd& V, const std::vector<std::vector<int>>& loops, const Eigen::Vector3d& apex) {
  RegionCage cage;
  std::vector<const std::vector<int>*> used;
  for (const auto& loop : loops)
    if (loop.size() >= 3) used.push_back(&loop);
  for (const auto* loop : used) cage.loop_vertices.insert(cage.loop_vertices.end(), loop->begin(), loop->end());
  const int L = static_cast<int>(cage.loop_vertices.size());
  const int n = L + 1 + static_cast<int>(used.size());
  cage.V.resize(n, 3);
  for (int j = 0; j < L; ++j) cage.V.row(j) = V.row(cage.loop_vertices[j]);
  cage.V.row(L) = apex.transpose();
  cage.fold = Eigen::MatrixXd::Zero(L + 1, n);
  for (int j = 0; j <= L; ++j) cage.fold(j, j) = 1.0;

  std::vector<Eigen::Vector3i> tris;
  int first = 0;
  for (size_t k = 0; k < used.size(); ++k) {
    const int m = static_cast<int>(used[k]->size());
    const int centroid = L + 1 + static_cast<int>(k);
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int i = 0; i < m; ++i) c += cage.V.row(first + i).transpose();
    cage.V.row(centroid) = (c / m).transpose();
    for (int i = 0; i < m; ++i) {
      const int a = first + i, b = first + (i + 1) % m;
      // The cone and the cap use each loop edge in opposite directions: the cage is closed and
      // consistently oriented.
      tris.emplace_back(L, a, b);
      tris.emplace_back(centroid, b, a);
      cage.fold(first + i, centroid) = 1.0 / m;
    }
    first += m;
  }
  cage.F.resize(static_cast<int>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) cage.F.row(static_cast<int>(t)) = tris[t].transpose();
  return cage;
}

}  // namespace hanimface
