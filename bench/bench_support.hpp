#pragma once
/// \file What the benchmark programs share.

#include <cstdlib>
#include <filesystem>

namespace hanimface::bench {

/// ../shared/data beside the repository, or HANIMFACE_SHARED_DATA.
inline std::filesystem::path shared_data() {
  if (const char* env = std::getenv("HANIMFACE_SHARED_DATA")) return env;
  return std::filesystem::path(HANIMFACE_SOURCE_DIR) / "../shared/data";
}

}  // namespace hanimface::bench
