// Rhubarb Lip Sync mouth cues as weight curves: the JSON and TSV readers, the viseme and ARKit
// targets, the cross-fade, the refusals, and --weights with a cues file on the command line.
#include "hanimface/core/warning.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/lipsync.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>

using namespace hanimface;
using hanimface::test::run_cli;
using hanimface::test::TempDir;
using hanimface::test::write_text;

namespace {

struct Cue {
  double start, end;
  char shape;
};

// Rest, M/B/P, wide open, pucker, rest: each cue long enough to have a held middle.
const std::vector<Cue> kCues = {{0.0, 0.2, 'X'}, {0.2, 0.5, 'A'}, {0.5, 0.9, 'D'}, {0.9, 1.2, 'F'}, {1.2, 1.3, 'X'}};

// As Rhubarb writes them: two decimals, the JSON with its metadata, the TSV closed by an X line.
std::string rhubarb_json(const std::vector<Cue>& cues) {
  std::string s = fmt::format("{{\n  \"metadata\": {{\n    \"soundFile\": \"/tmp/a.wav\",\n    \"duration\": {:.2f}\n  }},\n",
                              cues.back().end);
  s += "  \"mouthCues\": [\n";
  for (size_t i = 0; i < cues.size(); ++i)
    s += fmt::format("    {{ \"start\": {:.2f}, \"end\": {:.2f}, \"value\": \"{}\" }}{}\n", cues[i].start, cues[i].end,
                     cues[i].shape, i + 1 < cues.size() ? "," : "");
  return s + "  ]\n}\n";
}

std::string rhubarb_tsv(const std::vector<Cue>& cues) {
  std::string s;
  for (const Cue& c : cues) s += fmt::format("{:.2f}\t{}\n", c.start, c.shape);
  return s + fmt::format("{:.2f}\tX\n", cues.back().end);
}

const std::vector<std::string> kOculus = {"viseme_sil", "viseme_PP", "viseme_FF", "viseme_TH", "viseme_DD",
                                          "viseme_kk",  "viseme_CH", "viseme_SS", "viseme_nn", "viseme_RR",
                                          "viseme_aa",  "viseme_E",  "viseme_I",  "viseme_O",  "viseme_U"};

// Apple's ARKit spelling, with shapes the lip sync must leave alone.
const std::vector<std::string> kArkit = {
    "eyeBlinkLeft",   "browInnerUp",     "jawOpen",          "mouthClose",        "mouthFunnel",        "mouthPucker",
    "mouthPressLeft", "mouthPressRight", "mouthRollLower",   "mouthRollUpper",    "mouthStretchLeft",   "mouthStretchRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthUpperUpLeft", "mouthUpperUpRight", "mouthLowerDownLeft", "mouthLowerDownRight"};

float weight(const WeightCurves& c, const std::string& name, Eigen::Index frame) {
  const auto it = std::find(c.names.begin(), c.names.end(), name);
  return it == c.names.end() ? 0.0f : c.W(frame, it - c.names.begin());
}

Eigen::Index frame_at(const WeightCurves& c, double t) { return static_cast<Eigen::Index>(std::lround(t * c.fps)); }

LipSyncOptions at_fps(double fps) {
  LipSyncOptions o;
  o.fps = fps;
  return o;
}

}  // namespace

TEST(LipSync, JsonAndTsvOfTheSameCuesGiveTheSameCurves) {
  TempDir dir;
  write_text(dir / "cues.json", rhubarb_json(kCues));
  write_text(dir / "cues.tsv", rhubarb_tsv(kCues));
  const MouthCues j = read_rhubarb(dir / "cues.json");
  const MouthCues t = read_rhubarb(dir / "cues.tsv");
  ASSERT_EQ(j.cues.size(), kCues.size());
  ASSERT_EQ(t.cues.size(), kCues.size());
  for (size_t i = 0; i < kCues.size(); ++i) {
    EXPECT_EQ(j.cues[i].shape, kCues[i].shape) << i;
    EXPECT_EQ(t.cues[i].shape, kCues[i].shape) << i;
    EXPECT_EQ(j.cues[i].start, t.cues[i].start) << i;
    EXPECT_EQ(j.cues[i].end, t.cues[i].end) << i;
  }
  EXPECT_EQ(j.cues[1].place, "mouthCues[1]");
  EXPECT_EQ(t.cues[1].place, "line 2");
  EXPECT_DOUBLE_EQ(j.duration, kCues.back().end);
  EXPECT_LT(t.duration, 0.0);
  const WeightCurves a = lipsync_weights(j, kOculus, at_fps(100));
  const WeightCurves b = lipsync_weights(t, kOculus, at_fps(100));
  EXPECT_EQ(a.names, b.names);
  EXPECT_EQ(a.times, b.times);
  EXPECT_EQ(a.W, b.W);
  EXPECT_EQ(a.W.rows(), std::lround(kCues.back().end * 100) + 1);
}

TEST(LipSync, OculusVisemesGetOneVisemePerCueAndCrossFade) {
  MouthCues cues = parse_rhubarb(rhubarb_tsv(kCues), "cues.tsv", false);
  LipSyncOptions o = at_fps(100);
  o.crossfade = 0.05;
  const WeightCurves c = lipsync_weights(cues, kOculus, o);
  EXPECT_EQ(c.fps, 100);
  for (const auto& n : c.names) EXPECT_NE(std::find(kOculus.begin(), kOculus.end(), n), kOculus.end()) << n;
  const auto only = [&](Eigen::Index f, const std::string& name) {
    for (size_t s = 0; s < c.names.size(); ++s)
      EXPECT_EQ(c.W(f, static_cast<Eigen::Index>(s)), c.names[s] == name ? 1.0f : 0.0f) << "frame " << f << " " << c.names[s];
  };
  only(frame_at(c, 0.35), "viseme_PP");   // A
  only(frame_at(c, 0.70), "viseme_aa");   // D
  only(frame_at(c, 1.05), "viseme_U");    // F
  only(frame_at(c, 0.10), "viseme_sil");  // X
  only(frame_at(c, 0.50), "viseme_aa");   // a cue is fully on at its start
  // Into D: from 0.45 to 0.5 the A fades out while the D fades in, together always 1.
  for (double t : {0.46, 0.47, 0.48, 0.49}) {
    const Eigen::Index f = frame_at(c, t);
    const float u = static_cast<float>((t - (0.5 - o.crossfade)) / o.crossfade);
    EXPECT_NEAR(weight(c, "viseme_aa", f), u, 1e-5) << t;
    EXPECT_NEAR(weight(c, "viseme_PP", f), 1.0f - u, 1e-5) << t;
    EXPECT_NEAR(c.W.row(f).sum(), 1.0f, 1e-6) << t;
  }
  for (Eigen::Index f = 0; f < c.W.rows(); ++f) EXPECT_NEAR(c.W.row(f).sum(), 1.0f, 1e-6) << f;
  // No cross-fade: steps at the cue starts.
  o.crossfade = 0.0;
  const WeightCurves steps = lipsync_weights(cues, kOculus, o);
  EXPECT_EQ(weight(steps, "viseme_PP", frame_at(steps, 0.49)), 1.0f);
  EXPECT_EQ(weight(steps, "viseme_aa", frame_at(steps, 0.50)), 1.0f);
}

TEST(LipSync, VisemeNamesMatchWhateverTheirCase) {
  // Talking-avatar tables spell it viseme_AA; Oculus and Ready Player Me spell it viseme_aa.
  std::vector<std::string> names = kOculus;
  for (auto& n : names)
    if (n == "viseme_aa") n = "viseme_AA";
    else if (n == "viseme_PP") n = "VISEME_pp";
  const WeightCurves c = lipsync_weights(parse_rhubarb(rhubarb_json(kCues), "c.json", true), names, at_fps(100));
  EXPECT_EQ(weight(c, "viseme_AA", frame_at(c, 0.7)), 1.0f);
  EXPECT_EQ(weight(c, "VISEME_pp", frame_at(c, 0.35)), 1.0f);
  // Without viseme_sil the rest is the neutral face: every weight 0.
  names.erase(names.begin());
  const WeightCurves no_sil = lipsync_weights(parse_rhubarb(rhubarb_json(kCues), "c.json", true), names, at_fps(100));
  EXPECT_EQ(no_sil.W.row(frame_at(no_sil, 0.1)).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(weight(no_sil, "viseme_U", frame_at(no_sil, 1.05)), 1.0f);
}

TEST(LipSync, RestFillsLeadingSilenceAndGaps) {
  const MouthCues cues = parse_rhubarb(
      R"({"mouthCues": [{"start": 0.3, "end": 0.6, "value": "D"}, {"start": 0.9, "end": 1.2, "value": "A"}]})", "gap.json", true);
  const WeightCurves c = lipsync_weights(cues, kOculus, at_fps(100));
  EXPECT_EQ(weight(c, "viseme_sil", frame_at(c, 0.1)), 1.0f);
  EXPECT_EQ(weight(c, "viseme_aa", frame_at(c, 0.45)), 1.0f);
  EXPECT_EQ(weight(c, "viseme_sil", frame_at(c, 0.75)), 1.0f);
  EXPECT_EQ(weight(c, "viseme_PP", frame_at(c, 1.0)), 1.0f);
  EXPECT_EQ(c.times.back(), 1.2);
}

namespace {

// Properties of the ARKit blend that hold whatever the table's numbers: the mouth at rest for X,
// closed jaw for A, the jaw opening most for D, the pucker strongest in F, both sides alike,
// weights within 0..1, and the cross-fade staying between its two cues.
void check_arkit_blend(const WeightCurves& c, const std::string& jaw, const std::string& pucker,
                       const std::vector<std::pair<std::string, std::string>>& sides) {
  const Eigen::Index x = frame_at(c, 0.1), a = frame_at(c, 0.35), d = frame_at(c, 0.7), f = frame_at(c, 1.05);
  EXPECT_EQ(c.W.row(x).cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(weight(c, jaw, a), 0.0f);
  EXPECT_GT(weight(c, jaw, d), weight(c, jaw, f));
  EXPECT_GT(weight(c, jaw, d), 0.0f);
  EXPECT_GT(weight(c, pucker, f), 0.0f);
  EXPECT_EQ(weight(c, pucker, d), 0.0f);
  for (Eigen::Index s = 0; s < c.W.cols(); ++s) EXPECT_LE(c.W(f, s), weight(c, pucker, f)) << c.names[s];
  EXPECT_GE(c.W.minCoeff(), 0.0f);
  EXPECT_LE(c.W.maxCoeff(), 1.0f);
  for (const auto& [l, r] : sides) {
    const auto li = std::find(c.names.begin(), c.names.end(), l) - c.names.begin();
    const auto ri = std::find(c.names.begin(), c.names.end(), r) - c.names.begin();
    ASSERT_LT(li, c.W.cols()) << l;
    ASSERT_LT(ri, c.W.cols()) << r;
    EXPECT_EQ(c.W.col(li), c.W.col(ri)) << l;
  }
  for (Eigen::Index k = frame_at(c, 0.46); k < frame_at(c, 0.5); ++k)
    for (Eigen::Index s = 0; s < c.W.cols(); ++s) {
      EXPECT_GE(c.W(k, s), std::min(c.W(a, s), c.W(d, s)) - 1e-6f) << k << " " << c.names[s];
      EXPECT_LE(c.W(k, s), std::max(c.W(a, s), c.W(d, s)) + 1e-6f) << k << " " << c.names[s];
    }
}

}  // namespace

TEST(LipSync, ArkitNamesGetTheBlend) {
  WarningCollector w;
  const WeightCurves c = lipsync_weights(parse_rhubarb(rhubarb_tsv(kCues), "c.tsv", false), kArkit, at_fps(100));
  EXPECT_TRUE(w.warnings().empty()) << w.warnings().front();
  for (const char* untouched : {"eyeBlinkLeft", "browInnerUp", "mouthClose"})
    EXPECT_EQ(std::find(c.names.begin(), c.names.end(), untouched), c.names.end()) << untouched;
  check_arkit_blend(c, "jawOpen", "mouthPucker",
                    {{"mouthPressLeft", "mouthPressRight"},
                     {"mouthStretchLeft", "mouthStretchRight"},
                     {"mouthSmileLeft", "mouthSmileRight"},
                     {"mouthUpperUpLeft", "mouthUpperUpRight"},
                     {"mouthLowerDownLeft", "mouthLowerDownRight"}});
  EXPECT_GT(weight(c, "mouthPressLeft", frame_at(c, 0.35)), 0.0f);  // A presses the lips
  // With every shape spoken, every curve moves: the curves name only shapes the table drives.
  std::vector<Cue> all;
  for (char shape : std::string("XABCDEFGHX")) all.push_back({all.size() * 0.1, all.size() * 0.1 + 0.1, shape});
  const WeightCurves every = lipsync_weights(parse_rhubarb(rhubarb_tsv(all), "all.tsv", false), kArkit, at_fps(100));
  EXPECT_EQ(every.names.size(), kArkit.size() - 3);  // all but eyeBlinkLeft, browInnerUp, mouthClose
  for (Eigen::Index s = 0; s < every.W.cols(); ++s) EXPECT_GT(every.W.col(s).maxCoeff(), 0.0f) << every.names[s];
}

TEST(LipSync, IctFaceKitNamesGetTheBlendAndMoveItsMouth) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/vertex_indices.json");
  std::ifstream in(data_path);
  const std::vector<std::string> names = nlohmann::json::parse(in).at("expressions").get<std::vector<std::string>>();
  WarningCollector w;
  const WeightCurves c = lipsync_weights(parse_rhubarb(rhubarb_json(kCues), "c.json", true), names, at_fps(100));
  EXPECT_TRUE(w.warnings().empty()) << w.warnings().front();
  check_arkit_blend(c, "jawOpen", "mouthPucker",
                    {{"mouthPress_L", "mouthPress_R"},
                     {"mouthStretch_L", "mouthStretch_R"},
                     {"mouthSmile_L", "mouthSmile_R"},
                     {"mouthUpperUp_L", "mouthUpperUp_R"},
                     {"mouthLowerDown_L", "mouthLowerDown_R"}});
  // The whole way: the folder, a cues file as --weights would read it, the evaluated face.
  TempDir dir;
  write_text(dir / "cues.json", rhubarb_json(kCues));
  const BlendshapeSet set = read_blendshape_folder(data_path.parent_path());
  const WeightCurves curves = read_weights_file(dir / "cues.json", set, 30.0);
  ASSERT_EQ(curves.names, set.names);
  const Animation anim = evaluate_blendshapes(set, curves);
  const auto moved = [&](double t) {
    return (anim.frame(frame_at(curves, t)) - anim.frame(frame_at(curves, 0.0))).rowwise().norm().maxCoeff();
  };
  EXPECT_EQ(moved(0.1), 0.0f);  // rest all along the first cue
  EXPECT_GT(moved(0.7), 0.1f);  // wide open: ICT-FaceKit is in centimetres
  EXPECT_GT(moved(1.05), 0.1f);
}

TEST(LipSync, MissingArkitShapesAreLeftOutWithOneWarning) {
  WarningCollector w;
  const WeightCurves c =
      lipsync_weights(parse_rhubarb(rhubarb_tsv(kCues), "few.tsv", false), {"eyeBlinkLeft", "jawOpen"}, at_fps(30));
  EXPECT_EQ(c.names, std::vector<std::string>{"jawOpen"});
  ASSERT_EQ(w.warnings().size(), 1u);
  EXPECT_NE(w.warnings()[0].find("few.tsv"), std::string::npos) << w.warnings()[0];
  EXPECT_NE(w.warnings()[0].find("mouthPucker"), std::string::npos) << w.warnings()[0];
  EXPECT_GT(c.W.col(0).maxCoeff(), 0.0f);
}

TEST(LipSync, NoMouthShapesIsAnErrorNamingWhatWasLookedFor) {
  const MouthCues cues = parse_rhubarb(rhubarb_tsv(kCues), "cues.tsv", false);
  EXPECT_THROW_MSG(lipsync_weights(cues, {"eyeBlinkLeft", "viseme_PP"}), ParseError, "cues.tsv", "viseme_kk", "viseme_TH",
                   "jawOpen", "2 shapes", "eyeBlinkLeft");
  EXPECT_THROW_MSG(lipsync_weights(cues, {}), ParseError, "cues.tsv", "jawOpen");
}

TEST(LipSync, MalformedInputsNameTheFileAndThePlace) {
  struct Case {
    const char* text;
    bool json;
    const char* place;
    const char* what;
  };
  const std::vector<Case> cases = {
      {R"({"mouthCues": [)", true, ":byte", "invalid JSON"},
      {R"({"metadata": {"duration": 1}})", true, ":top level", "no 'mouthCues'"},
      {R"({"mouthCues": {}})", true, ":top level", "'mouthCues' is object"},
      {R"([1, 2])", true, ":top level", "expected an object"},
      {R"({"mouthCues": []})", true, ":mouthCues", "no cues"},
      {R"({"mouthCues": [3]})", true, ":mouthCues[0]", "number, expected"},
      {R"({"mouthCues": [{"start": 0, "end": 1, "value": "A"}, {"start": 1, "end": 2, "value": "Q"}]})", true, ":mouthCues[1]",
       "mouth shape 'Q'"},
      {R"({"mouthCues": [{"start": 0, "end": 1, "value": "AB"}]})", true, ":mouthCues[0]", "mouth shape 'AB'"},
      {R"({"mouthCues": [{"start": 0, "end": 1, "value": 7}]})", true, ":mouthCues[0]", "'value' is number"},
      {R"({"mouthCues": [{"start": 0, "end": 1}]})", true, ":mouthCues[0]", "no 'value'"},
      {R"({"mouthCues": [{"end": 1, "value": "A"}]})", true, ":mouthCues[0]", "no 'start'"},
      {R"({"mouthCues": [{"start": "0", "end": 1, "value": "A"}]})", true, ":mouthCues[0]", "'start' is string"},
      {R"({"mouthCues": [{"start": 0, "end": 0.5, "value": "A"}, {"start": 0.3, "end": 0.6, "value": "B"}]})", true,
       ":mouthCues[1]", "before the previous cue ends"},
      {R"({"mouthCues": [{"start": 0.5, "end": 0.5, "value": "A"}, {"start": 0.5, "end": 0.6, "value": "B"}]})", true,
       ":mouthCues[1]", "not after the previous cue's start"},
      {R"({"mouthCues": [{"start": 0.5, "end": 0.2, "value": "A"}]})", true, ":mouthCues[0]", "before it starts"},
      {R"({"mouthCues": [{"start": -0.1, "end": 0.2, "value": "A"}]})", true, ":mouthCues[0]", "negative"},
      {R"({"mouthCues": [{"start": 0, "end": 1e300, "value": "A"}]})", true, ":mouthCues[0]", "over a day"},
      {R"({"mouthCues": [{"start": 0, "end": 1e400, "value": "A"}]})", true, ":byte ", "number overflow parsing '1e400'"},
      {R"({"metadata": {"duration": -3}, "mouthCues": [{"start": 0, "end": 1, "value": "A"}]})", true, ":metadata.duration",
       "negative"},
      {"0.00\tX\nnan\tA\n1.0\tX\n", false, ":line 2", "not finite"},
      {"0.00\tX\ninf\tA\n", false, ":line 2", "not finite"},
      {"0.00 X\n0.50\tX\n", false, ":line 1", "expected '<seconds><tab><shape>'"},
      {"0.00\tX\n0.20\tJ\n0.30\tX\n", false, ":line 2", "mouth shape 'J'"},
      {"0.00\tX\n0.20\t\n", false, ":line 2", "mouth shape ''"},
      {"0.00\tX\n0.50\tA\n0.40\tX\n", false, ":line 3", "does not increase"},
      {"0.00\tX\n0.50\tA\n0.50\tX\n", false, ":line 3", "does not increase"},
      {"-0.5\tA\n0.2\tX\n", false, ":line 1", "negative"},
      {"0\tA\n1e300\tX\n", false, ":line 2", "over a day"},
      {"0\tA\n1e400\tX\n", false, ":line 2", "expected a number"},
      {"abc\tA\n1\tX\n", false, ":line 1", "expected a number"},
      {"", false, ":line 1", "no cues"},
      {"\n\n", false, ":line 2", "no cues"},
      {"0.00\tX\n", false, ":line 1", "only the end line"},
  };
  for (const Case& c : cases) {
    const std::string file = c.json ? "bad.json" : "bad.tsv";
    const std::string where = file + c.place;
    EXPECT_THROW_MSG(parse_rhubarb(c.text, file, c.json), ParseError, where.c_str(), c.what);
  }
  // The file as named on disk, and an extension that is neither.
  TempDir dir;
  write_text(dir / "bad.tsv", "0.00\tX\n0.20\tZ\n0.30\tX\n");
  const std::string where = (dir / "bad.tsv").string() + ":line 2";
  EXPECT_THROW_MSG(read_rhubarb(dir / "bad.tsv"), ParseError, where.c_str());
  EXPECT_THROW_MSG(read_rhubarb(dir / "cues.xml"), Error, "expected a .json or .tsv");
}

TEST(LipSync, SizeLimitsStopAbsurdAllocations) {
  std::string many;
  for (size_t i = 0; i <= kMaxMouthCues + 1; ++i) many += fmt::format("{}\tA\n", static_cast<double>(i) * 0.01);
  EXPECT_THROW_MSG(parse_rhubarb(many, "many.tsv", false), ParseError, "many.tsv:line", "at most");
  // A day of cues is readable, but not at a rate that makes more than 1e7 frames.
  const MouthCues day = parse_rhubarb("0\tA\n86400\tX\n", "day.tsv", false);
  EXPECT_THROW_MSG(lipsync_weights(day, kOculus, at_fps(1000)), ParseError, "day.tsv:line 1", "frames");
  LipSyncOptions bad;
  bad.fps = 0;
  EXPECT_THROW_MSG(lipsync_weights(day, kOculus, bad), Error, "day.tsv", "frame rate");
  bad = {};
  bad.crossfade = -1;
  EXPECT_THROW_MSG(lipsync_weights(day, kOculus, bad), Error, "day.tsv", "cross-fade");
}

TEST(LipSync, RhubarbsEmptyRecordingIsOneRestFrame) {
  // Rhubarb writes one zero-length X cue for a recording without sound.
  const MouthCues cues = parse_rhubarb(R"({"mouthCues": [{"start": 0.00, "end": 0.00, "value": "X"}]})", "empty.json", true);
  const WeightCurves c = lipsync_weights(cues, kOculus);
  ASSERT_EQ(c.W.rows(), 1);
  EXPECT_EQ(weight(c, "viseme_sil", 0), 1.0f);
}

namespace {

// A triangle with two ARKit shapes: jawOpen lifts vertex 0 in z, mouthPucker moves vertex 1 in x.
void write_mouth_folder(const std::filesystem::path& dir) {
  const std::string f = "f 1 2 3\n";
  write_text(dir / "neutral.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n" + f);
  write_text(dir / "jawOpen.obj", "v 0 0 1\nv 1 0 0\nv 0 1 0\n" + f);
  write_text(dir / "mouthPucker.obj", "v 0 0 0\nv 2 0 0\nv 0 1 0\n" + f);
}

}  // namespace

TEST(LipSyncCli, ConvertPlaysRhubarbCuesOnABlendshapeFolder) {
  TempDir dir;
  write_mouth_folder(dir / "shapes");
  write_text(dir / "cues.json", rhubarb_json(kCues));
  const auto r = run_cli(fmt::format("convert {0}/shapes {0}/a.pc2 --weights {0}/cues.json", dir.path().string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("warning"), std::string::npos) << r.out;  // the other ARKit mouth shapes are missing
  const Animation a = read_pc2(dir / "a.pc2");
  const BlendshapeSet set = read_blendshape_folder(dir / "shapes");
  WarningCollector quiet;  // the same warning the CLI printed
  const WeightCurves curves = read_weights_file(dir / "cues.json", set);
  ASSERT_EQ(a.num_frames(), curves.W.rows());
  const Animation expected = evaluate_blendshapes(set, curves);
  EXPECT_LT((a.frames - expected.frames).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_EQ(a.frame(frame_at(curves, 0.1))(0, 2), 0.0f);   // rest
  EXPECT_GT(a.frame(frame_at(curves, 0.7))(0, 2), 0.0f);   // D opens the jaw
  EXPECT_GT(a.frame(frame_at(curves, 1.05))(1, 0), 1.0f);  // F puckers

  write_text(dir / "bad.tsv", "0.00\tX\n0.20\tQ\n0.40\tX\n");
  const auto bad = run_cli(fmt::format("convert {0}/shapes {0}/b.pc2 --weights {0}/bad.tsv", dir.path().string()));
  EXPECT_NE(bad.code, 0);
  EXPECT_EQ(std::count(bad.out.begin(), bad.out.end(), '\n'), 1) << bad.out;
  EXPECT_NE(bad.out.find("bad.tsv:line 2: mouth shape 'Q'"), std::string::npos) << bad.out;
}

TEST(LipSyncCli, ExportGltfAnimatesFromARhubarbTsv) {
  TempDir dir;
  write_mouth_folder(dir / "shapes");
  write_text(dir / "cues.tsv", rhubarb_tsv(kCues));
  const auto r =
      run_cli(fmt::format("export-gltf --anim {0}/shapes --weights {0}/cues.tsv --fps 50 -o {0}/face.glb", dir.path().string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const GltfScene back = read_gltf(dir / "face.glb");
  ASSERT_TRUE(back.curves.has_value());
  EXPECT_EQ(back.curves->W.rows(), std::lround(kCues.back().end * 50) + 1);
  const int jaw = back.shapes.find("jawOpen");
  ASSERT_GE(jaw, 0);
  const auto jaw_curve =
      back.curves->W.col(std::find(back.curves->names.begin(), back.curves->names.end(), "jawOpen") - back.curves->names.begin());
  EXPECT_GT(jaw_curve.maxCoeff(), 0.0f);
  EXPECT_EQ(jaw_curve(0), 0.0f);
}
