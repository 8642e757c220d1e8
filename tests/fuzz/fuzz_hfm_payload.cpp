// The .hfm payload behind a valid header and checksum: mutations reach the content checks (index
// ranges, block sizes, kinds, finite values) instead of stopping at the checksum.
#include "hfm_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  hanimface::fuzz::check_hfm(hanimface::model_file_bytes(hanimface::fuzz::bytes(data, size)));
  return 0;
}
