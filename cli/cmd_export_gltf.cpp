#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/gltf/gltf_write.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <chrono>
#include <utility>

namespace hanimface::cli {

void print_gltf_stats(const std::string& path, const GltfExportStats& s, double seconds) {
  fmt::print(
      "{}: {} primitives, {} vertices, {} triangles, {} morph targets ({} sparse, {} dense, {} empty accessors; "
      "{} vertex deltas; {} with weights mapped into [0, 1]), {} nodes, {} animation keys, {} bytes in {:.0f} ms\n",
      path, s.primitives, s.vertices, s.triangles, s.targets, s.sparse_targets, s.dense_targets, s.empty_targets,
      s.target_entries, s.rescaled_targets, s.nodes, s.keys, s.bytes, 1e3 * seconds);
  if (s.position_bits < 32)
    fmt::print("{}: compressed: {}-bit positions and morph deltas, error at most {:.3g} of the bounding-box diagonal\n", path,
               s.position_bits, s.max_error);
}

bool is_gltf_output(const std::string& path) {
  const std::string ext = lower_extension(path);
  return ext == ".glb" || ext == ".gltf";
}

void add_gltf_compress_options(CLI::App* cmd, GltfCompressArgs& a) {
  cmd->add_flag("--compress", a.compress,
                "quantize positions, normals and morph deltas (KHR_mesh_quantization) and compress with meshoptimizer "
                "(EXT_meshopt_compression)");
  cmd->add_option("--error-budget", a.budget,
                  "--compress: the largest position error allowed, as a fraction of the bounding-box diagonal")
      ->capture_default_str();
}

void write_model_gltf(const std::string& path, const FaceModel& model, const Tracks& tracks, double fps,
                      const GltfCompressArgs& compress) {
  GltfExportOptions o;
  o.generator = "hanimface decode";
  o.compress = compress.compress;
  o.error_budget = compress.budget;
  const auto t0 = std::chrono::steady_clock::now();
  const GltfExportStats s = export_gltf(path, export_face_of_model(model, tracks, fps), o);
  print_gltf_stats(path, s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
}

void add_export_gltf_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("export-gltf",
                                 "Export a face as glTF 2.0 (.glb or .gltf): mesh, regions (_REGION), "
                                 "feature points as nodes, expressions as morph targets, animation");
  struct Args {
    FaceArgs face;
    std::string layout = "single", out, name = "face";
    bool dense = false;
    GltfCompressArgs compress;
  };
  auto a = std::make_shared<Args>();
  add_face_options(cmd, a->face);
  cmd->add_option("--layout", a->layout, "single (one primitive) | segments (one primitive per region)")->capture_default_str();
  cmd->add_option("--name", a->name, "name of the mesh node")->capture_default_str();
  cmd->add_flag("--dense", a->dense, "write every morph target as a dense accessor (default: sparse where smaller)");
  add_gltf_compress_options(cmd, a->compress);
  cmd->add_option("-o,--output", a->out, "file to write (.glb or .gltf)")->required();
  cmd->callback([a] {
    GltfExportOptions o;
    o.layout = parse_gltf_layout(a->layout);
    o.name = a->name;
    o.sparse = !a->dense;
    o.compress = a->compress.compress;
    o.error_budget = a->compress.budget;
    o.generator = "hanimface export-gltf";
    const ExportFace face = export_face_of_inputs(load_face_inputs(a->face, "export-gltf", false));
    const auto t0 = std::chrono::steady_clock::now();
    const GltfExportStats s = export_gltf(a->out, face, o);
    print_gltf_stats(a->out, s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  });
}

}  // namespace hanimface::cli
