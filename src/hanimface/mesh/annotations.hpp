#pragma once
/// \file What a face carries beside its mesh: per-vertex region labels and named feature points
/// (their files are read and written by io/annotations.hpp).

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace hanimface {

/// Per-vertex region labels as a segmentation writes them.
struct RegionLabels {
  int loe = 0;                            ///< level of expression detail, 0 when absent
  std::string method;                     ///< how the labels were made, "" when absent
  Eigen::VectorXi labels;                 ///< #V region index per vertex, -1 = none
  std::vector<std::string> region_names;  ///< index = label
  std::vector<int> feature_vertices;      ///< per region, -1 when absent
  int num_regions() const { return static_cast<int>(region_names.size()); }
};

/// Named feature points on a mesh.
struct FeaturePoints {
  int loe = 0;
  int mesh_vertices = -1;          ///< vertex count of the mesh they were placed on, -1 = unknown
  std::string mesh_hash;           ///< hex position_hash of that mesh, "" = unknown
  std::vector<std::string> names;  ///< the region each point belongs to
  std::vector<int> vertices;       ///< vertex index per point
  Eigen::MatrixXd positions;       ///< #P by 3
  int size() const { return static_cast<int>(names.size()); }
};

/// The hash string the feature-points file records for `V`: position_hash as 16 hex digits.
std::string position_hash_hex(const Eigen::MatrixXd& V);

/// True when the points record no hash or the hash of `mesh`'s positions (a mismatch with a
/// matching vertex count is worth a warning, not an error: the mesh may just have been moved).
bool points_hash_matches(const FeaturePoints& points, const Mesh& mesh);

}  // namespace hanimface
