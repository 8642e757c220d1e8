#pragma once
/// \file Overlay files drawn over a mesh: region labels, feature points and per-vertex values.
///
/// Labels JSON:
///   {"loe": 2, "method": "...", "labels": [0, 0, 1, -1, ...],
///    "regions": [{"name": "mouth", "feature_vertex": 123, ...}, ...]}
/// "labels" (one integer per vertex, -1 = no region) and "regions" (objects with a string "name")
/// are required; "loe" (integer), "method" (string) and each region's "feature_vertex" (integer)
/// are optional; other members are ignored.
///
/// Feature points JSON:
///   {"loe": 2, "mesh": {"vertices": 26719, "hash": "0123456789abcdef"},
///    "points": [{"region": "mouth", "vertex": 123, "position": [x, y, z]}, ...]}
/// "points" is required, each with a string "region", an integer "vertex" >= 0 and three finite
/// numbers "position"; "loe" and "mesh" are optional (both written by write_points_json).
///
/// Values text: one number per line; blank lines and lines starting with '#' are skipped.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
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

/// ParseError (file + byte for bad JSON, file + member path such as "labels[12]" otherwise) on
/// malformed input; labels must be integers in [-1, regions-1].
RegionLabels read_labels_json(const std::filesystem::path& path);

/// ParseError on malformed input (see the file comment for the format).
FeaturePoints read_points_json(const std::filesystem::path& path);

/// Write the feature-points format atomically (positions with full double precision). Error when
/// the names, vertices and positions disagree in count.
void write_points_json(const std::filesystem::path& path, const FeaturePoints& points);

/// One finite number per line; ParseError with the line number otherwise.
Eigen::VectorXd read_values_text(const std::filesystem::path& path);

/// The hash string the feature-points file records for `V`: position_hash as 16 hex digits.
std::string position_hash_hex(const Eigen::MatrixXd& V);

/// Checks against the mesh the overlay is drawn on; ParseError naming `file` on a count mismatch
/// or an out-of-range vertex index.
void check_labels(const RegionLabels& labels, const Mesh& mesh, const std::filesystem::path& file);
void check_points(const FeaturePoints& points, const Mesh& mesh, const std::filesystem::path& file);
void check_values(const Eigen::VectorXd& values, const Mesh& mesh, const std::filesystem::path& file);

/// True when the points record no hash or the hash of `mesh`'s positions (a mismatch with a
/// matching vertex count is worth a warning, not an error: the mesh may just have been moved).
bool points_hash_matches(const FeaturePoints& points, const Mesh& mesh);

}  // namespace hanimface
