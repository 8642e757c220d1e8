#include "commands.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <set>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {
int labelled_regions(const Eigen::VectorXi& labels) {
  std::set<int> regions(labels.data(), labels.data() + labels.size());
  regions.erase(-1);
  return static_cast<int>(regions.size());
}
// A `time,...` weights CSV: the curves' own times in seconds (their spacing need not match any
// frame rate), each number in shortest round-trip form.
void write_time_weights_csv(const fs::path& path, const WeightCurves& curves) {
  std::string text = "time";
  for (const auto& n : curves.names) text += "," + n;
  text += "\n";
  for (Eigen::Index k = 0; k < curves.W.rows(); ++k) {
    text += fmt::format("{}", curves.times[static_cast<size_t>(k)]);
    for (Eigen::Index s = 0; s < curves.W.cols(); ++s) text += fmt::format(",{}", curves.W(k, s));
    text += "\n";
  }
  write_file_atomic(path, [&](std::ostream& o) { o.write(text.data(), static_cast<std::streamsize>(text.size())); });
}
}  // namespace

void add_import_x3d_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("import-x3d",
                                 "Import an H-Anim X3D face (the Web3D LOE 1 models): welded mesh, LOE 1 "
                                 "labels, feature points, expressions and their animation");
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto tolerance = std::make_shared<double>(X3dImportOptions{}.weld_tolerance);
  auto strict = std::make_shared<bool>(false);
  cmd->add_option("FILE", *in, "X3D file (.x3d, XML encoding, X3D 3.3 or 4.0)")->required();
  cmd->add_option("-o,--output", *out,
                  "folder to write mesh.obj, labels.json, points.json, expressions/, animation.pc2 and weights.csv")
      ->required();
  cmd->add_option("--weld-tolerance", *tolerance, "weld distance as a fraction of the bounding-box diagonal")
      ->capture_default_str();
  cmd->add_flag("--strict", *strict,
                "a defect local to one node (an index out of range, a displacer without coordinates) "
                "is an error instead of a warning and a dropped node");
  cmd->callback([=] {
    // Above a tenth of the diagonal a weld merges the whole face into a few vertices.
    if (!(*tolerance >= 0 && *tolerance <= 0.1))
      throw Error(fmt::format("--weld-tolerance {}: expected a fraction of the diagonal in 0..0.1", *tolerance));
    X3dImportOptions o;
    o.weld_tolerance = *tolerance;
    o.strict = *strict;
    const X3dImport x = import_x3d(*in, o);
    for (const auto& w : x.warnings) fmt::print(stderr, "warning: {}: {}\n", *in, printable(w));
    const fs::path dir(*out);
    write_obj(dir / "mesh.obj", x.mesh);
    const std::vector<std::string>& names = x.region_names;
    const int nr = static_cast<int>(names.size());
    const bool labelled = (x.labels.array() >= 0).any();
    // Feature points: the file's <region>_pt sites when every site names a region, else (the
    // Web3D Jin files have none) per region the vertex nearest its area-weighted centroid.
    bool from_sites = !x.sites.empty();
    for (const X3dSite& s : x.sites) from_sites = from_sites && !s.region.empty() && s.vertex >= 0;
    std::vector<int> feature(static_cast<size_t>(nr), -1);
    FeaturePoints points;
    points.loe = x.loe;
    points.mesh_vertices = x.mesh.num_vertices();
    points.mesh_hash = position_hash_hex(x.mesh.V);
    std::vector<Eigen::Vector3d> positions;
    if (from_sites) {
      for (const X3dSite& s : x.sites) {
        points.names.push_back(s.region);
        points.vertices.push_back(s.vertex);
        positions.push_back(s.position);
        for (int r = 0; r < nr; ++r)
          if (find_region(x.loe, names[static_cast<size_t>(r)]) == find_region(x.loe, s.region))
            feature[static_cast<size_t>(r)] = s.vertex;
      }
    } else if (labelled) {
      std::vector<int> size(static_cast<size_t>(nr), 0);
      for (Eigen::Index v = 0; v < x.labels.size(); ++v)
        if (x.labels[v] >= 0) ++size[static_cast<size_t>(x.labels[v])];
      if (std::find(size.begin(), size.end(), 0) == size.end()) {
        feature = points_from_labels(x.mesh, x.labels, nr);
        for (int r = 0; r < nr; ++r) {
          points.names.push_back(names[static_cast<size_t>(r)]);
          points.vertices.push_back(feature[static_cast<size_t>(r)]);
          positions.push_back(x.mesh.V.row(feature[static_cast<size_t>(r)]).transpose());
        }
      } else {
        fmt::print(stderr, "warning: {}: some regions have no vertices and the file has no region sites: no points.json\n", *in);
      }
    }
    // Written unlabelled too (every vertex -1): export-x3d --from then re-exports any humanoid.
    if (labelled) write_labels_json(dir / "labels.json", x.mesh, x.labels, names, feature, x.loe, "x3d-segments");
    else write_labels_json(dir / "labels.json", x.mesh, x.labels, {}, {}, x.loe, "x3d-segments");
    if (!points.names.empty()) {
      points.positions.resize(static_cast<Eigen::Index>(positions.size()), 3);
      for (size_t i = 0; i < positions.size(); ++i) points.positions.row(static_cast<Eigen::Index>(i)) = positions[i].transpose();
      write_points_json(dir / "points.json", points);
    }
    write_blendshape_folder(dir / "expressions", x.expressions);
    if (x.curves) {
      write_pc2(dir / "animation.pc2", evaluate_blendshapes(x.expressions, *x.curves));
      write_time_weights_csv(dir / "weights.csv", *x.curves);
    }
    fmt::print(
        "{}: {} segments, {} vertices welded to {} ({} components), {} labelled regions, {} expressions{}, {} "
        "warnings\nwrote {}\n",
        *in, x.segments.size(), x.unwelded_to_welded.size(), x.mesh.num_vertices(), x.components, labelled_regions(x.labels),
        x.expressions.num_shapes(), x.curves ? " with animation" : "", x.warnings.size(), dir.string());
  });
}

}  // namespace hanimface::cli
