#pragma once
/// \file The face mesh and the animation types every stage of the pipeline passes along.

#include <Eigen/Core>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace hanimface {

/// Row-major float matrix: animation frames are stored one frame per row (x0 y0 z0 x1 ...), so a
/// frame is one contiguous block that can be copied, streamed or viewed as #V by 3.
using MatrixXfR = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using FrameMap = Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>;
using ConstFrameMap = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>>;

/// Name of the part a polygon belongs to: the OBJ `o`, `g` and `usemtl` statements in force.
struct PolygonPart {
  std::string object;
  std::string group;
  std::string material;
  bool operator==(const PolygonPart&) const = default;
};

/// A polygon mesh with the triangulation the algorithms use. The original polygons, UVs, normals,
/// colours and part names are kept so that writing back loses nothing.
struct Mesh {
  Eigen::MatrixXd V;          ///< #V by 3 positions
  Eigen::MatrixXi F;          ///< #F by 3 triangles (polygons fan-split), filled by triangulate()
  Eigen::VectorXi F_polygon;  ///< #F: the polygon each triangle came from

  std::vector<int> poly_offsets{0};  ///< #P+1 offsets into poly_vertices
  std::vector<int> poly_vertices;    ///< corner vertex indices of all polygons

  Eigen::MatrixXd UV;            ///< #UV by 2 texture coordinates (may be empty)
  std::vector<int> poly_uv;      ///< per corner UV index, empty or same size as poly_vertices
  Eigen::MatrixXd N;             ///< #N by 3 normals as read (may be empty)
  std::vector<int> poly_normal;  ///< per corner normal index, empty or same size as poly_vertices
  Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 4, Eigen::RowMajor> C;  ///< #V by 4 RGBA colours, or empty

  std::vector<PolygonPart> parts;               ///< distinct parts in order of first use
  std::vector<int> poly_part;                   ///< per polygon index into parts, empty when there are no parts
  std::vector<std::string> material_libraries;  ///< OBJ `mtllib` names, written back as they were

  int num_vertices() const { return static_cast<int>(V.rows()); }
  int num_polygons() const { return static_cast<int>(poly_offsets.size()) - 1; }
  int num_triangles() const { return static_cast<int>(F.rows()); }
  std::span<const int> polygon(int p) const {
    return {poly_vertices.data() + poly_offsets[p], static_cast<size_t>(poly_offsets[p + 1] - poly_offsets[p])};
  }
  /// Append a polygon (3 or more corners); uv and normal may be empty.
  void add_polygon(std::span<const int> vertices, std::span<const int> uv = {}, std::span<const int> normal = {});
};

/// Rebuild F and F_polygon from the polygons by fan splitting (a quad gives two triangles).
void triangulate(Mesh& mesh);

/// A mesh built from positions and triangles only.
Mesh mesh_from_triangles(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

/// Area-weighted unit vertex normals of triangles F (#F by 3) at positions V (#V by 3); zero rows
/// for vertices that no triangle with area touches.
Eigen::MatrixXd vertex_normals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

/// Axis-aligned bounding box of V (#V by 3): min and max corners.
struct BoundingBox {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  double diagonal() const { return (max - min).norm(); }
};
BoundingBox bounding_box(const Eigen::MatrixXd& V);

/// FNV-1a hash of the positions rounded to 1e-6 of the bounding-box diagonal, so that the same mesh
/// read from OBJ or PLY hashes the same. Feature-point and model files record it.
std::uint64_t position_hash(const Eigen::MatrixXd& V);

/// An expression animation: rest positions plus frames of absolute positions.
struct Animation {
  Eigen::MatrixXd rest;  ///< #V by 3
  MatrixXfR frames;      ///< #frames by 3#V, frame k row k laid out x0 y0 z0 x1 ...
  double fps = 30.0;
  double start_frame = 0.0;              ///< first frame number (PC2 start frame)
  double frame_step = 1.0;               ///< frames between samples (PC2 "sample rate")
  std::vector<std::string> frame_names;  ///< optional, one per frame
  std::vector<std::string> shape_names;  ///< optional, the blendshapes the frames were made of
  MatrixXfR weights;                     ///< optional #frames by #shapes weights that made the frames

  int num_frames() const { return static_cast<int>(frames.rows()); }
  int num_vertices() const { return static_cast<int>(rest.rows()); }
  ConstFrameMap frame(int k) const { return {frames.row(k).data(), frames.cols() / 3, 3}; }
  FrameMap frame(int k) { return {frames.row(k).data(), frames.cols() / 3, 3}; }
};

}  // namespace hanimface
