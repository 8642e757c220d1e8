// Decoding ICT-FaceKit frames (26,719 vertices, LOE 3 feature points, expansion regions, region
// variant) against copying a frame (memcpy: the limit) and against dense evaluation of the 53
// blendshapes (what a user would run instead), single thread, ratios from the same run.
// Run: build/bench_decode   (prints the Google Benchmark table, then the ratios)
#include "bench_support.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/formats.hpp"
#include "hanimface/partition/partition.hpp"

#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <tbb/global_control.h>

#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <random>

#include <sched.h>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

struct Setup {
  Mesh mesh;
  MatrixXfR deltas;   // 53 by 3#V
  FaceModel model;
  MatrixXfR weights;  // frames by 53
  MatrixXfR dr;       // frames by 3#K feature displacements of the same frames
};

constexpr int kFrames = 256;

const Setup* setup() {
  static std::unique_ptr<Setup> s;
  static bool tried = false;
  if (tried) return s.get();
  tried = true;
  const fs::path folder = bench::shared_data() / "ict-facekit/FaceXModel";
  if (!fs::exists(folder)) return nullptr;
  auto out = std::make_unique<Setup>();
  out->mesh = read_mesh(folder / "generic_neutral_mesh.obj");
  const Animation shapes = read_animation(folder, {}, &out->mesh);
  const int nv = out->mesh.num_vertices();
  out->deltas = shapes.frames;
  for (int k = 0; k < shapes.num_frames(); ++k)
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) out->deltas(k, 3 * v + c) -= static_cast<float>(out->mesh.V(v, c));
  const FeaturePoints points = read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data/landmarks/ict-facekit-loe3.json");
  PartitionOptions po;
  po.progress = false;
  const Partition p = partition_mesh(out->mesh, points.vertices, nullptr, po);
  out->model = fit_face_model(out->mesh, shapes.frames, points.vertices, p.labels, points.names, 3);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> U(0.0f, 1.0f);
  out->weights = MatrixXfR::Zero(kFrames, shapes.num_frames());
  for (int k = 0; k < kFrames; ++k)
    for (int j = 0; j < 4; ++j) out->weights(k, static_cast<int>(rng() % shapes.num_frames())) = U(rng);
  MatrixXfR frames = out->weights * out->deltas;
  for (int k = 0; k < kFrames; ++k)
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) frames(k, 3 * v + c) += static_cast<float>(out->mesh.V(v, c));
  out->dr = feature_displacements(out->model, tracks_from_frames(out->model, frames));
  size_t weights = 0, decoded = 0;
  for (const RegionBlock& b : out->model.blocks) {
    weights += b.vertices.size() * b.drivers.size();
    decoded += b.vertices.size();
  }
  fmt::print("model: {} vertices ({} decoded) in {} regions, {} weights ({:.1f} drivers per vertex), {} entries of {} "
             "vertices in the decoder's chunks\n",
             nv, decoded, out->model.blocks.size(), weights, static_cast<double>(weights) / static_cast<double>(std::max<size_t>(decoded, 1)),
             out->model.entry_driver.size(), kDecodeLanes);
  s = std::move(out);
  return s.get();
}

#define REQUIRE_SETUP(state)                                                                   \
  const Setup* S = setup();                                                                    \
  if (!S) {                                                                                    \
    (state).SkipWithError("ICT-FaceKit not found under ../shared/data (HANIMFACE_SHARED_DATA)"); \
    return;                                                                                    \
  }

void BM_CopyFrame(benchmark::State& state) {
  REQUIRE_SETUP(state);
  const size_t n = 3 * static_cast<size_t>(S->mesh.num_vertices());
  std::vector<float> src(n, 1.0f), dst(n);
  for (auto _ : state) {
    std::memcpy(dst.data(), src.data(), n * sizeof(float));
    benchmark::DoNotOptimize(dst.data());
    benchmark::ClobberMemory();
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * n * sizeof(float)));
  state.counters["frames"] = 1;
}

/// What a user runs per frame: neutral + sum_s w_s delta_s over all 53 shapes.
void BM_DenseBlendshapesFrame(benchmark::State& state) {
  REQUIRE_SETUP(state);
  const Eigen::RowVectorXf neutral = Eigen::Map<const Eigen::RowVectorXf>(S->deltas.data(), S->deltas.cols()) * 0.0f;
  Eigen::RowVectorXf out(S->deltas.cols());
  int k = 0;
  for (auto _ : state) {
    out.noalias() = neutral + S->weights.row(k) * S->deltas;
    benchmark::DoNotOptimize(out.data());
    k = (k + 1) % kFrames;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["frames"] = 1;
}

/// The same, batched over 64 frames as one matrix product (per-frame time reported).
void BM_DenseBlendshapesBatched(benchmark::State& state) {
  REQUIRE_SETUP(state);
  MatrixXfR out(64, S->deltas.cols());
  for (auto _ : state) {
    out.noalias() = S->weights.topRows(64) * S->deltas;
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * 64);
  state.counters["frames"] = 64;
}

void decode_bench(benchmark::State& state, int frames, int batch, bool parallel) {
  REQUIRE_SETUP(state);
  DecodeOptions o;
  o.parallel = parallel;
  o.batch = batch;
  MatrixXfR out;
  const MatrixXfR dr = S->dr.topRows(frames);
  for (auto _ : state) {
    decode_displacements(S->model, dr, out, o);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * frames);
  state.counters["frames"] = frames;  // per iteration, for the ratio table
}

void BM_DecodeFrame(benchmark::State& state) { decode_bench(state, 1, 1, false); }
void BM_DecodeBatched(benchmark::State& state) { decode_bench(state, 64, static_cast<int>(state.range(0)), false); }
void BM_DecodeBatchedThreads(benchmark::State& state) {
  cpu_set_t cpus;
  if (sched_getaffinity(0, sizeof cpus, &cpus) == 0 && CPU_COUNT(&cpus) < 2) {
    state.SkipWithError("one CPU allowed (taskset?): a threaded figure would mean nothing");
    return;
  }
  decode_bench(state, 256, 8, true);
}

BENCHMARK(BM_CopyFrame)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DenseBlendshapesFrame)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DenseBlendshapesBatched)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DecodeFrame)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DecodeBatched)->Unit(benchmark::kMicrosecond)->Arg(4)->Arg(8)->Arg(16)->Arg(64);
BENCHMARK(BM_DecodeBatchedThreads)->Unit(benchmark::kMicrosecond)->UseRealTime();

/// Keeps each benchmark's time per frame so the ratios can be printed after the table.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      if (r.error_occurred) continue;
      // With --benchmark_repetitions the median stands for the benchmark; other aggregates are skipped.
      const bool aggregate = r.run_type == Run::RT_Aggregate;
      if (aggregate && r.aggregate_name != "median") continue;
      const double per_iter = r.GetAdjustedRealTime();  // in the run's time unit (microseconds)
      const auto it = r.counters.find("frames");
      const double frames_per_iter = it == r.counters.end() ? 1.0 : it->second.value;
      per_frame_us[r.run_name.str()] = per_iter / std::max(frames_per_iter, 1e-12);
    }
    ConsoleReporter::ReportRuns(runs);
  }
  std::map<std::string, double> per_frame_us;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  // Single-thread figures: one TBB worker unless a benchmark asks for threads explicitly.
  RatioReporter reporter;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    benchmark::RunSpecifiedBenchmarks(&reporter, nullptr, "^BM_(Copy|Dense|DecodeFrame|DecodeBatched/)");
  }
  benchmark::RunSpecifiedBenchmarks(&reporter, nullptr, "^BM_DecodeBatchedThreads");
  const auto& t = reporter.per_frame_us;
  auto get = [&](const char* name) {
    const auto it = t.find(name);
    return it == t.end() ? 0.0 : it->second;
  };
  const double copy = get("BM_CopyFrame"), dense = get("BM_DenseBlendshapesFrame");
  if (copy > 0 && dense > 0) {
    fmt::print("\nper frame (us), single thread unless noted; ratio to memcpy / speed-up over dense blendshapes:\n");
    for (const char* name : {"BM_CopyFrame", "BM_DenseBlendshapesFrame", "BM_DenseBlendshapesBatched", "BM_DecodeFrame",
                             "BM_DecodeBatched/4", "BM_DecodeBatched/8", "BM_DecodeBatched/16", "BM_DecodeBatched/64",
                             "BM_DecodeBatchedThreads/real_time"}) {
      const double us = get(name);
      if (us > 0) fmt::print("  {:36} {:9.1f} us   {:6.2f}x memcpy   {:6.2f}x faster than dense\n", name, us, us / copy, dense / us);
    }
  }
  benchmark::Shutdown();
  return 0;
}
