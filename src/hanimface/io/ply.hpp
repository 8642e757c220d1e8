#pragma once
/// \file Stanford PLY meshes: reading ASCII and binary (little- and big-endian) files, writing
/// ASCII and binary little-endian files.
///
/// Reading keeps what the Mesh can hold:
/// - `element vertex` with x y z (any numeric PLY type), optional nx ny nz (per-vertex normals,
///   then poly_normal equals poly_vertices), optional texture coordinates s t / u v / texture_u
///   texture_v / texture_s texture_t (per-vertex UVs, then poly_uv equals poly_vertices), optional
///   colour red green blue [alpha] (also diffuse_red ...): uchar/uint8 as is, float/double as 0..1
///   scaled to 0..255, other integer types clamped to 0..255; alpha defaults to 255.
/// - `element face` with a list property vertex_indices (or vertex_index) of integer types.
///   Polygons of any size are kept as polygons and then triangulated.
/// - Every other element and property, list properties included, is skipped.
/// Bad input throws ParseError naming the file and the 1-based line (ASCII header and ASCII data)
/// or the 0-based byte offset (binary data). In ASCII data every element instance is one line.
/// Binary files must end exactly after the last element.
///
/// Writing uses `double` for positions, normals and UVs so that a mesh read back is exact; colours
/// (when C is non-empty) as uchar RGBA; faces as `list uchar int vertex_indices` (at most 255
/// corners). Normals and UVs are written only when they are per vertex (N or UV has #V rows and
/// poly_normal / poly_uv equals poly_vertices); part names are not representable in PLY.

#include "hanimface/mesh/mesh.hpp"

#include <filesystem>

namespace hanimface {

enum class PlyFormat { Ascii, BinaryLittleEndian };

/// Read a .ply file (ASCII, binary_little_endian or binary_big_endian 1.0). IoError when the file
/// cannot be read, ParseError on malformed content.
Mesh read_ply(const std::filesystem::path& path);

/// Write `mesh` as PLY, all or nothing (write_file_atomic). Error when a polygon has fewer than 3
/// or more than 255 corners, an index is out of range, or C has a row count other than #V.
void write_ply(const std::filesystem::path& path, const Mesh& mesh, PlyFormat format = PlyFormat::BinaryLittleEndian);

}  // namespace hanimface
