// glTF (.gltf JSON, embedded or external buffers inside the private folder).
#include "gltf_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  hanimface::fuzz::check_gltf(data, size, "in.gltf");
  return 0;
}
