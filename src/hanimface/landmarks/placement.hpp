#pragma once
/// \file Placing one feature point per catalog region (docs/landmarks.md).
///
/// LOE 3 (122 regions) is placed by a table of recipes, one line per region: a vertex set (skin,
/// ear, iris, sclera, a group of teeth, the tongue), a target point computed from anatomical
/// anchors (landmarks of the mesh: eye corners, lid margins, brows, nose, lips, chin, jaw, ears,
/// and points derived from them), and a rule that turns the target into a vertex (the anchor's own
/// vertex, the nearest vertex, the outermost vertex along a line through the target, the extreme
/// vertex in a direction, the occlusal vertex of a tooth group). The table is written for the
/// left (+X) and midline regions; the right ones are their mirror images.
///
/// LOE 2 and LOE 1 come from LOE 3 by one generic rule: partition the mesh by expansion from the
/// LOE 3 points, merge the labels into the coarser regions (coarsening_map), then take per region
/// the vertex nearest to its area-weighted centroid (points_from_labels). The same rule places the
/// points of any labelled mesh, e.g. the Web3D LOE 1 Jin model (one segment per region).

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/procedural/head.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>
#include <vector>

namespace hanimface {

/// Meshes with a built-in LOE 3 recipe table.
enum class PlacementPreset {
  IctFaceKit,      ///< ICT-FaceKit topology (26,719 vertices, any identity), landmarks from its README
  ProceduralHead,  ///< the embedded procedural head (make_procedural_head() with default options)
};
/// "ict-facekit" or "procedural-head"; Error listing both otherwise.
PlacementPreset parse_placement_preset(const std::string& name);
std::string preset_name(PlacementPreset preset);

/// The preset a mesh is made for: IctFaceKit for 26,719 vertices with UVs (ICT-FaceKit's topology,
/// any identity), ProceduralHead for the default procedural head (same position hash); none otherwise.
std::optional<PlacementPreset> detect_placement_preset(const Mesh& mesh);

/// LOE 3 feature vertices (122, catalog order) of a mesh with the ICT-FaceKit topology (vertex
/// order as in ICT-FaceKit's generic_neutral_mesh.obj, with its UVs: the tongue is told from the
/// gums by its texture chart). Error when the vertex count is not 26,719 or UVs are missing.
std::vector<int> place_ict_facekit_loe3(const Mesh& mesh);

/// LOE 3 feature vertices (122, catalog order) of a procedural head, from its named landmarks and
/// parts. Any HeadOptions work.
std::vector<int> place_procedural_head_loe3(const ProceduralHead& head);

/// Per region 0..num_regions-1: the vertex labelled with that region nearest to the region's
/// area-weighted centroid (a vertex weighs a third of the area of the triangles around it; a
/// region of zero area falls back to the plain mean). The centroid may lie in empty space (all
/// the upper teeth) and a region may have several components: the nearest vertex of the region is
/// taken either way; ties go to the smaller vertex index. `labels` is #V, -1 = no region.
/// Error when the label count differs from the vertex count, a label is out of range, or a region
/// has no vertex.
std::vector<int> points_from_labels(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions);

/// The feature vertices of `loe` (1, 2 or 3) from the 122 LOE 3 vertices: `loe3` itself for
/// LOE 3; otherwise expansion from `loe3` (PartitionMethod::Expand, components without a point
/// join the nearest region), labels coarsened with coarsening_map(3, loe), then points_from_labels
/// over the vertices where `eligible` is true (all when empty; ICT-FaceKit excludes its mouth and
/// eye sockets, lashes and eye overlays, so that no coarse point lands inside the mouth or an orbit).
std::vector<int> coarsen_feature_vertices(const Mesh& mesh, const std::vector<int>& loe3, int loe,
                                          const std::vector<bool>& eligible = {});

/// Feature points of a preset at `loe`, ready for write_points_json. For ProceduralHead the mesh
/// must be the default procedural head (same vertex count and position hash; Error otherwise).
FeaturePoints place_feature_points(const Mesh& mesh, PlacementPreset preset, int loe);

/// Feature points from a region labelling (the centroid rule on every region): `labels.region_names`
/// are catalog names of level `loe` (either spelling) and must cover every region of that level;
/// names that are not regions of the level are an Error, as is a region without vertices.
FeaturePoints feature_points_from_labels(const Mesh& mesh, const RegionLabels& labels, int loe);

}  // namespace hanimface
