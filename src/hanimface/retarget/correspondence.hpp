#pragma once
/// \file Where each part of one face lies on another: the correspondence that carries motion
/// between faces (docs/retarget.md). It comes from the named feature points both faces carry and
/// from their surfaces, never from vertex order.
///
/// 1. The anatomy of every vertex of both faces: skin (the lips and eyelids apart, by the LOE 1
///    region their grown region descends from), the left and right eyeballs (find_eyeballs), the
///    teeth and tongue on the skull and on the mandible (bind_jaw over the regions grown from the
///    feature points).
/// 2. A warp of the source onto the target: the similarity that best maps the shared feature
///    points (Umeyama), plus an RBF field (phi = r) through their residuals, refined by rounds of
///    pulling a sample of the source's skin onto the target's skin (closest points with agreeing
///    normals, as soft RBF centres).
/// 3. For every target vertex, the closest point of the warped source surface of the same
///    anatomy (a triangle and barycentric coordinates), and for every target triangle its
///    source triangle.

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/mesh/surface_index.hpp"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace hanimface {

/// What a vertex is, for carrying motion: skin follows the surface, eyeballs and bones move
/// rigidly. The lips and eyelids are skin of their own, so that an upper lip takes its motion from
/// the other face's upper lip and never from the lower one across the mouth.
enum class Anatomy : std::int8_t { Skin = 0, UpperLip, LowerLip, UpperLid, LowerLid, LeftEye, RightEye, UpperBone, LowerBone };
inline constexpr int kAnatomyCount = 9;
/// "skin", "upper lip", "lower lip", "upper eyelid", "lower eyelid", "left eyeball", "right eyeball",
/// "upper teeth", "lower teeth and tongue".
const char* anatomy_name(Anatomy a);
/// Skin, a lip or an eyelid: moves with the surface.
inline bool is_skin(Anatomy a) { return a <= Anatomy::LowerLid; }
/// Two skin anatomies whose motion must not mix (the two lips, the two eyelids).
inline bool opposite(Anatomy a, Anatomy b) {
  return (a == Anatomy::UpperLip && b == Anatomy::LowerLip) || (a == Anatomy::LowerLip && b == Anatomy::UpperLip) ||
         (a == Anatomy::UpperLid && b == Anatomy::LowerLid) || (a == Anatomy::LowerLid && b == Anatomy::UpperLid);
}

struct FaceAnatomy {
  std::vector<Anatomy> of_vertex;               ///< #V
  std::array<int, kAnatomyCount> count{};       ///< vertices of each anatomy
  std::array<Eigen::Vector3d, 2> eye_centre{};  ///< left, right (when present)
  int skin_count() const { return count[0] + count[1] + count[2] + count[3] + count[4]; }
  /// #V: the feature point whose region (grown by expansion from the points) holds the vertex.
  Eigen::VectorXi region;
  bool has(Anatomy a) const { return count[static_cast<size_t>(a)] > 0; }
};

/// The anatomy of `mesh` (triangulated) from its feature points (catalog names, LOE 3 for teeth and
/// tongue). Error when the points are out of range or fewer than 1.
FaceAnatomy face_anatomy(const Mesh& mesh, const FeaturePoints& points);

struct CorrespondenceOptions {
  /// Rounds of pulling the source's skin onto the target's. Off by default: measured with 4 rounds,
  /// ARKit's face onto ICT-FaceKit's comes out at 0.949 of "no motion" against 0.829 with the
  /// points alone (the pulls near the eye holes bend the warp), and ICT-FaceKit onto the ARKit
  /// face gains almost nothing (0.652 against 0.656; docs/retarget.md).
  int rounds = 0;
  int samples = 800;  ///< source skin vertices that pull (spread over the skin)
  /// RBF smoothing of the feature points' residuals and of the pulled samples, fractions of the
  /// face size (the RMS distance of the shared points from their centroid): soft, so that a
  /// point placed a little off, or a closest point that slid, bends the warp less.
  double point_smoothing = 0.002;
  double sample_smoothing = 0.05;
  /// A sample farther than this fraction of the face size from the target skin, or whose normal
  /// is more than 60 degrees off the surface's, does not pull.
  double max_distance = 0.08;
};

struct Correspondence {
  std::vector<std::string> names;  ///< the shared feature points the warp uses
  std::vector<int> source_vertices, target_vertices;
  std::vector<std::string> dropped;  ///< shared points not used, with the reason
  double scale = 1.0;                ///< of the similarity, source to target
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double face_size = 0.0;         ///< target units
  Eigen::MatrixXd fitted_source;  ///< #V_source by 3: the source's vertices warped onto the target
  FaceAnatomy source, target;
  /// Per target vertex, the closest point of the warped source surface of its anatomy (triangle
  /// -1 where the source has none).
  std::vector<SurfacePoint> of_target_vertex;
  /// Per target triangle, the source triangle nearest its centroid among those of its anatomy, or -1.
  std::vector<int> of_target_triangle;
  /// Median distance from a target skin vertex to the warped source skin, fraction of the face size.
  double median_gap = 0.0;
  int pulling_samples = 0;  ///< samples that pulled in the last round
};

/// The correspondence from `source` to `target` through their feature points (matched by name).
/// Points of the eyeballs are left out when either face has no eyeballs (a face mask's transferred
/// pupil lands on its eyelid). Error when fewer than 6 points are shared, or a point is out of range.
Correspondence correspond(const Mesh& source, const FeaturePoints& source_points, const Mesh& target,
                          const FeaturePoints& target_points, const CorrespondenceOptions& options = {});

}  // namespace hanimface
