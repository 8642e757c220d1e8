#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <cctype>
#include <optional>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

// A glTF's morph targets as a blendshape folder, names kept, that every command reads back as the
// same set; its weights animation, when it has one, beside them as weights.csv.
std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

void write_gltf_shapes(const fs::path& src, const fs::path& dst, const MeshReadOptions& ro) {
  GltfReadOptions go;
  go.mesh_names = ro.mesh_names;
  GltfScene scene = read_gltf(src, go);
  check_mesh(scene.shapes.neutral, src, ro);
  if (scene.shapes.num_shapes() == 0)
    throw Error(
        fmt::format("{}: the mesh read has no morph targets to write as a blendshape folder (convert it to .obj "
                    "or .ply instead)",
                    src.string()));
  for (const std::string& name : scene.shapes.names)
    if (name.empty() || name.find_first_of("/\\") != std::string::npos || name == "." || name == ".." ||
        lower(name).find("neutral") != std::string::npos)
      throw Error(
          fmt::format("{}: morph target '{}' cannot be a file name in a blendshape folder", src.string(), printable(name)));
  fs::create_directories(dst);
  write_blendshape_folder(dst, scene.shapes);
  if (scene.curves) write_weights_csv(dst / "weights.csv", *scene.curves);
  fmt::print("wrote {} (neutral.obj and {} shapes{}, {} vertices)\n", dst.string(), scene.shapes.num_shapes(),
             scene.curves ? fmt::format(", weights.csv with {} keys", scene.curves->times.size()) : std::string(),
             scene.shapes.neutral.num_vertices());
}

}  // namespace

void add_convert_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "convert",
      "Convert meshes (.obj .ply .gltf .glb -> .obj .ply) and animations "
      "(.pc2, .gltf/.glb, blendshape folder [+ --weights] -> .pc2 or a folder of OBJ frames; a .gltf/.glb's morph "
      "targets -> a blendshape folder)");
  auto in = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto weights = std::make_shared<std::string>();
  auto mesh_path = std::make_shared<std::string>();
  cmd->add_option("IN", *in, "input mesh (.obj .ply .gltf .glb .x3d) or animation")->required();
  cmd->add_option("OUT", *out,
                  "output: .obj, .ply (.ascii.ply for ASCII), .pc2, or a folder (OBJ frames; for a .gltf/.glb: neutral.obj "
                  "and one OBJ per morph target, and weights.csv when it animates)")
      ->required();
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
    MeshReadOptions ro = read_options();
    ro.strict = *strict;
    ro.require_faces = false;  // a point cloud converts too
    if (!anim_in && !anim_out) {
      write_mesh(dst, read_mesh(src, ro));
      fmt::print("wrote {}\n", dst.string());
      return;
    }
    if ((ie == ".gltf" || ie == ".glb") && oe.empty() && weights->empty()) {
      write_gltf_shapes(src, dst, ro);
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
