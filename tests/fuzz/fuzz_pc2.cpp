// PC2 point caches: accepted animations are finite and write back to the same samples.
#include "fuzz_support.hpp"

#include "hanimface/io/pc2.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  const std::string_view bytes = fuzz::bytes(data, size);
  fuzz::run(
      [&] {
        const Animation anim = parse_pc2(bytes, "in.pc2");
        FUZZ_CHECK(fuzz::all_finite(anim.frames) && fuzz::all_finite(anim.rest));
        FUZZ_CHECK(anim.frames.cols() == 3 * anim.rest.rows());
        fuzz::must([&] {
          const auto out = fuzz::private_folder() / "back.pc2";
          write_pc2(out, anim);
          FUZZ_CHECK(read_pc2(out).frames == anim.frames);
        });
      },
      "in.pc2");
  // With a rest mesh of a fixed size the sample count may be 0.
  const Eigen::MatrixXd rest = Eigen::MatrixXd::Zero(2, 3);
  fuzz::run(
      [&] {
        const Animation anim = parse_pc2(bytes, "in.pc2", &rest);
        FUZZ_CHECK(anim.frames.cols() == 6 && fuzz::all_finite(anim.frames));
      },
      "in.pc2");
  return 0;
}
