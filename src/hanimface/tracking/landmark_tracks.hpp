#pragma once
/// \file Landmarks -> the codec's feature tracks: per frame the head pose by a similarity
/// Procrustes fit (Umeyama) of the rigid landmarks to the rest map's, then the observed feature
/// points' displacements in the head frame, smoothed over time by a One Euro filter (Casiez,
/// Roussel, Vogel, CHI 2012).

#include "hanimface/expression/codec.hpp"
#include "hanimface/tracking/face_tracker.hpp"
#include "hanimface/tracking/landmark_map.hpp"

#include <Eigen/Core>

#include <vector>

namespace hanimface {

/// One Euro filter: a low-pass whose cutoff rises with speed, cutoff = min_cutoff + beta |dx/dt|
/// (dx/dt itself low-passed at d_cutoff), so slow motion loses its jitter and fast motion its lag
/// stays small. Frequencies in Hz, the signal's units per second for beta.
struct OneEuroOptions {
  bool enabled = true;
  double min_cutoff = 1.0;
  double beta = 0.0;
  double d_cutoff = 1.0;
};

/// Each column of X (#F by D) filtered over the rows, `fps` rows per second. A row with a
/// non-finite value in a column restarts that column's filter (a frame without a face).
Eigen::MatrixXd one_euro_filter(const Eigen::MatrixXd& X, double fps, const OneEuroOptions& options);

/// What a landmark's displacement is measured from.
enum class NeutralReference {
  Rest,     ///< the map's rest render: the mesh's own face (a render of the mesh, or the mesh's performer)
  Frame,    ///< the frame numbered neutral_frame: the performer's own neutral
  Typical,  ///< the frame nearest the sequence's per-landmark median (in the head frame)
};

struct LandmarkTrackOptions {
  double fps = 30.0;
  /// Filters the landmarks (normalised image coordinates, so beta is per image width per second).
  OneEuroOptions filter;
  /// The pose fit is refitted on this share of the rigid landmarks that fit best.
  double rigid_keep = 0.8;
  /// Fit the scale of the similarity (the face nearer or farther from the camera than in the rest
  /// render); false fits rotation and translation only.
  bool fit_scale = true;
  /// Weight of the landmarks' displacement along the camera axis (MediaPipe's z, its least
  /// certain coordinate): 1 keeps it, 0 keeps the motion in the image plane only.
  double depth_weight = 1.0;
  /// Weight of the rigid landmarks' residual along the camera axis in the head-pose fit: 1 is a
  /// plain similarity fit in 3D; below 1 the image-plane positions decide more of the rotation.
  double pose_depth_weight = 1.0;
  /// Another performer than the mesh (a real person) has another face: measured from the map's
  /// rest, their identity reads as expression. A neutral frame of their own removes it.
  NeutralReference neutral = NeutralReference::Rest;
  int neutral_frame = 0;  ///< with NeutralReference::Frame: the frame number (the CSV's frame column)
  /// The pose and the expression solved together: a 3L by k orthonormal basis of how the landmarks
  /// move with expression on a still head (rows landmark-major, x y z; the calibration's frames
  /// give it). When not empty, each frame's pose is fitted to every landmark near the surface with
  /// the expression the basis explains taken out, alternating with the expression's least-squares
  /// coefficients, starting from the rigid landmarks' fit. Empty: the rigid landmarks alone.
  Eigen::MatrixXd expression_basis;
  int joint_iterations = 10;
};

/// What landmark_tracks found per frame (frames without a face are left out of the tracks).
struct LandmarkTrackInfo {
  std::vector<double> scale;     ///< per kept frame, the similarity's scale (1: the rest render's size)
  std::vector<double> pose_rms;  ///< RMS residual of the rigid landmarks after the fit, mesh units
  std::vector<int> skipped;      ///< frame indices without a face
  int neutral_frame = -1;        ///< the frame number displacements were measured from (-1: the map's rest)
  /// Per kept frame, every landmark's displacement in the head frame (#frames by 3L), for methods
  /// that read the landmarks themselves (a blendshape solve).
  Eigen::MatrixXd landmark_displacements;
};

/// The `count` landmarks that move least over frames of a still head making expressions (rendered
/// training frames on the map's camera, say), among those within `max_residual` (fraction of the
/// diagonal) of the surface: MediaPipe's landmarks are one regression over the whole face, so its
/// forehead and temples shift with the mouth and brows, and a rigid set chosen by anatomy alone
/// lets expressions turn the head (1.3 degrees RMS measured on ICT-FaceKit, docs/tracking.md).
/// Error when no frame has a face or fewer than `count` landmarks qualify.
std::vector<int> choose_rigid_landmarks(const LandmarkMap& map, const LandmarkFrames& still_head, int count = 24,
                                        double max_residual = 0.02);

/// Tracks (in world coordinates, with the head pose; the scale removed) of the map's observed
/// feature points, positions = R (rest + displacement) + t with the feature's rest position from
/// `rest` (the map's mesh positions, #V by 3). Error when no frame has a face, the map observes no
/// feature point, or the landmarks' count differs from the map's.
Tracks landmark_tracks(const LandmarkMap& map, const Eigen::MatrixXd& rest, const LandmarkFrames& frames,
                       const LandmarkTrackOptions& options = {}, LandmarkTrackInfo* info = nullptr);

/// Tracks over every frame number of `frames` (ascending): the frames `tracks` holds are copied;
/// the others (no face found there) are bridged, positions linearly between the nearest held frames
/// before and after, the pose's rotation by slerp and its translation linearly; before the first or
/// after the last held frame, that frame is held. Error when `tracks` holds no frame.
Tracks bridge_missing_frames(const Tracks& tracks, const std::vector<int>& frames);

}  // namespace hanimface
