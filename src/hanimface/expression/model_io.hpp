#pragma once
/// \file The `.hfm` model file and the feature-track CSV.
///
/// `.hfm` version 3 (docs/codec.md), all numbers little-endian:
///   8 bytes magic "HANIMFM\x1a", u32 version, u64 payload bytes, payload, u64 FNV-1a 64 of payload.
/// Payload: u32 loe, u32 variant (0 paper, 1 region), u32 #V, u32 #P polygons, u32 #K, u32 #blocks,
/// u32 #rigid, u64 rest-mesh position_hash, f64 #V*3 rest positions, u32 #P+1 polygon offsets,
/// u32 corner vertices, #K names (u32 length + UTF-8 bytes), u32 #K feature vertices, u32 rigid
/// vertices, then per block: u32 region, u32 #n, u32 #d, u32 boundary count, u32 kind (0: 3 by 3
/// matrices, 1: isotropic), u32 #n vertices, u32 #d drivers, f32 operator entries (row-major,
/// 3n by 3d, or n by d when isotropic); then the in-span correction (version 2 on: u32 #modes, f32 G,
/// per mode its name, vertices and displacements) and the training's feature motion (version 3:
/// u32 #directions, f32 directions by 3#K).
/// The reader checks the sizes before allocating, every index against its range, the checksum, and
/// rejects unknown versions and trailing bytes.
///
/// Tracks CSV: header `frame,<region>_x,<region>_y,<region>_z,...` (some regions may be left out), then
/// optionally `rigid_qw,rigid_qx,rigid_qy,rigid_qz,rigid_tx,rigid_ty,rigid_tz`; one row per frame.
/// Positions are world coordinates; the rigid columns are the head pose (world = R rest-frame + t).

#include "hanimface/expression/codec.hpp"

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace hanimface {

/// The version model_bytes writes; parse_model reads it and every earlier one.
inline constexpr std::uint32_t kModelFileVersion = 3;

/// The serialized bytes of a model.
std::string model_bytes(const FaceModel& model);
/// A payload wrapped as a whole `.hfm` file: magic, version, size, the payload, its checksum
/// (model_bytes is model_file_bytes of the serialized payload). Tests and fuzzers use it to reach
/// the payload checks behind a valid checksum.
std::string model_file_bytes(std::string_view payload);
/// Parse model bytes; ParseError naming `name` and the byte offset on anything malformed.
FaceModel parse_model(std::string_view bytes, const std::filesystem::path& name);

void write_model(const std::filesystem::path& path, const FaceModel& model);
FaceModel read_model(const std::filesystem::path& path);

/// A JSON summary: sizes, LOE, variant, hash, regions with their feature vertex and block size.
std::string model_summary_json(const FaceModel& model, std::uintmax_t file_bytes = 0);

void write_tracks_csv(const std::filesystem::path& path, const Tracks& tracks);
/// ParseError (file, line) on a bad header, a non-number, a wrong column count. When `expected`
/// (the model's region names) is given, the columns may list them in any order and leave some out:
/// the result is in the model's order, and `observed` flags the regions given when not all are.
/// A column naming no expected region, or a region twice, is an error.
Tracks read_tracks_csv(const std::filesystem::path& path, const std::vector<std::string>& expected = {});

}  // namespace hanimface
