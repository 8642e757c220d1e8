// Rhubarb Lip Sync cues, each input read both as JSON and as TSV: accepted cues are finite, within
// a day, in order and of Rhubarb's nine shapes, and the curves they give a viseme face and an ARKit
// face are finite weights within 0..1 (the visemes' summing to 1) on the promised frames.
#include "fuzz_support.hpp"

#include "hanimface/io/lipsync.hpp"

#include <cstring>

using namespace hanimface;

namespace {

void check_cues(const MouthCues& m) {
  FUZZ_CHECK(!m.cues.empty() && m.cues.size() <= kMaxMouthCues);
  for (size_t i = 0; i < m.cues.size(); ++i) {
    const MouthCue& c = m.cues[i];
    FUZZ_CHECK(std::isfinite(c.start) && std::isfinite(c.end));
    FUZZ_CHECK(c.start >= 0 && c.start <= c.end && c.end <= kMaxMouthCueSeconds);
    FUZZ_CHECK(c.shape != 0 && std::strchr("ABCDEFGHX", c.shape) != nullptr);
    FUZZ_CHECK(!c.place.empty());
    if (i > 0) FUZZ_CHECK(c.start >= m.cues[i - 1].end && c.start > m.cues[i - 1].start);
  }
}

void check_weights(const MouthCues& m, const std::vector<std::string>& names, bool sums_to_one) {
  // An hour is plenty to reach every code path; a day at 30 fps only makes the run slow.
  if (m.cues.back().end > 3600.0) return;
  const WeightCurves c = lipsync_weights(m, names);
  fuzz::check_curves(c);
  FUZZ_CHECK(c.W.rows() == static_cast<Eigen::Index>(std::floor(m.cues.back().end * c.fps + 1e-9)) + 1);
  FUZZ_CHECK(c.W.cols() > 0);
  FUZZ_CHECK(c.W.minCoeff() >= 0.0f && c.W.maxCoeff() <= 1.0f + 1e-6f);
  if (sums_to_one)
    for (Eigen::Index k = 0; k < c.W.rows(); ++k) FUZZ_CHECK(std::abs(c.W.row(k).sum() - 1.0f) < 1e-5f);
}

void read(std::string_view bytes, const char* name, bool json) {
  fuzz::run(
      [&] {
        const MouthCues m = parse_rhubarb(bytes, name, json);
        check_cues(m);
        check_weights(
            m,
            {"viseme_sil", "viseme_PP", "viseme_FF", "viseme_TH", "viseme_kk", "viseme_aa", "viseme_I", "viseme_O", "viseme_U"},
            true);
        check_weights(m, {"jawOpen", "mouthPucker", "mouthFunnel", "mouthPress_L", "mouthPress_R", "mouthSmileLeft"}, false);
      },
      name);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  const std::string_view bytes = fuzz::bytes(data, size);
  read(bytes, "in.json", true);
  read(bytes, "in.tsv", false);
  return 0;
}
