// Shape-match CSV (retarget-eval --match): every accepted match names a target and at least one
// source, none of them empty or padded.
#include "fuzz_support.hpp"

#include "hanimface/eval/retarget_eval.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::run(
      [&] {
        const std::vector<ShapeMatch> m = parse_shape_matches(fuzz::bytes(data, size), "in.csv");
        FUZZ_CHECK(!m.empty());
        auto clean = [](const std::string& s) {
          return !s.empty() && s.front() != ' ' && s.back() != ' ' && s.find(',') == std::string::npos &&
                 s.find('\n') == std::string::npos;
        };
        for (const auto& x : m) {
          FUZZ_CHECK(clean(x.target));
          FUZZ_CHECK(!x.sources.empty());
          for (const auto& s : x.sources) FUZZ_CHECK(clean(s) && s.find('+') == std::string::npos);
        }
      },
      "in.csv");
  return 0;
}
