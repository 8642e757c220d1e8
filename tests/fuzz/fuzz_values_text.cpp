// Per-vertex values text: accepted values are finite.
#include "fuzz_support.hpp"

#include "hanimface/io/annotations.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.txt",
                        [](const std::filesystem::path& path) { FUZZ_CHECK(fuzz::all_finite(read_values_text(path))); });
  return 0;
}
