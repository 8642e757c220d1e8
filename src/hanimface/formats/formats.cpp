#include "hanimface/formats/formats.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/io/ply.hpp"

#include <fmt/format.h>

#include <cctype>
#include <cmath>
#include <ostream>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

GltfReadOptions gltf_options(const MeshReadOptions& options) {
  GltfReadOptions o;
  o.mesh_names = options.mesh_names;
  return o;
}

}  // namespace

void check_mesh(const Mesh& mesh, const fs::path& name, const MeshReadOptions& options) {
  if (mesh.num_vertices() == 0) throw ParseError(name, "", "the mesh has no vertices (expected a face mesh)");
  if (options.require_faces && mesh.num_polygons() == 0)
    throw ParseError(name, "", fmt::format("the mesh has {} vertices but no polygons (expected a surface)", mesh.num_vertices()));
  // Coordinates this large are an export unit or byte-order error, and would overflow the
  // squared distances the algorithms take.
  constexpr double kAbsurd = 1e9;
  for (Eigen::Index v = 0; v < mesh.V.rows(); ++v)
    for (int c = 0; c < 3; ++c) {
      const double x = mesh.V(v, c);
      if (!std::isfinite(x) || std::abs(x) > kAbsurd)
        throw ParseError(name, "",
                         fmt::format("vertex {} coordinate {} is {} (expected a finite number within ±1e9)", v, "xyz"[c], x));
    }
}

Mesh read_mesh(const fs::path& path, const MeshReadOptions& options) {
  if (!fs::exists(path)) throw IoError(fmt::format("{}: no such file", path.string()));
  if (fs::is_directory(path)) throw IoError(fmt::format("{}: a folder, expected a mesh file", path.string()));
  const std::string ext = lower_extension(path);
  Mesh mesh;
  if (ext == ".obj") mesh = read_obj(path);
  else if (ext == ".ply") mesh = read_ply(path);
  else if (ext == ".gltf" || ext == ".glb") mesh = read_gltf(path, gltf_options(options)).shapes.neutral;
  else if (ext == ".x3d") {
    X3dImportOptions xo;
    xo.strict = options.strict;
    X3dImport x = import_x3d(path, xo);
    for (const auto& w : x.warnings) warn(fmt::format("{}: {}", path.string(), w));
    mesh = std::move(x.mesh);
  } else {
    throw Error(fmt::format("{}: unknown mesh type '{}' (expected .obj, .ply, .gltf, .glb or .x3d)", path.string(), ext));
  }
  check_mesh(mesh, path, options);
  if (mesh.F.rows() == 0 && mesh.num_polygons() > 0) triangulate(mesh);
  return mesh;
}

BlendshapeSet read_shapes(const fs::path& path, const MeshReadOptions& options) {
  if (!fs::exists(path)) throw IoError(fmt::format("{}: no such file or folder", path.string()));
  if (fs::is_directory(path)) return read_blendshape_folder(path);
  const std::string ext = lower_extension(path);
  BlendshapeSet set;
  if (ext == ".gltf" || ext == ".glb") {
    set = read_gltf(path, gltf_options(options)).shapes;
  } else if (ext == ".x3d") {
    X3dImportOptions xo;
    xo.strict = options.strict;
    X3dImport x = import_x3d(path, xo);
    for (const auto& w : x.warnings) warn(fmt::format("{}: {}", path.string(), w));
    set = std::move(x.expressions);
    set.neutral = std::move(x.mesh);
  } else {
    throw Error(fmt::format("{}: no expression shapes in a '{}' file (expected a blendshape folder, .gltf, .glb or .x3d)",
                            path.string(), ext));
  }
  check_mesh(set.neutral, path, options);
  if (set.neutral.F.rows() == 0 && set.neutral.num_polygons() > 0) triangulate(set.neutral);
  return set;
}

void write_mesh(const fs::path& path, const Mesh& mesh) {
  const std::string ext = lower_extension(path);
  if (ext == ".obj") return write_obj(path, mesh);
  if (ext == ".ply") {
    const bool ascii = path.stem().extension() == ".ascii";
    return write_ply(path, mesh, ascii ? PlyFormat::Ascii : PlyFormat::BinaryLittleEndian);
  }
  throw Error(fmt::format("{}: cannot write mesh type '{}' (expected .obj or .ply)", path.string(), ext));
}

Animation read_animation(const fs::path& anim, const fs::path& weights_csv, const Mesh* rest, const MeshReadOptions& options) {
  WeightMatchOptions wo;
  wo.strict = options.strict;
  if (!fs::exists(anim)) throw IoError(fmt::format("{}: no such file or folder", anim.string()));
  const std::string ext = lower_extension(anim);
  Animation out;
  if (fs::is_directory(anim)) {
    const BlendshapeSet set = read_blendshape_folder(anim);
    if (weights_csv.empty()) {
      out = shapes_as_frames(set);
    } else {
      out = evaluate_blendshapes(set, read_weights_file(weights_csv, set, 30.0, wo));
    }
  } else if (ext == ".pc2") {
    if (!weights_csv.empty()) throw Error(fmt::format("{}: a point cache takes no weights CSV", anim.string()));
    return read_pc2(anim, rest ? &rest->V : nullptr);
  } else if (ext == ".gltf" || ext == ".glb") {
    const GltfScene scene = read_gltf(anim, gltf_options(options));
    if (weights_csv.empty()) {
      out = gltf_animation(scene);
    } else {
      out = evaluate_blendshapes(scene.shapes, read_weights_file(weights_csv, scene.shapes, 30.0, wo));
    }
  } else if (ext == ".csv") {
    throw Error(
        fmt::format("{}: a weights CSV needs its blendshapes: pass the shape folder as the animation and "
                    "this file as the weights",
                    anim.string()));
  } else {
    throw Error(
        fmt::format("{}: unknown animation type '{}' (expected .pc2, .gltf, .glb or a blendshape folder)", anim.string(), ext));
  }
  if (rest) {
    if (rest->num_vertices() != out.num_vertices())
      throw Error(fmt::format("{}: the animation has {} vertices but the mesh has {}", anim.string(), out.num_vertices(),
                              rest->num_vertices()));
    out.rest = rest->V;
  }
  return out;
}

void write_animation(const fs::path& path, const Animation& anim, const Mesh* topology) {
  const std::string ext = lower_extension(path);
  if (ext == ".pc2") return write_pc2(path, anim);
  if (!ext.empty())
    throw Error(fmt::format("{}: cannot write animation type '{}' (expected .pc2 or a folder)", path.string(), ext));
  if (!topology) throw Error(fmt::format("{}: writing OBJ frames needs the mesh's polygons", path.string()));
  if (topology->num_vertices() != anim.num_vertices())
    throw Error(fmt::format("{}: the mesh has {} vertices, the animation {}", path.string(), topology->num_vertices(),
                            anim.num_vertices()));
  fs::create_directories(path);
  for (int k = 0; k < anim.num_frames(); ++k) {
    const std::string text = obj_text(*topology, anim.frame(k).cast<double>());
    std::string name = fmt::format("frame_{:04d}", k);
    if (static_cast<size_t>(k) < anim.frame_names.size() && !anim.frame_names[static_cast<size_t>(k)].empty()) {
      // The frame's own name (a shape of a blendshape folder), reduced to characters every file
      // system takes.
      name += "_";
      for (char c : anim.frame_names[static_cast<size_t>(k)])
        name += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.') ? c : '_';
    }
    write_file_atomic(path / (name + ".obj"),
                      [&](std::ostream& o) { o.write(text.data(), static_cast<std::streamsize>(text.size())); });
  }
}

}  // namespace hanimface
