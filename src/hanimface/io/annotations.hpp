#pragma once
/// \file Overlay files drawn over a mesh: region labels, feature points and per-vertex values
/// (the types are in mesh/annotations.hpp).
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

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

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

/// Checks against the mesh the overlay is drawn on; ParseError naming `file` on a count mismatch
/// or an out-of-range vertex index.
void check_labels(const RegionLabels& labels, const Mesh& mesh, const std::filesystem::path& file);
void check_points(const FeaturePoints& points, const Mesh& mesh, const std::filesystem::path& file);
void check_values(const Eigen::VectorXd& values, const Mesh& mesh, const std::filesystem::path& file);

/// Write a labels JSON (the format read_labels_json reads) atomically:
/// `{"loe", "method", "labels": [#V], "regions": [{"name", "feature_vertex", "size", "neighbors",
/// "boundary_vertices"}]}`, with sizes, neighbours and boundaries computed on `mesh`.
void write_labels_json(const std::filesystem::path& path, const Mesh& mesh, const Eigen::VectorXi& labels,
                       const std::vector<std::string>& region_names, const std::vector<int>& feature_vertices, int loe,
                       const std::string& method);

}  // namespace hanimface
