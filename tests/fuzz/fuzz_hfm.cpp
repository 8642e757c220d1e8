// The .hfm model file as it is on disk (magic, version, size, payload, checksum).
#include "hfm_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  hanimface::fuzz::check_hfm(hanimface::fuzz::bytes(data, size));
  return 0;
}
