#pragma once
// Shared by the libFuzzer targets: the input as a file for readers that take a path, the checks
// every accepted result must pass, and the rule for a refusal (a hanimface::Error whose message is
// one short printable line). Any other exception (std::bad_alloc, std::out_of_range, ...) escapes
// and libFuzzer reports it as a finding, as it does a failed FUZZ_CHECK, a sanitizer report, an
// allocation over -malloc_limit_mb or a run over -timeout.

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <unistd.h>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#define FUZZ_CHECK(cond)                                                                  \
  do {                                                                                    \
    if (!(cond)) {                                                                        \
      std::fprintf(stderr, "FUZZ_CHECK failed: %s (%s:%d)\n", #cond, __FILE__, __LINE__); \
      std::abort();                                                                       \
    }                                                                                     \
  } while (0)

namespace hanimface::fuzz {

inline std::string_view bytes(const std::uint8_t* data, size_t size) { return {reinterpret_cast<const char*>(data), size}; }

/// A private folder for this process (removed at exit), so that parallel fuzzers do not meet and a
/// glTF's relative URIs can only find the input itself.
inline const std::filesystem::path& private_folder() {
  static const std::filesystem::path folder = [] {
    std::string tmpl = (std::filesystem::temp_directory_path() / "hanimface_fuzz_XXXXXX").string();
    if (!::mkdtemp(tmpl.data())) std::abort();
    static std::filesystem::path keep = tmpl;
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(keep, ec);
    });
    return keep;
  }();
  return folder;
}

/// The input written as `name` in the private folder.
inline std::filesystem::path input_file(std::string_view data, const std::string& name) {
  const std::filesystem::path p = private_folder() / name;
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(data.data(), static_cast<std::streamsize>(data.size()));
  out.close();
  if (!out) std::abort();
  return p;
}

/// A refusal must read as one printable line of reasonable length that names the file.
inline void check_message(const Error& e, std::string_view file = {}) {
  const std::string_view m = e.what();
  FUZZ_CHECK(!m.empty());
  FUZZ_CHECK(m.size() < 2000);
  for (unsigned char c : m) FUZZ_CHECK(c >= 0x20 && c != 0x7F);
  if (!file.empty()) FUZZ_CHECK(m.find(file) != std::string_view::npos);
}

/// Run a reader: an Error is a refusal (checked), anything else escapes.
template <class F>
void run(F&& f, std::string_view file = {}) {
  try {
    f();
  } catch (const Error& e) {
    check_message(e, file);
  }
}

/// A step after an accepted input (a write and read back) must not fail: an Error there is a
/// finding, reported with its message.
template <class F>
void must(F&& f) {
  try {
    f();
  } catch (const Error& e) {
    std::fprintf(stderr, "round trip failed: %s\n", e.what());
    std::abort();
  }
}

/// The input as file `name`, handed to `read` through run(): the targets of readers that take a path.
template <class F>
void with_input_file(const std::uint8_t* data, size_t size, const std::string& name, F&& read) {
  const std::filesystem::path path = input_file(bytes(data, size), name);
  run([&] { read(path); }, name);
}

template <class M>
bool all_finite(const M& m) {
  for (Eigen::Index i = 0; i < m.size(); ++i)
    if (!std::isfinite(static_cast<double>(m.data()[i]))) return false;
  return true;
}

/// A consistent mesh: finite positions, polygons of 3+ corners in range, the triangulation, UVs,
/// normals, colours and parts matching what they index.
inline void check_mesh(const Mesh& m) {
  const int nv = m.num_vertices();
  FUZZ_CHECK(m.V.rows() == 0 || m.V.cols() == 3);
  FUZZ_CHECK(all_finite(m.V));
  FUZZ_CHECK(!m.poly_offsets.empty() && m.poly_offsets.front() == 0);
  FUZZ_CHECK(static_cast<size_t>(m.poly_offsets.back()) == m.poly_vertices.size());
  for (int p = 0; p < m.num_polygons(); ++p) FUZZ_CHECK(m.poly_offsets[p + 1] - m.poly_offsets[p] >= 3);
  for (int v : m.poly_vertices) FUZZ_CHECK(v >= 0 && v < nv);
  FUZZ_CHECK(m.F.rows() == m.F_polygon.size());
  for (Eigen::Index t = 0; t < m.F.rows(); ++t) {
    for (int c = 0; c < 3; ++c) FUZZ_CHECK(m.F(t, c) >= 0 && m.F(t, c) < nv);
    FUZZ_CHECK(m.F_polygon[t] >= 0 && m.F_polygon[t] < m.num_polygons());
  }
  FUZZ_CHECK(m.poly_uv.empty() || m.poly_uv.size() == m.poly_vertices.size());
  for (int t : m.poly_uv) FUZZ_CHECK(t >= -1 && t < m.UV.rows());
  FUZZ_CHECK(all_finite(m.UV));
  FUZZ_CHECK(m.poly_normal.empty() || m.poly_normal.size() == m.poly_vertices.size());
  for (int n : m.poly_normal) FUZZ_CHECK(n >= -1 && n < m.N.rows());
  FUZZ_CHECK(all_finite(m.N));
  FUZZ_CHECK(m.C.rows() == 0 || m.C.rows() == nv);
  FUZZ_CHECK(m.poly_part.empty() || static_cast<int>(m.poly_part.size()) == m.num_polygons());
  for (int p : m.poly_part) FUZZ_CHECK(p >= 0 && static_cast<size_t>(p) < m.parts.size());
}

/// Two meshes with the same positions and polygons, bit for bit.
inline void check_same_geometry(const Mesh& a, const Mesh& b) {
  FUZZ_CHECK(a.V.rows() == b.V.rows());
  FUZZ_CHECK(a.V == b.V);
  FUZZ_CHECK(a.poly_offsets == b.poly_offsets);
  FUZZ_CHECK(a.poly_vertices == b.poly_vertices);
}

inline void check_shapes(const BlendshapeSet& s) {
  check_mesh(s.neutral);
  FUZZ_CHECK(s.deltas.rows() == s.num_shapes());
  FUZZ_CHECK(s.deltas.rows() == 0 || s.deltas.cols() == 3 * s.neutral.V.rows());
  FUZZ_CHECK(all_finite(s.deltas));
}

inline void check_curves(const WeightCurves& c) {
  FUZZ_CHECK(c.W.rows() == static_cast<Eigen::Index>(c.times.size()));
  FUZZ_CHECK(c.W.cols() == static_cast<Eigen::Index>(c.names.size()));
  FUZZ_CHECK(all_finite(c.W));
  FUZZ_CHECK(std::isfinite(c.fps) && c.fps > 0.0);
  for (size_t k = 0; k < c.times.size(); ++k) {
    FUZZ_CHECK(std::isfinite(c.times[k]));
    if (k > 0) FUZZ_CHECK(c.times[k] >= c.times[k - 1]);
  }
}

}  // namespace hanimface::fuzz
