#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/render/render.hpp"
#include "hanimface/tracking/face_paint.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <memory>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

struct RenderArgs {
  std::string mesh, output, labels, points, values, view = "front", anim, weights, title, color_points;
  int frame = -1;
  int width = 1024, height = 1024;
  bool no_borders = false, no_names = false, no_legend = false, flat = false, no_title = false, strict = false;
  bool face_colors = false;
};

BoundingBox merge(const BoundingBox& a, const BoundingBox& b) { return {a.min.cwiseMin(b.min), a.max.cwiseMax(b.max)}; }

void run_render(const RenderArgs& a) {
  const View view = parse_view(a.view);  // before the slow reads, so a typo fails at once
  if (a.frame >= 0 && a.anim.empty()) throw Error("render: --frame needs --anim (the animation to take the frame from)");
  if (!a.weights.empty() && a.anim.empty()) throw Error("render: --weights needs --anim (the blendshape folder it drives)");

  if (a.width < 16 || a.height < 16 || a.width > 16384 || a.height > 16384)
    throw Error(fmt::format("render: --width {} --height {}: expected 16..16384 pixels each", a.width, a.height));
  MeshReadOptions ro = read_options();
  ro.strict = a.strict;
  const Mesh mesh = read_mesh(a.mesh, ro);
  Eigen::MatrixXd V = mesh.V;
  RenderOptions options;
  options.width = a.width;
  options.height = a.height;
  options.view = view;
  options.draw_borders = !a.no_borders;
  options.draw_point_names = !a.no_names;
  options.draw_legend = !a.no_legend;
  options.smooth_shading = !a.flat;

  std::string frame_note;
  if (!a.anim.empty()) {
    const Animation anim = read_animation(a.anim, a.weights, &mesh, ro);
    if (anim.num_vertices() != mesh.num_vertices())
      throw Error(fmt::format("render: {} has {} vertices, the mesh {} has {}", a.anim, anim.num_vertices(), a.mesh,
                              mesh.num_vertices()));
    if (anim.num_frames() == 0) throw Error(fmt::format("render: {} has no frames", a.anim));
    if (a.frame < 0) throw Error(fmt::format("render: --anim needs --frame K, a frame index in 0..{}", anim.num_frames() - 1));
    if (a.frame >= anim.num_frames())
      throw Error(fmt::format("render: --frame {} is out of range: {} has {} frames (0..{})", a.frame, a.anim, anim.num_frames(),
                              anim.num_frames() - 1));
    V = anim.frame(a.frame).cast<double>();
    // Fit every frame of one animation the same way (rest pose and all frames), so that pictures
    // of different frames line up and no frame is clipped.
    BoundingBox box = bounding_box(mesh.V);
    for (int k = 0; k < anim.num_frames(); ++k) box = merge(box, bounding_box(anim.frame(k).cast<double>()));
    options.fit_box = box;
    frame_note = fmt::format(", frame {}", a.frame);
    if (a.frame < static_cast<int>(anim.frame_names.size()) && !anim.frame_names[a.frame].empty())
      frame_note += " (" + anim.frame_names[a.frame] + ")";
  }

  RenderLayers layers;
  if (!a.labels.empty()) {
    RegionLabels labels = read_labels_json(a.labels);
    check_labels(labels, mesh, a.labels);
    layers.labels = std::move(labels.labels);
    layers.region_names = std::move(labels.region_names);
  }
  FeaturePoints points;
  if (!a.points.empty()) {
    points = read_points_json(a.points);
    check_points(points, mesh, a.points);
    if (!points_hash_matches(points, mesh))
      fmt::print(stderr, "hanimface: warning: {}: mesh hash {} differs from {}'s {}; the points may belong to another mesh\n",
                 a.points, points.mesh_hash, a.mesh, position_hash_hex(mesh.V));
    for (int p = 0; p < points.size(); ++p) layers.points.push_back({points.vertices[p], points.names[p]});
  }
  if (!a.values.empty()) {
    layers.values = read_values_text(a.values);
    check_values(layers.values, mesh, a.values);
  }
  if (!a.color_points.empty() && !a.face_colors) throw Error("render: --color-points needs --face-colors");
  if (a.face_colors) {
    FeaturePoints cp;
    if (!a.color_points.empty()) {
      cp = read_points_json(a.color_points);
      check_points(cp, mesh, a.color_points);
    }
    layers.colors = face_paint(mesh, cp.names, cp.vertices);
  }

  if (!a.no_title)
    options.title = a.title.empty()
                        ? fmt::format("{} - {} view{}", fs::path(a.mesh).filename().string(), view_name(view), frame_note)
                        : a.title;

  const auto t0 = std::chrono::steady_clock::now();
  RenderInfo info;
  const Image image = render_mesh(mesh, V, layers, options, &info);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  write_png(a.output, image);

  if (info.value_range) fmt::print("value range: {:.6g} .. {:.6g}\n", info.value_range->min, info.value_range->max);
  std::string extra;
  if (!layers.points.empty()) extra = fmt::format(", {} of {} points visible", info.points_drawn, layers.points.size());
  fmt::print("wrote {} ({}x{}, {} view{}, rendered in {:.0f} ms{})\n", a.output, image.width, image.height, view_name(view),
             frame_note, ms, extra);
}

}  // namespace

void add_render_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "render",
      "Draw a mesh or an animation frame to PNG, with region colours (--labels), a per-vertex heatmap (--values) and "
      "feature points (--points). Views: front (camera on +Z), left (camera on the subject's left, +X: the face "
      "points to the image's left), right (camera on -X), top (camera on +Y, face toward the image bottom).");
  auto a = std::make_shared<RenderArgs>();
  cmd->add_option("MESH", a->mesh, "mesh to draw (.obj .ply .gltf .glb .x3d)")->required();
  cmd->add_option("-o,--output", a->output, "PNG to write")->required();
  cmd->add_option("--labels", a->labels, "region labels JSON (one region index per vertex)");
  cmd->add_option("--points", a->points, "feature points JSON");
  cmd->add_option("--values", a->values, "per-vertex values, one number per line, drawn as a heatmap");
  cmd->add_option("--view", a->view, "front, left, right or top")->capture_default_str();
  cmd->add_option("--frame", a->frame, "frame index (0-based) of --anim to draw instead of the mesh's positions");
  cmd->add_option("--anim", a->anim, "animation: .pc2, .gltf/.glb with morph targets, or a blendshape folder");
  cmd->add_option("--weights", a->weights,
                  "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder given as --anim");
  cmd->add_option("--width", a->width, "image width in pixels")->capture_default_str();
  cmd->add_option("--height", a->height, "image height in pixels")->capture_default_str();
  cmd->add_option("--title", a->title, "title text (default: mesh file name, view and frame)");
  cmd->add_flag("--no-title", a->no_title, "draw no title");
  cmd->add_flag("--no-borders", a->no_borders, "do not darken region borders");
  cmd->add_flag("--no-names", a->no_names, "draw feature points without their names");
  cmd->add_flag("--no-legend", a->no_legend, "draw no region legend");
  cmd->add_flag("--flat", a->flat, "flat shading per triangle instead of smooth");
  cmd->add_flag("--face-colors", a->face_colors,
                "draw the face as the tracker's renders do: the mesh's own colours, else irises, sclera, teeth by part name "
                "(eye occlusion and tear film left out) and skin (docs/tracking.md)");
  cmd->add_option("--color-points", a->color_points,
                  "with --face-colors: feature points JSON whose regions colour the lips and brows (not drawn)");
  cmd->add_flag("--strict", a->strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
  cmd->callback([a] { run_render(*a); });
}

}  // namespace hanimface::cli
