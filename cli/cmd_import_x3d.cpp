#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/catalog.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <set>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {
int labelled_regions(const Eigen::VectorXi& labels) {
  std::set<int> regions(labels.data(), labels.data() + labels.size());
  regions.erase(-1);
  return static_cast<int>(regions.size());
}
}  // namespace

void add_import_x3d_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("import-x3d", "Import an H-Anim X3D face (the Web3D LOE 1 models): welded mesh, LOE 1 "
                                               "labels, feature points, expressions and their animation");
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto tolerance = std::make_shared<double>(X3dImportOptions{}.weld_tolerance);
  cmd->add_option("FILE", *in, "X3D file (.x3d, XML encoding, X3D 3.3 or 4.0)")->required();
  cmd->add_option("-o,--output", *out, "folder to write mesh.obj, labels.json, points.json, expressions/, animation.pc2")
      ->required();
  cmd->add_option("--weld-tolerance", *tolerance, "weld distance as a fraction of the bounding-box diagonal")
      ->capture_default_str();
  cmd->callback([=] {
    X3dImportOptions o;
    o.weld_tolerance = *tolerance;
    const X3dImport x = import_x3d(*in, o);
    for (const auto& w : x.warnings) fmt::print(stderr, "warning: {}: {}\n", *in, w);
    const fs::path dir(*out);
    write_obj(dir / "mesh.obj", x.mesh);
    const auto& regions = regions_at_loe(1);
    std::vector<std::string> names;
    for (const auto& r : regions) names.push_back(r.name);
    const bool labelled = (x.labels.array() >= 0).any();
    if (labelled) {
      // Feature points by the centroid rule: per region, the vertex nearest its area-weighted centroid.
      std::vector<int> feature = points_from_labels(x.mesh, x.labels, static_cast<int>(regions.size()));
      write_labels_json(dir / "labels.json", x.mesh, x.labels, names, feature, 1, "x3d-segments");
      FeaturePoints points;
      points.loe = 1;
      points.mesh_vertices = x.mesh.num_vertices();
      points.mesh_hash = position_hash_hex(x.mesh.V);
      std::vector<int> rows;
      for (size_t r = 0; r < feature.size(); ++r)
        if (feature[r] >= 0) {
          points.names.push_back(names[r]);
          points.vertices.push_back(feature[r]);
          rows.push_back(feature[r]);
        }
      points.positions.resize(static_cast<Eigen::Index>(rows.size()), 3);
      for (size_t i = 0; i < rows.size(); ++i) points.positions.row(static_cast<Eigen::Index>(i)) = x.mesh.V.row(rows[i]);
      write_points_json(dir / "points.json", points);
    }
    write_blendshape_folder(dir / "expressions", x.expressions);
    if (x.curves) write_pc2(dir / "animation.pc2", evaluate_blendshapes(x.expressions, *x.curves));
    fmt::print("{}: {} segments, {} vertices welded to {} ({} components), {} labelled regions, {} expressions{}, {} "
               "warnings\nwrote {}\n",
               *in, x.segments.size(), x.unwelded_to_welded.size(), x.mesh.num_vertices(), x.components,
               labelled_regions(x.labels),
               x.expressions.num_shapes(), x.curves ? " with animation" : "", x.warnings.size(), dir.string());
  });
}

}  // namespace hanimface::cli
