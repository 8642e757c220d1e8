#pragma once
/// \file Reading a glTF 2.0 (.gltf) or GLB (.glb) file as a blendshape set with its weight
/// animation (morph targets and a `weights` animation channel), through tinygltf.
///
/// Which mesh: the mesh of the first node (in node order) whose mesh has morph targets; when no
/// such node exists, the mesh of the first node that has a mesh; when no node has a mesh, mesh 0
/// (then there is no animation). The node's world transform (its own and its ancestors' matrix or
/// translation, rotation, scale) is applied to the positions and, without the translation, to the
/// morph-target deltas, so the mesh comes in as its author saw it; a mirroring transform reverses
/// the triangles' corner order. A skinned node's transform is not applied (as glTF says).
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
/// Default weights (the node's `weights`, else the mesh's) that are not zero are a pose: the
/// neutral is that pose (positions plus the weighted deltas) and the curves are taken relative to
/// it, so the frames are those a player shows; an export with weights mapped into [0, 1] keeps its
/// rest pose there (docs/gltf.md).
///
/// Weight animation: the first animation (in file order) with a channel of path "weights" that
/// targets the chosen node; the first such channel of that animation is used. times = the sampler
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

namespace hanimface {

struct GltfScene {
  BlendshapeSet shapes;                ///< neutral = the merged mesh; one shape per morph target
  std::optional<WeightCurves> curves;  ///< the weights animation of that mesh's node, if any
};

/// Read a .gltf (external or embedded buffers) or .glb file, chosen by extension.
GltfScene read_gltf(const std::filesystem::path& path);

/// evaluate_blendshapes(shapes, *curves) when there are curves, else one frame per target at
/// weight 1 (shapes_as_frames).
Animation gltf_animation(const GltfScene& scene);

}  // namespace hanimface
