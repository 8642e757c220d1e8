#pragma once
/// \file Writing a facial model as glTF 2.0 (.gltf with embedded buffers, or .glb) through tinygltf:
/// the mesh (one primitive, or one per region), its normals, expressions as morph targets named in
/// `mesh.extras.targetNames`, their weight curves as one animation (a LINEAR `weights` channel,
/// times in seconds), the head pose as `rotation` and `translation` channels of the same node, the
/// region of every vertex as the application attribute `_REGION` (unsigned short; 65535 = no
/// region), the region names, colours and coarser levels in `mesh.extras.hanimface`, and the
/// feature points as child nodes named after their catalog regions (docs/gltf.md).
///
/// Morph-target deltas are written as sparse accessors (no bufferView, only the moved vertices)
/// where that is smaller than the dense array, which it is for the columns of a decoder: a column
/// touches the few vertices its feature point drives.

#include "hanimface/io/export_face.hpp"

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hanimface {

enum class GltfLayout {
  Single,  ///< one primitive with every vertex
  /// One primitive per region (and one for unlabelled vertices), border vertices copied; a region
  /// none of whose polygons it holds most corners of has no primitive.
  Segments,
};

/// "single" or "segments"; Error listing both otherwise.
GltfLayout parse_gltf_layout(const std::string& name);

/// `_REGION` value of a vertex without a region.
inline constexpr std::uint16_t kGltfNoRegion = 65535;

struct GltfExportOptions {
  GltfLayout layout = GltfLayout::Single;
  std::string name = "face";  ///< name of the mesh node (and of the mesh)
  /// Morph targets: sparse accessors where they are smaller than dense ones; false: always dense.
  bool sparse = true;
  /// Deltas whose three components are all at most this in magnitude are left out (0: every
  /// vertex a shape moves at all, so the file reproduces the shapes exactly).
  float min_displacement = 0.0f;
  bool normals = true;  ///< per-vertex normals of the rest mesh (area-weighted)
  /// .gltf only: indented JSON (buffers are embedded as a data URI either way).
  bool pretty = false;
  std::string generator = "hanimface";
};

struct GltfExportStats {
  int primitives = 0;
  int vertices = 0;  ///< over all primitives (border copies counted)
  int triangles = 0;
  int targets = 0;
  int sparse_targets = 0;  ///< target accessors written sparse (per primitive)
  int dense_targets = 0;
  int empty_targets = 0;         ///< target accessors that move nothing (no data at all)
  long long target_entries = 0;  ///< vertex deltas stored over all targets and primitives
  int nodes = 0;
  int keys = 0;
  std::size_t bytes = 0;  ///< size of the written file
};

/// Write `face` to `path` (.glb or .gltf, by extension) atomically. Throws Error naming what is
/// wrong for: an unknown extension, no vertices or no polygons, a non-finite position, a corner out of range,
/// labels not #V or out of range, more than 65534 regions, points out of range, shapes whose
/// delta width is not 3#V, non-finite deltas or weights, curves naming an unknown shape, curve
/// weights not #times by #names, times that are not finite or decrease, poses not one per time,
/// the segments layout without labels.
GltfExportStats export_gltf(const std::filesystem::path& path, const ExportFace& face, const GltfExportOptions& options = {});

}  // namespace hanimface
