#pragma once
/// \file PC2 point cache (Blender, 3ds Max): a 32-byte header ("POINTCACHE2\0", int32 version 1,
/// int32 points, float32 start frame, float32 sample rate, int32 samples), then float32 x y z per
/// point per sample, little-endian.

#include "hanimface/mesh/mesh.hpp"

#include <filesystem>
#include <string_view>

namespace hanimface {

/// Read a PC2 file. The rest pose is `rest` when given (its vertex count must match), else the
/// first sample. ParseError with the byte offset on a bad magic, version, size or non-finite value;
/// truncated files and trailing bytes are rejected.
Animation read_pc2(const std::filesystem::path& path, const Eigen::MatrixXd* rest = nullptr);
Animation parse_pc2(std::string_view bytes, const std::filesystem::path& name, const Eigen::MatrixXd* rest = nullptr);

/// Write the frames as PC2, atomically (start frame and sample rate from the animation).
void write_pc2(const std::filesystem::path& path, const Animation& anim);

}  // namespace hanimface
