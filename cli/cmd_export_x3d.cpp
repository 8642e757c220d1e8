#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_export.hpp"

#include <fmt/format.h>

#include <utility>

namespace hanimface::cli {

void add_export_x3d_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("export-x3d",
                                 "Export a face as an H-Anim X3D 4.0 humanoid: regions as segments or one "
                                 "skin, feature points as sites, expressions as displacers, animation");
  struct Args {
    FaceArgs face;
    std::string layout = "segments", out, name = "face";
    bool no_segment_coord = false;
  };
  auto a = std::make_shared<Args>();
  add_face_options(cmd, a->face);
  cmd->add_option("--layout", a->layout, "segments | skin")->capture_default_str();
  cmd->add_option("--name", a->name, "HAnimHumanoid name")->capture_default_str();
  cmd->add_flag("--no-segment-coord", a->no_segment_coord,
                "segments layout: leave out the HAnimSegment coord field (schema-valid, but browsers then do not play "
                "segment displacers)");
  cmd->add_option("-o,--output", a->out, "X3D file to write (.x3d)")->required();
  cmd->callback([a] {
    X3dExportOptions o;
    o.layout = parse_x3d_layout(a->layout);
    o.humanoid_name = a->name;
    o.segment_coord = !a->no_segment_coord;
    const ExportFace face = export_face_of_inputs(load_face_inputs(a->face, "export-x3d", true));
    const X3dExportStats s = export_x3d(a->out, face, o);
    fmt::print(
        "{}: {} layout, {} vertices, {} polygons, {} segments, {} joints, {} sites, {} displacers ({} displaced "
        "vertex entries), {} interpolators, {} bytes\n",
        a->out, a->layout, face.mesh.num_vertices(), face.mesh.num_polygons(), s.segments, s.joints, s.sites, s.displacers,
        s.displaced_vertices, s.interpolators, s.bytes);
  });
}

}  // namespace hanimface::cli
