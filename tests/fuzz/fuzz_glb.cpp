// GLB (binary glTF: a JSON chunk and a BIN chunk).
#include "gltf_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  hanimface::fuzz::check_gltf(data, size, "in.glb");
  return 0;
}
