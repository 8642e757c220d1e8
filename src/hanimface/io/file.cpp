#include "hanimface/io/file.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>

#include <unistd.h>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>

namespace hanimface {

namespace fs = std::filesystem;

std::string read_file_bytes(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw IoError(fmt::format("{}: is a folder, expected a file", path.string()));
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open for reading ({})", path.string(), std::strerror(errno)));
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) throw IoError(fmt::format("{}: cannot determine the file size", path.string()));
  in.seekg(0, std::ios::beg);
  std::string bytes(static_cast<size_t>(size), '\0');
  if (size > 0 && !in.read(bytes.data(), size))
    throw IoError(fmt::format("{}: read failed after {} of {} bytes", path.string(), in.gcount(), size));
  return bytes;
}

namespace {

fs::path temp_folder_path(std::string_view what, const fs::path& keep) {
  if (!keep.empty()) return keep;
  static std::atomic<unsigned> counter{0};
  return fs::temp_directory_path() / fmt::format("hanimface_{}_{}_{}", what, ::getpid(), counter++);
}

}  // namespace

TempFolder::TempFolder(std::string_view what, const fs::path& keep) : path(temp_folder_path(what, keep)), remove_(keep.empty()) {
  fs::create_directories(path);
}

TempFolder::~TempFolder() {
  std::error_code ec;
  if (remove_) fs::remove_all(path, ec);
}

void write_file_atomic(const fs::path& path, const std::function<void(std::ostream&)>& fill) {
  static std::atomic<unsigned> counter{0};
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (fs::is_directory(path, ec)) throw IoError(fmt::format("{}: is a folder, cannot write a file there", path.string()));
  const fs::path tmp = parent / fmt::format(".{}.tmp{}.{}", path.filename().string(), ::getpid(), counter++);
  try {
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      if (!out) throw IoError(fmt::format("{}: cannot open for writing ({})", path.string(), std::strerror(errno)));
      fill(out);
      out.flush();
      if (!out) throw IoError(fmt::format("{}: write failed ({})", path.string(), std::strerror(errno)));
    }
    fs::rename(tmp, path);
  } catch (...) {
    fs::remove(tmp, ec);
    throw;
  }
}

void reject_bare_cr(std::string_view text, const fs::path& name) {
  for (size_t i = text.find('\r'); i != std::string_view::npos; i = text.find('\r', i + 1)) {
    if (i + 1 == text.size() || text[i + 1] == '\n') continue;  // CRLF, or a CR ending the file
    const auto line = 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(i), '\n');
    throw ParseError(name, at_line(line),
                     "carriage return without a line feed: CR-only line ends (classic Mac OS) are not supported, "
                     "expected LF or CRLF");
  }
}

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

}  // namespace hanimface
