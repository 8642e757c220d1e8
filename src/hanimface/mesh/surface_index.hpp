#pragma once
/// \file Nearest vertices and closest surface points of a triangle mesh, through a k-d tree
/// (nanoflann) over the vertices that triangles use: microseconds a query on a face mesh.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace hanimface {

/// Closest point of triangle abc to p (Ericson, Real-Time Collision Detection §5.1.5); `bary`, when
/// given, receives its barycentric coordinates (weights of a, b, c).
Eigen::Vector3d closest_point_on_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                          const Eigen::Vector3d& c, Eigen::Vector3d* bary = nullptr);

/// A point on a mesh's surface: its triangle, the barycentric coordinates of the point in it and
/// the point itself.
struct SurfacePoint {
  int triangle = -1;
  Eigen::Vector3d bary = Eigen::Vector3d::Zero();
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
};

class SurfaceIndex {
 public:
  /// Over the triangles F (#F by 3) at positions V (#V by 3), both copied; with `triangles`
  /// non-empty (#F), only those marked non-zero are surface (and only their vertices are found).
  SurfaceIndex(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const std::vector<char>& triangles = {});
  explicit SurfaceIndex(const Mesh& mesh) : SurfaceIndex(mesh.V, mesh.F) {}
  ~SurfaceIndex();
  SurfaceIndex(SurfaceIndex&&) noexcept;
  SurfaceIndex& operator=(SurfaceIndex&&) noexcept;

  /// The vertices the surface triangles use (the only ones nearest() returns), ascending. All
  /// vertices when no triangle is given at all.
  const std::vector<Eigen::Index>& surface_vertices() const;
  bool empty() const { return surface_vertices().empty(); }
  /// The k nearest surface vertices (fewer when there are fewer), nearest first; squared distances in d2.
  int nearest(const Eigen::Vector3d& p, int k, Eigen::Index* out, double* d2) const;
  /// Closest point on the surface triangles around the 4 nearest surface vertices (the exact closest
  /// point wherever the mesh is not much coarser in places than in others). Triangle -1 on an
  /// empty surface.
  SurfacePoint closest(const Eigen::Vector3d& p) const;
  /// Unit normal of a triangle by its winding (zero for a degenerate one, or f < 0).
  Eigen::Vector3d normal(int f) const;
  const Eigen::MatrixXd& positions() const;
  const Eigen::MatrixXi& triangles() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hanimface
