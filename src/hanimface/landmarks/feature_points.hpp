#pragma once
/// \file Feature-point files checked against the region catalog and the mesh they belong to.

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

/// What check_feature_points found: errors make the file unusable; warnings do not.
struct FeaturePointReport {
  std::vector<std::string> errors;
  std::vector<std::string> warnings;
  bool ok() const { return errors.empty(); }
};

/// Check `points` (read from `file`) against the catalog level `loe` (0: the file's own level) and
/// `mesh`: the level is 1, 2 or 3; every region of the level is present exactly once (by either
/// spelling) and nothing else; no vertex is used twice; indices are in range; the recorded
/// position equals the vertex position (to 1e-6 of the diagonal); the vertex count and the
/// position hash match the mesh. A hash mismatch with a matching vertex count is an error unless
/// `force`, then a warning.
FeaturePointReport check_feature_points(const FeaturePoints& points, const Mesh& mesh, int loe, bool force,
                                        const std::filesystem::path& file);

/// Put the points in catalog order of their level, names in the catalog spelling. Error when a
/// region is missing or unknown (run check_feature_points first for the full list).
FeaturePoints to_catalog_order(const FeaturePoints& points, int loe, const std::filesystem::path& file);

/// Feature points for `mesh` at `loe` from one vertex per catalog region (catalog order), with the
/// positions and the mesh's vertex count and hash filled in.
FeaturePoints make_feature_points(const Mesh& mesh, int loe, const std::vector<int>& vertices);

}  // namespace hanimface
