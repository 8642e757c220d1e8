// `hanimface animate`: a video of a face to an animated face in one command (the map, the
// tracker's calibration kept beside the face, the tracking, the codec, the export), with the bad
// inputs a user meets: no face, frames of different sizes, a face lost mid-sequence, a calibration
// made for another face.
#include "gltf_test_support.hpp"
#include "test_support.hpp"

#include "hanimface/eval/closed_loop.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/procedural/head.hpp"
#include "hanimface/tracking/calibration.hpp"
#include "hanimface/tracking/face_tracker.hpp"
#include "hanimface/tracking/landmark_map.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

std::string no_tracker_or_ffmpeg() {
  if (std::string why = tracker_unavailable(); !why.empty()) return "the tracker cannot run: " + why;
  if (test::run_command("ffmpeg -version").code != 0) return "ffmpeg not installed (Debian package ffmpeg)";
  return {};
}

// Frames of `set` under `weights` rendered for the tracker as the closed loop renders them (the
// face in face_paint's colours for `points`, the ones animate uses; no labels, no points drawn),
// `size` pixels, into `dir`/f_0000.png ...
void render_frames(const BlendshapeSet& set, const WeightCurves& weights, int size, const fs::path& dir,
                   const FeaturePoints& points) {
  fs::create_directories(dir);
  const Animation anim = evaluate_blendshapes(set, weights);
  const BoundingBox box = bounding_box(set.neutral.V);
  const VertexColors paint = face_paint(set.neutral, points.names, points.vertices);
  for (int f = 0; f < anim.num_frames(); ++f)
    write_png(dir / fmt::format("f_{:04d}.png", f),
              tracking_render(set.neutral, anim.frame(f).cast<double>(), box, size, nullptr, paint));
}

// An H.264 video of the frames in `dir`.
void encode_video(const fs::path& dir, const fs::path& video) {
  const auto r = test::run_command(
      fmt::format("ffmpeg -nostdin -loglevel error -y -framerate 30 -i '{}' -c:v libx264 -pix_fmt yuv420p -crf 18 '{}'",
                  (dir / "f_%04d.png").string(), video.string()));
  ASSERT_EQ(r.code, 0) << r.out;
}

// jawOpen alone, rising and falling over the middle of `n` frames (peak 1).
WeightCurves jaw_curve(const BlendshapeSet& set, int n) {
  WeightCurves w;
  w.names = set.names;
  for (int f = 0; f < n; ++f) w.times.push_back(f / 30.0);
  w.W = MatrixXfR::Zero(n, set.num_shapes());
  const int jaw = set.find("jawOpen");
  for (int f = 0; f < n; ++f) w.W(f, jaw) = static_cast<float>(std::max(0.0, std::sin(M_PI * (f - 2) / (n - 5.0))));
  return w;
}

// Per frame, how far `vertex` is below its rest position (the head still).
std::vector<double> drop_of(const Animation& anim, const Eigen::MatrixXd& rest, int vertex) {
  std::vector<double> d;
  for (int f = 0; f < anim.num_frames(); ++f) d.push_back(rest(vertex, 1) - anim.frames(f, 3 * vertex + 1));
  return d;
}

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const Eigen::Map<const Eigen::VectorXd> x(a.data(), static_cast<Eigen::Index>(a.size())),
      y(b.data(), static_cast<Eigen::Index>(b.size()));
  const Eigen::VectorXd xc = x.array() - x.mean(), yc = y.array() - y.mean();
  return xc.dot(yc) / std::sqrt(xc.squaredNorm() * yc.squaredNorm());
}

int point_vertex(const FeaturePoints& p, const std::string& name) {
  for (int i = 0; i < p.size(); ++i)
    if (p.names[static_cast<size_t>(i)] == name) return p.vertices[static_cast<size_t>(i)];
  ADD_FAILURE() << "no feature point " << name;
  return 0;
}

}  // namespace

// A video of the procedural head opening its jaw: the command calibrates the tracker once (the file
// where --calibration says, reused on the next run; beside the face by default), and the decoded
// chin drops with the jaw and rests where it rests. A calibration made for another face is refused.
TEST(Animate, TurnsAVideoOfTheProceduralHeadIntoAnAnimatedFace) {
  if (const std::string why = no_tracker_or_ffmpeg(); !why.empty()) GTEST_SKIP() << why;
  HANIMFACE_SKIP_WHEN_SANITIZED("four runs of the command; BridgesLostFrames... runs the same code under the sanitizers");
  const test::TempDir dir;
  const ProceduralHead head = make_procedural_head();
  const BlendshapeSet& set = head.shapes;
  write_blendshape_folder(dir / "head", set);
  const WeightCurves w = jaw_curve(set, 24);
  render_frames(set, w, 480, dir / "frames", place_feature_points(set.neutral, PlacementPreset::ProceduralHead, 3));
  encode_video(dir / "frames", dir / "clip.mp4");
  const std::string d = dir.path().string();
  const std::string common = fmt::format("animate '{0}/clip.mp4' --face '{0}/head' --calibration-frames 30 --mixes 30", d);
  test::CliRun r = test::run_cli(common + fmt::format(" --calibration '{0}/cal.json' --no-head-motion -o '{0}/out.pc2'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("tracked 24 frames"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("30 frames of the face's shapes tracked, kept in"), std::string::npos) << r.out;
  const Animation out = read_pc2(dir / "out.pc2", &set.neutral.V);
  ASSERT_EQ(out.num_frames(), 24);
  const FeaturePoints points = place_feature_points(set.neutral, PlacementPreset::ProceduralHead, 3);
  const int chin = point_vertex(points, "Mental_protuberance");
  const std::vector<double> got = drop_of(out, set.neutral.V, chin);
  const std::vector<double> truth = drop_of(evaluate_blendshapes(set, w), set.neutral.V, chin);
  const double peak = *std::max_element(truth.begin(), truth.end());
  ASSERT_GT(peak, 0.5);
  std::printf("procedural head, chin drop: Pearson %.3f with the truth, peak %.2f of its peak\n", pearson(got, truth),
              *std::max_element(got.begin(), got.end()) / peak);
  EXPECT_GT(pearson(got, truth), 0.85);  // the tracker's noise on 24 frames of a fast jaw
  EXPECT_GT(*std::max_element(got.begin(), got.end()), 0.4 * peak);
  EXPECT_LT(std::abs(got[0]), 0.15 * peak) << "the first frame is the rest pose";

  // The calibration is reused: no second calibration, and the glTF is valid.
  r = test::run_cli(common + fmt::format(" --calibration '{0}/cal.json' -o '{0}/out.glb'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find(fmt::format("calibration: {}/cal.json (30 frames)", d)), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("calibrate"), std::string::npos) << r.out;
  if (const std::string why = test::node_missing(false); why.empty()) EXPECT_GLTF_VALID(dir / "out.glb");

  // By default the calibration is kept beside the face; X3D carries the face's motion only.
  r = test::run_cli(common + fmt::format(" -o '{0}/out.x3d'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(dir / "head.calibration.json")) << r.out;
  EXPECT_NE(r.out.find("head motion left out"), std::string::npos) << r.out;
  EXPECT_NE(read_file_bytes(dir / "out.x3d").find("HAnimDisplacer"), std::string::npos);

  // Another face's calibration: one clear error, no output.
  TrackerCalibration cal = read_calibration(dir / "cal.json");
  cal.mesh_hash = "00000000000000ff";
  write_calibration(dir / "other.json", cal);
  r = test::run_cli(common + fmt::format(" --calibration '{0}/other.json' -o '{0}/bad.glb'", d));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("other.json: a calibration made for another face"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "bad.glb"));
}

// Frames where the face is lost are bridged and named; a video without a face, frames of two
// sizes and an output type the command cannot write are one-line errors before any output.
TEST(Animate, BridgesLostFramesAndRefusesInputsWithoutAFaceOrOfMixedSizes) {
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  const test::TempDir dir;
  const ProceduralHead head = make_procedural_head();
  write_blendshape_folder(dir / "head", head.shapes);
  render_frames(head.shapes, jaw_curve(head.shapes, 8), 384, dir / "lost", {});
  const Image blank(384, 384, {30, 30, 30});
  write_png(dir / "lost" / "f_0003.png", blank);
  const std::string d = dir.path().string();
  const std::string face = fmt::format("--face '{0}/head' --calibration '{0}/cal.json' --calibration-frames 16 --mixes 10", d);
  test::CliRun r = test::run_cli(fmt::format("animate '{0}/lost' {1} -o '{0}/lost.pc2'", d, face));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("no face in 1 of 8 frames (3): bridged"), std::string::npos) << r.out;
  EXPECT_EQ(read_pc2(dir / "lost.pc2").num_frames(), 8);

  fs::create_directories(dir / "none");
  for (int f = 0; f < 3; ++f) write_png(dir / "none" / fmt::format("f_{}.png", f), blank);
  r = test::run_cli(fmt::format("animate '{0}/none' {1} -o '{0}/none.pc2'", d, face));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("found no face in any of its 3 frames"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "none.pc2"));

  fs::create_directories(dir / "mixed");
  fs::copy_file(dir / "lost" / "f_0000.png", dir / "mixed" / "a.png");
  write_png(dir / "mixed" / "b.png",
            tracking_render(head.shapes.neutral, head.shapes.neutral.V, bounding_box(head.shapes.neutral.V), 512));
  r = test::run_cli(fmt::format("animate '{0}/mixed' {1} -o '{0}/mixed.pc2'", d, face));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("b.png is 512x512"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("expected the frames of one video, all of one size"), std::string::npos) << r.out;

  r = test::run_cli(fmt::format("animate '{0}/lost' {1} -o '{0}/out.fbx'", d, face));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("expected .pc2, .glb, .gltf, .x3d or a folder"), std::string::npos) << r.out;
}

// The one-command path on real data: the 60-frame closed-loop performance of ICT-FaceKit
// (eight shapes, jawOpen among them, the head turning by up to 6 degrees) as an H.264 video, to a
// .glb that glTF-Validator passes, and the decoded jaw opens where the performance opens it.
TEST(Animate, IctFaceKitVideoToGlb) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  if (const std::string why = no_tracker_or_ffmpeg(); !why.empty()) GTEST_SKIP() << why;
  HANIMFACE_SKIP_WHEN_SANITIZED("minutes of rendering under ASan; the procedural head's animate tests run the same code");
  const test::TempDir dir;
  const fs::path ict = test::shared_data() / "ict-facekit" / "FaceXModel";
  const BlendshapeSet set = read_blendshape_folder(ict);
  PerformanceOptions po;
  po.frames = 60;
  const WeightCurves w = smooth_performance(
      set, {"jawOpen", "eyeBlink_L", "eyeBlink_R", "mouthSmile_L", "mouthSmile_R", "browInnerUp_L", "mouthPucker", "browDown_R"},
      po);
  render_frames(set, w, 640, dir / "frames", place_feature_points(set.neutral, PlacementPreset::IctFaceKit, 3));
  encode_video(dir / "frames", dir / "clip.mp4");
  const std::string d = dir.path().string();
  const auto t0 = std::chrono::steady_clock::now();
  test::CliRun r = test::run_cli(
      fmt::format("animate '{0}/clip.mp4' --face '{1}' --calibration '{0}/cal.json' -o '{0}/out.glb'", d, ict.string()));
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r.code, 0) << r.out;
  std::printf("animate, ICT-FaceKit, 60 frames to .glb: %.0f s\n%s", seconds, r.out.c_str());
  if (const std::string why = test::node_missing(false); why.empty()) EXPECT_GLTF_VALID(dir / "out.glb");
  // The same video without the head's motion as vertex frames, the calibration reused.
  r = test::run_cli(fmt::format(
      "animate '{0}/clip.mp4' --face '{1}' --calibration '{0}/cal.json' --no-head-motion -o '{0}/out.pc2'", d, ict.string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const Animation out = read_pc2(dir / "out.pc2", &set.neutral.V);
  ASSERT_EQ(out.num_frames(), 60);
  WeightCurves still = w;
  still.head_rotation.resize(0, 0);
  const FeaturePoints points = place_feature_points(set.neutral, PlacementPreset::IctFaceKit, 3);
  const int chin = point_vertex(points, "Mental_protuberance");
  const std::vector<double> got = drop_of(out, set.neutral.V, chin);
  const std::vector<double> truth = drop_of(evaluate_blendshapes(set, still), set.neutral.V, chin);
  // The curves' columns are the performance's shapes (w.names), not the set's.
  const int jaw = static_cast<int>(std::find(w.names.begin(), w.names.end(), "jawOpen") - w.names.begin());
  ASSERT_LT(jaw, static_cast<int>(w.names.size()));
  double got_open = 0, truth_open = 0;
  int open = 0;
  for (int f = 0; f < 60; ++f)
    if (w.W(f, jaw) > 0.5) got_open += got[static_cast<size_t>(f)], truth_open += truth[static_cast<size_t>(f)], ++open;
  ASSERT_GT(open, 3) << "the performance opens the jaw";
  std::printf("chin drop while jawOpen > 0.5: decoded %.3f, truth %.3f (mean over %d frames); Pearson %.3f\n", got_open / open,
              truth_open / open, open, pearson(got, truth));
  EXPECT_GT(got_open, 0.5 * truth_open);
  EXPECT_GT(pearson(got, truth), 0.8);
}
