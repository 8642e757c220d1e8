// `landmarks check` and `landmarks place`: feature-point files against the catalog and their mesh.

#include "commands.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/procedural/head.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <memory>
#include <optional>
#include <string>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

constexpr const char* kProceduralHead = "procedural-head";

/// A mesh file, `procedural-head` (the embedded head), or an X3D humanoid (welded, with its LOE 1
/// labels when `x3d_labels` is given).
Mesh load_mesh(const std::string& path, std::optional<Eigen::VectorXi>* x3d_labels = nullptr) {
  if (path == kProceduralHead) return make_procedural_head().shapes.neutral;
  if (lower_extension(path) == ".x3d" && x3d_labels) {
    X3dImport imp = import_x3d(path);
    for (const auto& w : imp.warnings) warn(fmt::format("{}: {}", path, w));
    check_mesh(imp.mesh, path);
    *x3d_labels = imp.labels;
    return std::move(imp.mesh);
  }
  return read_mesh(path, read_options());
}

struct CheckArgs {
  std::string mesh, points;
  int loe = 0;
  bool force = false;
};

void run_check(const CheckArgs& a) {
  const Mesh mesh = load_mesh(a.mesh);
  const FeaturePoints points = read_points_json(a.points);
  const FeaturePointReport report = check_feature_points(points, mesh, a.loe, a.force, a.points);
  for (const auto& e : report.errors) fmt::print("error: {}\n", e);
  for (const auto& w : report.warnings) fmt::print("warning: {}\n", w);
  const int level = a.loe > 0 ? a.loe : points.loe;
  const std::string summary =
      fmt::format("{}: {} points, LOE {}, mesh {} ({} vertices): {} error{}, {} warning{}", a.points, points.size(), level,
                  a.mesh, mesh.num_vertices(), report.errors.size(), report.errors.size() == 1 ? "" : "s", report.warnings.size(),
                  report.warnings.size() == 1 ? "" : "s");
  if (!report.ok()) throw Error(summary);
  fmt::print("ok: {}\n", summary);
}

struct PlaceArgs {
  std::string mesh, preset, from_labels, output;
  int loe = 3;
};

void run_place(const PlaceArgs& a) {
  if (a.loe < 1 || a.loe > 3) throw Error(fmt::format("landmarks place: --loe {} does not exist (1, 2 or 3)", a.loe));
  if (!a.preset.empty() && !a.from_labels.empty())
    throw Error("landmarks place: give either --preset or --from-labels, not both");
  std::optional<Eigen::VectorXi> x3d_labels;
  const Mesh mesh = load_mesh(a.mesh, &x3d_labels);
  FeaturePoints points;
  std::string how;
  if (!a.preset.empty()) {
    const PlacementPreset preset = parse_placement_preset(a.preset);
    points = place_feature_points(mesh, preset, a.loe);
    how = fmt::format("preset {}", preset_name(preset));
  } else if (!a.from_labels.empty()) {
    const RegionLabels labels = read_labels_json(a.from_labels);
    check_labels(labels, mesh, a.from_labels);
    points = feature_points_from_labels(mesh, labels, a.loe);
    how = fmt::format("centroids of the regions of {}", a.from_labels);
  } else if (x3d_labels) {
    if (a.loe != 1) throw Error(fmt::format("landmarks place: {} is labelled at LOE 1, not LOE {}", a.mesh, a.loe));
    RegionLabels labels;
    labels.loe = 1;
    labels.labels = *x3d_labels;
    for (const auto& r : regions_at_loe(1)) labels.region_names.push_back(r.name);
    points = feature_points_from_labels(mesh, labels, 1);
    how = "centroids of the X3D segments' regions";
  } else {
    throw Error("landmarks place: give --preset ict-facekit|procedural-head, or --from-labels L.json, or an .x3d mesh");
  }
  write_points_json(a.output, points);
  fmt::print("{}: {} points at LOE {} on {} ({} vertices, hash {}) from {}\n", a.output, points.size(), points.loe, a.mesh,
             points.mesh_vertices, points.mesh_hash, how);
}

}  // namespace

void add_landmark_points_commands(CLI::App& landmarks) {
  {
    auto* cmd = landmarks.add_subcommand(
        "check",
        "Check a feature-points file against the region catalog and its mesh (every region once, no vertex twice, "
        "indices, positions, vertex count and hash)");
    auto a = std::make_shared<CheckArgs>();
    cmd->add_option("MESH", a->mesh, "mesh the points belong to (.obj .ply .gltf .glb .x3d, or procedural-head)")->required();
    cmd->add_option("POINTS", a->points, "feature points JSON")->required();
    cmd->add_option("--loe", a->loe, "level of expression to check against (default: the file's)");
    cmd->add_flag("--force", a->force, "accept a position-hash mismatch when the vertex count matches (a warning then)");
    cmd->callback([a] { run_check(*a); });
  }
  {
    auto* cmd = landmarks.add_subcommand(
        "place",
        "Place one feature point per catalog region: a preset's LOE 3 recipes (coarsened to LOE 2/1 by region "
        "centroids), or the centroid rule on a labelled mesh");
    auto a = std::make_shared<PlaceArgs>();
    cmd->add_option("MESH", a->mesh, "mesh (.obj .ply .gltf .glb .x3d, or procedural-head for the embedded head)")->required();
    cmd->add_option("--preset", a->preset, "ict-facekit or procedural-head");
    cmd->add_option("--from-labels", a->from_labels, "region labels JSON whose region names are catalog names of --loe");
    cmd->add_option("--loe", a->loe, "level of expression (1, 2 or 3)")->capture_default_str();
    cmd->add_option("-o,--output", a->output, "feature points JSON to write")->required();
    cmd->callback([a] { run_place(*a); });
  }
}

}  // namespace hanimface::cli
