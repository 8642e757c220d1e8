// Reading the ICT-FaceKit blendshape set (neutral + 53 expression OBJs, 147 MB): our reader against
// reading the same bytes without parsing (the limit) and against tinyobjloader (what a user would
// pick instead). Run: build/bench_io --benchmark_counters_tabular=true
#include "bench_support.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"

#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <tiny_obj_loader.h>

#include <filesystem>
#include <vector>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

fs::path ict_folder() { return bench::shared_data() / "ict-facekit/FaceXModel"; }

std::vector<fs::path> ict_files() {
  std::vector<fs::path> files{ict_folder() / "generic_neutral_mesh.obj"};
  // The same 53 expressions the folder reader loads, from the list in vertex_indices.json.
  const auto json = read_file_bytes(ict_folder() / "vertex_indices.json");
  const auto start = json.find("\"expressions\"");
  const auto open = json.find('[', start), close = json.find(']', open);
  std::string list = json.substr(open + 1, close - open - 1);
  size_t pos = 0;
  while ((pos = list.find('"', pos)) != std::string::npos) {
    const size_t end = list.find('"', pos + 1);
    files.push_back(ict_folder() / (list.substr(pos + 1, end - pos - 1) + ".obj"));
    pos = end + 1;
  }
  return files;
}

bool have_data(benchmark::State& state) {
  if (fs::exists(ict_folder() / "vertex_indices.json")) return true;
  state.SkipWithError("ICT-FaceKit not found under ../shared/data");
  return false;
}

void set_bytes(benchmark::State& state, const std::vector<fs::path>& files) {
  std::int64_t bytes = 0;
  for (const auto& f : files) bytes += static_cast<std::int64_t>(fs::file_size(f));
  state.SetBytesProcessed(bytes * state.iterations());
  state.counters["files"] = static_cast<double>(files.size());
}

void BM_ReadBytesOnly(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto files = ict_files();
  for (auto _ : state)
    for (const auto& f : files) benchmark::DoNotOptimize(read_file_bytes(f));
  set_bytes(state, files);
}

void BM_ReadBlendshapeFolder(benchmark::State& state) {
  if (!have_data(state)) return;
  BlendshapeFolderOptions options;
  options.parallel = state.range(0) != 0;
  for (auto _ : state) benchmark::DoNotOptimize(read_blendshape_folder(ict_folder(), options));
  set_bytes(state, ict_files());
}

void BM_TinyObjLoaderAllFiles(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto files = ict_files();
  for (auto _ : state)
    for (const auto& f : files) {
      tinyobj::ObjReader reader;
      tinyobj::ObjReaderConfig config;
      config.triangulate = false;
      config.vertex_color = false;
      if (!reader.ParseFromFile(f.string(), config)) state.SkipWithError(reader.Error().c_str());
      benchmark::DoNotOptimize(reader.GetAttrib().vertices.data());
    }
  set_bytes(state, files);
}

}  // namespace

BENCHMARK(BM_ReadBytesOnly)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ReadBlendshapeFolder)->Arg(0)->Arg(1)->ArgName("parallel")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TinyObjLoaderAllFiles)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

BENCHMARK_MAIN();
