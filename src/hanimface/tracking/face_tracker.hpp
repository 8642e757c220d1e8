#pragma once
/// \file Face landmarks from images: MediaPipe Face Mesh (npm `@mediapipe/face_mesh`, run by
/// `tracker/track.mjs` in headless Debian chromium) over a folder of frames or a video, and the
/// landmark CSV it is stored in.
///
/// Landmark CSV: header `frame,width,height,face,lm0_x,lm0_y,lm0_z,...,lm{L-1}_z`, then one row
/// per frame: the frame index, the image size in pixels, `1` when a face was found and its L
/// landmarks in MediaPipe's normalised image coordinates (x by the width, y by the height, origin
/// top-left, y down; z in about the units of x, smaller = nearer the camera), or `0` and empty
/// landmark fields when none was found.

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

class Progress;

/// Per-frame landmarks of one face.
struct LandmarkFrames {
  int num_landmarks = 0;             ///< L: 478 with MediaPipe's iris refinement, 468 without
  std::vector<int> frames;           ///< #F frame indices
  std::vector<int> widths, heights;  ///< #F image sizes in pixels
  std::vector<bool> found;           ///< #F: a face was found
  Eigen::MatrixXd coords;            ///< #F by 3L (x, y, z per landmark), NaN where not found
  int num_frames() const { return static_cast<int>(frames.size()); }
  int num_found() const;
  /// Landmarks of frame f as L by 3.
  Eigen::MatrixXd frame(int f) const;
};

void write_landmarks_csv(const std::filesystem::path& path, const LandmarkFrames& landmarks);
/// ParseError (file, line, what was expected) on a malformed header, a row with the wrong number
/// of fields, a non-number, a `face` other than 0/1, landmarks on a frame without a face or
/// missing on one with a face, a non-positive image size, or no frames.
LandmarkFrames read_landmarks_csv(const std::filesystem::path& path);

/// The image files of a folder (.png .jpg .jpeg, case-insensitive) in name order; Error when the
/// folder cannot be read or holds none.
std::vector<std::filesystem::path> frame_files(const std::filesystem::path& folder);

/// The images of what a user points the tracker at: a folder of frames (frame_files), one .png /
/// .jpg image, or a video whose frames ffmpeg extracts into `video_folder`. Error naming `input`
/// when it does not exist.
std::vector<std::filesystem::path> input_images(const std::filesystem::path& input, const std::filesystem::path& video_folder);

struct TrackerOptions {
  /// The folder with track.mjs and its node_modules; empty = tracker_dir().
  std::filesystem::path tracker_dir;
  /// reset() before every image: the images are unrelated (not frames of one sequence), so the
  /// tracker must detect the face afresh in each.
  bool reset_each = false;
  bool webgl = false;  ///< WebGL (SwiftShader) inference instead of the faster CPU path
  /// Each image is sent this many times and the last answer kept. In tracking mode MediaPipe crops
  /// the face where the previous frame's landmarks were, and its landmarks lean toward that crop
  /// (a lag on a turning head); a second pass crops from the same image.
  int passes = 1;
  Progress* progress = nullptr;
};

/// Where the tracker lives: $HANIMFACE_TRACKER_DIR, else `tracker/` beside the executable, else the
/// source tree's `tracker/`. Returns the first holding track.mjs and the npm package.
std::filesystem::path tracker_dir();
/// Empty when the tracker can run (node, chromium, the npm packages present), else why not.
std::string tracker_unavailable(const std::filesystem::path& dir = {});

/// Run the tracker over the images in order (frame f = images[f]). Error with the tracker's own
/// message when it fails (no node, no chromium, an image it cannot decode).
LandmarkFrames track_images(const std::vector<std::filesystem::path>& images, const TrackerOptions& options = {});

/// Landmarks of one still image as the tracker sees a frame of a sequence: the image is tracked
/// `repeats` times in a row and the last result kept. MediaPipe's first, detection-mode result on
/// an image differs from its tracking-mode results on the same image (measured on ICT-FaceKit's
/// front render: the rigid landmarks sit about 6 pixels of 640 lower), so a rest pose meant to be
/// compared with frames of a sequence must come from tracking mode. One frame, found or not.
LandmarkFrames track_still(const std::filesystem::path& image, int repeats = 3, const TrackerOptions& options = {});

/// Frames of a video extracted by ffmpeg (when installed) into `folder` as PNGs; Error when ffmpeg
/// is missing or fails. Returns the files in order.
std::vector<std::filesystem::path> extract_video_frames(const std::filesystem::path& video, const std::filesystem::path& folder);

}  // namespace hanimface
