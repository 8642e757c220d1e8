// Landmark map JSON (hanimface landmark-map): accepted maps have every index in range and write
// back to the same map.
#include "fuzz_support.hpp"

#include "hanimface/tracking/landmark_map.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.json", [](const std::filesystem::path& path) {
    const LandmarkMap m = read_landmark_map(path);
    const int L = m.num_landmarks();
    FUZZ_CHECK(L > 0 && m.barycentric.rows() == L && m.surface.rows() == L && m.rest.rows() == L);
    FUZZ_CHECK(m.residual.size() == L && static_cast<int>(m.hit.size()) == L);
    for (int r : m.rigid) FUZZ_CHECK(r >= 0 && r < L);
    for (const auto& o : m.features) {
      FUZZ_CHECK(o.vertex >= 0 && o.vertex < m.num_vertices);
      FUZZ_CHECK(!o.landmarks.empty() && o.landmarks.size() == o.weights.size());
      for (int l : o.landmarks) FUZZ_CHECK(l >= 0 && l < L);
    }
    fuzz::must([&] {
      const auto out = fuzz::private_folder() / "back.json";
      write_landmark_map(out, m);
      const LandmarkMap back = read_landmark_map(out);
      FUZZ_CHECK(back.triangle == m.triangle && back.rigid == m.rigid && back.features.size() == m.features.size());
    });
  });
  return 0;
}
