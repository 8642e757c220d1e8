#pragma once
/// \file 3D mean value coordinates (Ju, Schaefer, Warren, "Mean value coordinates for closed
/// triangular meshes", SIGGRAPH 2005) and the closed cages hanimface builds around open face regions.

#include <Eigen/Core>

#include <vector>

namespace hanimface {

/// Mean value coordinates of point `x` with respect to the closed, consistently oriented triangle
/// cage (`cage_V` #C by 3, `cage_F` #T by 3). The weights sum to one and reproduce linear functions:
/// sum_j w_j cage_V.row(j) == x for every x not on a degenerate part of the cage (inside or
/// outside). A point on a cage vertex gets that vertex; on a cage triangle, its barycentric weights.
Eigen::VectorXd mean_value_coordinates(const Eigen::Vector3d& x, const Eigen::MatrixXd& cage_V, const Eigen::MatrixXi& cage_F);

/// A closed cage around an open surface patch: the patch's border loops, a cone from an apex to
/// every loop and a flat fan cap over every loop from the loop's centroid.
///
/// The cage vertices are the loop vertices (`loop_vertices`, mesh indices), then the apex, then one
/// centroid per loop. Centroids are linear in their loop's vertices, so coordinates on the cage fold
/// back onto loop vertices and the apex exactly (`fold`), which keeps linear precision.
struct RegionCage {
  std::vector<int> loop_vertices;  ///< mesh vertex per cage vertex 0..#L-1
  Eigen::MatrixXd V;               ///< #L+1+#loops by 3 cage positions
  Eigen::MatrixXi F;               ///< cage triangles
  /// (#L+1) by (#L+1+#loops): weights on loop vertices and the apex for every cage vertex.
  Eigen::MatrixXd fold;
  int apex() const { return static_cast<int>(loop_vertices.size()); }
};

/// Build the cage for border loops (each a cycle of mesh vertex indices, in the patch's boundary
/// orientation) of a patch whose representative point is `apex` (rest position). Loops with fewer
/// than three vertices are skipped.
RegionCage make_region_cage(const Eigen::MatrixXd& V, const std::vector<std::vector<int>>& loops, const Eigen::Vector3d& apex);

}  // namespace hanimface
