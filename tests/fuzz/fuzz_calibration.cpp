// Tracker calibration JSON (hanimface calibrate): accepted files have maps of the sizes their
// feature points imply and write back to the same calibration.
#include "fuzz_support.hpp"

#include "hanimface/tracking/calibration.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.json", [](const std::filesystem::path& path) {
    const TrackerCalibration c = read_calibration(path);
    const auto K = static_cast<Eigen::Index>(c.feature_names.size());
    const auto O = static_cast<Eigen::Index>(c.fill.observed().size());
    FUZZ_CHECK(K > 0 && O > 0 && O <= K && c.fill.num_features() == K);
    FUZZ_CHECK(static_cast<Eigen::Index>(c.reach.size()) == K && c.feature_vertices.size() == c.feature_names.size());
    FUZZ_CHECK(c.fill.observed_map().rows() == 3 * O && c.fill.map().rows() == 3 * (K - O) && c.fill.map().cols() == 3 * O);
    for (int v : c.feature_vertices) FUZZ_CHECK(v >= 0 && v < c.num_vertices);
    fuzz::must([&] {
      const auto out = fuzz::private_folder() / "back.json";
      write_calibration(out, c);
      const TrackerCalibration back = read_calibration(out);
      FUZZ_CHECK(back.feature_names == c.feature_names && back.observed_names == c.observed_names && back.rigid == c.rigid);
      FUZZ_CHECK(back.fill.map() == c.fill.map() && back.fill.observed_map() == c.fill.observed_map());
    });
  });
  return 0;
}
