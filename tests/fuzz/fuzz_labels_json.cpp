// Region-labels JSON: accepted labels lie in [-1, regions).
#include "fuzz_support.hpp"

#include "hanimface/io/annotations.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.json", [](const std::filesystem::path& path) {
    const RegionLabels l = read_labels_json(path);
    FUZZ_CHECK(l.feature_vertices.size() == l.region_names.size());
    for (Eigen::Index v = 0; v < l.labels.size(); ++v) FUZZ_CHECK(l.labels[v] >= -1 && l.labels[v] < l.num_regions());
    for (int f : l.feature_vertices) FUZZ_CHECK(f >= -1);
  });
  return 0;
}
