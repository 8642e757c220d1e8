#pragma once
/// \file What the benchmark programs share.

#include <cstdio>
#include <cstdlib>
#include <filesystem>

namespace hanimface::bench {

/// ../shared/data beside the repository, or HANIMFACE_SHARED_DATA.
inline std::filesystem::path shared_data() {
  if (const char* env = std::getenv("HANIMFACE_SHARED_DATA")) return env;
  return std::filesystem::path(HANIMFACE_SOURCE_DIR) / "../shared/data";
}

/// ICT-FaceKit's blendshape folder, or a message and exit status 1 for the programs that only
/// measure on it.
inline std::filesystem::path ict_facekit_or_exit() {
  const std::filesystem::path folder = shared_data() / "ict-facekit/FaceXModel";
  if (!std::filesystem::exists(folder)) {
    std::fprintf(stderr, "ICT-FaceKit not found under %s\n", folder.string().c_str());
    std::exit(1);
  }
  return folder;
}

}  // namespace hanimface::bench
