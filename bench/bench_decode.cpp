// Decoding ICT-FaceKit frames (26,719 vertices, LOE 3 feature points, expansion regions, region
// variant with its in-span correction, and the region operator alone) against copying a frame
// (memcpy: the limit), dense evaluation of the 53 blendshapes, and sparse evaluation (each shape
// applied only to the vertices it moves, what engines do), single thread, ratios from the same run.
// Run: build/bench_decode   (prints the Google Benchmark table, then the ratios)
#include "bench_support.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/partition/partition.hpp"

#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <random>

#include <sched.h>
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

struct Setup {
  Mesh mesh;
  MatrixXfR deltas;  // 53 by 3#V
  FaceModel model;
  FaceModel operator_only;  // the same model without the in-span correction
  // The same model with the correction's smallest chunk entries dropped until its decode of the
  // frames below is kPrunedBudget cm (moving RMSE) from the exact one: what the correction costs
  // when exactness is traded away, to show where the decode's floor is.
  FaceModel pruned;
  MatrixXfR weights;  // frames by 53
  // Sparse shapes: per shape the vertices it moves by more than 1e-4 of the diagonal, and by how much.
  std::vector<std::vector<int>> sparse_vertices;
  std::vector<std::vector<float>> sparse_deltas;
  size_t sparse_entries = 0;
  MatrixXfR dr;  // frames by 3#K feature displacements of the same frames
};

constexpr int kFrames = 256;
constexpr double kPrunedBudget = 1e-3;  // cm: ICT LOE 3 combos stay below global ridge's 0.00158 cm

/// `model` with the chunk entries of its correction's modes that contribute least to `dr` (by
/// their expected energy on those frames) dropped, as many as fit in `budget` (moving RMSE, cm,
/// over `moving` vertices).
FaceModel prune_modes(const FaceModel& model, const MatrixXfR& dr, double budget, int moving) {
  const Eigen::MatrixXd w = dr.cast<double>() * model.correction.G.cast<double>().transpose();
  const Eigen::VectorXd mean_w2 = w.colwise().squaredNorm().transpose() / static_cast<double>(w.rows());
  const size_t E = model.mode_entry.size(), per = 3 * kDecodeLanes;
  std::vector<std::pair<double, size_t>> cost(E);
  for (size_t e = 0; e < E; ++e) {
    double n2 = 0.0;
    for (size_t i = 0; i < per; ++i) n2 += static_cast<double>(model.mode_weights[e * per + i]) * model.mode_weights[e * per + i];
    cost[e] = {n2 * mean_w2[model.mode_entry[e]], e};
  }
  std::sort(cost.begin(), cost.end());
  std::vector<char> drop(E, 0);
  double spent = 0.0;
  for (const auto& [c, e] : cost) {
    if (spent + c > budget * budget * moving) break;
    spent += c;
    drop[e] = 1;
  }
  FaceModel out = model;
  out.mode_begin.clear();
  out.mode_entry.clear();
  out.mode_weights.clear();
  for (size_t c = 0; c + 1 < model.mode_begin.size(); ++c) {
    out.mode_begin.push_back(static_cast<int>(out.mode_entry.size()));
    for (int e = model.mode_begin[c]; e < model.mode_begin[c + 1]; ++e) {
      if (drop[static_cast<size_t>(e)]) continue;
      out.mode_entry.push_back(model.mode_entry[static_cast<size_t>(e)]);
      const auto first = model.mode_weights.begin() + static_cast<std::ptrdiff_t>(static_cast<size_t>(e) * per);
      out.mode_weights.insert(out.mode_weights.end(), first, first + static_cast<std::ptrdiff_t>(per));
    }
  }
  out.mode_begin.push_back(static_cast<int>(out.mode_entry.size()));
  return out;
}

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
  out->operator_only = out->model;
  out->operator_only.correction = SpanCorrection{};
  index_blocks(out->operator_only);
  {
    int moving = 0;
    const MatrixXfR motion = out->weights * out->deltas;
    for (int v = 0; v < nv; ++v)
      moving += motion.middleCols(3 * v, 3).rowwise().norm().maxCoeff() > 1e-4 * bounding_box(out->mesh.V).diagonal();
    out->pruned = prune_modes(out->model, out->dr, kPrunedBudget, moving);
    DecodeOptions o;
    o.parallel = false;
    MatrixXfR exact, approx;
    decode_displacements(out->model, out->dr, exact, o);
    decode_displacements(out->pruned, out->dr, approx, o);
    const double rmse = std::sqrt((exact - approx).squaredNorm() / (static_cast<double>(kFrames) * std::max(moving, 1)));
    fmt::print(
        "pruned correction: {} of {} mode entries kept; its decode of the {} frames is {:.2e} cm (moving RMSE over {} "
        "vertices) from the exact one\n",
        out->pruned.mode_entry.size(), out->model.mode_entry.size(), kFrames, rmse, moving);
  }
  const double tol = 1e-4 * bounding_box(out->mesh.V).diagonal();
  for (int k = 0; k < shapes.num_frames(); ++k) {
    std::vector<int> verts;
    std::vector<float> d;
    for (int v = 0; v < nv; ++v) {
      const Eigen::Vector3f x = out->deltas.block(k, 3 * v, 1, 3).transpose();
      if (x.norm() <= tol) continue;
      verts.push_back(v);
      d.insert(d.end(), {x.x(), x.y(), x.z()});
    }
    out->sparse_entries += verts.size();
    out->sparse_vertices.push_back(std::move(verts));
    out->sparse_deltas.push_back(std::move(d));
  }
  size_t mode_entries = 0;
  for (const CorrectionMode& m : out->model.correction.modes) mode_entries += m.vertices.size();
  fmt::print(
      "sparse blendshapes: {} vertex entries above 1e-4 of the diagonal; in-span correction: {} modes, {} vertex "
      "entries, {} mode entries of {} vertices in the chunks\n",
      out->sparse_entries, out->model.correction.modes.size(), mode_entries, out->model.mode_entry.size(), kDecodeLanes);
  size_t weights = 0, decoded = 0;
  for (const RegionBlock& b : out->model.blocks) {
    weights += b.vertices.size() * b.drivers.size();
    decoded += b.vertices.size();
  }
  fmt::print(
      "model: {} vertices ({} decoded) in {} regions, {} weights ({:.1f} drivers per vertex), {} entries of {} "
      "vertices in the decoder's chunks\n",
      nv, decoded, out->model.blocks.size(), weights,
      static_cast<double>(weights) / static_cast<double>(std::max<size_t>(decoded, 1)), out->model.entry_driver.size(),
      kDecodeLanes);
  size_t tiny = 0;  // entries whose 8 weights are all below 1e-3: what pruning small weights would save
  for (size_t e = 0; e < out->model.entry_driver.size(); ++e) {
    const auto lanes = out->model.entry_weights.begin() + static_cast<std::ptrdiff_t>(e * kDecodeLanes);
    tiny += std::all_of(lanes, lanes + kDecodeLanes, [](float w) { return std::abs(w) < 1e-3f; });
  }
  fmt::print("{} of the entries ({:.1f}%) have all weights below 1e-3\n", tiny,
             100.0 * static_cast<double>(tiny) / static_cast<double>(out->model.entry_driver.size()));
  s = std::move(out);
  return s.get();
}

#define REQUIRE_SETUP(state)                                                                     \
  const Setup* S = setup();                                                                      \
  if (!S) {                                                                                      \
    (state).SkipWithError("ICT-FaceKit not found under ../shared/data (HANIMFACE_SHARED_DATA)"); \
    return;                                                                                      \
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

/// Sparse blendshapes: the neutral, then each shape with a non-zero weight added on the vertices it
/// moves. Arg 0: the frames' own weights (4 shapes active); arg 1: every shape active.
void BM_SparseBlendshapesFrame(benchmark::State& state) {
  REQUIRE_SETUP(state);
  const bool all = state.range(0) != 0;
  MatrixXfR weights = S->weights;
  if (all) weights = (weights.array() + 0.05f).matrix();
  const size_t n = 3 * static_cast<size_t>(S->mesh.num_vertices());
  std::vector<float> neutral(n, 0.0f), out(n);
  int k = 0;
  for (auto _ : state) {
    std::memcpy(out.data(), neutral.data(), n * sizeof(float));
    for (size_t s = 0; s < S->sparse_vertices.size(); ++s) {
      const float w = weights(k, static_cast<Eigen::Index>(s));
      if (w == 0.0f) continue;
      const std::vector<int>& verts = S->sparse_vertices[s];
      const float* d = S->sparse_deltas[s].data();
      for (size_t i = 0; i < verts.size(); ++i) {
        float* o = out.data() + 3 * static_cast<size_t>(verts[i]);
        o[0] += w * d[3 * i];
        o[1] += w * d[3 * i + 1];
        o[2] += w * d[3 * i + 2];
      }
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
    k = (k + 1) % kFrames;
  }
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

void decode_bench(benchmark::State& state, int frames, int batch, bool parallel, bool correction = true) {
  REQUIRE_SETUP(state);
  const FaceModel& model = correction ? S->model : S->operator_only;
  DecodeOptions o;
  o.parallel = parallel;
  o.batch = batch;
  MatrixXfR out;
  const MatrixXfR dr = S->dr.topRows(frames);
  for (auto _ : state) {
    decode_displacements(model, dr, out, o);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(state.iterations() * frames);
  state.counters["frames"] = frames;  // per iteration, for the ratio table
}

void BM_DecodeFrame(benchmark::State& state) { decode_bench(state, 1, 1, false); }
void BM_DecodeFramePrunedModes(benchmark::State& state) {
  REQUIRE_SETUP(state);
  DecodeOptions o;
  o.parallel = false;
  MatrixXfR out;
  const MatrixXfR dr = S->dr.topRows(1);
  for (auto _ : state) {
    decode_displacements(S->pruned, dr, out, o);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["frames"] = 1;
  state.counters["mode_entries"] = static_cast<double>(S->pruned.mode_entry.size());
}
void BM_DecodeFrameOperatorOnly(benchmark::State& state) { decode_bench(state, 1, 1, false, false); }
void BM_DecodeBatched(benchmark::State& state) { decode_bench(state, 64, static_cast<int>(state.range(0)), false); }
void BM_DecodeBatchedThreads(benchmark::State& state) {
  cpu_set_t cpus;
  if (sched_getaffinity(0, sizeof cpus, &cpus) == 0 && CPU_COUNT(&cpus) < 2) {
    state.SkipWithError("one CPU allowed (taskset?): a threaded figure would mean nothing");
    return;
  }
  decode_bench(state, 256, 8, true);
}

// Two kernel experiments beside the library's decoder, to show what bounds it (README).
//
// Fixed entry counts: every chunk padded (zero weights) or cut to N entries. The result is wrong
// where a chunk is cut; only the time matters. If the decoder's time came from mispredicted ends of
// the variable-length entry loops, a fixed count would be faster per entry than the real layout.
void BM_DecodeFrameFixedEntries(benchmark::State& state) {
  REQUIRE_SETUP(state);
  const int N = static_cast<int>(state.range(0));
  FaceModel m = S->operator_only;
  m.chunk_begin.clear();
  m.entry_driver.clear();
  m.entry_weights.clear();
  const FaceModel& src = S->operator_only;
  for (size_t c = 0; c + 1 < src.chunk_begin.size(); ++c) {
    m.chunk_begin.push_back(static_cast<int>(m.entry_driver.size()));
    const int b = src.chunk_begin[c], e = src.chunk_begin[c + 1];
    for (int i = 0; i < N; ++i) {
      const bool real = b + i < e;
      m.entry_driver.push_back(real ? src.entry_driver[static_cast<size_t>(b + i)] : 0);
      for (int l = 0; l < kDecodeLanes; ++l)
        m.entry_weights.push_back(real ? src.entry_weights[static_cast<size_t>((b + i) * kDecodeLanes + l)] : 0.0f);
    }
  }
  m.chunk_begin.push_back(static_cast<int>(m.entry_driver.size()));
  DecodeOptions o;
  o.parallel = false;
  MatrixXfR out;
  const MatrixXfR dr = S->dr.topRows(1);
  for (auto _ : state) {
    decode_displacements(m, dr, out, o);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["frames"] = 1;
  state.counters["entries"] = static_cast<double>(m.entry_driver.size());
}

#if defined(__x86_64__) && defined(__GNUC__)
/// The chunk layout of index_blocks with 16 vertices per chunk (one AVX-512 register).
struct Chunks16 {
  std::vector<int> begin, column;
  std::vector<float> weights;
};

Chunks16 chunks16(const FaceModel& model) {
  constexpr int L = 16;
  const int nv = model.num_vertices();
  std::vector<int> block_of(static_cast<size_t>(nv), -1), row_of(static_cast<size_t>(nv), -1);
  for (size_t b = 0; b < model.blocks.size(); ++b)
    for (size_t i = 0; i < model.blocks[b].vertices.size(); ++i) {
      block_of[static_cast<size_t>(model.blocks[b].vertices[i])] = static_cast<int>(b);
      row_of[static_cast<size_t>(model.blocks[b].vertices[i])] = static_cast<int>(i);
    }
  Chunks16 out;
  for (int v0 = 0; v0 < nv; v0 += L) {
    out.begin.push_back(static_cast<int>(out.column.size()));
    std::vector<int> drivers;
    for (int v = v0; v < std::min(nv, v0 + L); ++v)
      if (const int b = block_of[static_cast<size_t>(v)]; b >= 0)
        drivers.insert(drivers.end(), model.blocks[static_cast<size_t>(b)].drivers.begin(),
                       model.blocks[static_cast<size_t>(b)].drivers.end());
    std::sort(drivers.begin(), drivers.end());
    drivers.erase(std::unique(drivers.begin(), drivers.end()), drivers.end());
    std::vector<float> w(drivers.size() * L, 0.0f);
    for (int v = v0; v < std::min(nv, v0 + L); ++v) {
      const int b = block_of[static_cast<size_t>(v)];
      if (b < 0) continue;
      const RegionBlock& blk = model.blocks[static_cast<size_t>(b)];
      for (size_t j = 0; j < blk.drivers.size(); ++j) {
        const auto e = static_cast<size_t>(std::lower_bound(drivers.begin(), drivers.end(), blk.drivers[j]) - drivers.begin());
        w[e * L + static_cast<size_t>(v - v0)] += blk.A(row_of[static_cast<size_t>(v)], static_cast<Eigen::Index>(j));
      }
    }
    for (size_t e = 0; e < drivers.size(); ++e) {
      if (std::all_of(w.begin() + static_cast<std::ptrdiff_t>(e * L), w.begin() + static_cast<std::ptrdiff_t>((e + 1) * L),
                      [](float x) { return x == 0.0f; }))
        continue;
      out.column.push_back(3 * drivers[e]);
      out.weights.insert(out.weights.end(), w.begin() + static_cast<std::ptrdiff_t>(e * L),
                         w.begin() + static_cast<std::ptrdiff_t>((e + 1) * L));
    }
  }
  out.begin.push_back(static_cast<int>(out.column.size()));
  return out;
}

/// One frame with 16 vertices per chunk: the same sums as the library's kernel, in AVX-512
/// registers, written interleaved by two-source permutes.
__attribute__((target("avx512f"))) void decode16(const Chunks16& ch, int nv, const float* x, float* y) {
  __m512i pick_xy[3], pick_z[3];  // output register j, lane l: float 16 j + l of the chunk's 48
  for (int j = 0; j < 3; ++j) {
    alignas(64) int a[16], b[16];
    for (int l = 0; l < 16; ++l) {
      const int g = 16 * j + l, v = g / 3, k = g % 3;
      a[l] = k == 0 ? v : (k == 1 ? 16 + v : 0);
      b[l] = k == 2 ? 16 + v : l;
    }
    pick_xy[j] = _mm512_load_si512(a);
    pick_z[j] = _mm512_load_si512(b);
  }
  const int chunks = static_cast<int>(ch.begin.size()) - 1;
  for (int c = 0; c < chunks; ++c) {
    __m512 x0 = _mm512_setzero_ps(), y0 = x0, z0 = x0, x1 = x0, y1 = x0, z1 = x0;
    int e = ch.begin[static_cast<size_t>(c)];
    const int e1 = ch.begin[static_cast<size_t>(c) + 1];
    for (; e + 2 <= e1; e += 2) {
      const __m512 a = _mm512_loadu_ps(ch.weights.data() + static_cast<std::ptrdiff_t>(e) * 16);
      const __m512 b = _mm512_loadu_ps(ch.weights.data() + static_cast<std::ptrdiff_t>(e + 1) * 16);
      const float* p = x + ch.column[static_cast<size_t>(e)];
      const float* q = x + ch.column[static_cast<size_t>(e) + 1];
      x0 = _mm512_fmadd_ps(a, _mm512_set1_ps(p[0]), x0);
      y0 = _mm512_fmadd_ps(a, _mm512_set1_ps(p[1]), y0);
      z0 = _mm512_fmadd_ps(a, _mm512_set1_ps(p[2]), z0);
      x1 = _mm512_fmadd_ps(b, _mm512_set1_ps(q[0]), x1);
      y1 = _mm512_fmadd_ps(b, _mm512_set1_ps(q[1]), y1);
      z1 = _mm512_fmadd_ps(b, _mm512_set1_ps(q[2]), z1);
    }
    if (e < e1) {
      const __m512 a = _mm512_loadu_ps(ch.weights.data() + static_cast<std::ptrdiff_t>(e) * 16);
      const float* p = x + ch.column[static_cast<size_t>(e)];
      x0 = _mm512_fmadd_ps(a, _mm512_set1_ps(p[0]), x0);
      y0 = _mm512_fmadd_ps(a, _mm512_set1_ps(p[1]), y0);
      z0 = _mm512_fmadd_ps(a, _mm512_set1_ps(p[2]), z0);
    }
    x0 = _mm512_add_ps(x0, x1);
    y0 = _mm512_add_ps(y0, y1);
    z0 = _mm512_add_ps(z0, z1);
    const int v0 = 16 * c;
    float* out = y + 3 * v0;
    if (v0 + 16 <= nv) {
      for (int j = 0; j < 3; ++j)
        _mm512_storeu_ps(out + 16 * j, _mm512_permutex2var_ps(_mm512_permutex2var_ps(x0, pick_xy[j], y0), pick_z[j], z0));
    } else {
      alignas(64) float t[3][16];
      _mm512_store_ps(t[0], x0);
      _mm512_store_ps(t[1], y0);
      _mm512_store_ps(t[2], z0);
      for (int i = 0; i < nv - v0; ++i)
        for (int k = 0; k < 3; ++k) out[3 * i + k] = t[k][i];
    }
  }
}

void BM_DecodeFrameAvx512x16(benchmark::State& state) {
  REQUIRE_SETUP(state);
  if (!__builtin_cpu_supports("avx512f")) {
    state.SkipWithError("no AVX-512 on this processor");
    return;
  }
  const Chunks16 ch = chunks16(S->operator_only);
  const int nv = S->mesh.num_vertices();
  MatrixXfR out(1, 3 * nv), library;
  DecodeOptions o;
  o.parallel = false;
  decode_displacements(S->operator_only, S->dr.topRows(1), library, o);
  decode16(ch, nv, S->dr.row(0).data(), out.data());
  if (!out.isApprox(library, 1e-5f)) {
    state.SkipWithError("the 16-lane kernel disagrees with the library's decoder");
    return;
  }
  for (auto _ : state) {
    decode16(ch, nv, S->dr.row(0).data(), out.data());
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.counters["frames"] = 1;
  state.counters["entries"] = static_cast<double>(ch.column.size());
}
BENCHMARK(BM_DecodeFrameAvx512x16)->Unit(benchmark::kMicrosecond);
#endif

BENCHMARK(BM_DecodeFrameFixedEntries)->Unit(benchmark::kMicrosecond)->Arg(8)->Arg(12);
BENCHMARK(BM_CopyFrame)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DenseBlendshapesFrame)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DenseBlendshapesBatched)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SparseBlendshapesFrame)->Unit(benchmark::kMicrosecond)->Arg(0)->Arg(1);
BENCHMARK(BM_DecodeFrame)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DecodeFrameOperatorOnly)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_DecodeFramePrunedModes)->Unit(benchmark::kMicrosecond);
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
    benchmark::RunSpecifiedBenchmarks(&reporter, nullptr, "^BM_(Copy|Dense|Sparse|DecodeFrame|DecodeBatched/)");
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
    for (const char* name :
         {"BM_CopyFrame", "BM_DenseBlendshapesFrame", "BM_DenseBlendshapesBatched", "BM_SparseBlendshapesFrame/0",
          "BM_SparseBlendshapesFrame/1", "BM_DecodeFrame", "BM_DecodeFrameOperatorOnly", "BM_DecodeFramePrunedModes",
          "BM_DecodeBatched/4", "BM_DecodeBatched/8", "BM_DecodeBatched/16", "BM_DecodeBatched/64", "BM_DecodeFrameAvx512x16",
          "BM_DecodeFrameFixedEntries/8", "BM_DecodeFrameFixedEntries/12", "BM_DecodeBatchedThreads/real_time"}) {
      const double us = get(name);
      if (us > 0)
        fmt::print("  {:36} {:9.1f} us   {:6.2f}x memcpy   {:6.2f}x faster than dense\n", name, us, us / copy, dense / us);
    }
  }
  benchmark::Shutdown();
  return 0;
}
