#pragma once
/// \file Wavefront OBJ: a strict, fast reader (every malformed line is an error with its line
/// number) and a lossless writer.
///
/// Read: `v` (x y z, optional w or r g b colour), `vt`, `vn`, `f` with `i`, `i/j`, `i//k`,
/// `i/j/k` corners and negative (relative) indices, `o`, `g`, `usemtl`, `mtllib`. Other
/// statements (`s`, `l`, `p`, free-form geometry) are skipped. Positions are kept as written
/// (doubles), so write → read is exact.

#include "hanimface/mesh/mesh.hpp"

#include <filesystem>
#include <string_view>

namespace hanimface {

/// Read an OBJ file. ParseError "file:line N: ..." on any malformed statement, index 0, an index
/// out of range, a face with fewer than 3 corners, or a non-finite number.
Mesh read_obj(const std::filesystem::path& path);

/// Parse OBJ text; `name` is used in error messages.
Mesh parse_obj(std::string_view text, const std::filesystem::path& name);

/// Only the `v` positions (#V by 3) and the number of `f` statements: the fast path for the
/// expression shapes of a blendshape set, which share the neutral mesh's polygons.
struct ObjPositions {
  Eigen::MatrixXd V;
  int num_faces = 0;
};
ObjPositions parse_obj_positions(std::string_view text, const std::filesystem::path& name);

/// Write an OBJ file atomically: mtllib, positions (shortest exact decimal form), colours as
/// `v x y z r g b` when present, UVs, normals, and the polygons with their o/g/usemtl parts.
void write_obj(const std::filesystem::path& path, const Mesh& mesh);

/// OBJ text of a mesh with other positions (#V by 3), e.g. one animation frame.
std::string obj_text(const Mesh& mesh, const Eigen::MatrixXd& V);

}  // namespace hanimface
