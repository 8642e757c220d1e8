// Landmark CSV (hanimface track): accepted files have increasing frames, positive image sizes,
// finite landmarks exactly on the frames with a face, and write back to the same numbers.
#include "fuzz_support.hpp"

#include "hanimface/tracking/face_tracker.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.csv", [](const std::filesystem::path& path) {
    const LandmarkFrames lm = read_landmarks_csv(path);
    FUZZ_CHECK(lm.num_frames() > 0 && lm.num_landmarks > 0);
    FUZZ_CHECK(lm.coords.rows() == lm.num_frames() && lm.coords.cols() == 3 * lm.num_landmarks);
    for (int f = 0; f < lm.num_frames(); ++f) {
      FUZZ_CHECK(f == 0 || lm.frames[f] > lm.frames[f - 1]);
      FUZZ_CHECK(lm.widths[f] > 0 && lm.heights[f] > 0);
      FUZZ_CHECK(lm.found[f] ? lm.coords.row(f).allFinite() : lm.coords.row(f).array().isNaN().all());
    }
    fuzz::must([&] {
      const auto out = fuzz::private_folder() / "back.csv";
      write_landmarks_csv(out, lm);
      const LandmarkFrames back = read_landmarks_csv(out);
      FUZZ_CHECK(back.frames == lm.frames && back.found == lm.found);
      for (int f = 0; f < lm.num_frames(); ++f)
        if (lm.found[f])
          FUZZ_CHECK(
              ((back.coords.row(f) - lm.coords.row(f)).array().abs() <= 1e-6 * (1 + lm.coords.row(f).array().abs())).all());
    });
  });
  return 0;
}
