#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/eval/closed_loop.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/render/render.hpp"
#include "hanimface/tracking/calibration.hpp"
#include "hanimface/tracking/face_tracker.hpp"
#include "hanimface/tracking/landmark_map.hpp"
#include "hanimface/tracking/landmark_tracks.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <memory>
#include <optional>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

struct TrackArgs {
  std::string input, output;
  bool reset_each = false, webgl = false;
  int passes = 1;
};

void run_track(const TrackArgs& a) {
  const TempFolder temp("video");
  const std::vector<fs::path> images = input_images(a.input, temp.path);
  TrackerOptions options;
  options.reset_each = a.reset_each;
  options.webgl = a.webgl;
  options.passes = a.passes;
  Progress progress("track", static_cast<std::int64_t>(images.size()));
  options.progress = &progress;
  const auto t0 = std::chrono::steady_clock::now();
  const LandmarkFrames lm = track_images(images, options);
  progress.done();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_landmarks_csv(a.output, lm);
  std::string missing;
  for (int f = 0; f < lm.num_frames(); ++f)
    if (!lm.found[f]) missing += (missing.empty() ? "" : ", ") + images[static_cast<size_t>(f)].filename().string();
  fmt::print("wrote {}: {} frames, a face in {} ({} landmarks each), {:.1f} s ({:.2f} s per frame)\n", a.output, lm.num_frames(),
             lm.num_found(), lm.num_landmarks, s, s / lm.num_frames());
  if (!missing.empty()) fmt::print(stderr, "hanimface: warning: no face found in {}\n", excerpt(missing, 400));
}

struct MapArgs {
  std::string mesh, points, output, png, landmarks;
  int size = 640;
  double radius = 0.03;
  bool strict = false;
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(std::lround(q * static_cast<double>(v.size() - 1)))];
}

void run_map(const MapArgs& a) {
  MeshReadOptions ro = read_options();
  ro.strict = a.strict;
  const Mesh mesh = read_mesh(a.mesh, ro);
  FeaturePoints points;
  if (!a.points.empty()) {
    points = read_points_json(a.points);
    check_points(points, mesh, a.points);
  }
  if (a.size < 64 || a.size > 4096) throw Error(fmt::format("landmark-map: --size {}: expected 64..4096 pixels", a.size));
  ObserveOptions oo;
  oo.radius = a.radius;
  LandmarkMap map;
  if (a.landmarks.empty()) {
    map = map_face(mesh, points.names, points.vertices, a.size, oo, "landmark-map: " + a.mesh, a.png);
  } else {
    RenderCamera camera;
    const Image image =
        tracking_render(mesh, mesh.V, bounding_box(mesh.V), a.size, &camera, face_paint(mesh, points.names, points.vertices));
    const LandmarkFrames lm = read_landmarks_csv(a.landmarks);
    if (!a.png.empty()) write_png(a.png, image);
    if (!lm.found[0])
      throw Error(
          fmt::format("landmark-map: MediaPipe found no face in the front render of {} ({}x{}); a face looking toward +Z, "
                      "Y up, is expected",
                      a.mesh, a.size, a.size));
    if (lm.widths[0] != a.size || lm.heights[0] != a.size)
      throw Error(fmt::format("landmark-map: {} is {}x{}, the render {}x{} (give the landmarks of this command's --png render)",
                              a.landmarks, lm.widths[0], lm.heights[0], a.size, a.size));
    map = map_landmarks(mesh, lm.frame(0), camera, a.size, a.size);
    map.paint = face_paint_version();
    if (points.size() > 0) observe_features(map, mesh, points.names, points.vertices, oo);
  }
  write_landmark_map(a.output, map);
  std::vector<double> res(map.residual.data(), map.residual.data() + map.residual.size());
  const int hits = static_cast<int>(std::count(map.hit.begin(), map.hit.end(), true));
  fmt::print(
      "wrote {}: {} landmarks ({} on the surface by their ray, the rest by closest point), residual median {:.4g} "
      "({:.2f}% of the diagonal {:.4g}), 90% {:.4g} ({:.2f}%), max {:.4g} ({:.2f}%); {} rigid landmarks",
      a.output, map.num_landmarks(), hits, quantile(res, 0.5), 100 * quantile(res, 0.5) / map.diagonal, map.diagonal,
      quantile(res, 0.9), 100 * quantile(res, 0.9) / map.diagonal, quantile(res, 1.0), 100 * quantile(res, 1.0) / map.diagonal,
      map.rigid.size());
  if (points.size() > 0) fmt::print("; {} of {} feature points observed", map.features.size(), points.size());
  fmt::print("\n");
}

// Error unless `map` (read from `map_file`) was made on `mesh` (read from `mesh_file`).
void check_map_mesh(const LandmarkMap& map, const Mesh& mesh, const std::string& map_file, const std::string& mesh_file,
                    const std::string& command) {
  if (mesh.num_vertices() != map.num_vertices || position_hash_hex(mesh.V) != map.mesh_hash)
    throw Error(fmt::format("{}: {} is not the mesh {} was made on ({} vertices, hash {}; the map's {}, {})", command, mesh_file,
                            map_file, mesh.num_vertices(), position_hash_hex(mesh.V), map.num_vertices, map.mesh_hash));
}

struct CalibrateArgs {
  std::string anim, points, map, output, keep;
  int frames = 100, rigid = 24, passes = 1, expression_basis = 0;
  unsigned seed = 1;
  bool strict = false;
};

void run_calibrate(const CalibrateArgs& a) {
  const BlendshapeSet set = read_shape_source(a.anim, a.strict);
  if (set.num_shapes() == 0) throw Error(fmt::format("calibrate: {} has no expression shapes to calibrate on", a.anim));
  const LandmarkMap map = read_landmark_map(a.map);
  check_map_mesh(map, set.neutral, a.map, a.anim, "calibrate");
  const FeaturePoints points = read_points_json(a.points);
  check_points(points, set.neutral, a.points);
  if (a.frames < 1 || a.frames > 10000) throw Error(fmt::format("calibrate: --frames {}: expected 1..10000", a.frames));
  // Every shape alone, then random mixes of 2 to 4 of them (as the closed loop's training).
  ComboOptions co;
  co.train_mixes = std::max(0, a.frames - set.num_shapes());
  co.seed = a.seed;
  const Split split = combination_split(set, co);
  const MatrixXfR train = split.train.topRows(std::min<Eigen::Index>(a.frames, split.train.rows()));
  TrackerCalibrationOptions o;
  o.passes = a.passes;
  o.rigid = a.rigid;
  o.expression_basis = a.expression_basis;
  if (!a.keep.empty()) o.work_dir = a.keep;
  Progress progress("calibrate", train.rows());
  o.progress = &progress;
  const auto t0 = std::chrono::steady_clock::now();
  const TrackerCalibration cal = calibrate_tracker(set.neutral, map, points.names, points.vertices, train, o);
  progress.done();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  write_calibration(a.output, cal);
  fmt::print(
      "wrote {}: {} of {} rendered training frames tracked ({:.1f} s), {} rigid landmarks, {} observed feature points "
      "calibrated, {} filled\n",
      a.output, cal.frames, train.rows(), s, cal.rigid.size(), cal.fill.observed().size(), cal.fill.missing().size());
  if (cal.frames < train.rows())
    fmt::print(stderr, "hanimface: warning: calibrate: no face found in {} of the {} training renders\n",
               train.rows() - cal.frames, train.rows());
}

struct TracksArgs {
  std::string landmarks, map, mesh, output, neutral = "rest", calibration;
  double fps = 30.0, min_cutoff = 1.0, beta = 0.0, pose_depth_weight = 1.0;
  bool no_filter = false, strict = false;
};

void run_tracks(const TracksArgs& a) {
  const LandmarkFrames lm = read_landmarks_csv(a.landmarks);
  LandmarkMap map = read_landmark_map(a.map);
  MeshReadOptions ro = read_options();
  ro.strict = a.strict;
  const Mesh mesh = read_mesh(a.mesh, ro);
  check_map_mesh(map, mesh, a.map, a.mesh, "landmark-tracks");
  std::optional<TrackerCalibration> cal;
  if (!a.calibration.empty()) {
    cal = read_calibration(a.calibration);
    check_calibration(*cal, mesh.V, map, a.calibration);
    map.rigid = cal->rigid;
  }
  LandmarkTrackOptions o;
  o.fps = a.fps;
  o.filter.enabled = !a.no_filter;
  o.filter.min_cutoff = a.min_cutoff;
  o.filter.beta = a.beta;
  o.pose_depth_weight = a.pose_depth_weight;
  parse_neutral_frame(a.neutral, o, "landmark-tracks");
  if (cal) o.expression_basis = cal->expression_basis;  // the pose solved as the calibration measured it
  LandmarkTrackInfo info;
  Tracks t = landmark_tracks(map, mesh.V, lm, o, &info);
  const size_t seen = t.names.size();
  if (cal) t = calibrated_and_bounded(*cal, mesh.V, t, "landmark-tracks");
  write_tracks_csv(a.output, t);
  fmt::print("wrote {}: {} frames of {} {}feature points with the head pose (scale median {:.4g}, rigid RMS median {:.4g})",
             a.output, t.num_frames(), t.names.size(), cal ? "" : "observed ", quantile(info.scale, 0.5),
             quantile(info.pose_rms, 0.5));
  if (cal)
    fmt::print("; {} observed and calibrated by {} ({} frames), {} filled", seen, a.calibration, cal->frames,
               t.names.size() - seen);
  fmt::print("\n");
  if (info.neutral_frame >= 0) fmt::print("displacements measured from frame {}, the performer's neutral\n", info.neutral_frame);
  if (!info.skipped.empty())
    fmt::print(stderr, "hanimface: warning: {}: {} frames without a face left out\n", a.landmarks, info.skipped.size());
}

struct EvalArgs {
  std::string anim, points, labels, out, split = "combos";
  int frames = 60, size = 640;
  unsigned seed = 1;
  double min_cutoff = 1.0, beta = 0.0, head_degrees = 6.0, depth_weight = 1.0, radius = 0.03, pose_depth_weight = 1.0;
  int calibration = 100, passes = 1, calibrated_rigid = 24, expression_basis = 0;
  bool no_filter = false, keep = false, no_scale = false, gray = false;
};

void run_eval(const EvalArgs& a) {
  const BlendshapeSet set = read_blendshape_folder(a.anim);
  Mesh mesh = set.neutral;
  const FeaturePoints points = read_points_json(a.points);
  check_points(points, mesh, a.points);
  Eigen::VectorXi labels;
  if (!a.labels.empty()) {
    const RegionLabels rl = read_labels_json(a.labels);
    check_labels(rl, mesh, a.labels);
    if (rl.region_names != points.names)
      throw Error(fmt::format("{}: the regions must be the feature points of {}, in their order", a.labels, a.points));
    labels = rl.labels;
  }
  ClosedLoopOptions o;
  o.split = a.split;
  o.performance.frames = a.frames;
  o.performance.seed = a.seed;
  o.performance.head_degrees = a.head_degrees;
  o.image_size = a.size;
  o.tracks.filter.enabled = !a.no_filter;
  o.tracks.filter.min_cutoff = a.min_cutoff;
  o.tracks.filter.beta = a.beta;
  o.tracks.depth_weight = a.depth_weight;
  o.tracks.pose_depth_weight = a.pose_depth_weight;
  o.observe.radius = a.radius;
  o.calibration_frames = a.calibration;
  o.tracks.fit_scale = !a.no_scale;
  o.passes = a.passes;
  o.calibrated_rigid = a.calibrated_rigid;
  o.paint = !a.gray;
  o.expression_basis = a.expression_basis;
  if (a.keep) o.work_dir = fs::path(a.out) / "work";
  Progress progress("track", a.frames);
  o.progress = &progress;
  const ClosedLoopResult r = run_closed_loop(set, points.vertices, points.names, labels, points.loe, o);
  progress.done();
  const std::string md = closed_loop_markdown(r);
  fs::create_directories(a.out);
  write_file_atomic(fs::path(a.out) / "tracking.md", [&](std::ostream& os) { os << md; });
  nlohmann::json j;
  j["split"] = r.split;
  j["frames"] = r.frames;
  j["frames_with_face"] = r.frames_with_face;
  j["features"] = r.features;
  j["observed"] = r.observed;
  j["track_seconds"] = r.track_seconds;
  j["calibration_frames"] = r.calibration_frames;
  j["rigid_landmarks"] = r.rigid_landmarks;
  j["pose_rotation_rms_degrees"] = r.pose_rotation_rms_degrees;
  j["pose_translation_rms"] = r.pose_translation_rms;
  j["observed_motion_rms"] = r.observed_motion_rms;
  j["observed_error_rms"] = r.observed_error_rms;
  for (const auto& row : r.rows)
    j["rows"].push_back({{"method", row.method},
                         {"skin_rmse", row.error.mask_rmse},
                         {"skin_max", row.error.mask_max},
                         {"moving_rmse", row.error.moving_rmse},
                         {"moving_max", row.error.moving_max},
                         {"diagonal", row.error.diagonal},
                         {"world_skin_rmse", row.world.mask_rmse},
                         {"area_rmse", row.area_rmse}});
  j["areas"] = r.areas;
  write_file_atomic(fs::path(a.out) / "tracking.json", [&](std::ostream& os) { os << j.dump(1) << '\n'; });
  // The frame that moves most: truth, the codec (trained fill), RBF, the rig solve.
  const BoundingBox box = bounding_box(mesh.V);
  const int f = r.showcase_frame;
  auto frame_of = [&](const MatrixXfR& frames) {
    Eigen::MatrixXd V(mesh.num_vertices(), 3);
    for (int v = 0; v < mesh.num_vertices(); ++v) V.row(v) = frames.block(f, 3 * v, 1, 3).cast<double>();
    return tracking_render(mesh, V, box, 400);
  };
  std::vector<Image> pics = {frame_of(r.truth)};
  std::vector<std::string> captions = {"truth"};
  // Captions and the start of the row names they show.
  const std::pair<const char*, const char*> shown[] = {{"codec, calibrated", "codec, tracker calibrated"},
                                                       {"codec, RBF fill", "codec, missing points by RBF"},
                                                       {"RBF", "RBF from the observed"},
                                                       {"rig solve", "rig solve"}};
  for (const auto& [caption, prefix] : shown)
    for (size_t i = 0; i < r.rows.size(); ++i)
      if (r.rows[i].method.rfind(prefix, 0) == 0) {
        pics.push_back(frame_of(r.decoded[i]));
        captions.emplace_back(caption);
      }
  // Each picture with its caption above.
  JoinOptions join;
  join.background = {34, 38, 46};
  join.caption_height = 28;
  write_png(fs::path(a.out) / "tracking-frame.png", join_side_by_side(pics, captions, join));
  fmt::print("{}\nwrote {}/tracking.md, tracking.json, tracking-frame.png (frame {})\n", md, a.out, f);
}

}  // namespace

void add_track_commands(CLI::App& app) {
  {
    auto* cmd = app.add_subcommand(
        "track",
        "Face landmarks of every frame: MediaPipe Face Mesh (npm, in headless chromium) over a folder of PNG/JPEG frames "
        "(name order), one image, or a video (ffmpeg) -> landmark CSV (docs/tracking.md)");
    auto a = std::make_shared<TrackArgs>();
    cmd->add_option("FRAMES", a->input, "folder of .png/.jpg frames, an image, or a video file (needs ffmpeg)")->required();
    cmd->add_option("-o,--output", a->output, "landmark CSV to write")->required();
    cmd->add_flag("--reset-each", a->reset_each, "detect the face afresh in every image (unrelated images, not a sequence)");
    cmd->add_flag("--webgl", a->webgl, "WebGL inference (SwiftShader here) instead of the faster CPU path");
    cmd->add_option("--passes", a->passes, "send each frame this many times, keep the last (less lag on a turning head)")
        ->capture_default_str();
    cmd->callback([a] { run_track(*a); });
  }
  {
    auto* cmd = app.add_subcommand(
        "landmark-map",
        "Cast MediaPipe's landmarks, found on a front render of the mesh, back onto its surface: a surface point and a "
        "residual per landmark, the rigid landmarks for the head pose, and the feature points they observe (docs/tracking.md)");
    auto a = std::make_shared<MapArgs>();
    cmd->add_option("MESH", a->mesh, "the face mesh (Y up, looking toward +Z)")->required();
    cmd->add_option("-o,--output", a->output, "landmark map JSON to write")->required();
    cmd->add_option("--points", a->points, "feature points JSON: which of them the landmarks observe");
    cmd->add_option("--png", a->png, "also write the front render the landmarks are found on");
    cmd->add_option("--landmarks", a->landmarks, "landmark CSV of that render (from `track`) instead of running the tracker");
    cmd->add_option("--size", a->size, "render size in pixels")->capture_default_str();
    cmd->add_option("--radius", a->radius,
                    "a feature point is observed when a landmark lies this fraction of the diagonal from it")
        ->capture_default_str();
    cmd->add_flag("--strict", a->strict, "repairable defects of the mesh are errors");
    cmd->callback([a] { run_map(*a); });
  }
  {
    auto* cmd = app.add_subcommand(
        "landmark-tracks",
        "Landmark CSV -> the codec's tracks CSV of the observed feature points: head pose by a similarity fit of the rigid "
        "landmarks, displacements in the head frame, a One Euro filter (docs/tracking.md)");
    auto a = std::make_shared<TracksArgs>();
    cmd->add_option("LANDMARKS", a->landmarks, "landmark CSV from `track`")->required();
    cmd->add_option("--map", a->map, "landmark map JSON from `landmark-map`")->required();
    cmd->add_option("--mesh", a->mesh, "the mesh the map was made on")->required();
    cmd->add_option("-o,--output", a->output, "tracks CSV to write")->required();
    cmd->add_option("--fps", a->fps, "frames per second of the landmarks")->capture_default_str();
    cmd->add_option("--min-cutoff", a->min_cutoff, "One Euro filter: cutoff at rest, Hz")->capture_default_str();
    cmd->add_option("--beta", a->beta, "One Euro filter: cutoff increase per image width per second of speed")
        ->capture_default_str();
    cmd->add_option("--pose-depth-weight", a->pose_depth_weight,
                    "weight of the rigid landmarks' depth in the head-pose fit (1: a 3D similarity fit; 0: the image "
                    "plane decides the rotation)")
        ->capture_default_str();
    cmd->add_option("--neutral-frame", a->neutral,
                    "what displacements are measured from: rest (the map's render of the mesh), a frame number (the "
                    "performer's own neutral), or typical (the frame nearest the sequence's median face)")
        ->capture_default_str();
    cmd->add_option("--calibration", a->calibration,
                    "tracker calibration JSON from `calibrate`: its rigid landmarks for the head pose, the tracker's "
                    "under-reading undone and every feature point filled");
    cmd->add_flag("--no-filter", a->no_filter, "no temporal filter");
    cmd->add_flag("--strict", a->strict, "repairable defects of the mesh are errors");
    cmd->callback([a] { run_tracks(*a); });
  }
  {
    auto* cmd = app.add_subcommand(
        "calibrate",
        "Calibrate the tracker for one face: render its shapes and mixes of them on the landmark map's camera, track them, "
        "and fit the map from what MediaPipe reports to every feature point's motion -> calibration JSON for "
        "`landmark-tracks --calibration` (docs/tracking.md)");
    auto a = std::make_shared<CalibrateArgs>();
    cmd->add_option("SHAPES", a->anim, "the face's expression shapes: blendshape folder, glTF/GLB with morph targets, X3D")
        ->required();
    cmd->add_option("--points", a->points, "feature points JSON of its neutral mesh")->required();
    cmd->add_option("--map", a->map, "landmark map JSON of its neutral mesh, from `landmark-map --points`")->required();
    cmd->add_option("-o,--output", a->output, "calibration JSON to write")->required();
    cmd->add_option("--frames", a->frames, "training frames rendered and tracked: every shape alone, then random mixes")
        ->capture_default_str();
    cmd->add_option("--seed", a->seed, "random seed of the mixes")->capture_default_str();
    cmd->add_option("--rigid", a->rigid,
                    "the head pose is fitted on this many landmarks that move least in the frames (0: the map's)")
        ->capture_default_str();
    cmd->add_option("--joint-basis", a->expression_basis,
                    "keep this many directions of the landmarks' expression motion, so that landmark-tracks and "
                    "animate solve the head pose and the expression together (0: the pose from the rigid landmarks)")
        ->capture_default_str();
    cmd->add_option("--passes", a->passes, "tracker passes per frame (the last kept)")->capture_default_str();
    cmd->add_option("--keep", a->keep, "keep the rendered frames in this folder");
    cmd->add_flag("--strict", a->strict, "repairable defects of the mesh are errors");
    cmd->callback([a] { run_calibrate(*a); });
  }
  {
    auto* cmd = app.add_subcommand(
        "track-eval",
        "The closed loop: render a performance of a blendshape folder, track it with MediaPipe, decode, and compare every "
        "vertex with the truth beside RBF and a blendshape-weight solve on the same landmarks (docs/tracking.md)");
    auto a = std::make_shared<EvalArgs>();
    cmd->add_option("--anim", a->anim, "blendshape folder (ICT-FaceKit's FaceXModel)")->required();
    cmd->add_option("--points", a->points, "feature points JSON of its neutral mesh")->required();
    cmd->add_option("--labels", a->labels, "region labels JSON (default: a hybrid partition of the training frames)");
    cmd->add_option("--split", a->split, "combos | leave-out:GROUP (mouth, eye, brow, cheek, nose)")->capture_default_str();
    cmd->add_option("--frames", a->frames, "frames of the performance")->capture_default_str();
    cmd->add_option("--size", a->size, "render size in pixels")->capture_default_str();
    cmd->add_option("--seed", a->seed, "random seed of the performance")->capture_default_str();
    cmd->add_option("--head-degrees", a->head_degrees, "head yaw/pitch swing of the performance")->capture_default_str();
    cmd->add_option("--min-cutoff", a->min_cutoff, "One Euro filter: cutoff at rest, Hz")->capture_default_str();
    cmd->add_option("--beta", a->beta, "One Euro filter: speed coefficient")->capture_default_str();
    cmd->add_flag("--no-filter", a->no_filter, "no temporal filter");
    cmd->add_option("--depth-weight", a->depth_weight,
                    "weight of the landmarks' motion along the camera axis (0: image plane only)")
        ->capture_default_str();
    cmd->add_option("--pose-depth-weight", a->pose_depth_weight,
                    "weight of the rigid landmarks' depth in the head-pose fit (1: a 3D similarity fit; 0: the image "
                    "plane decides the rotation)")
        ->capture_default_str();
    cmd->add_option("--radius", a->radius,
                    "a feature point is observed when a landmark lies this fraction of the diagonal from it")
        ->capture_default_str();
    cmd->add_option("--calibration", a->calibration, "training frames rendered and tracked to calibrate the tracker (0: none)")
        ->capture_default_str();
    cmd->add_option("--passes", a->passes, "tracker passes per frame (the last kept)")->capture_default_str();
    cmd->add_option("--calibrated-rigid", a->calibrated_rigid,
                    "with the calibration: fit the head pose on this many landmarks that move least in it (0: MediaPipe's "
                    "forehead, nose bridge and temples)")
        ->capture_default_str();
    cmd->add_option("--joint-basis", a->expression_basis,
                    "with the calibration: solve the head pose and the expression together on this many directions of "
                    "the landmarks' expression motion (0: the pose from the rigid landmarks alone)")
        ->capture_default_str();
    cmd->add_flag("--no-scale", a->no_scale, "head pose without scale (rotation and translation only)");
    cmd->add_flag("--gray", a->gray,
                  "render every frame gray instead of in the face's colours (skin, lips, brows, irises: docs/tracking.md)");
    cmd->add_flag("--keep", a->keep, "keep the rendered frames, landmarks and map in OUT/work");
    cmd->add_option("-o,--out", a->out, "output folder")->required();
    cmd->callback([a] { run_eval(*a); });
  }
}

}  // namespace hanimface::cli
