#pragma once
/// \file Rhubarb Lip Sync mouth cues (github.com/DanielSWolf/rhubarb-lip-sync, its JSON and TSV
/// exports) and the weight curves they give a face: the Oculus visemes when the face has them,
/// else a blend of ARKit mouth shapes (docs/lipsync.md has both tables).

#include "hanimface/mesh/blendshapes.hpp"

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

namespace hanimface {

/// One mouth shape held from `start` to `end` (seconds).
struct MouthCue {
  double start = 0.0;
  double end = 0.0;
  char shape = 'X';   ///< Preston Blair / Hanna-Barbera shape: 'A'..'H' or 'X' (rest), upper case
  std::string place;  ///< where the cue is in its file: "mouthCues[i]" or "line N"
};

struct MouthCues {
  std::filesystem::path file;  ///< named by every error about the cues
  std::vector<MouthCue> cues;  ///< in time order, none overlapping
  double duration = -1.0;      ///< the JSON's metadata.duration; -1 when absent (TSV)
};

/// Upper bounds a file must respect, so that a corrupt or hostile one cannot make the reader or
/// the sampling allocate without limit.
inline constexpr std::size_t kMaxMouthCues = 1'000'000;
inline constexpr double kMaxMouthCueSeconds = 86'400.0;  // a day
inline constexpr std::size_t kMaxLipSyncFrames = 10'000'000;

/// Read Rhubarb output by extension: `.json` (`{"metadata": {"duration": ...}, "mouthCues":
/// [{"start": s, "end": e, "value": "A"}, ...]}`) or `.tsv` (`<start>\t<shape>` per cue, then a
/// last line `<end>\t<shape>` that only closes the previous cue). ParseError "file:place: ..." on
/// bad JSON, a missing field, a shape other than A-H/X, a time that is not finite, negative, over
/// a day, or before the previous cue's, a TSV line without a tab, no cues, or over 1e6 cues.
MouthCues read_rhubarb(const std::filesystem::path& path);
MouthCues parse_rhubarb(std::string_view bytes, const std::filesystem::path& name, bool is_json);

/// True for a file read_rhubarb reads (by extension: .json or .tsv).
bool is_rhubarb_file(const std::filesystem::path& path);

struct LipSyncOptions {
  double fps = 30.0;  ///< sampling rate of the curves
  /// Seconds over which one cue hands over to the next, ending at the next cue's start (the cue
  /// is fully on at its start time); shortened where a cue is shorter. 0: steps.
  double crossfade = 0.05;
};

/// Weight curves for the shapes named `shape_names` that play `cues`: sampled at options.fps from
/// 0 to the last cue's end, each cue fully on at its start and held until the cross-fade into the
/// next; rest (X) before the first cue and in gaps between cues. The curves name only the shapes
/// they drive, spelt as in `shape_names`: the Oculus visemes (viseme_PP, viseme_kk, viseme_I,
/// viseme_aa, viseme_O, viseme_U, viseme_FF, viseme_TH, any case, and viseme_sil for X when
/// present) when all eight are there, else ARKit mouth shapes (jawOpen and others, matched as
/// match_weights_to_shapes matches names) through the blend table of docs/lipsync.md. ParseError
/// naming the file when neither set is there, or when the sampling would make over 1e7 frames.
WeightCurves lipsync_weights(const MouthCues& cues, const std::vector<std::string>& shape_names,
                             const LipSyncOptions& options = {});

}  // namespace hanimface
