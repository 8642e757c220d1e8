#pragma once
/// \file The closed loop, measured: an animation whose truth is known (a blendshape set driven by
/// smooth weight curves) is rendered, tracked by MediaPipe, turned into feature tracks, decoded, and
/// every vertex compared with the truth, beside baselines fed the same landmarks:
/// - the region codec (trained on the split's training frames) with the missing points filled by
///   geometry, and by the regression fitted on the training frames (tracking/tracker_fill.hpp);
/// - RBF interpolation of the observed feature points' displacements over the rest mesh;
/// - the rig solve of tracker-driven avatars: the shapes' weights (all of them, in [0, 1]) solved
///   from the landmarks' displacements by least squares, then the blendshapes played;
/// - the codec and RBF with the tracker calibrated: the split's training frames rendered and
///   tracked, and every feature point regressed on the measured ones (MissingPointFill's
///   measured mode), which learns how the tracker under-reads this face's motion;
/// - references: no motion, and the codec decoded from the true positions of all feature points
///   (what the tracker loses).

#include "hanimface/eval/metrics.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/tracking/landmark_map.hpp"
#include "hanimface/tracking/landmark_tracks.hpp"
#include "hanimface/tracking/tracker_fill.hpp"

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

class Progress;

/// Smooth weight curves: each chosen shape rises and falls once (a half sine) at a random time,
/// with a random length and peak, over `frames` frames at `fps`.
struct PerformanceOptions {
  int frames = 60;
  double fps = 30.0;
  int active_shapes = 12;                     ///< shapes taking part (all when fewer are given)
  double min_length = 0.4, max_length = 1.2;  ///< seconds a shape's bump lasts
  double min_peak = 0.5, max_peak = 1.0;
  /// Head turns: yaw and pitch swing by up to this many degrees (slow sines), so that the pose
  /// channel is exercised; 0 keeps the head still.
  double head_degrees = 6.0;
  unsigned seed = 1;
};
/// Curves over `shapes` (names of `set`, all when empty); Error naming an unknown shape.
WeightCurves smooth_performance(const BlendshapeSet& set, const std::vector<std::string>& shapes,
                                const PerformanceOptions& options = {});

struct ClosedLoopOptions {
  /// "combos": train on the shapes and random mixes, perform every group; "leave-out:GROUP": train
  /// without GROUP's shapes (eval/splits.hpp), perform only them.
  std::string split = "combos";
  PerformanceOptions performance;
  int image_size = 640;
  int passes = 1;  ///< tracker passes per frame (TrackerOptions::passes)
  /// Every render (the map's, the calibration's, the performance's) in face_paint's colours; false:
  /// gray, to measure what the paint is worth.
  bool paint = true;
  LandmarkTrackOptions tracks;
  ObserveOptions observe;
  MissingPointOptions missing;
  CodecOptions codec;
  /// Training frames rendered and tracked to calibrate the tracker (the first ones of the split's
  /// training frames: every shape alone, then mixes); 0 leaves the calibrated rows out.
  int calibration_frames = 100;
  /// With the calibration: the head pose is fitted on the landmarks that move least over the
  /// calibration frames (choose_rigid_landmarks) instead of MediaPipe's forehead, nose bridge and
  /// temples; 0 keeps those.
  int calibrated_rigid = 24;
  /// With the calibration: the pose and the expression solved together on this many directions of
  /// the landmarks' expression motion (TrackerCalibrationOptions::expression_basis); 0: the rigid
  /// landmarks alone.
  int expression_basis = 0;
  /// Ridge weight of the rig solve, relative to the mean squared landmark response of a shape.
  double rig_ridge = 1e-3;
  /// The rendered frames and landmark CSVs are written here when not empty (kept), else to a
  /// temporary folder that is removed.
  std::filesystem::path work_dir;
  Progress* progress = nullptr;
};

struct ClosedLoopRow {
  std::string method;
  ErrorMetrics error;             ///< in the head frame: the truth without its pose, the decode without the pose it was given
  ErrorMetrics world;             ///< world positions, the head pose's error included
  std::vector<double> area_rmse;  ///< head frame, per ClosedLoopResult::areas, over its moving skin vertices
};

struct ClosedLoopResult {
  std::string split;
  std::vector<ClosedLoopRow> rows;
  int frames = 0, frames_with_face = 0;
  int features = 0, observed = 0;    ///< the model's feature points, those the landmarks observe
  double track_seconds = 0.0;        ///< MediaPipe over the performance's frames
  int calibration_frames = 0;        ///< training frames tracked for the calibration (with a face)
  std::vector<int> rigid_landmarks;  ///< the landmarks the head pose was fitted on
  /// The catalog areas (eye, mouth, cheek, ...) of the regions whose skin moves, for area_rmse.
  std::vector<std::string> areas;
  double pose_rotation_rms_degrees = 0.0;  ///< tracked against true head rotation
  double pose_translation_rms = 0.0;       ///< the head pivot's tracked position across the image, mesh units
  /// The observed feature points: RMS of their true motion (head pose removed) and RMS error of
  /// their tracked positions, mesh units (what the tracker delivers, before any decode).
  double observed_motion_rms = 0.0, observed_error_rms = 0.0;
  /// The same error per axis of the head frame (x right, y up, z toward the camera), the head
  /// pose removed by the tracked pose on the tracked side and the true pose on the true side.
  Eigen::Vector3d observed_axis_rms = Eigen::Vector3d::Zero();
  MatrixXfR truth;                 ///< #frames with a face by 3#V
  std::vector<MatrixXfR> decoded;  ///< per row, same shape
  int showcase_frame = 0;          ///< the frame with the largest true motion
  WeightCurves weights;            ///< the performance
};

/// Run the loop on `set` (neutral = the rest mesh) with the model's feature points and labels
/// (empty: a hybrid partition of the split's training frames).
/// Needs the tracker (tracker_unavailable() empty); Error otherwise.
ClosedLoopResult run_closed_loop(const BlendshapeSet& set, const std::vector<int>& feature_vertices,
                                 const std::vector<std::string>& region_names, const Eigen::VectorXi& labels, int loe,
                                 const ClosedLoopOptions& options = {});

/// A markdown table of the rows: RMSE and max on the skin and over the moving vertices, in mesh
/// units and % of the diagonal.
std::string closed_loop_markdown(const ClosedLoopResult& result);

/// Box-constrained least squares, min |A x - b|^2 + ridge |x|^2 with lo <= x <= hi, by cyclic
/// coordinate descent (exact per coordinate; `sweeps` passes from x = clamp(0)).
Eigen::VectorXd bounded_least_squares(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, double ridge, double lo, double hi,
                                      int sweeps = 200);

}  // namespace hanimface
