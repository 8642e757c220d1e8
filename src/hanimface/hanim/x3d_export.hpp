#pragma once
/// \file Writing a facial model as an H-Anim (ISO/IEC 19774) humanoid in X3D 4.0 XML: the mesh
/// split into one HAnimSegment per region (the Web3D LOE 1 layout) or one shared skin, feature
/// points as HAnimSites, expressions as HAnimDisplacers, and their animation as a TimeSensor
/// driving one ScalarInterpolator per expression, ROUTEd to the displacer weights.
///
/// The file also carries a `MetadataSet name="hanimface"` on the humanoid, the segments and the
/// sites (vertex indices, polygon order, per-vertex regions), so that import_x3d gives back the
/// exact mesh, labels and points; any X3D browser simply ignores the metadata (docs/x3d-export.md).

#include "hanimface/io/export_face.hpp"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hanimface {

enum class X3dLayout {
  Segments,  ///< one HAnimSegment per region, each with its own Coordinate and IndexedFaceSet
  Skin,      ///< one mesh in HAnimHumanoid skinCoord/skin, displacers on the skullbase joint
};

/// "segments" or "skin"; Error listing both otherwise.
X3dLayout parse_x3d_layout(const std::string& name);

struct X3dExportOptions {
  X3dLayout layout = X3dLayout::Segments;
  std::string humanoid_name = "face";  ///< HAnimHumanoid name (an XML-safe DEF is derived from it)
  /// Extra HAnimHumanoid info entries, `key=value` (authorName=..., copyright=...).
  std::vector<std::string> info;
  /// Segments layout: write `<Coordinate USE=... containerField="coord"/>` in every segment that
  /// has displacers. H-Anim needs it (the displacers index HAnimSegment.coord, and X_ITE applies
  /// segment displacers only then), but both X3D 4.0 XML Schema revisions reject a Coordinate child
  /// of HAnimSegment (a known schema gap); false gives a schema-valid file whose segment
  /// displacers a browser does not play.
  bool segment_coord = true;
  /// Displacements whose three components are all at most this in magnitude are not listed (0:
  /// list every vertex a shape moves at all, so the file reproduces the shapes exactly).
  float min_displacement = 0.0f;
  /// A Viewpoint and NavigationInfo framing the face from the front (+Z).
  bool viewpoint = true;
  /// TimeSensor loop.
  bool loop = true;
};

/// Counts of what was written, for the CLI and the tests.
struct X3dExportStats {
  int segments = 0;
  int joints = 0;
  int sites = 0;
  int displacers = 0;
  long long displaced_vertices = 0;  ///< coordIndex entries over all displacers
  int interpolators = 0;
  size_t bytes = 0;
};

/// Write `face` to `path` atomically. Numbers are written in the shortest form that reads back as
/// the same float (positions, displacements, weights are X3D single precision), so importing the
/// file gives float(V) exactly. Throws Error naming what is wrong for: no vertices, a non-finite
/// position, a polygon corner out of range, a label count different from the vertex count, a
/// label out of range, a region name that is not a catalog region, a point out of range or with an
/// unknown region, shapes whose delta width is not 3#V, a non-finite delta or weight, curves
/// naming an unknown shape, curve weights not #times by #names, times that decrease, or a head pose
/// other than the identity (displacers cannot carry head motion).
X3dExportStats export_x3d(const std::filesystem::path& path, const ExportFace& face, const X3dExportOptions& options = {});

/// The document as text (what export_x3d writes).
std::string x3d_document(const ExportFace& face, const X3dExportOptions& options = {}, X3dExportStats* stats = nullptr);

}  // namespace hanimface
