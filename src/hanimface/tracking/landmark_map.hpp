#pragma once
/// \file The landmark->mesh map: MediaPipe's landmarks, found on one front render of a mesh whose
/// camera is known, cast back onto the mesh's surface, so that each landmark index gets a surface
/// point (triangle and barycentric weights) of this mesh; and which catalog feature points the
/// landmarks observe.
///
/// A landmark's 3D position is its pixel position unprojected through the render's orthographic
/// camera, at the depth of MediaPipe's z mapped to the mesh's depth axis (an offset and a scale
/// fitted to the depths the rays hit). Its residual is the distance between that point and its
/// surface point: how far MediaPipe's idea of the face is from this mesh.

#include "hanimface/mesh/mesh.hpp"
#include "hanimface/render/render.hpp"
#include "hanimface/tracking/face_paint.hpp"

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

/// MediaPipe Face Mesh landmarks on rigid anatomy (forehead, nose bridge, temples), the head pose
/// is fitted on: they move least with expression.
const std::vector<int>& mediapipe_rigid_landmarks();

/// A feature point seen through the landmarks: its displacement is the weighted sum of theirs.
struct ObservedFeature {
  std::string name;
  int vertex = -1;
  std::vector<int> landmarks;
  std::vector<double> weights;  ///< sum 1
  double distance = 0.0;        ///< to the nearest landmark's surface point, mesh units
};

struct LandmarkMap {
  std::string mesh_hash;  ///< position_hash of the mesh, hex
  int num_vertices = 0;
  double diagonal = 0.0;  ///< bounding-box diagonal of the mesh
  int image_width = 0, image_height = 0;
  RenderCamera camera;        ///< of the rest render the landmarks were found on
  double depth_offset = 0.0;  ///< depth along camera.toward = offset + scale * (-z * width / camera.scale)
  double depth_scale = 1.0;
  std::vector<int> triangle;    ///< #L triangle of mesh.F per landmark
  Eigen::MatrixXd barycentric;  ///< #L by 3
  Eigen::MatrixXd surface;      ///< #L by 3 surface points on the rest mesh
  Eigen::MatrixXd rest;         ///< #L by 3 the rest render's landmarks in mesh coordinates
  Eigen::VectorXd residual;     ///< #L |rest - surface|
  std::vector<bool> hit;        ///< #L the landmark's ray met the surface (else: closest point)
  std::vector<int> rigid;       ///< landmarks the head pose is fitted on
  std::vector<ObservedFeature> features;
  /// face_paint_version() of the rest render's colours; empty: a map of a gray render.
  std::string paint;
  int num_landmarks() const { return static_cast<int>(triangle.size()); }
};

struct LandmarkMapOptions {
  /// Landmarks whose residual exceeds this fraction of the diagonal are not used for the pose.
  double max_rigid_residual = 0.02;
};

/// A front render made for the tracker (headlight shading of `paint`, face_paint's colours, or gray
/// where empty; no title, legend or names, which stop MediaPipe's detection), `size` pixels square,
/// positions V (#V by 3) fitted to `box`, so that every frame of an animation shares the rest
/// render's camera. Sets `camera` when given.
Image tracking_render(const Mesh& mesh, const Eigen::MatrixXd& V, const BoundingBox& box, int size,
                      RenderCamera* camera = nullptr, const VertexColors& paint = {});

/// Landmarks (#L by 3, MediaPipe's normalised coordinates) of a render `width` by `height` made
/// with `camera`, cast onto `mesh` (triangulated). Error when the mesh has no triangles or the
/// landmarks are not finite.
LandmarkMap map_landmarks(const Mesh& mesh, const Eigen::MatrixXd& landmarks, const RenderCamera& camera, int width, int height,
                          const LandmarkMapOptions& options = {});

/// Landmarks of one frame in the map's mesh coordinates (#L by 3): pixel positions unprojected
/// through the map's camera, z to depth as fitted. The frame's pixels are read as the render's: a
/// frame of another size or aspect ratio differs by a similarity, which the head pose absorbs.
Eigen::MatrixXd landmarks_in_mesh(const LandmarkMap& map, const Eigen::MatrixXd& landmarks, int width, int height);

struct ObserveOptions {
  /// A feature point is observed when a landmark's surface point lies within this fraction of the
  /// diagonal of it and it is not hidden behind other surface in the front view.
  double radius = 0.03;
  int neighbours = 3;               ///< landmarks per observed feature point (inverse-square distance weights)
  double max_residual = 0.03;       ///< landmarks farther than this fraction of the diagonal from the surface are not used
  double hidden_tolerance = 0.005;  ///< a feature point is hidden when surface lies this fraction of the diagonal in front of it
};

/// Which feature points (name, vertex) the map's landmarks observe; sets map.features.
void observe_features(LandmarkMap& map, const Mesh& mesh, const std::vector<std::string>& names, const std::vector<int>& vertices,
                      const ObserveOptions& options = {});

void write_landmark_map(const std::filesystem::path& path, const LandmarkMap& map);
/// ParseError naming the file and what is wrong.
LandmarkMap read_landmark_map(const std::filesystem::path& path);

/// The nearest hit of the ray through pixel position (x, y) of `camera` with the triangles
/// (positions V): triangle index (-1 when none), barycentrics, depth.
int cast_ray(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const RenderCamera& camera, double x, double y,
             Eigen::Vector3d* barycentric = nullptr, double* depth = nullptr);

}  // namespace hanimface
