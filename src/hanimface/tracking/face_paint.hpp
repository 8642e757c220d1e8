#pragma once
/// \file Colours that make a render read as a face to a face tracker. MediaPipe's models were
/// trained on photographs: skin tone, red lips, dark brows, irises and pupils. A gray head with
/// blank eyes (ICT-FaceKit's eye occlusion shell drawn opaque over its irises) is a face it
/// half-sees, and its eyelids and lip edges are the landmarks it places worst on such renders.
///
/// The paint is fixed per vertex, like a texture: it moves with the surface and carries nothing of
/// a frame's motion that a camera could not see.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace hanimface {

using VertexColors = Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 4, Eigen::RowMajor>;

/// Surface colours for the tracker's renders (#V by 4 RGBA, RenderLayers::colors):
/// - the mesh's own vertex colours when it has them (the procedural head);
/// - else by part (OBJ group or material, matched by name): iris with a dark pupil at its centre,
///   sclera, eyelashes, teeth, gums and tongue; eye occlusion, eye blend and tear film get alpha 0
///   (not drawn, as a renderer would blend them away);
/// - and by catalog region, the feature points (`names`: region names, `vertices`) partitioning
///   the surface by edge-length distance: vermilion lips, eyebrows, the mouth's lining;
/// - skin elsewhere.
/// Error when `names` and `vertices` differ in length or a vertex is out of range.
VertexColors face_paint(const Mesh& mesh, const std::vector<std::string>& names, const std::vector<int>& vertices);

/// A name for what face_paint draws, kept in landmark maps and calibrations so that one made from
/// renders of another look is recognised as stale.
const std::string& face_paint_version();

}  // namespace hanimface
