#pragma once
/// \file The face an exporter writes (export_x3d, export_gltf): a mesh with its regions, feature
/// points, expressions and their animation, built from a blendshape set and weights here, or from
/// an encoded model and its tracks (expression/model_export.hpp).

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/mesh/rigid.hpp"

#include <optional>
#include <utility>
#include <vector>

namespace hanimface {

/// What is exported. Only `mesh` is required by glTF; X3D also requires `labels`.
struct ExportFace {
  Mesh mesh;
  /// #V labels into region_names, or empty. Region names that are catalog names (either spelling)
  /// of level `labels.loe` (0: the finest level that has all of them) also get the coarser levels:
  /// glTF writes them into its extras for an LOE switch, X3D needs catalog names.
  RegionLabels labels;
  std::optional<FeaturePoints> points;
  /// Shapes over `mesh` (deltas #shapes by 3#V; `neutral` is not used).
  std::optional<BlendshapeSet> expressions;
  /// Weights over time for (some of) the expressions; shapes without a curve stay at 0. Times
  /// should start at 0 for X3D (the TimeSensor's cycle is times.back() - times.front()).
  std::optional<WeightCurves> curves;
  /// Head pose per key of `curves` (world = R x + t), or empty. glTF writes it as the node's
  /// rotation and translation channels; X3D displacers cannot carry it (an Error when not the identity).
  std::vector<RigidPose> poses;
};

/// A blendshape set as a face: its neutral as the mesh, its shapes as the expressions, `curves`
/// as their animation.
ExportFace export_face_of_shapes(BlendshapeSet shapes, std::optional<WeightCurves> curves = {});

/// Every shape once, in turn: one second each (at least two frames), weight 0 -> 1 -> 0, so that a
/// player shows all of them (what the exporters animate when no weights are given).
WeightCurves each_shape_in_turn(const BlendshapeSet& set, double fps);

/// An animation of absolute frames (.pc2, glTF) as one shape per frame (frame minus the animation's rest
/// pose; `mesh` is the neutral), named `frame_0000` ..., each at weight 1 at its own time and 0 at the others: a
/// player's linear interpolation of the weights then blends neighbouring frames exactly as linear
/// interpolation of the positions would.
std::pair<BlendshapeSet, WeightCurves> frames_as_shapes(const Animation& anim, const Mesh& mesh);

}  // namespace hanimface
