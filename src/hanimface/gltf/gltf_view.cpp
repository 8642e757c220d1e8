#include "hanimface/gltf/gltf_view.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/render/render.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <unistd.h>
#include <cstdlib>
#include <fstream>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

const char* kNeeded[] = {"index.html",
                         "viewer.js",
                         "lib/three.module.js",
                         "lib/three.core.js",
                         "lib/addons/loaders/GLTFLoader.js",
                         "lib/addons/controls/OrbitControls.js",
                         "lib/addons/renderers/CSS2DRenderer.js",
                         "lib/addons/utils/BufferGeometryUtils.js",
                         "lib/addons/utils/SkeletonUtils.js"};

std::string missing_in(const fs::path& dir) {
  for (const char* f : kNeeded)
    if (!fs::is_regular_file(dir / f)) return f;
  return {};
}

bool is_view_folder(const fs::path& dir) {
  std::error_code ec;
  if (fs::is_empty(dir, ec)) return true;
  if (!fs::is_regular_file(dir / "view.json")) return false;
  const nlohmann::json j = nlohmann::json::parse(read_file_bytes(dir / "view.json"), nullptr, false);
  return j.is_object() && j.value("format", std::string()) == "hanimface-view";
}

}  // namespace

fs::path viewer_assets_dir() {
  std::vector<fs::path> tried;
  if (const char* env = std::getenv("HANIMFACE_VIEWER_DIR"); env && *env) {
    tried.emplace_back(env);
  } else {
    std::error_code ec;
    const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
    if (!ec) tried.push_back(exe.parent_path() / "viewer");
  }
  for (const fs::path& d : tried)
    if (missing_in(d).empty()) return d;
  const std::string where =
      tried.empty() ? std::string("(no folder: the executable's location is unknown)") : tried.front().string();
  const std::string what = tried.empty() ? std::string() : missing_in(tried.front());
  throw Error(
      fmt::format("view: the viewer's files are not in {} ({} is missing): run `npm ci` in the source's viewer/ "
                  "folder and build again (scripts/install-deps.sh runs npm ci), or set HANIMFACE_VIEWER_DIR",
                  where, what));
}

ViewStats write_view_folder(const fs::path& dir, const ViewFolder& view, const fs::path& assets) {
  if (const std::string m = missing_in(assets); !m.empty())
    throw Error(fmt::format("view: {} has no {} (expected the viewer's files)", assets.string(), m));
  if (view.error && !view.decoded) throw Error("view: a per-vertex error needs the decoded face");
  if (view.error) {
    const Eigen::Index keys = view.decoded->curves ? static_cast<Eigen::Index>(view.decoded->curves->times.size()) : 1;
    if (view.error->rows() != keys || view.error->cols() != view.decoded->mesh.num_vertices())
      throw Error(fmt::format("view: the error is {} by {}, expected {} keys by {} vertices", view.error->rows(),
                              view.error->cols(), keys, view.decoded->mesh.num_vertices()));
    if (!view.error->allFinite()) throw Error("view: the per-vertex error has a NaN or infinite value");
  }
  std::error_code ec;
  if (fs::exists(dir) && (!fs::is_directory(dir) || !is_view_folder(dir)))
    throw Error(fmt::format("view: {} exists and is not a folder that view wrote: give a new or empty folder", dir.string()));
  const fs::path parent = dir.has_parent_path() ? dir.parent_path() : fs::path(".");
  fs::create_directories(parent, ec);
  const fs::path tmp = parent / fmt::format(".{}.view{}", dir.filename().string(), ::getpid());
  fs::remove_all(tmp, ec);
  ViewStats stats;
  try {
    fs::create_directories(tmp);
    fs::copy(assets, tmp, fs::copy_options::recursive);
    nlohmann::json models = nlohmann::json::array();
    GltfExportOptions o;
    o.generator = "hanimface view";
    o.name = view.decoded ? "original" : "face";
    export_gltf(tmp / "face.glb", view.face, o);
    models.push_back({{"file", "face.glb"}, {"label", view.decoded ? "original" : ""}, {"node", o.name}});
    nlohmann::json j = {{"format", "hanimface-view"}, {"version", 1}, {"title", view.title}};
    if (view.decoded) {
      o.name = "decoded";
      export_gltf(tmp / "decoded.glb", *view.decoded, o);
      models.push_back({{"file", "decoded.glb"}, {"label", "decoded"}, {"node", o.name}});
    }
    j["models"] = models;
    if (view.error) {
      write_file_atomic(tmp / "error.bin", [&](std::ostream& os) {
        os.write(reinterpret_cast<const char*>(view.error->data()),
                 static_cast<std::streamsize>(view.error->size() * sizeof(float)));
      });
      j["error"] = {{"file", "error.bin"},
                    {"model", 1},
                    {"keys", view.error->rows()},
                    {"vertices", view.error->cols()},
                    {"min", 0.0},
                    {"max", static_cast<double>(view.error->maxCoeff())},
                    {"units", view.units}};
    }
    // The colour map of our pictures (render's colormap), so the heatmap reads the same.
    nlohmann::json cmap = nlohmann::json::array();
    for (int i = 0; i < 256; ++i) {
      const Rgb c = colormap(i / 255.0);
      cmap.push_back({c[0], c[1], c[2]});
    }
    j["colormap"] = cmap;
    write_file_atomic(tmp / "view.json", [&](std::ostream& os) { os << j.dump(1) << "\n"; });
    for (const auto& e : fs::recursive_directory_iterator(tmp))
      if (e.is_regular_file()) {
        stats.bytes += static_cast<size_t>(e.file_size());
        ++stats.files;
      }
    if (fs::exists(dir)) fs::remove_all(dir);
    fs::rename(tmp, dir);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  return stats;
}

}  // namespace hanimface
