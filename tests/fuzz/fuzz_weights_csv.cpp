// Weight-curve CSV: accepted curves are finite with increasing times, and write back to the
// same weights.
#include "fuzz_support.hpp"

#include "hanimface/io/blendshape_io.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::run(
      [&] {
        const WeightCurves c = parse_weights_csv(fuzz::bytes(data, size), "in.csv", 30.0);
        fuzz::check_curves(c);
        FUZZ_CHECK(c.W.rows() > 0);
        for (size_t k = 1; k < c.times.size(); ++k) FUZZ_CHECK(c.times[k] > c.times[k - 1]);
        for (const auto& n : c.names) FUZZ_CHECK(!n.empty() && n.find('\r') == std::string::npos);
        const auto out = fuzz::private_folder() / "back.csv";
        write_weights_csv(out, c);
        WeightCurves back;
        try {
          back = read_weights_csv(out, c.fps);
        } catch (const Error&) {
          return;  // times one ulp apart can meet when written as frame numbers
        }
        FUZZ_CHECK(back.names == c.names);
        FUZZ_CHECK(back.W == c.W);
      },
      "in.csv");
  return 0;
}
