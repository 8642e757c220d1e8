// Per-vertex values text: accepted values are finite.
#include "fuzz_support.hpp"

#include "hanimface/io/annotations.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  const auto path = fuzz::input_file(fuzz::bytes(data, size), "in.txt");
  fuzz::run([&] { FUZZ_CHECK(fuzz::all_finite(read_values_text(path))); }, "in.txt");
  return 0;
}
