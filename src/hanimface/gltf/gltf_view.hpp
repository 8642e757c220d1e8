#pragma once
/// \file The folder `hanimface view` writes: a page that shows glTF exports of a face in three.js
/// (lit and rotatable, regions in colour with a legend under the pointer and an LOE switch, the
/// feature points with their names, the animation with play/pause and a frame slider), and, for an
/// encoded model, the original and the decoded face side by side with the per-vertex error as a
/// heatmap with its colour bar (docs/viewer.md).
///
/// The folder holds index.html, viewer.js, view.json (what to show), the .glb files, error.bin
/// (float32 little-endian, #frames by #V, the distance between original and decoded vertex) and
/// lib/ (three.js). It needs no network: every file it loads is in it. Browsers refuse ES modules
/// from file:// URLs, so it is opened through a local web server (`python3 -m http.server`).

#include "hanimface/gltf/gltf_write.hpp"

#include <filesystem>
#include <optional>
#include <string>

namespace hanimface {

struct ViewFolder {
  std::string title = "hanimface";
  ExportFace face;                    ///< the face (the original, when `decoded` is given)
  std::optional<ExportFace> decoded;  ///< an encoded model's decode, shown beside `face`
  /// #keys by #V distances between the two at each animation key; needs `decoded`.
  std::optional<MatrixXfR> error;
  std::string units;  ///< unit of the positions, for the colour bar ("cm"), may be empty
};

struct ViewStats {
  std::size_t bytes = 0;  ///< over every file written
  int files = 0;
};

/// The folder of the viewer's own files: $HANIMFACE_VIEWER_DIR, else `viewer/` beside the running
/// executable (the build copies it there). Error naming both and how to get three.js when the
/// folder or its lib/three.module.js is missing.
std::filesystem::path viewer_assets_dir();

/// Write the folder at `dir` (created; a folder that a previous `view` wrote is replaced, any
/// other non-empty folder is an Error). Built beside `dir` and renamed into place, so a failure
/// leaves no half-written folder. `assets` is viewer_assets_dir() or a folder of the same layout.
ViewStats write_view_folder(const std::filesystem::path& dir, const ViewFolder& view, const std::filesystem::path& assets);

}  // namespace hanimface
