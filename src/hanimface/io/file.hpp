#pragma once
/// \file Whole-file reading and all-or-nothing writing shared by every reader and writer.

#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>

namespace hanimface {

/// The whole file as bytes; IoError naming the file when it cannot be opened or read.
std::string read_file_bytes(const std::filesystem::path& path);

/// Write through `fill` into a temporary file beside `path`, then rename it over `path`, so a
/// failure (an exception from `fill` included) never leaves a half-written output. Creates the
/// parent folder when missing.
void write_file_atomic(const std::filesystem::path& path, const std::function<void(std::ostream&)>& fill);

/// Lower-case extension with the dot (".obj"), "" when none.
std::string lower_extension(const std::filesystem::path& path);

}  // namespace hanimface
