#pragma once
/// \file Reading H-Anim (ISO/IEC 19774) humanoids from X3D XML: the Web3D LOE 1 facial models
/// ("Jin", one HAnimSegment with its own Coordinate per facial region) and humanoids with a shared
/// skin (HAnimHumanoid skinCoord + skin). Regions are mapped to the LOE 1 catalog, the split region
/// meshes are welded along their borders, HAnimDisplacers become blendshapes and the
/// TimeSensor → ScalarInterpolator → displacer weight ROUTEs become weight curves.

#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hanimface {

struct X3dImportOptions {
  /// Weld distance as a fraction of the bounding-box diagonal. Only mesh-border vertices of
  /// different segments are merged. Measured on JinJawDrop.x3d (docs/jin-import.md): every real
  /// border pair lies within 1.5e-4 of the diagonal, so 1e-3 stitches the face completely, while
  /// 3e-3 also joins the teeth and the tongue through 5 pairs 0.07-0.198 apart.
  double weld_tolerance = 1e-3;
  /// Weld the segments into one mesh; false keeps the plain concatenation (unwelded_to_welded is
  /// then the identity).
  bool weld = true;
  /// A defect local to one node (a coordIndex or texCoordIndex past its points, a displacer index
  /// past its coordinates, a displacer without coordinates, displacements not matching their
  /// indices) is a ParseError. False (the default): that polygon, those texture coordinates,
  /// those displacer values or that displacer are dropped, with a warning naming the line and what
  /// was dropped.
  bool strict = false;
};

/// One HAnimSegment of the file, in document order (segments without geometry included).
struct X3dSegment {
  std::string name;      ///< the `name` field as in the file (the DEF when `name` is empty)
  std::string region;    ///< LOE 1 catalog name (original spelling) it maps to, empty if none
  int first_vertex = 0;  ///< first vertex in the UNWELDED concatenation
  int vertex_count = 0;  ///< vertices of the segment's geometry (0 for an empty segment)
};

/// One HAnimSite: its origin in scene coordinates and the nearest welded vertex.
struct X3dSite {
  std::string name;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  int vertex = -1;  ///< nearest welded vertex (the recorded one in a hanimface file), -1 when the mesh is empty
  /// Catalog name (level X3dImport::loe) when the site is named `<region hanim name>_pt`, else "".
  std::string region;
};

/// Everything read from one X3D file.
struct X3dImport {
  /// Welded mesh of all segments' (and the humanoid skin's) IndexedFaceSet / IndexedTriangleSet
  /// polygons, positions in scene coordinates (Transform, HAnimJoint and HAnimHumanoid transforms
  /// applied). `parts` holds one part per segment (object = segment name, group = region) and
  /// `poly_part` the part of every polygon; UVs are kept when every geometry has them.
  Mesh mesh;
  /// #V (welded): region index into region_names per vertex, -1 for none. In a file without
  /// hanimface metadata the regions are the LOE 1 catalog (catalog order), and a vertex welded from
  /// several regions takes the region of its smallest segment (fewest vertices; ties: file order),
  /// so that small all-border regions such as the lip corners keep vertices.
  Eigen::VectorXi labels;
  /// The names labels index: the 43 LOE 1 catalog names, or the names a hanimface file records.
  std::vector<std::string> region_names;
  /// Level of expression detail of region_names (1 unless a hanimface file records another).
  int loe = 1;
  /// True when the file carries export_x3d's metadata (MetadataSet name="hanimface"): the mesh is
  /// then rebuilt exactly as exported (vertex and polygon order, copies joined by index, no weld),
  /// with the recorded labels, site vertices and expression and curve order.
  bool exact = false;
  std::vector<X3dSegment> segments;
  std::vector<X3dSite> sites;
  /// neutral = mesh. One shape per displacer set: displacers are grouped by their `name` with the
  /// owning segment's name as prefix removed (`chin_morphinterpolator` → `morphinterpolator`) and by
  /// the ScalarInterpolator that drives them. The set's name is that stripped name, unless it is an
  /// exporter's generic one (`morphinterpolator`, `displacer`, empty): then the driving
  /// interpolator's DEF without the `_`-ended prefix all interpolators share
  /// (`AnimationAdapter_JinBlink` → `JinBlink`), or, for a file with one expression, the file's
  /// name (`JinJawDrop.x3d` → `JinJawDrop`). Names left equal get `@<interpolator>` appended. A
  /// shape's delta is the displacements at weight 1, transformed like the coordinates they
  /// displace; where several displaced copies weld into one vertex, their displacements are
  /// averaged.
  BlendshapeSet expressions;
  /// When a TimeSensor drives ScalarInterpolators that drive displacer weights: one curve per such
  /// shape, sampled at the union of the interpolators' keys times cycleInterval (seconds), values
  /// linearly interpolated. Empty optional when nothing is animated.
  std::optional<WeightCurves> curves;
  /// Exporter glitches and repairs (glitch segment names, disagreeing displacements, ignored nodes).
  std::vector<std::string> warnings;
  /// #V unwelded: the welded vertex of each concatenated segment vertex (segments in file order,
  /// then the humanoid skin).
  Eigen::VectorXi unwelded_to_welded;
  /// Connected components of the welded mesh (polygon edges).
  int components = 0;
};

/// Read an X3D (3.x or 4.0, XML encoding) file with one HAnimHumanoid. The humanoid may sit in the
/// Scene or inside LayerSet, Layer, Group, StaticGroup, Transform, Switch, Collision, Anchor, LOD
/// or Billboard nodes; when the file has none, the first `Inline` whose url names an .x3d file in
/// the same folder that has one is read instead (its Transforms applied).
///
/// A file written by export_x3d (its humanoid has a `MetadataSet name="hanimface"`) is read back
/// exactly: the recorded vertex indices of every segment's (or the skin's) points, polygon order,
/// regions, site vertices, expression and curve order; ParseError when that metadata disagrees with
/// the geometry (a vertex without an owner, a polygon given twice, counts that do not match).
///
/// Segment names map to the LOE 1 catalog by the `name` field (case-insensitive; a `hanim_` prefix
/// and the DEF are tried as well). Segments with geometry whose name is not a catalog region are
/// repaired and reported in `warnings`: a name with a copy suffix (`left_upper_vermillion_lip001`)
/// lying on the mirror side of its base region maps to the mirror region when that one has no
/// geometry; a remaining unmatched segment maps to the only catalog region without geometry (the
/// `__0`, `__2`, `__4` segments carrying Right_lower_vermillion_lip); `hair` maps to Occipital_scalp;
/// anything else takes the region of the nearest labelled vertices.
///
/// Throws ParseError (file and line) for malformed XML, a missing Scene or HAnimHumanoid, a
/// non-number or NaN/Inf in a numeric field, a vector field whose count is not a multiple of its
/// size, and an unresolved USE; with `options.strict` also for the local defects listed there
/// (else they are dropped with a warning); IoError when the file cannot be read.
X3dImport import_x3d(const std::filesystem::path& path, const X3dImportOptions& options = {});

}  // namespace hanimface
