#pragma once
/// \file The built-in procedural head: a closed, parted face mesh of the paper's size with analytic
/// expression shapes, so that every stage of the pipeline can run and be tested without downloaded data.
///
/// Conventions (the whole project's): centimetres, Y up, the face looks toward +Z, the subject's left
/// is +X, origin near the centre of the head. Shape names ending in _L act on the subject's left (+X).

#include "hanimface/mesh/blendshapes.hpp"

#include <string>
#include <utility>
#include <vector>

namespace hanimface {

/// Knobs of the procedural head. The defaults reproduce the paper's model size.
struct HeadOptions {
  /// Rows of the skin grid from crown to neck; the grid has about 1.8 times as many columns. 112 gives
  /// about 24,000 vertices, close to the 23,725 of the paper's model. Valid range 32..400.
  int resolution = 112;
  /// Gap between the lips at rest, cm. The lips must not touch, or the mouth rim would be degenerate.
  double lip_gap = 0.05;
  /// Height of the eye opening (palpebral fissure) at rest, cm.
  double eye_opening = 0.95;
  /// Rotation of the lower jaw at full jawOpen, degrees.
  double jaw_open_degrees = 16.0;
  /// Fill Mesh::C with skin, lip, brow, eye, teeth and tongue colours, so that previews read as a face.
  bool colors = true;
  /// Identity: the proportions of another face of the same generator (1 = the default face; each
  /// within 0.7..1.4). The head and every expression shape are bent by one smooth map of space, so
  /// that the shapes stay the exact ground truth of the face they make (retargeting is judged so).
  double face_width = 1.0;     ///< the head's width
  double jaw_length = 1.0;     ///< the height of the head below the mouth line
  double nose_size = 1.0;      ///< the nose's size about its base
  double lip_thickness = 1.0;  ///< the lips' height about the mouth line
  double eye_spacing = 1.0;    ///< the distance between the eyes (eyes and lids move apart, the nose bridge widens)
};

/// A contiguous range of vertices that forms one part of the head.
struct HeadPart {
  std::string name;
  int first_vertex = 0;
  int vertex_count = 0;
};

/// The head mesh with its expressions, parts and anatomical landmarks.
struct ProceduralHead {
  /// shapes.neutral is the triangulated head (polygons, parts and colours kept); shapes.names and
  /// shapes.deltas are the expressions in ARKit style (jawOpen, eyeBlink_L, ...).
  BlendshapeSet shapes;
  /// "skin", "eyeball_left", "eyeball_right", "teeth_upper", "teeth_lower", "tongue", in vertex order,
  /// covering all vertices. The polygons of each carry the same name as PolygonPart::group.
  std::vector<HeadPart> parts;
  /// Named vertices: anthropometric points on the skin ("pronasale", "l_exocanthion", ...) and the
  /// front pole of each eyeball ("l_eyeball_front"). l_ and r_ are the subject's left and right.
  std::vector<std::pair<std::string, int>> landmarks;

  /// Vertex index of a landmark, -1 when absent.
  int landmark(const std::string& name) const;
  /// The part of that name, or nullptr.
  const HeadPart* part(const std::string& name) const;
};

/// `base` with the proportions of the head's second identity, the one `hanimface demo` retargets
/// onto: face width 1.1, jaw length 1.2, nose size 1.2, lip thickness 1.3, eye spacing 1.1.
HeadOptions second_identity(HeadOptions base = {});

/// Build the head. Deterministic: the same options always give the same mesh, bit for bit.
/// Throws Error when an option is out of range.
ProceduralHead make_procedural_head(const HeadOptions& options = {});

/// A short animation that mixes the expressions with smooth weight curves: raised-cosine bumps that
/// overlap in time, left and right sides at different times, every shape of the head used. Times are
/// k / fps. Throws Error when frames < 1 or fps <= 0.
WeightCurves procedural_head_curves(const ProceduralHead& head, int frames = 120, double fps = 30.0);

}  // namespace hanimface
