#include "hanimface/eval/closed_loop.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/eval/baselines.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/tracking/calibration.hpp"
#include "hanimface/tracking/face_tracker.hpp"

#include <fmt/format.h>

#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <optional>
#include <random>

namespace hanimface {

namespace fs = std::filesystem;

WeightCurves smooth_performance(const BlendshapeSet& set, const std::vector<std::string>& shapes_in,
                                const PerformanceOptions& o) {
  if (o.frames < 2 || !(o.fps > 0)) throw Error("performance: needs at least 2 frames and a positive fps");
  std::vector<std::string> shapes = shapes_in.empty() ? set.names : shapes_in;
  for (const auto& s : shapes)
    if (set.find(s) < 0) throw Error(fmt::format("performance: '{}' is not a shape of the set", s));
  std::mt19937 rng(o.seed);
  std::shuffle(shapes.begin(), shapes.end(), rng);
  if (static_cast<int>(shapes.size()) > o.active_shapes) shapes.resize(static_cast<size_t>(o.active_shapes));
  std::sort(shapes.begin(), shapes.end());
  WeightCurves c;
  c.names = shapes;
  c.fps = o.fps;
  c.W = MatrixXfR::Zero(o.frames, static_cast<Eigen::Index>(shapes.size()));
  const double T = o.frames / o.fps;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (size_t s = 0; s < shapes.size(); ++s) {
    const double len = std::min(T, o.min_length + u(rng) * (o.max_length - o.min_length));
    const double start = u(rng) * (T - len);
    const double peak = o.min_peak + u(rng) * (o.max_peak - o.min_peak);
    for (int f = 0; f < o.frames; ++f) {
      const double t = f / o.fps, x = (t - start) / len;
      if (x > 0 && x < 1) c.W(f, static_cast<Eigen::Index>(s)) = static_cast<float>(peak * std::sin(std::numbers::pi * x));
    }
  }
  for (int f = 0; f < o.frames; ++f) c.times.push_back(f / o.fps);
  if (o.head_degrees > 0) {
    c.head_rotation.resize(o.frames, 3);
    const double a = o.head_degrees * std::numbers::pi / 180.0, p1 = u(rng) * 6.28, p2 = u(rng) * 6.28;
    for (int f = 0; f < o.frames; ++f) {
      const double t = f / o.fps;
      c.head_rotation.row(f) << a * std::sin(2 * std::numbers::pi * t / T + p1),
          0.6 * a * std::sin(2 * std::numbers::pi * 1.5 * t / T + p2), 0.0;
    }
  }
  return c;
}

Eigen::VectorXd bounded_least_squares(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double ridge, double lo, double hi,
                                      int sweeps) {
  const Eigen::Index n = A.cols();
  const Eigen::MatrixXd G = A.transpose() * A;
  const Eigen::VectorXd h = A.transpose() * b;
  Eigen::VectorXd x = Eigen::VectorXd::Constant(n, std::clamp(0.0, lo, hi));
  Eigen::VectorXd g = G * x - h;  // gradient / 2 without the ridge
  for (int it = 0; it < sweeps; ++it) {
    double change = 0;
    for (Eigen::Index j = 0; j < n; ++j) {
      const double d = G(j, j) + ridge;
      if (!(d > 0)) continue;
      const double xj = std::clamp(x[j] - (g[j] + ridge * x[j]) / d, lo, hi);
      const double dx = xj - x[j];
      if (dx != 0) {
        g += G.col(j) * dx;
        x[j] = xj;
        change = std::max(change, std::abs(dx));
      }
    }
    if (change < 1e-10) break;
  }
  return x;
}

namespace {

MatrixXfR apply_poses(MatrixXfR frames, const std::vector<RigidPose>& poses) {
  for (Eigen::Index f = 0; f < frames.rows(); ++f) {
    const Eigen::Matrix3f R = poses[static_cast<size_t>(f)].rotation.toRotationMatrix().cast<float>();
    const Eigen::Vector3f t = poses[static_cast<size_t>(f)].translation.cast<float>();
    for (Eigen::Index v = 0; v < frames.cols() / 3; ++v) {
      const Eigen::Vector3f p = frames.block(f, 3 * v, 1, 3).transpose();
      frames.block(f, 3 * v, 1, 3) = (R * p + t).transpose();
    }
  }
  return frames;
}

struct SplitChoice {
  Split split;
  std::vector<std::string> performed;  ///< the shapes the performance plays (empty: all)
};

// Enough random mixes of the trained shapes for the calibration frames asked for.
SplitChoice choose_split(const BlendshapeSet& set, const std::string& name, int calibration_frames) {
  SplitChoice c;
  ComboOptions co;
  co.train_mixes = std::max(co.train_mixes, calibration_frames - set.num_shapes());
  if (name == "combos") {
    c.split = combination_split(set, co);
  } else if (name.rfind("leave-out:", 0) == 0) {
    const std::string group = name.substr(10);
    c.split = leave_out_split(set, group, co);
    for (const auto& n : set.names)
      if (expression_group(n) == group) c.performed.push_back(n);
  } else {
    throw Error(fmt::format("closed loop: split '{}': expected combos or leave-out:GROUP", name));
  }
  return c;
}

struct Tracked {
  LandmarkMap map;
  LandmarkFrames lm;
};

// The rest render and its map, then the performance's frames on the same camera.
Tracked track_performance(const Mesh& mesh, const Animation& truth_anim, const BoundingBox& box, const fs::path& work,
                          const std::vector<std::string>& region_names, const std::vector<int>& features,
                          const ClosedLoopOptions& o, ClosedLoopResult& res) {
  Tracked t{map_face(mesh, region_names, features, o.image_size, o.observe, "closed loop", work / "rest.png", o.paint), {}};
  const VertexColors paint = o.paint ? face_paint(mesh, region_names, features) : VertexColors();
  std::vector<fs::path> files;
  for (int f = 0; f < res.frames; ++f) {
    files.push_back(work / "frames" / fmt::format("frame_{:04d}.png", f));
    write_png(files.back(), tracking_render(mesh, truth_anim.frame(f).cast<double>(), box, o.image_size, nullptr, paint));
  }
  TrackerOptions to;
  res.features = static_cast<int>(features.size());
  res.observed = static_cast<int>(t.map.features.size());
  to.reset_each = false;
  to.passes = o.passes;
  to.progress = o.progress;
  const auto t0 = std::chrono::steady_clock::now();
  t.lm = track_images(files, to);
  res.track_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.frames_with_face = t.lm.num_found();
  write_landmarks_csv(work / "landmarks.csv", t.lm);
  return t;
}

// The calibration: training frames (no head motion) rendered on the same camera and tracked; the
// map takes its rigid landmarks.
std::optional<TrackerCalibration> closed_loop_calibration(const Mesh& mesh, const MatrixXfR& train,
                                                          const std::vector<std::string>& names, const std::vector<int>& features,
                                                          const fs::path& work, const ClosedLoopOptions& o, LandmarkMap& map) {
  if (o.calibration_frames <= 0) return std::nullopt;
  TrackerCalibrationOptions co;
  co.passes = o.passes;
  co.rigid = o.calibrated_rigid;
  co.expression_basis = o.expression_basis;
  co.max_residual = o.observe.max_residual;
  co.tracks = o.tracks;
  co.missing = o.missing;
  co.work_dir = work / "calibration";
  const Eigen::Index C = std::min<Eigen::Index>(o.calibration_frames, train.rows());
  TrackerCalibration cal = calibrate_tracker(mesh, map, names, features, train.topRows(C), co);
  map.rigid = cal.rigid;
  return cal;
}

// The region labels of the codec: the given ones, else fitted on the training frames only (the
// performance must not shape the regions).
Eigen::VectorXi codec_labels(const Mesh& mesh, const std::vector<int>& features, const Eigen::VectorXi& labels,
                             const MatrixXfR& train_frames) {
  Eigen::VectorXi region_labels = labels;
  if (region_labels.size() == 0) {
    Animation train;
    train.rest = mesh.V;
    train.frames = train_frames;
    PartitionOptions po;
    po.method = parse_partition_method("hybrid");
    po.progress = false;
    po.measure_recovery = false;
    region_labels = partition_mesh(mesh, features, &train, po).labels;
  }
  return region_labels;
}

struct Decoded {
  std::string name;
  MatrixXfR frames;
  bool true_pose = false;  // made with the true head pose (references), else the tracked one
};

void add(std::vector<Decoded>& decoded, std::string name, MatrixXfR frames, bool true_pose = false) {
  decoded.push_back({std::move(name), std::move(frames), true_pose});
}

// True head poses of the kept frames (evaluate_blendshapes turns the head about head_pivot).
std::vector<RigidPose> true_head_poses(const Mesh& mesh, const WeightCurves& weights, const std::vector<int>& kept) {
  std::vector<RigidPose> true_poses(kept.size());
  if (weights.head_rotation.rows() > 0) {
    const Eigen::Vector3d c = head_pivot(mesh);
    for (size_t i = 0; i < kept.size(); ++i) {
      const int f = kept[i];
      const Eigen::Matrix3d R =
          yaw_pitch_roll(weights.head_rotation(f, 0), weights.head_rotation(f, 1), weights.head_rotation(f, 2));
      true_poses[i].rotation = Eigen::Quaterniond(R);
      true_poses[i].translation = c - R * c;
    }
  }
  return true_poses;
}

// What the tracker delivers at the observed feature points, before any decode.
void measure_observed(const Tracks& tracks, const std::vector<RigidPose>& true_poses, const Eigen::MatrixXd& rest,
                      const std::vector<int>& features, const std::vector<int>& observed, ClosedLoopResult& res) {
  const size_t kept = true_poses.size();
  double motion = 0, err = 0;
  for (size_t i = 0; i < kept; ++i)
    for (size_t j = 0; j < observed.size(); ++j) {
      const int v = features[static_cast<size_t>(observed[j])];
      const Eigen::Vector3d t = res.truth.block(static_cast<Eigen::Index>(i), 3 * v, 1, 3).transpose().cast<double>();
      const Eigen::Vector3d x =
          tracks.positions.block(static_cast<Eigen::Index>(i), 3 * static_cast<Eigen::Index>(j), 1, 3).transpose().cast<double>();
      motion += (true_poses[i].unapply(t) - rest.row(v).transpose()).squaredNorm();
      err += (x - t).squaredNorm();
      res.observed_axis_rms += (tracks.poses[i].unapply(x) - true_poses[i].unapply(t)).cwiseAbs2();
    }
  const double n = static_cast<double>(kept * std::max<size_t>(1, observed.size()));
  res.observed_motion_rms = std::sqrt(motion / n);
  res.observed_error_rms = std::sqrt(err / n);
  res.observed_axis_rms = (res.observed_axis_rms / n).cwiseSqrt();
}

// The codec with the missing points filled by RBF, by the regression trained on the training
// frames, and by the model's own fill.
void add_codec_decodes(std::vector<Decoded>& decoded, const FaceModel& model, const Tracks& tracks, const Eigen::MatrixXd& rest,
                       const std::vector<int>& features, const std::vector<int>& observed, const MatrixXfR& train_dr,
                       const ClosedLoopOptions& o) {
  {
    MissingPointFill geo;
    geo.fit(rest, features, observed, nullptr, o.missing);
    add(decoded, "codec, missing points by RBF", decode(model, complete_tracks(model, tracks, geo)));
    MissingPointFill trained;
    trained.fit(rest, features, observed, &train_dr, o.missing);
    add(decoded, "codec, missing points by trained regression", decode(model, complete_tracks(model, tracks, trained)));
  }
  {
    // The model's own fill (expression/missing_points.hpp, the training's feature motion stored in
    // the model): what `hanimface decode` does with these tracks.
    Tracks partial;
    partial.names = model.region_names;
    partial.poses = tracks.poses;
    partial.frames = tracks.frames;
    partial.observed.assign(static_cast<size_t>(model.num_features()), 0);
    partial.positions = MatrixXfR::Zero(tracks.num_frames(), 3 * model.num_features());
    for (size_t i = 0; i < observed.size(); ++i) {
      partial.observed[static_cast<size_t>(observed[i])] = 1;
      partial.positions.middleCols(3 * observed[i], 3) = tracks.positions.middleCols(3 * static_cast<Eigen::Index>(i), 3);
    }
    add(decoded, "codec, missing points by the model's feature motion (decode)", decode(model, partial));
  }
}

// RBF from the observed points, and with the calibration the codec and RBF from the calibrated
// feature points.
void add_observed_decodes(std::vector<Decoded>& decoded, const FaceModel& model, const Tracks& tracks,
                          const std::optional<TrackerCalibration>& cal, const Eigen::MatrixXd& rest,
                          const std::vector<int>& features, const std::vector<int>& observed, ClosedLoopResult& res) {
  // Observed feature displacements in the head frame.
  std::vector<int> obs_vertices;
  for (int k : observed) obs_vertices.push_back(features[static_cast<size_t>(k)]);
  const MatrixXfR obs_dr = head_frame_displacements(tracks, rest, obs_vertices);
  RbfInterpolator rbf;
  rbf.fit(rest, obs_vertices);
  {
    MatrixXfR d = rbf.predict(obs_dr);
    add_rest(d, rest);
    add(decoded, "RBF from the observed points", apply_poses(std::move(d), tracks.poses));
  }
  if (cal) {
    res.calibration_frames = cal->frames;
    add(decoded, "codec, tracker calibrated on rendered training frames", decode(model, calibrated_tracks(*cal, rest, tracks)));
    // The observed points as the calibration re-estimates them (head frame), for RBF.
    const MatrixXfR dr_all = cal->fill.fill(obs_dr);
    MatrixXfR seen(dr_all.rows(), obs_dr.cols());
    for (size_t i = 0; i < observed.size(); ++i)
      seen.middleCols(3 * static_cast<Eigen::Index>(i), 3) = dr_all.middleCols(3 * observed[i], 3);
    MatrixXfR d = rbf.predict(seen);
    add_rest(d, rest);
    add(decoded, "RBF, tracker calibrated the same way", apply_poses(std::move(d), tracks.poses));
  }
}

// The rig solve: every shape's response at the landmarks' surface points (head frame), the
// landmarks that lie on the surface only. Returns the shapes' displacements played (#frames by 3#V).
MatrixXfR rig_solve(const BlendshapeSet& set, const LandmarkMap& map, const LandmarkTrackInfo& info, const Tracks& tracks,
                    const ClosedLoopOptions& o) {
  const Mesh& mesh = set.neutral;
  Mesh scratch;
  const Eigen::MatrixXi* F = &mesh.F;
  if (mesh.F.rows() == 0) {
    scratch = mesh;
    triangulate(scratch);
    F = &scratch.F;
  }
  std::vector<int> use;
  for (int l = 0; l < map.num_landmarks(); ++l)
    if (map.residual[l] <= o.observe.max_residual * map.diagonal) use.push_back(l);
  const Eigen::Index S = set.num_shapes(), U = static_cast<Eigen::Index>(use.size());
  Eigen::MatrixXd A(3 * U, S);
  for (Eigen::Index i = 0; i < U; ++i) {
    const int l = use[static_cast<size_t>(i)];
    for (Eigen::Index s = 0; s < S; ++s)
      for (int c = 0; c < 3; ++c) {
        double v = 0;
        for (int k = 0; k < 3; ++k)
          v += map.barycentric(l, k) * set.deltas(s, 3 * (*F)(map.triangle[static_cast<size_t>(l)], k) + c);
        A(3 * i + c, s) = v;
      }
  }
  const double ridge = o.rig_ridge * A.squaredNorm() / static_cast<double>(S);
  MatrixXfR W(tracks.num_frames(), S);
  for (int f = 0; f < tracks.num_frames(); ++f) {
    Eigen::VectorXd b(3 * U);
    for (Eigen::Index i = 0; i < U; ++i)
      b.segment<3>(3 * i) = info.landmark_displacements.block(f, 3 * use[static_cast<size_t>(i)], 1, 3).transpose();
    W.row(f) = bounded_least_squares(A, b, ridge, 0.0, 1.0).transpose().cast<float>();
  }
  return W * set.deltas;
}

// The codec fed the true feature points (head pose included): what the tracker loses.
Tracks true_tracks(const FaceModel& model, const MatrixXfR& truth, const std::vector<RigidPose>& true_poses,
                   const std::vector<int>& features) {
  Tracks exact;
  exact.names = model.region_names;
  exact.positions.resize(truth.rows(), 3 * model.num_features());
  exact.poses = true_poses;
  for (Eigen::Index f = 0; f < truth.rows(); ++f)
    for (int k = 0; k < model.num_features(); ++k)
      exact.positions.block(f, 3 * k, 1, 3) = truth.block(f, 3 * features[static_cast<size_t>(k)], 1, 3);
  return exact;
}

MatrixXfR unposed(const MatrixXfR& frames, const std::vector<RigidPose>& poses, const Eigen::MatrixXd& rest) {
  MatrixXfR out = frames;
  for (Eigen::Index f = 0; f < out.rows(); ++f)
    for (Eigen::Index v = 0; v < rest.rows(); ++v)
      out.block(f, 3 * v, 1, 3) = poses[static_cast<size_t>(f)]
                                      .unapply(frames.block(f, 3 * v, 1, 3).transpose().cast<double>())
                                      .transpose()
                                      .cast<float>();
  return out;
}

// Area of every moving skin vertex (its region's catalog area, an index into areas, which it
// extends), -1 elsewhere.
std::vector<int> vertex_areas(const MatrixXfR& truth_head, const Eigen::MatrixXd& rest, const Eigen::VectorXi& region_labels,
                              const std::vector<std::string>& region_names, int loe, const MetricsOptions& mo,
                              std::vector<std::string>& areas) {
  std::vector<int> vertex_area(static_cast<size_t>(rest.rows()), -1);
  const double threshold = mo.moving_threshold * bounding_box(rest).diagonal();
  for (Eigen::Index v = 0; v < rest.rows(); ++v) {
    if (!mo.mask.empty() && !mo.mask[static_cast<size_t>(v)]) continue;
    const int label = region_labels[v];
    if (label < 0 || label >= static_cast<int>(region_names.size())) continue;
    double moved = 0;
    for (Eigen::Index f = 0; f < truth_head.rows(); ++f)
      moved = std::max(moved, (truth_head.block(f, 3 * v, 1, 3).cast<double>() - rest.row(v)).norm());
    if (moved <= threshold) continue;
    const Region* region = find_region(loe, region_names[static_cast<size_t>(label)]);
    const std::string area = region ? region->area : "other";
    auto it = std::find(areas.begin(), areas.end(), area);
    if (it == areas.end()) it = areas.insert(areas.end(), area);
    vertex_area[static_cast<size_t>(v)] = static_cast<int>(it - areas.begin());
  }
  return vertex_area;
}

// One row per decode, its frames moved into res.decoded.
void score_decodes(std::vector<Decoded>& decoded, const MatrixXfR& truth_head, const std::vector<RigidPose>& true_poses,
                   const std::vector<RigidPose>& tracked_poses, const std::vector<int>& vertex_area, const Eigen::MatrixXd& rest,
                   const MetricsOptions& mo, ClosedLoopResult& res) {
  for (auto& d : decoded) {
    ClosedLoopRow row;
    row.method = d.name;
    const MatrixXfR head = unposed(d.frames, d.true_pose ? true_poses : tracked_poses, rest);
    row.error = compare_frames(truth_head, head, rest, mo);
    const Eigen::VectorXd vr = vertex_rms_error(truth_head, head);
    std::vector<double> sum(res.areas.size(), 0.0), count(res.areas.size(), 0.0);
    for (Eigen::Index v = 0; v < rest.rows(); ++v)
      if (const int a = vertex_area[static_cast<size_t>(v)]; a >= 0)
        sum[static_cast<size_t>(a)] += vr[v] * vr[v], count[static_cast<size_t>(a)] += 1;
    for (size_t a = 0; a < sum.size(); ++a) row.area_rmse.push_back(std::sqrt(sum[a] / count[a]));
    row.world = compare_frames(res.truth, d.frames, rest, mo);
    res.rows.push_back(std::move(row));
    res.decoded.push_back(std::move(d.frames));
  }
}

// The pose's error: rotation angle, and translation across the image (its depth is not observable).
void measure_pose_error(const Mesh& mesh, const LandmarkMap& map, const std::vector<RigidPose>& tracked_poses,
                        const std::vector<RigidPose>& true_poses, ClosedLoopResult& res) {
  const size_t kept = true_poses.size();
  double rot = 0, trans = 0;
  const Eigen::Vector3d toward = map.camera.axes.toward;
  for (size_t i = 0; i < kept; ++i) {
    rot += std::pow(tracked_poses[i].rotation.angularDistance(true_poses[i].rotation) * 180.0 / std::numbers::pi, 2);
    // Compare where each pose puts the head pivot, across the image plane.
    const Eigen::Vector3d c = head_pivot(mesh);
    Eigen::Vector3d d = tracked_poses[i].apply(c) - true_poses[i].apply(c);
    d -= d.dot(toward) * toward;
    trans += d.squaredNorm();
  }
  res.pose_rotation_rms_degrees = std::sqrt(rot / static_cast<double>(kept));
  res.pose_translation_rms = std::sqrt(trans / static_cast<double>(kept));
}

}  // namespace

ClosedLoopResult run_closed_loop(const BlendshapeSet& set, const std::vector<int>& features,
                                 const std::vector<std::string>& region_names, const Eigen::VectorXi& labels, int loe,
                                 const ClosedLoopOptions& o) {
  if (const std::string why = tracker_unavailable(); !why.empty()) throw Error("closed loop: the tracker cannot run: " + why);
  const Mesh& mesh = set.neutral;
  const Eigen::MatrixXd& rest = mesh.V;
  ClosedLoopResult res;
  res.split = o.split;
  // The split: training frames for the codec and the missing-point regression, the shapes performed.
  const SplitChoice choice = choose_split(set, o.split, o.calibration_frames);
  const Split& split = choice.split;
  res.weights = smooth_performance(set, choice.performed, o.performance);
  const Animation truth_anim = evaluate_blendshapes(set, res.weights);
  res.frames = truth_anim.num_frames();

  fs::path work = o.work_dir;
  const bool temp = work.empty();
  if (temp) work = fs::temp_directory_path() / fmt::format("hanimface_loop_{}_{}", ::getpid(), o.performance.seed);
  struct Cleanup {
    fs::path p;
    bool on;
    ~Cleanup() {
      std::error_code ec;
      if (on) fs::remove_all(p, ec);
    }
  } cleanup{work, temp};
  fs::create_directories(work / "frames");

  const BoundingBox box = bounding_box(rest);
  Tracked tracked = track_performance(mesh, truth_anim, box, work, region_names, features, o, res);
  LandmarkMap& map = tracked.map;
  const LandmarkFrames& lm = tracked.lm;
  const std::optional<TrackerCalibration> cal = closed_loop_calibration(mesh, split.train, region_names, features, work, o, map);
  res.rigid_landmarks = map.rigid;
  write_landmark_map(work / "map.json", map);
  LandmarkTrackInfo info;
  LandmarkTrackOptions to = o.tracks;
  if (cal) to.expression_basis = cal->expression_basis;
  const Tracks tracks = landmark_tracks(map, rest, lm, to, &info);
  // The truth on the frames with a face (the decodes exist only there).
  std::vector<int> kept;
  for (int f = 0; f < lm.num_frames(); ++f)
    if (lm.found[f]) kept.push_back(f);
  res.truth.resize(static_cast<Eigen::Index>(kept.size()), truth_anim.frames.cols());
  for (size_t i = 0; i < kept.size(); ++i) res.truth.row(static_cast<Eigen::Index>(i)) = truth_anim.frames.row(kept[i]);

  // The codec, trained on the split's training frames (no rigid motion in them).
  CodecOptions co = o.codec;
  co.remove_rigid = false;
  co.frame_names = &split.train_names;
  const Eigen::VectorXi region_labels = codec_labels(mesh, features, labels, split.train);
  const FaceModel model = fit_face_model(mesh, split.train, features, region_labels, region_names, loe, co);
  const MatrixXfR train_dr = feature_displacements(split.train, rest, features);
  const std::vector<int> observed = observed_regions(model, tracks.names);
  std::vector<int> obs_sorted = observed;
  std::sort(obs_sorted.begin(), obs_sorted.end());
  // landmark_tracks lists the features in the map's order, which is the model's: ascending.
  if (obs_sorted != observed) throw Error("closed loop: the observed features are not in model order");

  std::vector<Decoded> decoded;
  const std::vector<RigidPose> true_poses = true_head_poses(mesh, res.weights, kept);
  measure_observed(tracks, true_poses, rest, features, observed, res);
  {
    MatrixXfR d = MatrixXfR::Zero(static_cast<Eigen::Index>(kept.size()), 3 * rest.rows());
    add_rest(d, rest);
    add(decoded, "no motion (the motion to recover)", apply_poses(std::move(d), true_poses), true);
  }
  add_codec_decodes(decoded, model, tracks, rest, features, observed, train_dr, o);
  add_observed_decodes(decoded, model, tracks, cal, rest, features, observed, res);
  {
    MatrixXfR d = rig_solve(set, map, info, tracks, o);
    add_rest(d, rest);
    add(decoded, fmt::format("rig solve: {} weights by least squares, blendshapes played", set.num_shapes()),
        apply_poses(std::move(d), tracks.poses));
  }
  {
    MatrixXfR d = MatrixXfR::Zero(tracks.num_frames(), 3 * rest.rows());
    add_rest(d, rest);
    Tracks exact = true_tracks(model, res.truth, true_poses, features);
    add(decoded, "codec from the true feature points (no tracker)", decode(model, exact), true);
    exact.frames.assign(kept.begin(), kept.end());
    write_tracks_csv(work / "true_tracks.csv", exact);
    write_tracks_csv(work / "tracks.csv", tracks);
  }
  MetricsOptions mo;
  mo.mask = visible_skin_mask(mesh);
  // In the head frame: each side's own pose removed (the truth's true pose, a decode's tracked
  // pose), so the rows compare expressions; the pose's own error is reported apart. The depth of
  // the head is not observable in an orthographic front view, nor in MediaPipe's z (relative to
  // the face), so world positions carry the pose's depth error whatever the decode.
  const MatrixXfR truth_head = unposed(res.truth, true_poses, rest);
  const std::vector<int> vertex_area = vertex_areas(truth_head, rest, region_labels, region_names, loe, mo, res.areas);
  score_decodes(decoded, truth_head, true_poses, tracks.poses, vertex_area, rest, mo, res);
  measure_pose_error(mesh, map, tracks.poses, true_poses, res);
  double best = -1;
  for (Eigen::Index f = 0; f < res.truth.rows(); ++f) {
    double m = 0;
    for (Eigen::Index v = 0; v < rest.rows(); ++v)
      if (mo.mask.empty() || mo.mask[static_cast<size_t>(v)])
        m += (res.truth.block(f, 3 * v, 1, 3).cast<double>() - rest.row(v)).squaredNorm();
    if (m > best) best = m, res.showcase_frame = static_cast<int>(f);
  }
  return res;
}

std::string closed_loop_markdown(const ClosedLoopResult& r) {
  std::string s = fmt::format(
      "Split `{}`: {} frames, a face found in {}; {} of {} feature points observed; MediaPipe {:.1f} s; {} training frames "
      "tracked for the calibration. "
      "The observed points move by {:.3g} RMS (head pose removed); their tracked positions are {:.3g} RMS off (in the head frame "
      "x {:.3g}, y {:.3g}, z {:.3g}).\n\n",
      r.split, r.frames, r.frames_with_face, r.observed, r.features, r.track_seconds, r.calibration_frames, r.observed_motion_rms,
      r.observed_error_rms, r.observed_axis_rms.x(), r.observed_axis_rms.y(), r.observed_axis_rms.z());
  s += fmt::format("Head pose: rotation off by {:.3g} degrees RMS, the head's pivot by {:.3g} across the image.\n\n",
                   r.pose_rotation_rms_degrees, r.pose_translation_rms);
  s += "| method | skin RMSE | skin max | moving RMSE | moving max | world skin RMSE |\n|---|---|---|---|---|---|\n";
  for (const auto& row : r.rows) {
    const auto& e = row.error;
    s += fmt::format("| {} | {:.3g} ({:.2f}%) | {:.3g} | {:.3g} ({:.2f}%) | {:.3g} | {:.3g} |\n", row.method, e.mask_rmse,
                     e.mask_rmse_pct, e.mask_max, e.moving_rmse, e.moving_rmse_pct, e.moving_max, row.world.mask_rmse);
  }
  if (!r.areas.empty()) {
    s += "\nSkin RMSE by area (head frame, the moving skin of the regions in each catalog area):\n\n| method |";
    for (const auto& a : r.areas) s += " " + a + " |";
    s += "\n|---|";
    for (size_t i = 0; i < r.areas.size(); ++i) s += "---|";
    s += "\n";
    for (const auto& row : r.rows) {
      s += "| " + row.method + " |";
      for (double v : row.area_rmse) s += fmt::format(" {:.3g} |", v);
      s += "\n";
    }
  }
  return s;
}

}  // namespace hanimface
