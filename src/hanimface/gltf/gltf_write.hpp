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
  /// Morph weights within [0, 1], for players that clamp them (Blender 3.4 to a slider range taken
  /// from the first key, Unity to 0..100): a target whose curve leaves [0, 1], with weights in
  /// [a, b] widened to hold 0, is written with its deltas times s = b - a and weights (w - a) / s,
  /// and a times its deltas is added to the base POSITION, so the weighted sum is unchanged;
  /// `mesh.weights` is -a / s (the rest pose). Targets whose weights are within [0, 1] are written
  /// as given, so blendshape exports do not change (docs/gltf.md).
  bool unit_weights = true;
  /// KHR_mesh_quantization and EXT_meshopt_compression (docs/gltf.md, "Compression"): positions
  /// and morph deltas as 8- or 16-bit integers (the fewest bits that meet `error_budget`) on a grid
  /// the mesh's own node scales back, normals as bytes, every morph target dense (meshopt packs
  /// the zeros), and the vertex data, indices and animation keys compressed with meshoptimizer.
  /// Targets whose weights were mapped into [0, 1] also get their deltas scaled to fill the grid
  /// (their weights shrink by as much), so a small delta keeps its relative precision.
  bool compress = false;
  /// compress: the largest error any written position may have at any key, as a fraction of the
  /// rest mesh's bounding-box diagonal (a bound: the base's rounding plus every target's rounding
  /// times its largest weight). An Error names the error reached when 16 bits cannot meet it.
  double error_budget = 1e-4;
  /// .gltf only: indented JSON (buffers are embedded as a data URI either way).
  bool pretty = false;
  std::string generator = "hanimface";
};

struct GltfExportStats {
  int primitives = 0;
  int vertices = 0;  ///< over all primitives (border copies counted)
  int triangles = 0;
  int targets = 0;
  int rescaled_targets = 0;  ///< targets whose weights were mapped into [0, 1] (unit_weights)
  int sparse_targets = 0;    ///< target accessors written sparse (per primitive)
  int dense_targets = 0;
  int empty_targets = 0;         ///< target accessors that move nothing (no data at all)
  long long target_entries = 0;  ///< vertex deltas stored over all targets and primitives
  int nodes = 0;
  int position_bits = 32;  ///< bits per position and delta component: 32 (floats), 16 or 8 (compress)
  /// compress: the bound on any played position's error, as a fraction of the diagonal (0 for floats).
  double max_error = 0.0;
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
