// Partitioning ICT-FaceKit (26,719 vertices; the 53 expressions as frames; LOE 3 feature points)
// by each method: time, iterations and the linear PCA recovery error with k vectors per region.
// Run: build/bench_partition --benchmark_counters_tabular=true
#include "bench_support.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/partition/partition.hpp"

#include <benchmark/benchmark.h>

#include <filesystem>
#include <optional>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

struct Ict {
  Mesh mesh;
  Animation anim;
  std::vector<int> seeds;
};

const Ict* ict(int loe) {
  static std::optional<Ict> cache[4];
  static bool tried[4] = {false, false, false, false};
  if (!tried[loe]) {
    tried[loe] = true;
    const fs::path folder = bench::shared_data() / "ict-facekit/FaceXModel";
    const fs::path points =
        fs::path(HANIMFACE_SOURCE_DIR) / "data/landmarks" / ("ict-facekit-loe" + std::to_string(loe) + ".json");
    if (fs::exists(folder) && fs::exists(points)) {
      const BlendshapeSet set = read_blendshape_folder(folder);
      Ict d{set.neutral, shapes_as_frames(set), read_points_json(points).vertices};
      cache[loe] = std::move(d);
    }
  }
  return cache[loe] ? &*cache[loe] : nullptr;
}

void BM_Partition(benchmark::State& state) {
  const auto method = static_cast<PartitionMethod>(state.range(0));
  const int loe = static_cast<int>(state.range(1));
  const Ict* d = ict(loe);
  if (!d) {
    state.SkipWithError("ICT-FaceKit or data/landmarks/ict-facekit-loe*.json not found");
    return;
  }
  PartitionOptions o;
  o.method = method;
  o.basis = 4;
  o.progress = false;
  o.measure_recovery = false;
  // Expansion ignores motion: time it without the animation, then measure its recovery error.
  const bool uses_motion = method == PartitionMethod::ClusteredPca || method == PartitionMethod::Hybrid;
  Partition p;
  for (auto _ : state) p = partition_mesh(d->mesh, d->seeds, uses_motion ? &d->anim : nullptr, o);
  state.SetLabel(method_name(method));
  state.counters["iterations"] = static_cast<double>(p.history.size());
  state.counters["rmse_cm"] = pca_recovery_rmse(trajectory_matrix(d->anim), p.labels, p.num_regions(), o.basis);
  state.counters["regions"] = p.num_regions();
}

}  // namespace

// One core, as the targets are stated: run with taskset -c 0 (TBB then uses one thread).
BENCHMARK(BM_Partition)
    ->ArgsProduct({{static_cast<int>(PartitionMethod::Expand), static_cast<int>(PartitionMethod::Geodesic),
                    static_cast<int>(PartitionMethod::Hybrid), static_cast<int>(PartitionMethod::ClusteredPca)},
                   {1, 3}})
    ->ArgNames({"method", "loe"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

BENCHMARK_MAIN();
