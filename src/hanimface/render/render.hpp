#pragma once
/// \file A small software rasterizer that draws a mesh (or an animation frame of it) with region
/// colours, a per-vertex heatmap and feature points, for checking the pipeline by eye.
///
/// View conventions (the mesh is Y up, the face looks toward +Z, the subject's left is +X):
/// - Front: camera on +Z looking toward -Z. Image right is +X, so the subject's left is on the
///   image's right, as in a photograph of the subject (not mirrored).
/// - Left: camera on the subject's left (+X) looking toward -X, image up +Y. Image right is -Z,
///   so the face points to the image's LEFT: a profile photograph taken from the subject's left.
/// - Right: camera on -X looking toward +X. Image right is +Z: the face points to the image's right.
/// - Top: camera on +Y looking down. Image right is +X, image down is +Z: the face points to the
///   image's bottom and the subject's left is on the image's right, as in the front view.
/// All views are orthographic and fitted to a bounding box with a margin; none is mirrored.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hanimface {

using Rgb = std::array<std::uint8_t, 3>;

/// An 8-bit RGB picture, rows top to bottom, 3 bytes per pixel.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<std::uint8_t> pixels;  ///< width*height*3 bytes, row-major from the top-left

  Image() = default;
  Image(int w, int h, Rgb fill = {0, 0, 0});
  Rgb at(int x, int y) const {
    const std::uint8_t* p = &pixels[(static_cast<size_t>(y) * width + x) * 3];
    return {p[0], p[1], p[2]};
  }
  void set(int x, int y, Rgb c) {
    std::uint8_t* p = &pixels[(static_cast<size_t>(y) * width + x) * 3];
    p[0] = c[0];
    p[1] = c[1];
    p[2] = c[2];
  }
};

enum class View { Front, Left, Right, Top };

/// "front", "left", "right" or "top" (case-insensitive); Error listing these otherwise.
View parse_view(const std::string& name);
/// The lower-case name parse_view accepts.
std::string view_name(View view);

/// Image-plane axes of a view in mesh coordinates: `right` and `up` span the image, `toward` points
/// from the mesh to the camera (larger `toward` coordinate = nearer). right x up = toward.
struct ViewAxes {
  Eigen::Vector3d right, up, toward;
};
ViewAxes view_axes(View view);

/// A named vertex to mark with a dot and its name.
struct FeaturePoint {
  int vertex = -1;
  std::string name;
};

/// What to draw over the shaded mesh. Every member is optional (empty = not drawn).
struct RenderLayers {
  Eigen::VectorXi labels;                 ///< #V region index per vertex, -1 = no region
  std::vector<std::string> region_names;  ///< names for the legend, index = label
  Eigen::VectorXd values;                 ///< #V finite scalars drawn as a heatmap (wins over labels for colour)
  std::vector<FeaturePoint> points;       ///< marked when visible from the camera
  /// #V by 4 RGBA surface colours (Mesh::C's layout) in place of the base colour, interpolated
  /// across each triangle; a triangle with alpha 0 at all three corners is not drawn (a tear film
  /// or an eye's occlusion shell, which a renderer would blend). Regions and heatmaps draw over it.
  Eigen::Matrix<std::uint8_t, Eigen::Dynamic, 4, Eigen::RowMajor> colors;
};

struct RenderOptions {
  int width = 1024;
  int height = 1024;
  View view = View::Front;
  bool draw_borders = true;      ///< darken pixels where the region label changes
  bool draw_point_names = true;  ///< write each feature point's name beside its dot
  /// Region colour legend (only without a heatmap, when names are given), listing every region:
  /// one column on the right when it fits, else columns below the picture, which then grows
  /// taller than `height`.
  bool draw_legend = true;
  /// With the legend: each region's number on its visible part and before its name in the legend
  /// (colours repeat between regions that do not touch; the numbers tell them apart).
  bool draw_region_numbers = true;
  bool smooth_shading = true;  ///< interpolate vertex normals; false = flat per triangle
  std::string title;           ///< drawn at the top when not empty
  double margin = 0.05;        ///< fraction of the drawing area left empty around the mesh
  /// Box to fit the view to instead of the drawn positions' box, so that frames of one animation
  /// share the framing.
  std::optional<BoundingBox> fit_box;
  std::optional<double> value_min;  ///< heatmap range; unset = the values' minimum
  std::optional<double> value_max;  ///< heatmap range; unset = the values' maximum
  /// A point is hidden when the surface in front of it is nearer than this fraction of the box
  /// diagonal.
  double point_depth_tolerance = 0.01;
  Rgb background{34, 38, 46};
  Rgb base_color{200, 200, 200};  ///< surface colour without a region or value
  double ambient = 0.2;           ///< shading = ambient + (1 - ambient) * |n . l|
};

/// Heatmap range actually used by render_mesh.
struct ValueRange {
  double min = 0.0;
  double max = 0.0;
};
/// The range render_mesh maps to the colour map ends: the options' bounds where set, else the
/// values' extremes. Error when the values are empty.
ValueRange heatmap_range(const Eigen::VectorXd& values, const RenderOptions& options);

/// The orthographic camera of a render: a point p lands at the continuous pixel position
/// (x_centre + scale (p.right - u_centre), y_centre - scale (p.up - v_centre)), pixel (i, j)
/// covering [i, i+1) x [j, j+1); `toward` is the depth (larger = nearer the camera).
struct RenderCamera {
  ViewAxes axes{Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ()};
  double scale = 1.0;
  double u_centre = 0.0, v_centre = 0.0;
  double x_centre = 0.0, y_centre = 0.0;
  Eigen::Vector2d pixel(const Eigen::Vector3d& p) const {
    return {x_centre + scale * (p.dot(axes.right) - u_centre), y_centre - scale * (p.dot(axes.up) - v_centre)};
  }
  /// The point at pixel position (x, y) and depth `depth` along `toward`.
  Eigen::Vector3d unproject(double x, double y, double depth) const {
    return axes.right * ((x - x_centre) / scale + u_centre) + axes.up * ((y_centre - y) / scale + v_centre) + axes.toward * depth;
  }
};

/// What render_mesh found out while drawing.
struct RenderInfo {
  RenderCamera camera;                    ///< how mesh positions map to the picture's pixels
  std::optional<ValueRange> value_range;  ///< set when a heatmap was drawn
  int points_drawn = 0;
  int points_hidden = 0;    ///< behind the surface, or outside the picture
  int pixels_covered = 0;   ///< pixels showing the mesh
  int labels_placed = 0;    ///< point names and region numbers drawn, none over another
  int labels_unplaced = 0;  ///< left out: no free place within a third of the picture
  int legend_entries = 0;   ///< regions listed in the legend
  /// The point names did not all fit beside their dots: the points carry numbers and their names
  /// are listed below the picture.
  bool point_names_numbered = false;
};

/// Draw `mesh.F` with positions `V` (#V by 3, e.g. an animation frame; must have the mesh's vertex
/// count). Z-buffered, headlight Lambert shading, back faces shaded like front faces. Regions are
/// coloured so that no two neighbours (sharing a mesh edge, or touching in the picture) share a
/// colour. Labels never overlap: a point's name goes beside its dot or, when that is taken, a
/// little further out with a leader line; when some name finds no place, every point shows its
/// number and the names are listed below the picture. Error on mismatched layer sizes, out-of-range indices,
/// non-finite values or an unreasonable size. The image is `width` wide and `height` tall, taller
/// when the legend goes below the picture.
Image render_mesh(const Mesh& mesh, const Eigen::MatrixXd& V, const RenderLayers& layers, const RenderOptions& options,
                  RenderInfo* info = nullptr);

/// Perceptual colour map (viridis), t clamped to [0, 1]: 0 = dark purple, 1 = yellow.
Rgb colormap(double t);

/// Colour of region `label` when neighbouring regions are not known (the legend and the surface
/// use region_colors, which keeps neighbours apart).
Rgb region_color(int label);

/// One colour per region 0..num_regions-1 such that regions sharing a mesh edge get different
/// colours where the 16-colour palette allows (graph colouring, most constrained region first,
/// each taking the free colour furthest from those around it, the palette used evenly). Labels
/// are #V, -1 = none.
std::vector<Rgb> region_colors(const Eigen::MatrixXi& F, const Eigen::VectorXi& labels, int num_regions);

/// Draw ASCII text (stb_easy_font, other bytes shown as '?') with its top-left at (x, y), each font
/// pixel `scale` pixels wide; with `box` a translucent dark box goes behind it so it reads on any
/// colour. Clipped to the image.
void draw_text(Image& image, int x, int y, const std::string& text, int scale, Rgb color, bool box);
/// Size in pixels draw_text covers (without the box padding).
std::array<int, 2> text_size(const std::string& text, int scale);

/// How join_side_by_side lays its pictures out.
struct JoinOptions {
  Rgb background{0, 0, 0};  ///< the caption strip and the room below pictures shorter than the tallest
  int caption_height = 0;   ///< height of a strip above the pictures for their captions (0 = none)
  int caption_scale = 2;    ///< draw_text scale of the captions
  int caption_inset = 6;    ///< a caption's top-left corner from its picture's left edge and the image's top
};

/// The pictures left to right in their order, top-aligned, without gaps, below a caption strip:
/// the result is as wide as their widths together and `caption_height` taller than the tallest,
/// picture k's pixel (x, y) landing at (x + the widths of pictures 0..k-1, y + caption_height).
/// `captions` is empty or one per picture, each drawn in white without a box (draw_text).
/// Error when there are no pictures, the caption count differs, or caption_height is negative.
Image join_side_by_side(const std::vector<Image>& pictures, const std::vector<std::string>& captions = {},
                        const JoinOptions& options = {});

/// Write a PNG atomically (write_file_atomic); IoError when it cannot be written.
void write_png(const std::filesystem::path& path, const Image& image);

}  // namespace hanimface
