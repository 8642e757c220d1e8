#pragma once
// Faces to export as glTF and the node programs that judge the files (tests/gltf_browser).

#include "hanimface/gltf/gltf_write.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface::test {

/// The embedded head with LOE 3 points, expansion regions, its 11 expressions and 24 frames of
/// their animation.
inline const ExportFace& procedural_gltf_face() {
  static const ExportFace face = [] {
    const ProceduralHead head = make_procedural_head();
    ExportFace f;
    f.mesh = head.shapes.neutral;
    f.points = place_feature_points(f.mesh, PlacementPreset::ProceduralHead, 3);
    f.labels = expansion_labels(f.mesh, *f.points);
    f.expressions = head.shapes;
    f.curves = procedural_head_curves(head, 24, 24.0);
    return f;
  }();
  return face;
}

inline std::filesystem::path gltf_node_dir() { return std::filesystem::path(HANIMFACE_SOURCE_DIR) / "tests" / "gltf_browser"; }
inline std::filesystem::path viewer_dir() { return std::filesystem::path(HANIMFACE_SOURCE_DIR) / "viewer"; }

/// Why the node-based checks cannot run here, or "" when they can.
inline std::string node_missing(bool browser) {
  namespace fs = std::filesystem;
  if (run_command("node --version").code != 0) return "node not installed";
  for (const char* pkg : {"gltf-validator", "playwright-core"})
    if (!fs::exists(gltf_node_dir() / "node_modules" / pkg))
      return "tests/gltf_browser/node_modules missing (run npm ci there; scripts/test.sh does)";
  if (browser) {
    if (!fs::exists("/usr/bin/chromium")) return "/usr/bin/chromium missing (Debian chromium; scripts/install-deps.sh)";
    if (!fs::exists(viewer_dir() / "node_modules" / "three"))
      return "viewer/node_modules missing (run npm ci there; scripts/install-deps.sh does)";
  }
  return {};
}

/// The lines "REPORT {json}" a node script printed.
inline std::vector<nlohmann::json> node_reports(const std::string& out) {
  std::vector<nlohmann::json> reports;
  size_t at = 0;
  while ((at = out.find("REPORT ", at)) != std::string::npos) {
    const size_t end = out.find('\n', at);
    const nlohmann::json j =
        nlohmann::json::parse(out.substr(at + 7, end == std::string::npos ? std::string::npos : end - at - 7), nullptr, false);
    if (!j.is_discarded()) reports.push_back(j);
    at = end == std::string::npos ? out.size() : end;
  }
  return reports;
}

/// Khronos glTF-Validator's report of one file (errors, warnings, infos, hints, messages).
inline nlohmann::json validate_gltf(const std::filesystem::path& file) {
  const CliRun r =
      run_command(fmt::format("timeout 300 node '{}' '{}'", (gltf_node_dir() / "validate.mjs").string(), file.string()));
  const auto reports = node_reports(r.out);
  EXPECT_EQ(r.code, 0) << r.out.substr(0, 2000);
  EXPECT_EQ(reports.size(), 1u) << r.out.substr(0, 2000);
  return reports.empty() ? nlohmann::json() : reports[0];
}

#define EXPECT_GLTF_VALID(file)                                                                                       \
  do {                                                                                                                \
    const nlohmann::json rep = ::hanimface::test::validate_gltf(file);                                                \
    if (rep.is_null()) break;                                                                                         \
    EXPECT_EQ(rep["errors"].get<int>(), 0) << rep["messages"].dump(1).substr(0, 3000);                                \
    EXPECT_EQ(rep["warnings"].get<int>(), 0) << rep["messages"].dump(1).substr(0, 3000);                              \
    std::printf("glTF-Validator %s: %d errors, %d warnings, %d infos, %d hints\n",                                    \
                std::filesystem::path(file).filename().c_str(), rep["errors"].get<int>(), rep["warnings"].get<int>(), \
                rep["infos"].get<int>(), rep["hints"].get<int>());                                                    \
  } while (0)

}  // namespace hanimface::test
