#pragma once
/// \file Blendshape sets on disk (a neutral OBJ and a folder of same-topology expression OBJs, the
/// ICT-FaceKit layout) and weight-curve CSV files that drive them.

#include "hanimface/mesh/blendshapes.hpp"

#include <filesystem>
#include <string_view>

namespace hanimface {

struct BlendshapeFolderOptions {
  /// The neutral mesh; empty: the folder's only `*neutral*.obj`.
  std::filesystem::path neutral;
  /// Shape names to load; empty: the `expressions` list of a `vertex_indices.json` in the folder
  /// (ICT-FaceKit), else every other .obj in the folder, sorted by name.
  std::vector<std::string> shapes;
  /// Parse the files on all cores.
  bool parallel = true;
};

/// The folder's only `*neutral*.obj`; Error when there is none or more than one.
std::filesystem::path find_neutral_mesh(const std::filesystem::path& folder);

/// Read a blendshape folder: the neutral mesh in full, each shape's positions, each shape's delta
/// = shape - neutral. Error naming the file on a missing neutral, a vertex or face count that
/// differs from the neutral's, or any OBJ parse error.
BlendshapeSet read_blendshape_folder(const std::filesystem::path& folder, const BlendshapeFolderOptions& options = {});

/// Write a blendshape set in the layout read_blendshape_folder reads back: `neutral.obj` and one
/// `<name>.obj` per shape (absolute positions), all over the neutral mesh's polygons.
void write_blendshape_folder(const std::filesystem::path& folder, const BlendshapeSet& set);

/// Read a weights CSV. Layouts:
/// - first column `frame` (frame numbers, times = frame / fps) or `time` (seconds), then one
///   column per shape name;
/// - the ARKit / Live Link Face layout: `Timecode` (HH:MM:SS:FF[.sss]), `BlendShapeCount`, then
///   the ARKit shape columns (`EyeBlinkLeft`, ...). The frame rate is the rows' own (the median
///   step between timecodes), so a 60 fps capture with every other row kept reads as 30 fps.
/// Rotation columns in any layout (`HeadYaw`, `HeadPitch`, `HeadRoll`, `LeftEyeYaw`, ...,
/// `RightEyeRoll`, case-insensitive) are radians and fill WeightCurves::head_rotation and
/// eye_rotation instead of shape curves.
/// ParseError "file:line N: ..." on a bad header, a row with the wrong number of cells, a cell that
/// is not a finite number, or non-increasing times.
WeightCurves read_weights_csv(const std::filesystem::path& path, double fps = 30.0);
WeightCurves parse_weights_csv(std::string_view text, const std::filesystem::path& name, double fps = 30.0);

struct WeightMatchOptions {
  /// A column that names no shape of the set is an error instead of a warning.
  bool strict = false;
};

/// The shapes of `set` a name means: the shape of that name; else those whose name is the same up
/// to case, `_`, ` ` and `-`, with `Left`/`Right` read as `L`/`R` (`EyeBlinkLeft` = `eyeBlink_L`);
/// else both sides of an unsided name the set splits (`BrowInnerUp` = `browInnerUp_L` and
/// `browInnerUp_R`). Empty when none.
std::vector<int> shapes_named(const BlendshapeSet& set, const std::string& name);
/// The same among `names` (indices into it).
std::vector<int> shapes_named(const std::vector<std::string>& names, const std::string& name);

/// Match curve names to the shapes of `set`: exact names first, then ARKit spellings
/// (`EyeBlinkLeft` ↔ `eyeBlink_L`, case-insensitive), and a curve for an unsided ARKit shape
/// (`BrowInnerUp`, `CheekPuff`) drives both `_L` and `_R` shapes when the set splits it. Columns
/// that match no shape (Live Link Face always writes `TongueOut`, which ICT-FaceKit lacks) are
/// skipped with one warning naming them all; with `options.strict` they are a ParseError naming
/// the CSV and the columns. The head and eye rotations are carried over.
WeightCurves match_weights_to_shapes(const WeightCurves& curves, const BlendshapeSet& set, const std::filesystem::path& csv_name,
                                     const WeightMatchOptions& options = {});

/// The curves a `--weights` file gives `set`, matched to its shapes (match_weights_to_shapes):
/// Rhubarb Lip Sync mouth cues for a `.json` or `.tsv` (read_rhubarb, lipsync_weights, sampled at
/// `fps`), else a weights CSV (read_weights_csv, whose frame numbers count at `fps`). Every reader
/// of weights for a shape set goes through here, so each accepts the same files.
WeightCurves read_weights_file(const std::filesystem::path& path, const BlendshapeSet& set, double fps = 30.0,
                               const WeightMatchOptions& options = {});

/// Write weights as a `frame,...` CSV, atomically.
void write_weights_csv(const std::filesystem::path& path, const WeightCurves& curves);

}  // namespace hanimface
