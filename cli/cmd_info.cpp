#include "commands.hpp"

#include "hanimface/expression/model_io.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>

#include <optional>

#include <algorithm>
#include <map>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

std::string grouped(long long n) {
  const std::string digits = std::to_string(n < 0 ? -n : n);
  std::string out = n < 0 ? "-" : "";
  for (size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && (digits.size() - i) % 3 == 0) out += ',';
    out += digits[i];
  }
  return out;
}

void print_mesh(const Mesh& mesh) {
  fmt::print("vertices:   {}\n", grouped(mesh.num_vertices()));
  std::map<int, long long> by_size;
  for (int p = 0; p < mesh.num_polygons(); ++p) ++by_size[static_cast<int>(mesh.polygon(p).size())];
  std::string sizes;
  for (auto [k, count] : by_size) {
    const char* name = k == 3 ? "triangles" : k == 4 ? "quads" : nullptr;
    sizes += fmt::format("{}{} {}", sizes.empty() ? "" : ", ", grouped(count), name ? name : fmt::format("{}-gons", k));
  }
  fmt::print("polygons:   {} ({})\n", grouped(mesh.num_polygons()), sizes);
  fmt::print("triangles:  {} after splitting\n", grouped(mesh.num_triangles()));
  if (mesh.UV.rows() > 0) fmt::print("uvs:        {}\n", grouped(mesh.UV.rows()));
  if (mesh.C.rows() > 0) fmt::print("colours:    per vertex\n");
  if (!mesh.parts.empty()) {
    std::vector<long long> count(mesh.parts.size(), 0);
    for (int part : mesh.poly_part) ++count[static_cast<size_t>(part)];
    fmt::print("parts:      {}\n", mesh.parts.size());
    for (size_t i = 0; i < mesh.parts.size(); ++i) {
      const auto& p = mesh.parts[i];
      std::string label;
      if (!p.object.empty()) label += "o " + p.object + " ";
      if (!p.group.empty()) label += "g " + p.group + " ";
      if (!p.material.empty()) label += "usemtl " + p.material;
      fmt::print("  {:<40} {} polygons\n", label, grouped(count[i]));
    }
  }
  const Components comps = connected_components(vertex_adjacency(mesh));
  std::vector<int> sizes_sorted = comps.sizes;
  std::sort(sizes_sorted.rbegin(), sizes_sorted.rend());
  fmt::print("components: {} (largest {} vertices)\n", comps.count(), sizes_sorted.empty() ? "0" : grouped(sizes_sorted[0]));
  std::string list;
  for (size_t i = 0; i < sizes_sorted.size() && i < 24; ++i) list += (i ? " " : "") + grouped(sizes_sorted[i]);
  if (sizes_sorted.size() > 24) list += fmt::format(" ... ({} more)", sizes_sorted.size() - 24);
  fmt::print("  sizes:    {}\n", list);
  const BoundingBox box = bounding_box(mesh.V);
  fmt::print(
      "bounding box: [{:.4g}, {:.4g}, {:.4g}] .. [{:.4g}, {:.4g}, {:.4g}], size {:.4g} x {:.4g} x {:.4g}, diagonal {:.4g}\n",
      box.min.x(), box.min.y(), box.min.z(), box.max.x(), box.max.y(), box.max.z(), box.max.x() - box.min.x(),
      box.max.y() - box.min.y(), box.max.z() - box.min.z(), box.diagonal());
  const auto loops = boundary_loops(mesh.F, mesh.num_vertices());
  std::vector<size_t> lens;
  for (const auto& l : loops) lens.push_back(l.size());
  std::sort(lens.rbegin(), lens.rend());
  std::string ll;
  for (size_t i = 0; i < lens.size() && i < 16; ++i) ll += (i ? " " : "") + std::to_string(lens[i]);
  if (lens.size() > 16) ll += fmt::format(" ... ({} more)", lens.size() - 16);
  fmt::print("boundary loops: {}{}\n", loops.size(), loops.empty() ? " (closed)" : " (vertex counts: " + ll + ")");
}

void print_animation(const Animation& anim) {
  fmt::print("frames:     {} at {:.4g} fps (start frame {:.4g}, step {:.4g})\n", anim.num_frames(), anim.fps, anim.start_frame,
             anim.frame_step);
  if (!anim.shape_names.empty()) fmt::print("shapes:     {}\n", anim.shape_names.size());
  if (anim.num_frames() == 0) return;
  Eigen::VectorXd motion(anim.num_frames());
  for (int k = 0; k < anim.num_frames(); ++k) motion[k] = (anim.frame(k).cast<double>() - anim.rest).rowwise().norm().maxCoeff();
  Eigen::Index kmax = 0, kmin = 0;
  motion.maxCoeff(&kmax);
  motion.minCoeff(&kmin);
  const double diag = bounding_box(anim.rest).diagonal();
  const auto name = [&](Eigen::Index k) {
    return static_cast<size_t>(k) < anim.frame_names.size() ? " (" + anim.frame_names[static_cast<size_t>(k)] + ")"
                                                            : std::string();
  };
  fmt::print(
      "per-frame motion (largest vertex displacement from rest): min {:.4g} at frame {}{}, max {:.4g} at frame {}{} ({:.2f}% of "
      "the diagonal)\n",
      motion[kmin], kmin, name(kmin), motion[kmax], kmax, name(kmax), diag > 0 ? 100.0 * motion[kmax] / diag : 0.0);
}

// Every mesh node of a glTF file, and which of them were read as the face.
void print_mesh_nodes(const GltfScene& scene) {
  if (scene.mesh_nodes.size() < 2 && !scene.mesh_nodes.front().skinned) return;
  fmt::print("mesh nodes: {}\n", scene.mesh_nodes.size());
  for (const GltfMeshNode& n : scene.mesh_nodes) {
    std::string targets = fmt::format("{} morph targets", n.target_names.size());
    if (!n.target_names.empty()) {
      targets += ":";
      for (size_t i = 0; i < n.target_names.size() && i < 4; ++i) targets += " " + printable(n.target_names[i]);
      if (n.target_names.size() > 4) targets += " ...";
    }
    fmt::print("  {} {:<24} {:>9} vertices  {}{}\n",
               n.head   ? "F*"
               : n.read ? "F "
                        : "  ",
               printable(n.name), grouped(static_cast<long long>(n.vertices)), n.skinned ? "skinned, " : "", targets);
  }
  size_t read = 0;
  for (const GltfMeshNode& n : scene.mesh_nodes) read += n.read;
  fmt::print("the face (F; * its head): {} mesh{} merged below{}\n", read, read == 1 ? "" : "es",
             scene.empty_targets.empty() ? "" : fmt::format("; {} targets moving nothing skipped", scene.empty_targets.size()));
}

}  // namespace

void add_info_command(CLI::App& app) {
  auto* cmd =
      app.add_subcommand("info", "Describe a mesh or an animation: counts, components, bounding box, boundary loops, motion");
  auto file = std::make_shared<std::string>();
  auto weights = std::make_shared<std::string>();
  auto mesh_path = std::make_shared<std::string>();
  auto strict = std::make_shared<bool>(false);
  cmd->add_option(
         "FILE", *file,
         "mesh (.obj .ply .gltf .glb .x3d), animation (.pc2 .gltf .glb), blendshape folder, or model (.hfm: a JSON summary)")
      ->required();
  cmd->add_flag("--strict", *strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
  cmd->add_option("--weights", *weights,
                  "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder or glTF morph targets");
  cmd->add_option("--mesh", *mesh_path, "rest mesh for a .pc2 point cache");
  cmd->callback([=] {
    const fs::path path(*file);
    const std::string ext = lower_extension(path);
    MeshReadOptions ro = read_options();
    ro.strict = *strict;
    ro.require_faces = false;  // a point cloud can be described
    if (ext == ".hfm") {
      fmt::print("{}", model_summary_json(read_model(path), fs::file_size(path)));
      return;
    }
    if (fs::is_directory(path) || ext == ".pc2") {
      std::optional<Mesh> rest;
      if (!mesh_path->empty()) rest = read_mesh(*mesh_path, ro);
      const Animation anim = read_animation(path, *weights, rest ? &*rest : nullptr, ro);
      fmt::print("{}\n", path.string());
      if (rest) print_mesh(*rest);
      else fmt::print("vertices:   {}\n", grouped(anim.num_vertices()));
      print_animation(anim);
      return;
    }
    if (ext == ".gltf" || ext == ".glb") {
      GltfReadOptions go;
      go.mesh_names = ro.mesh_names;
      const GltfScene scene = read_gltf(path, go);
      check_mesh(scene.shapes.neutral, path, ro);
      fmt::print("{}\n", path.string());
      print_mesh_nodes(scene);
      print_mesh(scene.shapes.neutral);
      fmt::print("morph targets: {}\n", scene.shapes.num_shapes());
      if (scene.shapes.num_shapes() > 0) print_animation(read_animation(path, *weights, nullptr, ro));
      return;
    }
    const Mesh mesh = read_mesh(path, ro);
    fmt::print("{}\n", path.string());
    print_mesh(mesh);
  });
}

}  // namespace hanimface::cli
