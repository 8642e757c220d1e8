#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/hanim/x3d_export.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/tracking/calibration.hpp"
#include "hanimface/tracking/face_tracker.hpp"
#include "hanimface/tracking/landmark_tracks.hpp"

#include <fmt/format.h>

#include <unistd.h>
#include <chrono>
#include <cstdlib>
#include <optional>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

struct AnimateArgs {
  std::string input, face, points, calibration, output, neutral = "rest";
  int size = 640, calibration_frames = 100, train_mixes = 100, passes = 1;
  // 3 Hz: the calibrated codec loses least to the filter's lag (docs/tracking.md, "The One Euro
  // filter's setting") while a real video's jitter is still smoothed.
  double fps = 30.0, min_cutoff = 3.0, beta = 0.0;
  bool no_head_motion = false, no_filter = false, strict = false;
  GltfCompressArgs compress;
};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The tracks in the head frame: each frame's pose undone.
Tracks without_poses(Tracks t) {
  for (int f = 0; f < t.num_frames() && !t.poses.empty(); ++f)
    for (Eigen::Index k = 0; k < t.positions.cols() / 3; ++k)
      t.positions.block(f, 3 * k, 1, 3) = t.poses[static_cast<size_t>(f)]
                                              .unapply(t.positions.block(f, 3 * k, 1, 3).transpose().cast<double>())
                                              .transpose()
                                              .cast<float>();
  t.poses.clear();
  return t;
}

// What -o names, checked before any work: .pc2, .glb/.gltf, .x3d, or a folder of OBJ frames.
void check_output(const std::string& out) {
  const std::string ext = lower_extension(out);
  if (!ext.empty() && ext != ".pc2" && ext != ".glb" && ext != ".gltf" && ext != ".x3d")
    throw Error(fmt::format("animate: -o {}: expected .pc2, .glb, .gltf, .x3d or a folder (no extension)", out));
}

// Where the face's calibration is kept: beside the face (SHAPES/ -> SHAPES.calibration.json,
// x.glb -> x.calibration.json) when that folder is writable, else the user's cache folder.
fs::path default_calibration_path(const std::string& face, const std::string& hash) {
  fs::path p(face);
  if (p.filename().empty()) p = p.parent_path();
  const fs::path parent = p.parent_path().empty() ? fs::path(".") : p.parent_path();
  const std::string name = p.stem().string() + ".calibration.json";
  if (::access(parent.c_str(), W_OK) == 0) return parent / name;
  const char* xdg = std::getenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  const fs::path cache = xdg && *xdg ? fs::path(xdg) : fs::path(home && *home ? home : "/tmp") / ".cache";
  return cache / "hanimface" / (p.stem().string() + "-" + hash + ".calibration.json");
}

// The calibration at `path` when it fits this face, map and points. A file the user named must
// fit (Error otherwise); a cached one that does not is made again.
std::optional<TrackerCalibration> usable_calibration(const fs::path& path, bool named, const Mesh& mesh, const LandmarkMap& map,
                                                     const FeaturePoints& points) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return std::nullopt;
  try {
    TrackerCalibration cal = read_calibration(path);
    check_calibration(cal, mesh.V, map, path.string());
    if (cal.feature_names != points.names)
      throw Error(fmt::format("{}: made for {} other feature points", path.string(), cal.feature_names.size()));
    return cal;
  } catch (const Error& e) {
    if (named) throw;
    fmt::print("{}: does not fit this face ({}); calibrating again\n", path.string(), e.what());
    return std::nullopt;
  }
}

// The tracker's landmarks of every frame, all of one size; frames without a face are named.
LandmarkFrames track_input(const AnimateArgs& a, std::vector<fs::path>& images, const TempFolder& video) {
  images = input_images(a.input, video.path);
  TrackerOptions to;
  to.passes = a.passes;
  Progress progress("track", static_cast<std::int64_t>(images.size()));
  to.progress = &progress;
  const auto t0 = std::chrono::steady_clock::now();
  LandmarkFrames lm = track_images(images, to);
  progress.done();
  fmt::print("tracked {} frames in {:.1f} s, a face in {}\n", lm.num_frames(), seconds_since(t0), lm.num_found());
  if (lm.num_found() == 0)
    throw Error(fmt::format("animate: {}: MediaPipe found no face in any of its {} frames", a.input, lm.num_frames()));
  int first = -1;
  for (int f = 0; f < lm.num_frames(); ++f) {
    if (!lm.found[static_cast<size_t>(f)]) continue;
    if (first < 0) first = f;
    if (lm.widths[f] != lm.widths[first] || lm.heights[f] != lm.heights[first])
      throw Error(fmt::format("animate: {} is {}x{}, {} {}x{}: expected the frames of one video, all of one size",
                              images[static_cast<size_t>(f)].string(), lm.widths[f], lm.heights[f],
                              images[static_cast<size_t>(first)].string(), lm.widths[first], lm.heights[first]));
  }
  std::string lost;
  int n = 0;
  for (int f = 0; f < lm.num_frames(); ++f)
    if (!lm.found[static_cast<size_t>(f)]) lost += (n++ ? ", " : "") + std::to_string(lm.frames[f]);
  if (n > 0)
    warn(fmt::format("animate: no face in {} of {} frames ({}): bridged from the frames around them", n, lm.num_frames(),
                     excerpt(lost, 200)));
  return lm;
}

// The codec of the face: a hybrid partition and the region model, both fitted on its training frames.
FaceModel face_model(const BlendshapeSet& set, const FeaturePoints& points, const Split& split) {
  Animation train;
  train.rest = set.neutral.V;
  train.frames = split.train;
  PartitionOptions po;
  po.method = parse_partition_method("hybrid");
  po.measure_recovery = false;
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::VectorXi labels = partition_mesh(set.neutral, points.vertices, &train, po).labels;
  CodecOptions co;
  co.remove_rigid = false;
  co.frame_names = &split.train_names;
  Progress progress("fitting regions", static_cast<std::int64_t>(points.vertices.size()));
  co.progress = &progress;
  FaceModel model = fit_face_model(set.neutral, split.train, points.vertices, labels, points.names, points.loe, co);
  progress.done();
  fmt::print("encoded the face: {} regions on {} training frames in {:.1f} s\n", points.size(), split.train.rows(),
             seconds_since(t0));
  return model;
}

void write_output(const AnimateArgs& a, const FaceModel& model, const Tracks& tracks) {
  const std::string ext = lower_extension(a.output);
  if (ext == ".glb" || ext == ".gltf") {
    write_model_gltf(a.output, model, tracks, a.fps, a.compress);
  } else if (ext == ".x3d") {
    X3dExportOptions o;
    const X3dExportStats s = export_x3d(a.output, export_face_of_model(model, tracks, a.fps), o);
    fmt::print("{}: {} segments, {} displacers, {} interpolators, {} bytes\n", a.output, s.segments, s.displacers,
               s.interpolators, s.bytes);
  } else {
    Animation out;
    out.rest = model.mesh.V;
    out.frames = decode(model, tracks);
    out.fps = a.fps;
    write_animation(a.output, out, &model.mesh);
  }
}

void run_animate(const AnimateArgs& a) {
  check_output(a.output);
  if (a.calibration_frames < 1 || a.calibration_frames > 10000)
    throw Error(fmt::format("animate: --calibration-frames {}: expected 1..10000", a.calibration_frames));
  if (a.size < 64 || a.size > 4096) throw Error(fmt::format("animate: --size {}: expected 64..4096 pixels", a.size));
  if (!(a.fps > 0)) throw Error(fmt::format("animate: --fps {}: expected a positive rate", a.fps));
  LandmarkTrackOptions to;
  to.fps = a.fps;
  to.filter.enabled = !a.no_filter;
  to.filter.min_cutoff = a.min_cutoff;
  to.filter.beta = a.beta;
  parse_neutral_frame(a.neutral, to, "animate");
  const BlendshapeSet set = read_shape_source(a.face, a.strict);
  if (set.num_shapes() == 0) throw Error(fmt::format("animate: {} has no expression shapes to drive", a.face));
  const Mesh& mesh = set.neutral;
  const FeaturePoints points = points_of(mesh, a.points, "animate: --face " + a.face, "--points");
  const auto t0 = std::chrono::steady_clock::now();

  const TempFolder video("animate");
  std::vector<fs::path> images;
  const LandmarkFrames lm = track_input(a, images, video);
  LandmarkMap map = map_face(mesh, points.names, points.vertices, a.size, {}, "animate: --face " + a.face);

  // Training: every shape alone, then random mixes; the calibration renders the first of them.
  ComboOptions co;
  co.train_mixes = std::max(a.train_mixes, a.calibration_frames - set.num_shapes());
  const Split split = combination_split(set, co);
  const bool named = !a.calibration.empty();
  const fs::path cal_path = named ? fs::path(a.calibration) : default_calibration_path(a.face, position_hash_hex(mesh.V));
  std::optional<TrackerCalibration> cal = usable_calibration(cal_path, named, mesh, map, points);
  if (cal) {
    fmt::print("calibration: {} ({} frames)\n", cal_path.string(), cal->frames);
  } else {
    TrackerCalibrationOptions o;
    o.passes = a.passes;
    o.tracks = to;
    const Eigen::Index C = std::min<Eigen::Index>(a.calibration_frames, split.train.rows());
    Progress progress("calibrate", C);
    o.progress = &progress;
    cal = calibrate_tracker(mesh, map, points.names, points.vertices, split.train.topRows(C), o);
    progress.done();
    write_calibration(cal_path, *cal);
    fmt::print("calibration: {} frames of the face's shapes tracked, kept in {}\n", cal->frames, cal_path.string());
  }
  map.rigid = cal->rigid;
  to.expression_basis = cal->expression_basis;  // the pose solved as the calibration measured it
  LandmarkTrackInfo info;
  Tracks tracks = calibrated_and_bounded(*cal, mesh.V, landmark_tracks(map, mesh.V, lm, to, &info), "animate");
  if (info.neutral_frame >= 0) fmt::print("displacements measured from frame {}, the performer's neutral\n", info.neutral_frame);
  tracks = bridge_missing_frames(tracks, lm.frames);
  const bool x3d = lower_extension(a.output) == ".x3d";
  if (x3d && !a.no_head_motion)
    fmt::print("{}: H-Anim displacers carry the face's motion, not the head's: head motion left out\n", a.output);
  const bool head_motion = !a.no_head_motion && !x3d;
  if (!head_motion) tracks = without_poses(tracks);

  const FaceModel model = face_model(set, points, split);
  write_output(a, model, tracks);
  fmt::print("wrote {}: {} frames of {} vertices at {:g} fps{}, {:.1f} s in all\n", a.output, tracks.num_frames(),
             model.num_vertices(), a.fps, head_motion ? " with the head's motion" : "", seconds_since(t0));
}

}  // namespace

void add_animate_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "animate",
      "A video (or a folder of frames) -> an animated face in one step: the face's landmark map, the tracker calibrated "
      "on its own shapes (kept beside the face), MediaPipe's landmarks, the feature tracks, the codec, the export "
      "(docs/tracking.md)");
  auto a = std::make_shared<AnimateArgs>();
  cmd->add_option("VIDEO", a->input, "a video (needs ffmpeg), a folder of .png/.jpg frames in name order, or one image")
      ->required();
  cmd->add_option("--face", a->face,
                  "the face: a blendshape folder, a glTF/GLB with morph targets, or an X3D face with "
                  "displacers")
      ->required();
  cmd->add_option("--points", a->points,
                  "its feature points JSON (default: the shipped points of ICT-FaceKit and the procedural head)");
  cmd->add_option("-o,--output", a->output,
                  "output: .glb/.gltf (the decoder driven by the tracks), .pc2, .x3d, or a folder of OBJ frames")
      ->required();
  cmd->add_option("--calibration", a->calibration,
                  "the tracker calibration to use or make (default: FACE.calibration.json beside the face, made on first use)");
  cmd->add_option("--calibration-frames", a->calibration_frames, "training frames rendered and tracked for a new calibration")
      ->capture_default_str();
  cmd->add_option("--mixes", a->train_mixes, "random mixes of the shapes the codec trains on besides each shape")
      ->capture_default_str();
  cmd->add_option("--size", a->size, "size in pixels of the face's renders for the tracker")->capture_default_str();
  cmd->add_option("--fps", a->fps, "frames per second of the video")->capture_default_str();
  cmd->add_option("--neutral-frame", a->neutral,
                  "what motion is measured from: rest (the face's own render), a frame number (the performer's neutral), "
                  "or typical")
      ->capture_default_str();
  cmd->add_option("--min-cutoff", a->min_cutoff, "One Euro filter: cutoff at rest, Hz")->capture_default_str();
  cmd->add_option("--beta", a->beta, "One Euro filter: speed coefficient")->capture_default_str();
  cmd->add_flag("--no-filter", a->no_filter, "no temporal filter");
  cmd->add_option("--passes", a->passes, "tracker passes per frame (the last kept)")->capture_default_str();
  cmd->add_flag("--no-head-motion", a->no_head_motion, "the face only: leave the tracked head pose out");
  add_gltf_compress_options(cmd, a->compress);
  cmd->add_flag("--strict", a->strict, "repairable defects of the input are errors");
  cmd->callback([a] { run_animate(*a); });
}

}  // namespace hanimface::cli
