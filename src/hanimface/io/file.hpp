#pragma once
/// \file Whole-file reading and all-or-nothing writing shared by every reader and writer.

#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>
#include <string_view>

namespace hanimface {

/// The whole file as bytes; IoError naming the file when it cannot be opened or read.
std::string read_file_bytes(const std::filesystem::path& path);

/// Write through `fill` into a temporary file beside `path`, then rename it over `path`, so a
/// failure (an exception from `fill` included) never leaves a half-written output. Creates the
/// parent folder when missing.
void write_file_atomic(const std::filesystem::path& path, const std::function<void(std::ostream&)>& fill);

/// ParseError naming the line when `text` has a carriage return that is not followed by a line
/// feed. The text readers split lines at LF (and drop the CR of CRLF); a CR-only file (classic
/// Mac OS) would otherwise be one long line with a misleading error, or CRs inside names.
void reject_bare_cr(std::string_view text, const std::filesystem::path& name);

/// A work folder: a new one under the system's temporary directory (named after `what`, this
/// process and a counter), removed with its contents when the object goes; or `keep` when given,
/// created and left in place.
class TempFolder {
 public:
  explicit TempFolder(std::string_view what, const std::filesystem::path& keep = {});
  ~TempFolder();
  TempFolder(const TempFolder&) = delete;
  TempFolder& operator=(const TempFolder&) = delete;
  const std::filesystem::path path;

 private:
  bool remove_;
};

/// Lower-case extension with the dot (".obj"), "" when none.
std::string lower_extension(const std::filesystem::path& path);

}  // namespace hanimface
