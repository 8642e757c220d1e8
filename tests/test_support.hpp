#pragma once
// Shared helpers for the tests: real data location, temporary folders, and error expectations.

#include "hanimface/core/error.hpp"

#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/partition/partition.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <cstdio>
#include <ostream>

#include <unistd.h>
#include <cmath>
#include <filesystem>
#include <string>

namespace hanimface::test {

/// ../shared/data beside the repository (HANIMFACE_SHARED_DATA overrides), or empty when absent.
inline std::filesystem::path shared_data() {
  if (const char* env = std::getenv("HANIMFACE_SHARED_DATA")) return env;
  const std::filesystem::path p = std::filesystem::path(HANIMFACE_SOURCE_DIR) / ".." / "shared" / "data";
  return std::filesystem::exists(p) ? p : std::filesystem::path();
}

/// A fresh folder under the system temporary folder, removed at the end of the test.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ =
        std::filesystem::temp_directory_path() / ("hanimface_test_" + std::string(info ? info->test_suite_name() : "x") + "_" +
                                                  std::string(info ? info->name() : "y") + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

/// Exit code and output (stdout and stderr together) of a shell command.
struct CliRun {
  int code = -1;
  std::string out;
};
inline CliRun run_command(const std::string& command) {
  const std::string cmd = command + " 2>&1";
  CliRun r;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (!pipe) return r;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) r.out.append(buf, n);
  const int status = ::pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}
/// The built CLI run with `args`.
inline CliRun run_cli(const std::string& args) { return run_command(std::string(HANIMFACE_CLI) + " " + args); }

inline void write_text(const std::filesystem::path& p, const std::string& text) {
  write_file_atomic(p, [&](std::ostream& os) { os << text; });
}

/// Labels by expansion from the points (catalog names, the points' level).
inline RegionLabels expansion_labels(const Mesh& mesh, const FeaturePoints& points) {
  PartitionOptions o;
  o.progress = false;
  const Partition p = partition_mesh(mesh, points.vertices, nullptr, o);
  RegionLabels L;
  L.loe = points.loe;
  L.method = "expand";
  L.labels = p.labels;
  L.region_names = points.names;
  L.feature_vertices = p.feature_vertices;
  return L;
}

/// Two seconds at 30 fps (61 keys) in which every shape of `set` rises and falls once, each at
/// its own phase: every shape moves, many at once.
inline WeightCurves every_shape_blended(const BlendshapeSet& set) {
  WeightCurves c;
  c.names = set.names;
  c.W = MatrixXfR::Zero(61, set.num_shapes());
  for (int k = 0; k <= 60; ++k) {
    c.times.push_back(k / 30.0);
    for (int s = 0; s < set.num_shapes(); ++s)
      c.W(k, s) = static_cast<float>(0.5 - 0.5 * std::cos(2.0 * M_PI * (k / 60.0 + static_cast<double>(s) / set.num_shapes())));
  }
  return c;
}

}  // namespace hanimface::test

/// 1 in a build with AddressSanitizer (gcc defines __SANITIZE_ADDRESS__, clang has the feature).
#if defined(__SANITIZE_ADDRESS__)
#define HANIMFACE_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define HANIMFACE_SANITIZED 1
#endif
#endif
#ifndef HANIMFACE_SANITIZED
#define HANIMFACE_SANITIZED 0
#endif

/// Skip a test in the sanitizer build: one whose minutes there would push CI past its budget while
/// the code it runs is already under the sanitizers in other tests, or one the sanitizer defeats.
#define HANIMFACE_SKIP_WHEN_SANITIZED(why) \
  if (HANIMFACE_SANITIZED) GTEST_SKIP() << "skipped in the sanitizer build: " << (why)

/// Skip the test with a clear message when ../shared/data (or a file in it) is absent.
#define HANIMFACE_REQUIRE_DATA(relative)                                                 \
  const std::filesystem::path data_path = ::hanimface::test::shared_data() / (relative); \
  if (::hanimface::test::shared_data().empty() || !std::filesystem::exists(data_path))   \
  GTEST_SKIP() << "real data not found: " << (relative) << " (expected under ../shared/data)"

/// Expect `stmt` to throw an exception of type `type` whose message contains every given part.
#define EXPECT_THROW_MSG(stmt, type, ...)                                   \
  do {                                                                      \
    try {                                                                   \
      stmt;                                                                 \
      ADD_FAILURE() << "expected " #type " from " #stmt;                    \
    } catch (const type& e) {                                               \
      for (const char* msg_part_ : {__VA_ARGS__})                           \
        EXPECT_NE(std::string(e.what()).find(msg_part_), std::string::npos) \
            << "message '" << e.what() << "' lacks '" << msg_part_ << "'";  \
    }                                                                       \
  } while (0)
