#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <optional>

namespace hanimface::cli {

namespace fs = std::filesystem;

void add_convert_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("convert",
                                 "Convert meshes (.obj .ply .gltf .glb -> .obj .ply) and animations "
                                 "(.pc2, .gltf/.glb, blendshape folder [+ --weights] -> .pc2 or a folder of OBJ frames)");
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto weights = std::make_shared<std::string>();
  auto mesh_path = std::make_shared<std::string>();
  cmd->add_option("IN", *in, "input mesh (.obj .ply .gltf .glb .x3d) or animation")->required();
  cmd->add_option("OUT", *out, "output: .obj, .ply (.ascii.ply for ASCII), .pc2, or a folder for OBJ frames")->required();
  cmd->add_option("--weights", *weights,
                  "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder or glTF morph targets");
  cmd->add_option("--mesh", *mesh_path, "rest mesh: the topology for OBJ frames and the rest pose of a .pc2 input");
  auto strict = std::make_shared<bool>(false);
  cmd->add_flag("--strict", *strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
  cmd->callback([=] {
    const fs::path src(*in), dst(*out);
    const std::string ie = lower_extension(src), oe = lower_extension(dst);
    const bool anim_in = fs::is_directory(src) || ie == ".pc2" || !weights->empty();
    const bool anim_out = oe == ".pc2" || oe.empty();
    MeshReadOptions ro;
    ro.strict = *strict;
    ro.require_faces = false;  // a point cloud converts too
    if (!anim_in && !anim_out) {
      write_mesh(dst, read_mesh(src, ro));
      fmt::print("wrote {}\n", dst.string());
      return;
    }
    std::optional<Mesh> topology;
    if (!mesh_path->empty()) topology = read_mesh(*mesh_path, ro);
    else if (ie == ".gltf" || ie == ".glb") topology = read_mesh(src, ro);
    if (!anim_out)
      throw Error(fmt::format("{}: an animation converts to .pc2 or a folder of OBJ frames, not '{}'", src.string(), oe));
    const Animation anim = read_animation(src, *weights, topology ? &*topology : nullptr, ro);
    if (oe.empty() && !topology && fs::is_directory(src)) {
      // The blendshape folder's own neutral mesh is the topology of its frames.
      topology = read_mesh(find_neutral_mesh(src), ro);
    }
    write_animation(dst, anim, topology ? &*topology : nullptr);
    fmt::print("wrote {} ({} frames, {} vertices)\n", dst.string(), anim.num_frames(), anim.num_vertices());
  });
}

}  // namespace hanimface::cli
