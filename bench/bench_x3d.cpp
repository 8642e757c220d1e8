// H-Anim X3D export and exact re-import of the procedural head (24k vertices, 122 LOE 3 regions,
// 122 sites) with its 11 expressions, and with 366 sparse decoder-like columns (one per feature
// point and axis, support of 1 cm radius, weights in [-3, 3], 60 frames): what the encoded model's
// export will write. The document is built in memory (x3d_document) so the disk is not measured;
// counters: MB/s of XML written or read, displacers, displaced-vertex entries.
// Run: build/bench_x3d --benchmark_counters_tabular=true
#include "hanimface/catalog/catalog.hpp"
#include "hanimface/hanim/x3d_export.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <filesystem>
#include <random>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

ExportFace make_face(bool decoder) {
  const ProceduralHead head = make_procedural_head();
  ExportFace face;
  face.mesh = head.shapes.neutral;
  const std::vector<int> vertices = place_procedural_head_loe3(head);
  FeaturePoints P;
  P.loe = 3;
  P.positions.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) {
    P.names.push_back(regions_at_loe(3)[i].name);
    P.vertices.push_back(vertices[i]);
    P.positions.row(static_cast<Eigen::Index>(i)) = face.mesh.V.row(vertices[i]);
  }
  PartitionOptions po;
  po.progress = false;
  const Partition part = partition_mesh(face.mesh, vertices, nullptr, po);
  face.labels.loe = 3;
  face.labels.labels = part.labels;
  face.labels.region_names = P.names;
  face.points = P;
  if (!decoder) {
    face.expressions = head.shapes;
    face.curves = procedural_head_curves(head, 60, 30.0);
    return face;
  }
  const int nv = face.mesh.num_vertices(), shapes = 3 * static_cast<int>(vertices.size());
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  BlendshapeSet set;
  set.neutral = face.mesh;
  set.deltas = MatrixXfR::Zero(shapes, 3 * nv);
  for (int s = 0; s < shapes; ++s) {
    set.names.push_back(fmt::format("{}_{}", P.names[static_cast<size_t>(s / 3)], "xyz"[s % 3]));
    const int c = vertices[static_cast<size_t>(s / 3)];
    for (int v = 0; v < nv; ++v)
      if ((face.mesh.V.row(v) - face.mesh.V.row(c)).norm() < 1.0) set.deltas(s, 3 * v + s % 3) = u(rng);
  }
  WeightCurves w;
  w.names = set.names;
  w.W.resize(60, shapes);
  for (int k = 0; k < 60; ++k) {
    w.times.push_back(k / 30.0);
    for (int s = 0; s < shapes; ++s) w.W(k, s) = 3.0f * u(rng);
  }
  face.expressions = set;
  face.curves = w;
  return face;
}

const ExportFace& face(bool decoder) {
  static const ExportFace shapes = make_face(false), columns = make_face(true);
  return decoder ? columns : shapes;
}

void BM_Export(benchmark::State& state) {
  const bool decoder = state.range(1) != 0;
  X3dExportOptions o;
  o.layout = state.range(0) ? X3dLayout::Skin : X3dLayout::Segments;
  const ExportFace& f = face(decoder);
  X3dExportStats stats;
  for (auto _ : state) {
    std::string text = x3d_document(f, o, &stats);
    benchmark::DoNotOptimize(text.data());
  }
  state.SetLabel(fmt::format("{} {}", state.range(0) ? "skin" : "segments", decoder ? "decoder-columns" : "expressions"));
  state.counters["MB"] = static_cast<double>(stats.bytes) / 1e6;
  state.counters["MB/s"] =
      benchmark::Counter(static_cast<double>(stats.bytes) / 1e6, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["displacers"] = stats.displacers;
  state.counters["entries"] = static_cast<double>(stats.displaced_vertices);
}
BENCHMARK(BM_Export)->ArgsProduct({{0, 1}, {0, 1}})->Unit(benchmark::kMillisecond);

void BM_Import(benchmark::State& state) {
  const bool decoder = state.range(1) != 0;
  X3dExportOptions o;
  o.layout = state.range(0) ? X3dLayout::Skin : X3dLayout::Segments;
  const fs::path path = fs::temp_directory_path() / fmt::format("bench_x3d_{}_{}.x3d", state.range(0), state.range(1));
  const X3dExportStats stats = export_x3d(path, face(decoder), o);
  for (auto _ : state) {
    X3dImport x = import_x3d(path);
    benchmark::DoNotOptimize(x.mesh.V.data());
  }
  fs::remove(path);
  state.SetLabel(fmt::format("{} {}", state.range(0) ? "skin" : "segments", decoder ? "decoder-columns" : "expressions"));
  state.counters["MB/s"] =
      benchmark::Counter(static_cast<double>(stats.bytes) / 1e6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_Import)->ArgsProduct({{0, 1}, {0, 1}})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
