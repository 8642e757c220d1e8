// The decoder of the region codec (codec.hpp): the blocks' products, the chunked isotropic
// layout, and the operators and blendshape columns that export a model.
#include "hanimface/expression/codec.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif
#include <vector>

namespace hanimface {

namespace {

/// One frame of an isotropic block: y_c = A x_c for the three coordinates in one pass over A's
/// columns (A is a few KB and stays in L1 across frames).
void isotropic_product(const RegionBlock& blk, const float* x, float* y0, float* y1, float* y2) {
  const int n = static_cast<int>(blk.vertices.size());
  const int d = static_cast<int>(blk.drivers.size());
  for (int j = 0; j < d; ++j) {
    const float* a = blk.A.col(j).data();
    const int drv = 3 * blk.drivers[static_cast<size_t>(j)];
    const float x0 = x[drv], x1 = x[drv + 1], x2 = x[drv + 2];
    if (j == 0) {
      for (int i = 0; i < n; ++i) {
        y0[i] = a[i] * x0;
        y1[i] = a[i] * x1;
        y2[i] = a[i] * x2;
      }
    } else {
      for (int i = 0; i < n; ++i) {
        y0[i] += a[i] * x0;
        y1[i] += a[i] * x1;
        y2[i] += a[i] * x2;
      }
    }
  }
}

/// Frames [f0, f0+m) of one region: gather the drivers' displacements, one dense product, scatter.
void decode_block(const RegionBlock& blk, const MatrixXfR& dr, Eigen::Index f0, Eigen::Index m, MatrixXfR& out,
                  Eigen::MatrixXf& X, Eigen::MatrixXf& Y) {
  const int n = static_cast<int>(blk.vertices.size());
  const int d = static_cast<int>(blk.drivers.size());
  if (blk.isotropic) {
    // A model mixing block kinds (decode_isotropic takes all-isotropic ones): per frame, then
    // each vertex's three values go to its place.
    Y.resize(n, 3);
    float* y0 = Y.col(0).data();
    float* y1 = Y.col(1).data();
    float* y2 = Y.col(2).data();
    for (Eigen::Index k = 0; k < m; ++k) {
      const float* x = dr.row(f0 + k).data();
      isotropic_product(blk, x, y0, y1, y2);
      float* row = out.row(f0 + k).data();
      for (int i = 0; i < n; ++i) {
        float* p = row + 3 * blk.vertices[static_cast<size_t>(i)];
        p[0] = y0[i];
        p[1] = y1[i];
        p[2] = y2[i];
      }
    }
    return;
  }
  // X: 3d by m; Y = A X: 3n by m.
  X.resize(3 * d, m);
  for (int j = 0; j < d; ++j)
    for (int c = 0; c < 3; ++c)
      for (Eigen::Index k = 0; k < m; ++k) X(3 * j + c, k) = dr(f0 + k, 3 * blk.drivers[static_cast<size_t>(j)] + c);
  Y.noalias() = blk.A.lazyProduct(X);
  for (Eigen::Index k = 0; k < m; ++k) {
    float* row = out.row(f0 + k).data();
    const float* y = Y.col(k).data();
    for (int i = 0; i < n; ++i) {
      float* p = row + 3 * blk.vertices[static_cast<size_t>(i)];
      p[0] = y[3 * i];
      p[1] = y[3 * i + 1];
      p[2] = y[3 * i + 2];
    }
  }
}

#if defined(__AVX2__) && defined(__FMA__)
/// x, y, z of 8 consecutive vertices to 24 interleaved floats: an in-lane 3 by 4 transpose on both
/// 128-bit halves at once (unpacks and shufps), then the halves put in place.
inline void store_xyz8(float* p, __m256 x, __m256 y, __m256 z) {
  const __m256 xy_lo = _mm256_unpacklo_ps(x, y);                              // x0 y0 x1 y1 | x4 y4 x5 y5
  const __m256 xy_hi = _mm256_unpackhi_ps(x, y);                              // x2 y2 x3 y3 | x6 ...
  const __m256 zx_lo = _mm256_unpacklo_ps(z, x);                              // z0 x0 z1 x1
  const __m256 zx_hi = _mm256_unpackhi_ps(z, x);                              // z2 x2 z3 x3
  const __m256 yz_lo = _mm256_unpacklo_ps(y, z);                              // y0 z0 y1 z1
  const __m256 yz_hi = _mm256_unpackhi_ps(y, z);                              // y2 z2 y3 z3
  const __m256 a = _mm256_shuffle_ps(xy_lo, zx_lo, _MM_SHUFFLE(3, 0, 1, 0));  // x0 y0 z0 x1 | x4 y4 z4 x5
  const __m256 b = _mm256_shuffle_ps(yz_lo, xy_hi, _MM_SHUFFLE(1, 0, 3, 2));  // y1 z1 x2 y2 | y5 z5 x6 y6
  const __m256 c = _mm256_shuffle_ps(zx_hi, yz_hi, _MM_SHUFFLE(3, 2, 3, 0));  // z2 x3 y3 z3 | z6 x7 y7 z7
  _mm256_storeu_ps(p, _mm256_permute2f128_ps(a, b, 0x20));
  _mm256_storeu_ps(p + 8, _mm256_permute2f128_ps(c, a, 0x30));
  _mm256_storeu_ps(p + 16, _mm256_permute2f128_ps(b, c, 0x31));
}
#endif

/// One frame of an isotropic model (x: its displacement row, y: the output row), chunk after chunk
/// of consecutive vertices, the chunk's sums in registers and written already interleaved.
/// Measured on ICT-FaceKit (bench_decode): passing several frames over the weights at once was
/// slower, not faster (the decode is bound by the FMA chains, not by reading the weights).
void decode_chunks(const FaceModel& model, const float* x, const float* mw, float* y) {
  constexpr int L = kDecodeLanes;
  const int nv = model.num_vertices();
  const int chunks = static_cast<int>(model.chunk_begin.size()) - 1;
  const float* weights = model.entry_weights.data();
  const int* column = model.entry_driver.data();
  const int* begin = model.chunk_begin.data();
  const bool modes = !model.mode_entry.empty();
  const float* mdisp = model.mode_weights.data();
  const int* mode = model.mode_entry.data();
  const int* mbegin = model.mode_begin.data();
  for (int c = 0; c < chunks; ++c) {
    const int v0 = c * L;
    const int e1 = begin[c + 1];
    int e = begin[c];
#if defined(__AVX2__) && defined(__FMA__)
    static_assert(L == 8, "one AVX register per coordinate");
    // Two sets of sums, for even and odd entries: three chains alone wait on the FMA latency.
    // Named variables, not an array indexed in a helper: that sent the sums through the stack
    // (about 2 ns per entry instead of 1, measured on ICT-FaceKit).
    __m256 x0 = _mm256_setzero_ps(), y0 = x0, z0 = x0, x1 = x0, y1 = x0, z1 = x0;
    auto weight = [&](int i) {
      __m256 a = _mm256_loadu_ps(weights + static_cast<ptrdiff_t>(i) * L);
      asm("" : "+x"(a));  // one load in a register, not one folded into each of the three FMAs
      return a;
    };
    for (; e + 2 <= e1; e += 2) {
      const __m256 a = weight(e), b = weight(e + 1);
      const float* p = x + column[e];
      const float* q = x + column[e + 1];
      x0 = _mm256_fmadd_ps(a, _mm256_broadcast_ss(p), x0);
      y0 = _mm256_fmadd_ps(a, _mm256_broadcast_ss(p + 1), y0);
      z0 = _mm256_fmadd_ps(a, _mm256_broadcast_ss(p + 2), z0);
      x1 = _mm256_fmadd_ps(b, _mm256_broadcast_ss(q), x1);
      y1 = _mm256_fmadd_ps(b, _mm256_broadcast_ss(q + 1), y1);
      z1 = _mm256_fmadd_ps(b, _mm256_broadcast_ss(q + 2), z1);
    }
    if (e < e1) {
      const __m256 a = weight(e);
      const float* p = x + column[e];
      x0 = _mm256_fmadd_ps(a, _mm256_broadcast_ss(p), x0);
      y0 = _mm256_fmadd_ps(a, _mm256_broadcast_ss(p + 1), y0);
      z0 = _mm256_fmadd_ps(a, _mm256_broadcast_ss(p + 2), z0);
    }
    if (modes)
      for (int k = mbegin[c]; k < mbegin[c + 1]; ++k) {
        const __m256 w = _mm256_broadcast_ss(mw + mode[k]);
        const float* d = mdisp + static_cast<ptrdiff_t>(k) * 3 * L;
        x1 = _mm256_fmadd_ps(_mm256_loadu_ps(d), w, x1);
        y1 = _mm256_fmadd_ps(_mm256_loadu_ps(d + L), w, y1);
        z1 = _mm256_fmadd_ps(_mm256_loadu_ps(d + 2 * L), w, z1);
      }
    x0 = _mm256_add_ps(x0, x1);
    y0 = _mm256_add_ps(y0, y1);
    z0 = _mm256_add_ps(z0, z1);
    float* out = y + 3 * v0;
    if (v0 + L <= nv) {
      store_xyz8(out, x0, y0, z0);
    } else {
      alignas(32) float t[3][L];
      _mm256_store_ps(t[0], x0);
      _mm256_store_ps(t[1], y0);
      _mm256_store_ps(t[2], z0);
      for (int i = 0; i < nv - v0; ++i)
        for (int k = 0; k < 3; ++k) out[3 * i + k] = t[k][i];
    }
#else
    using Lanes = Eigen::Array<float, L, 1>;
    Lanes acc[3] = {Lanes::Zero(), Lanes::Zero(), Lanes::Zero()};
    for (; e < e1; ++e) {
      const Lanes a = Eigen::Map<const Lanes>(weights + static_cast<ptrdiff_t>(e) * L);
      for (int k = 0; k < 3; ++k) acc[k] += a * x[column[e] + k];
    }
    if (modes)
      for (int j = mbegin[c]; j < mbegin[c + 1]; ++j)
        for (int k = 0; k < 3; ++k)
          acc[k] += Eigen::Map<const Lanes>(mdisp + (static_cast<ptrdiff_t>(j) * 3 + k) * L) * mw[mode[j]];
    for (int i = 0; i < std::min(L, nv - v0); ++i)
      for (int k = 0; k < 3; ++k) y[3 * (v0 + i) + k] = acc[k][i];
#endif
  }
}

void decode_isotropic(const FaceModel& model, const MatrixXfR& dr, Eigen::Index f0, Eigen::Index f1, MatrixXfR& out) {
  Eigen::VectorXf w(model.correction.num_modes());
  for (Eigen::Index k = f0; k < f1; ++k) {
    if (w.size()) w.noalias() = model.correction.G * dr.row(k).transpose();
    decode_chunks(model, dr.row(k).data(), w.data(), out.row(k).data());
  }
}

/// out += M (G dr) for the models without the chunk layout.
void add_correction(const FaceModel& model, const MatrixXfR& dr, MatrixXfR& out) {
  if (model.correction.empty()) return;
  const MatrixXfR W = dr * model.correction.G.transpose();  // #F by #modes
  for (int m = 0; m < model.correction.num_modes(); ++m) {
    const CorrectionMode& mode = model.correction.modes[static_cast<size_t>(m)];
    for (Eigen::Index k = 0; k < out.rows(); ++k) {
      const float w = W(k, m);
      if (w == 0.0f) continue;
      for (size_t i = 0; i < mode.vertices.size(); ++i)
        for (int c = 0; c < 3; ++c) out(k, 3 * mode.vertices[i] + c) += w * mode.displacements(static_cast<Eigen::Index>(i), c);
    }
  }
}

}  // namespace

void decode_displacements(const FaceModel& model, const MatrixXfR& dr, MatrixXfR& out, const DecodeOptions& options) {
  const int K = model.num_features();
  const int nv = model.num_vertices();
  if (dr.cols() != 3 * K) throw Error(fmt::format("decode: {} displacement columns for {} feature points", dr.cols(), K));
  const Eigen::Index F = dr.rows();
  if (out.rows() != F || out.cols() != 3 * nv) out.resize(F, 3 * nv);
  const Eigen::Index batch = std::max(1, options.batch);
  const int R = static_cast<int>(model.blocks.size());
  // The chunk layout writes every value (static vertices get zero weights).
  if (static_cast<int>(model.chunk_begin.size()) == (nv + kDecodeLanes - 1) / kDecodeLanes + 1) {
    if (options.parallel && F > 1)
      tbb::parallel_for(tbb::blocked_range<Eigen::Index>(0, F, std::max<Eigen::Index>(1, batch)),
                        [&](const tbb::blocked_range<Eigen::Index>& r) { decode_isotropic(model, dr, r.begin(), r.end(), out); });
    else decode_isotropic(model, dr, 0, F, out);
    return;
  }
  // Vertices in no region (static) stay at zero; the blocks overwrite all others.
  std::vector<char> covered(static_cast<size_t>(nv), 0);
  for (const RegionBlock& blk : model.blocks)
    for (int v : blk.vertices) covered[static_cast<size_t>(v)] = 1;
  if (std::find(covered.begin(), covered.end(), 0) != covered.end()) out.setZero();
  // Frames outside, regions inside: a batch of output rows stays in cache while every region
  // writes into it, and threads own disjoint frames.
  auto frames = [&](Eigen::Index f0, Eigen::Index f1) {
    Eigen::MatrixXf X, Y;
    for (Eigen::Index b0 = f0; b0 < f1; b0 += batch) {
      const Eigen::Index m = std::min(batch, f1 - b0);
      for (int b = 0; b < R; ++b) decode_block(model.blocks[static_cast<size_t>(b)], dr, b0, m, out, X, Y);
    }
  };
  if (!options.parallel) {
    frames(0, F);
  } else if (F >= 2 * batch) {
    const Eigen::Index chunks = (F + batch - 1) / batch;
    tbb::parallel_for(Eigen::Index{0}, chunks, [&](Eigen::Index c) { frames(c * batch, std::min(F, (c + 1) * batch)); });
  } else {
    // Few frames: split the regions instead.
    tbb::parallel_for(0, R, [&](int b) {
      Eigen::MatrixXf X, Y;
      for (Eigen::Index b0 = 0; b0 < F; b0 += batch)
        decode_block(model.blocks[static_cast<size_t>(b)], dr, b0, std::min(batch, F - b0), out, X, Y);
    });
  }
  add_correction(model, dr, out);
}

MatrixXfR decode(const FaceModel& model, const Tracks& tracks, const DecodeOptions& options) {
  MatrixXfR out;
  decode_displacements(model, feature_displacements(model, tracks), out, options);
  const int nv = model.num_vertices();
  const Eigen::MatrixXf rest = model.mesh.V.cast<float>();
  auto frame = [&](int k) {
    FrameMap f(out.row(k).data(), nv, 3);
    f += rest;
    if (!tracks.poses.empty() && !tracks.poses[static_cast<size_t>(k)].is_identity()) {
      const RigidPose& pose = tracks.poses[static_cast<size_t>(k)];
      const Eigen::Matrix3f R = pose.rotation.toRotationMatrix().cast<float>();
      const Eigen::RowVector3f t = pose.translation.transpose().cast<float>();
      for (int v = 0; v < nv; ++v) f.row(v) = f.row(v) * R.transpose() + t;
    }
  };
  if (options.parallel) tbb::parallel_for(0, static_cast<int>(out.rows()), frame);
  else
    for (int k = 0; k < out.rows(); ++k) frame(k);
  return out;
}

Eigen::SparseMatrix<float, Eigen::RowMajor> decoder_operator(const FaceModel& model) {
  std::vector<Eigen::Triplet<float>> entries;
  for (const RegionBlock& blk : model.blocks)
    for (size_t i = 0; i < blk.vertices.size(); ++i)
      for (size_t j = 0; j < blk.drivers.size(); ++j)
        for (int c = 0; c < 3; ++c) {
          if (blk.isotropic) {
            const float a = blk.A(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
            if (a != 0.0f) entries.emplace_back(3 * blk.vertices[i] + c, 3 * blk.drivers[j] + c, a);
            continue;
          }
          for (int c2 = 0; c2 < 3; ++c2) {
            const float a = blk.A(static_cast<Eigen::Index>(3 * i + c), static_cast<Eigen::Index>(3 * j + c2));
            if (a != 0.0f) entries.emplace_back(3 * blk.vertices[i] + c, 3 * blk.drivers[j] + c2, a);
          }
        }
  Eigen::SparseMatrix<float, Eigen::RowMajor> D(3 * model.num_vertices(), 3 * model.num_features());
  D.setFromTriplets(entries.begin(), entries.end());
  return D;
}

Eigen::SparseMatrix<float, Eigen::RowMajor> correction_operator(const FaceModel& model) {
  std::vector<Eigen::Triplet<float>> entries;
  for (int m = 0; m < model.correction.num_modes(); ++m) {
    const CorrectionMode& mode = model.correction.modes[static_cast<size_t>(m)];
    for (size_t i = 0; i < mode.vertices.size(); ++i)
      for (int c = 0; c < 3; ++c)
        if (const float a = mode.displacements(static_cast<Eigen::Index>(i), c); a != 0.0f)
          entries.emplace_back(3 * mode.vertices[i] + c, m, a);
  }
  Eigen::SparseMatrix<float, Eigen::RowMajor> M(3 * model.num_vertices(), model.correction.num_modes());
  M.setFromTriplets(entries.begin(), entries.end());
  return M;
}

BlendshapeSet decoder_columns(const FaceModel& model) {
  BlendshapeSet set;
  set.neutral = model.mesh;
  const auto D = decoder_operator(model);
  const int K = model.num_features(), M = model.correction.num_modes();
  set.deltas = MatrixXfR::Zero(3 * K + M, 3 * model.num_vertices());
  for (int r = 0; r < D.outerSize(); ++r)
    for (Eigen::SparseMatrix<float, Eigen::RowMajor>::InnerIterator it(D, r); it; ++it) set.deltas(it.col(), r) = it.value();
  for (int k = 0; k < K; ++k)
    for (const char* axis : {"_x", "_y", "_z"}) set.names.push_back(model.region_names[static_cast<size_t>(k)] + axis);
  for (int m = 0; m < M; ++m) {
    const CorrectionMode& mode = model.correction.modes[static_cast<size_t>(m)];
    for (size_t i = 0; i < mode.vertices.size(); ++i)
      for (int c = 0; c < 3; ++c)
        set.deltas(3 * K + m, 3 * mode.vertices[i] + c) = mode.displacements(static_cast<Eigen::Index>(i), c);
    set.names.push_back(mode.name);
  }
  return set;
}

}  // namespace hanimface
