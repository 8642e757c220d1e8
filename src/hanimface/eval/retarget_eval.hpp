#pragma once
/// \file Judging a retarget against a target that has its own shapes of the same names
/// (docs/retarget.md): per shape, the RMSE over the vertices the target's own shape moves and over
/// its visible skin, as a fraction of "no motion" (the RMS of that shape's own motion there); the
/// mean and median over shapes; and for the closing shapes (eyeBlink, mouthClose) how much of the
/// lid or lip gap each closes beside the target's own shape.

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/retarget/retarget.hpp"

#include <cmath>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace hanimface {

/// Which source shapes make a target shape: their sum, over one side of the face or both.
struct ShapeMatch {
  std::string target;
  std::vector<std::string> sources;
  /// -1 the target's right side only, +1 its left, 0 both: an unsided source shape (cheekPuff)
  /// against a target that splits it (cheekPuff_L) is judged on that side.
  int side = 0;
};

/// Every target shape a source shape matches by name (io/blendshape_io.hpp shapes_named, and an
/// unsided source for a sided target), in the target's order; targets without one are left out.
std::vector<ShapeMatch> match_shapes_by_name(const BlendshapeSet& source, const BlendshapeSet& target);

/// A table of matches from a CSV: `target,source[+source...]` per line (`#` comments, blank lines
/// skipped; a first entry `target,source` is a header, after comments too). ParseError naming the
/// file and line.
std::vector<ShapeMatch> read_shape_matches(const std::filesystem::path& path);
/// The same from the file's bytes; `path` names it in errors.
std::vector<ShapeMatch> parse_shape_matches(std::string_view text, const std::filesystem::path& path);

struct RetargetEvalOptions {
  /// A vertex moves when the target's own shape displaces it by more than this fraction of the
  /// target's bounding-box diagonal.
  double moving_threshold = 1e-4;
  /// #V_target or empty: the visible skin (eval/metrics.hpp visible_skin_mask).
  std::vector<char> skin;
  std::vector<RetargetMethod> methods = {RetargetMethod::Surface, RetargetMethod::DeformationTransfer, RetargetMethod::RbfWarp};
  RetargetOptions retarget;
};

inline constexpr double kNoValue = std::numeric_limits<double>::quiet_NaN();

struct RetargetShapeScore {
  ShapeMatch match;
  int moving = 0;             ///< vertices the target's own shape moves
  double motion = 0.0;        ///< RMS of the target's own shape over them ("no motion"'s RMSE)
  double skin_motion = 0.0;   ///< the same over the moving skin
  std::vector<double> ratio;  ///< per method: RMSE over the moving vertices / motion
  std::vector<double> skin_ratio;
  /// eyeBlink*, mouthClose: the share of the target's rest gap (lids or lips) that the target's
  /// own shape closes, and each method's (kNoValue for other shapes, or without the regions).
  double truth_closure = kNoValue;
  std::vector<double> closure;
};

struct RetargetMethodSummary {
  RetargetMethod method = RetargetMethod::Surface;
  double mean = 0.0, median = 0.0, skin_mean = 0.0, skin_median = 0.0;
};

struct RetargetEval {
  std::vector<RetargetMethod> methods;
  std::vector<RetargetShapeScore> shapes;
  std::vector<RetargetMethodSummary> summary;  ///< one per method
  std::vector<std::string> warnings;           ///< what the surface method's shapes lost
  Correspondence correspondence;               ///< counts and fit of the correspondence used
  /// The retargeted shapes of each method, over the target mesh, named as the target's.
  std::vector<BlendshapeSet> predicted;
};

/// Retarget each matched source shape onto the target by every method and judge it against the
/// target's own. `matches` empty: match_shapes_by_name. Error when nothing matches, or as
/// Retargeter.
RetargetEval evaluate_retarget(const BlendshapeSet& source, const FeaturePoints& source_points, const BlendshapeSet& target,
                               const FeaturePoints& target_points, std::vector<ShapeMatch> matches = {},
                               const RetargetEvalOptions& options = {});

}  // namespace hanimface
