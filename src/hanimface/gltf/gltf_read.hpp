#pragma once
/// \file Reading a glTF 2.0 (.gltf) or GLB (.glb) file as a blendshape set with its weight
/// animation (morph targets and a `weights` animation channel), through tinygltf.
///
/// Which meshes ("the face"): with GltfReadOptions::mesh_names, the mesh nodes of those names (node
/// or mesh name). Otherwise the head is the mesh node with morph targets that has the most
/// vertices, and the face is the head with every other mesh node whose targets share at least
/// half of the smaller one's names with it (an avatar's teeth and eyes repeat the head's targets,
/// its body and outfit do not); without targets anywhere, the largest mesh node. With no node,
/// mesh 0. A choice among several mesh nodes is stated in one warning line. The read meshes are
/// merged in node order into one mesh whose parts are named after the nodes, over the union of
/// their target names (the head's order first; a mesh without a target contributes zero deltas).
///
/// Placement: each node's world transform (its own and its ancestors' matrix or translation,
/// rotation, scale) is applied to the positions and, without the translation, to the deltas, so
/// the mesh comes in as its author saw it; a mirroring transform reverses the triangles' corner
/// order. A skinned node is posed as a viewer shows it at rest: each vertex by the weighted sum of
/// its joints' world transforms times their inverse bind matrices (JOINTS_0/1, WEIGHTS_0/1), its
/// deltas by that sum's linear part; the node's own transform is ignored (glTF 2.0 §3.7.3).
///
/// Primitives: mode TRIANGLES (or unset), TRIANGLE_STRIP and TRIANGLE_FAN are merged, in order,
/// by offsetting vertex indices (glTF vertices are per primitive, so no vertex is shared between
/// primitives); points and lines are skipped. Each primitive becomes a PolygonPart with object =
/// node name, group = mesh name, material = material name (equal parts are shared). POSITION
/// (VEC3, float or normalized/quantized integer components as KHR_mesh_quantization allows, sparse
/// accessors included) is required; bufferViews compressed with EXT_meshopt_compression (any mode
/// and filter) are decoded with meshoptimizer; TEXCOORD_0 becomes per-vertex UVs (poly_uv equals poly_vertices) converted to the
/// OBJ convention v' = 1 - v (glTF has its origin at the top left); primitives without TEXCOORD_0
/// get UV (0, 0) when another primitive has UVs. NORMAL and other attributes are ignored.
///
/// Morph targets: every triangle primitive must have the same number of targets; a target without
/// POSITION contributes zero deltas. Names come from mesh.extras.targetNames (falling back to
/// primitive-level extras.targetNames); a missing, empty or duplicate name becomes "target_<i>".
///
/// Targets that move no vertex (a head's tongueOut whose tongue is in another mesh that was not
/// read) are dropped with a warning line naming them.
///
/// Default weights (the node's `weights`, else the mesh's) that are not zero are a pose: the
/// neutral is that pose (positions plus the weighted deltas) and the curves are taken relative to
/// it, so the frames are those a player shows; an export with weights mapped into [0, 1] keeps its
/// rest pose there (docs/gltf.md).
///
/// Weight animation: the first animation (in file order) with a channel of path "weights" that
/// targets a read node (the head's first); the first such channel of that animation is used. times = the sampler
/// input, one curve row per key as given (LINEAR and STEP), for CUBICSPLINE the value element of
/// each (in-tangent, value, out-tangent) triple. fps = (#keys - 1) / duration, rounded to an
/// integer when within 1e-3 of one, 30 when there are fewer than 2 keys.
///
/// Errors: IoError when the file cannot be read; ParseError naming the file (with tinygltf's error
/// and warning text when tinygltf rejects the file) for an unknown extension, invalid JSON or GLB,
/// a required KHR_draco_mesh_compression, meshopt data that does not decode or whose sizes disagree,
/// a node transform that is singular, not finite or part of a cycle of ancestors,
/// no mesh, no triangle primitive, accessors or buffer views out of range of their buffers,
/// wrong accessor types, index out of range, index counts not a multiple of 3, morph-target count
/// or size mismatches, non-finite positions, deltas, UVs, times or weights, times that decrease,
/// and a weights output whose count is not #keys * #targets (x3 for CUBICSPLINE).

#include "hanimface/mesh/blendshapes.hpp"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hanimface {

struct GltfReadOptions {
  /// Mesh nodes to read, by node name or mesh name (every node that matches); empty: the face.
  std::vector<std::string> mesh_names;
  /// Report the choice of meshes and the dropped targets through warn().
  bool report = true;
};

/// A node with a mesh, as the file has it.
struct GltfMeshNode {
  int node = -1;  ///< -1: mesh 0 of a file whose nodes have no mesh
  int mesh = 0;
  std::string name;       ///< node name, else mesh name, else "node N"
  std::string mesh_name;  ///< the mesh's own name
  size_t vertices = 0;    ///< over its triangle primitives
  std::vector<std::string> target_names;
  bool skinned = false;
  bool read = false;  ///< part of the mesh that was read
  bool head = false;  ///< the mesh whose targets lead (first in the target order)
};

struct GltfScene {
  BlendshapeSet shapes;                    ///< neutral = the merged mesh; one shape per morph target
  std::optional<WeightCurves> curves;      ///< the weights animation of the head's (or a read) node, if any
  std::vector<GltfMeshNode> mesh_nodes;    ///< every mesh node of the file, in node order
  std::string choice;                      ///< the choice of meshes the file left open, or empty
  std::vector<std::string> empty_targets;  ///< targets dropped because they move nothing
};

/// Read a .gltf (external or embedded buffers) or .glb file, chosen by extension.
GltfScene read_gltf(const std::filesystem::path& path, const GltfReadOptions& options = {});

/// evaluate_blendshapes(shapes, *curves) when there are curves, else one frame per target at
/// weight 1 (shapes_as_frames).
Animation gltf_animation(const GltfScene& scene);

}  // namespace hanimface
