#pragma once
/// \file Merging coincident vertices of split meshes (the Web3D LOE 1 models store each region as
/// its own mesh) while keeping the maps both ways.

#include "hanimface/mesh/mesh.hpp"

#include <vector>

namespace hanimface {

struct WeldOptions {
  /// Merge distance as a fraction of the bounding-box diagonal.
  double relative_tolerance = 1e-6;
  /// Only vertices on a mesh border (an edge used by one triangle) are merged. Split regions meet
  /// along their borders, so this keeps distinct interior vertices apart at larger tolerances.
  bool borders_only = false;
  /// Optional #V group per vertex (a region label): two vertices of the same group are never
  /// merged, even through a chain of others. Empty: no constraint.
  Eigen::VectorXi groups;
};

struct WeldResult {
  Mesh mesh;                            ///< welded mesh; each new vertex takes the position of its first old vertex
  Eigen::VectorXi old_to_new;           ///< #V_old
  std::vector<int> new_to_old_offsets;  ///< #V_new+1, CSR rows into new_to_old
  std::vector<int> new_to_old;          ///< old vertices of each new vertex, ascending
  int dropped_polygons = 0;             ///< polygons left with fewer than 3 distinct corners
  double tolerance = 0.0;               ///< the absolute distance used
};

/// Weld by position. Deterministic: new vertices are numbered in order of their first old vertex.
WeldResult weld(const Mesh& mesh, const WeldOptions& options = {});

}  // namespace hanimface
