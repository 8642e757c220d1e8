#pragma once
/// \file An encoded model as a face the exporters write: its decoder's columns as shapes driven by
/// the tracks (docs/gltf.md, docs/x3d-export.md).

#include "hanimface/expression/codec.hpp"
#include "hanimface/io/export_face.hpp"
#include "hanimface/mesh/annotations.hpp"

namespace hanimface {

/// An encoded model as a face to export: the rest mesh, the region of every vertex (from the decoder's
/// blocks; -1 for the vertices no block holds), the feature points, decoder_columns() as the
/// morph targets and tracks_as_weights() of the tracks as their curves (time = frame / fps). Head
/// motion in the tracks becomes `poses` (the weights are taken in the head frame), so a player
/// reproduces decode() exactly.
ExportFace export_face_of_model(const FaceModel& model, const Tracks& tracks, double fps);

/// The regions of the decoder's blocks as labels (LOE and names of the model).
RegionLabels model_region_labels(const FaceModel& model);

/// The model's feature points (vertex and rest position per region).
FeaturePoints model_feature_points(const FaceModel& model);

}  // namespace hanimface
