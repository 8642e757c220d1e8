#pragma once
/// \file The tracker's calibration for one face: what MediaPipe's landmarks report when the face
/// itself makes known expressions. Training frames of the face (every shape alone, then mixes) are
/// rendered on the landmark map's camera and tracked; from them come
/// - the rigid landmarks: the ones that move least while the head is still (choose_rigid_landmarks);
/// - a linear map from the observed feature points' measured displacements (head frame) to every
///   feature point's true displacement (MissingPointFill fitted on the measurements): it undoes the
///   tracker's under-reading and fills the points a camera cannot see.
/// The calibration is saved as a file keyed by the mesh's position hash, so that a video is tracked
/// and solved without rendering again, and a calibration made for another face is refused.

#include "hanimface/tracking/landmark_map.hpp"
#include "hanimface/tracking/landmark_tracks.hpp"
#include "hanimface/tracking/tracker_fill.hpp"

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

class Progress;

struct TrackerCalibrationOptions {
  int passes = 1;              ///< tracker passes per rendered frame
  int rigid = 24;              ///< rigid landmarks chosen from the frames (0: keep the map's)
  double max_residual = 0.03;  ///< landmarks farther from the surface (fraction of the diagonal) are never rigid
  /// Directions of the landmarks' expression motion kept for the joint pose fit
  /// (LandmarkTrackOptions::expression_basis); 0: the pose from the rigid landmarks alone.
  int expression_basis = 0;
  LandmarkTrackOptions tracks;  ///< the head-pose fit (its filter is off: the frames are unrelated expressions)
  MissingPointOptions missing;
  /// Keeps the rendered frames here; empty: a temporary folder, removed afterwards.
  std::filesystem::path work_dir;
  Progress* progress = nullptr;
};

struct TrackerCalibration {
  std::string mesh_hash;  ///< position_hash_hex of the face's rest positions
  int num_vertices = 0;
  std::vector<std::string> feature_names;  ///< every feature point, in the model's order
  std::vector<int> feature_vertices;
  std::vector<std::string> observed_names;  ///< the map's observed feature points, in its order
  std::vector<int> rigid;                   ///< landmarks the head pose is fitted on
  int frames = 0;                           ///< calibration frames with a face
  std::string paint;                        ///< the map's LandmarkMap::paint, which the frames were rendered with
  /// 3L by k: how the landmarks move with expression on the still head of the calibration's frames
  /// (LandmarkTrackOptions::expression_basis); empty when not fitted.
  Eigen::MatrixXd expression_basis;
  MissingPointFill fill;  ///< measured observed displacements -> every feature's
  /// Per feature point, its largest displacement over the training frames (mesh units): how far
  /// the face's own shapes move it.
  std::vector<double> reach;
};

/// The landmark map of a face: its rest front render (`size` pixels square, tracking_render)
/// tracked as a still, cast onto the mesh, and the feature points `names` / `features` observed.
/// Writes the render to `png` when given. Error naming `what` when MediaPipe finds no face. The
/// render carries face_paint's colours unless `painted` is false (gray, for comparison).
LandmarkMap map_face(const Mesh& mesh, const std::vector<std::string>& names, const std::vector<int>& features, int size,
                     const ObserveOptions& observe, const std::string& what, const std::filesystem::path& png = {},
                     bool painted = true);

/// The tracks' positions (#F by 3#vertices, world, with poses) in the head frame, minus `rest`'s
/// rows `vertices` (one per track column triple).
MatrixXfR head_frame_displacements(const Tracks& tracks, const Eigen::MatrixXd& rest, const std::vector<int>& vertices);

/// Renders `train` (#F by 3#V absolute frames of `mesh`, head still) as the map's rest render was
/// made (tracking_render with `paint`, the map's image size, the rest bounding box) and tracks them.
LandmarkFrames track_training_frames(const Mesh& mesh, const MatrixXfR& train, const LandmarkMap& map,
                                     const TrackerCalibrationOptions& options = {}, const VertexColors& paint = {});

/// The calibration from tracked training frames: `cal` the landmarks of `train`'s rows (frames
/// without a face are skipped), `names` / `features` every feature point (the map's observed ones
/// among them). Error when no frame has a face or the map observes a point not in `names`.
TrackerCalibration fit_tracker_calibration(const LandmarkMap& map, const Eigen::MatrixXd& rest,
                                           const std::vector<std::string>& names, const std::vector<int>& features,
                                           const MatrixXfR& train, const LandmarkFrames& cal,
                                           const TrackerCalibrationOptions& options = {});

/// track_training_frames then fit_tracker_calibration.
TrackerCalibration calibrate_tracker(const Mesh& mesh, const LandmarkMap& map, const std::vector<std::string>& names,
                                     const std::vector<int>& features, const MatrixXfR& train,
                                     const TrackerCalibrationOptions& options = {});

/// Error unless `cal` was made for this mesh (its position hash) and this map (its observed points).
void check_calibration(const TrackerCalibration& cal, const Eigen::MatrixXd& rest, const LandmarkMap& map,
                       const std::string& cal_file);

/// Tracks of every feature point (cal.feature_names, with the tracks' poses) from landmark_tracks'
/// tracks of the observed ones, through the calibration's map. Error when the tracks' names are
/// not the calibration's observed points.
Tracks calibrated_tracks(const TrackerCalibration& cal, const Eigen::MatrixXd& rest, const Tracks& observed);

/// A tracker-driven decode must not move a point further than the face's training or geometry
/// supports: each feature point's head-frame displacement in `tracks` (tracks of every point,
/// cal.feature_names) is shortened, its direction kept, to `factor` times its reach plus
/// `floor` times the rest's bounding-box diagonal. Returns the frame numbers where a point was
/// shortened.
std::vector<double> clamp_to_reach(Tracks& tracks, const TrackerCalibration& cal, const Eigen::MatrixXd& rest,
                                   double factor = 1.25, double floor = 0.005);

/// JSON ("format": "hanimface-tracker-calibration"), written atomically.
void write_calibration(const std::filesystem::path& path, const TrackerCalibration& cal);
/// ParseError naming the file, the field and what was expected.
TrackerCalibration read_calibration(const std::filesystem::path& path);

}  // namespace hanimface
