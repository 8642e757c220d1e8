#include "commands.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/render/render.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <optional>

namespace hanimface::cli {

namespace fs = std::filesystem;

void add_partition_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("partition", "Partition a mesh into one region per feature point (paper §2)");
  struct Args {
    std::string mesh, points, anim, weights, out, png, method = "expand", orphans = "nearest";
    int basis = 4, max_iterations = 50, coarsen = 0;
    unsigned seed = 1;
    bool kmeanspp = false, force = false, strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("MESH", a->mesh, "mesh (.obj .ply .gltf .glb .x3d)")->required();
  cmd->add_flag("--strict", a->strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
  cmd->add_option("--points", a->points, "feature points JSON: one region per point")->required();
  cmd->add_option("--anim", a->anim, "animation for cpca and hybrid (.pc2, .gltf/.glb, blendshape folder)");
  cmd->add_option("--weights", a->weights, "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder");
  cmd->add_option("--method", a->method, "expand | geodesic | cpca | hybrid")->capture_default_str();
  cmd->add_option("--basis", a->basis, "PCA basis vectors per region (cpca, hybrid)")->capture_default_str();
  cmd->add_option("--max-iterations", a->max_iterations, "iteration limit (cpca, hybrid)")->capture_default_str();
  cmd->add_option("--seed", a->seed, "random seed (k-means++ centres)")->capture_default_str();
  cmd->add_flag("--kmeans++", a->kmeanspp, "cpca: k-means++ centres instead of the feature points");
  cmd->add_option("--orphans", a->orphans, "components without a feature point: nearest | static")->capture_default_str();
  cmd->add_flag("--force", a->force, "accept feature points made for a mesh with other positions");
  cmd->add_option("-o,--output", a->out, "labels JSON to write")->required();
  cmd->add_option("--png", a->png, "also draw the regions (front view) into this PNG");
  cmd->add_option("--coarsen", a->coarsen,
                  "merge the regions into this coarser level of expression (1 or 2) by the "
                  "catalog's parents; feature points become the vertices nearest the merged "
                  "regions' centroids");
  cmd->callback([a] {
    if (a->basis < 1) throw Error(fmt::format("--basis {}: expected at least 1 basis vector", a->basis));
    if (a->max_iterations < 1) throw Error(fmt::format("--max-iterations {}: expected at least 1", a->max_iterations));
    if (a->coarsen < 0) throw Error(fmt::format("--coarsen {}: expected 1 or 2", a->coarsen));
    MeshReadOptions ro = read_options();
    ro.strict = a->strict;
    const Mesh mesh = read_mesh(a->mesh, ro);
    const FeaturePoints points = read_points_json(a->points);
    check_points(points, mesh, a->points);
    if (!points_hash_matches(points, mesh)) {
      if (!a->force)
        throw Error(
            fmt::format("{}: the feature points were placed on a mesh with other positions than {} "
                        "(hash differs); pass --force to use them anyway",
                        a->points, a->mesh));
      fmt::print(stderr, "warning: {}: mesh hash differs from {}, used because of --force\n", a->points, a->mesh);
    }
    PartitionOptions o;
    o.method = parse_partition_method(a->method);
    o.basis = a->basis;
    o.max_iterations = a->max_iterations;
    o.seed = a->seed;
    o.kmeans_plus_plus = a->kmeanspp;
    if (a->orphans == "nearest") o.orphans = OrphanRule::NearestFeature;
    else if (a->orphans == "static") o.orphans = OrphanRule::Static;
    else throw Error(fmt::format("--orphans '{}': expected nearest or static", a->orphans));
    std::optional<Animation> anim;
    if (!a->anim.empty()) anim = read_animation(a->anim, a->weights, &mesh, ro);
    const auto t0 = std::chrono::steady_clock::now();
    const Partition p = partition_mesh(mesh, points.vertices, anim ? &*anim : nullptr, o);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    Eigen::VectorXi labels = p.labels;
    std::vector<std::string> names = points.names;
    std::vector<int> features = p.feature_vertices;
    int loe = points.loe;
    if (a->coarsen > 0) {
      if (points.loe < 2 || points.loe > 3 || a->coarsen >= points.loe)
        throw Error(fmt::format("--coarsen {}: the points are LOE {}; a partition coarsens to a lower level only", a->coarsen,
                                points.loe));
      // Labels index the points; the catalog map needs catalog order.
      const auto map = coarsening_map(points.loe, a->coarsen);
      std::vector<int> to_coarse(names.size());
      for (size_t i = 0; i < names.size(); ++i) {
        const Region* r = find_region(points.loe, names[i]);
        if (!r) throw Error(fmt::format("{}: '{}' is not a region of LOE {}", a->points, names[i], points.loe));
        to_coarse[i] = map[static_cast<size_t>(r->index)];
      }
      for (Eigen::Index v = 0; v < labels.size(); ++v)
        if (labels[v] >= 0) labels[v] = to_coarse[static_cast<size_t>(labels[v])];
      names.clear();
      for (const auto& r : regions_at_loe(a->coarsen)) names.push_back(r.name);
      features = points_from_labels(mesh, labels, static_cast<int>(names.size()));
      loe = a->coarsen;
    }
    write_labels_json(a->out, mesh, labels, names, features, loe, a->method);
    for (size_t i = 0; i < p.history.size(); ++i)
      fmt::print("iteration {:2}: error {:.6g}, {} vertices moved, {:.3f} s\n", i + 1, p.history[i].error, p.history[i].moved,
                 p.history[i].seconds);
    const RegionGraph g = region_graph(mesh, p.labels, p.num_regions());
    const auto [smallest, largest] = std::minmax_element(g.sizes.begin(), g.sizes.end());
    fmt::print("{}: {} regions (sizes {}..{}), {} static vertices, {:.3f} s", a->method, p.num_regions(), *smallest, *largest,
               (p.labels.array() < 0).count(), secs);
    if (anim) fmt::print(", PCA recovery RMSE with {} vectors per region {:.6g}", o.basis, p.recovery_rmse);
    fmt::print("\nwrote {}\n", a->out);
    if (!a->png.empty()) {
      RenderLayers layers;
      layers.labels = labels;
      layers.region_names = names;
      for (int f : features) layers.points.push_back({f, ""});
      RenderOptions picture;
      picture.title =
          fmt::format("{} ({}, LOE {}, {} regions)", fs::path(a->mesh).filename().string(), a->method, loe, names.size());
      picture.draw_point_names = false;
      write_png(a->png, render_mesh(mesh, mesh.V, layers, picture));
      fmt::print("wrote {}\n", a->png);
    }
  });
}

}  // namespace hanimface::cli
