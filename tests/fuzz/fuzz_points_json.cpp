// Feature-points JSON: accepted points are consistent and write back exactly.
#include "fuzz_support.hpp"

#include "hanimface/io/annotations.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.json", [](const std::filesystem::path& path) {
    const FeaturePoints p = read_points_json(path);
    FUZZ_CHECK(p.vertices.size() == p.names.size());
    FUZZ_CHECK(p.positions.rows() == p.size() && (p.size() == 0 || p.positions.cols() == 3));
    FUZZ_CHECK(fuzz::all_finite(p.positions));
    for (int v : p.vertices) FUZZ_CHECK(v >= 0);
    fuzz::must([&] {
      const auto out = fuzz::private_folder() / "back.json";
      write_points_json(out, p);
      const FeaturePoints back = read_points_json(out);
      FUZZ_CHECK(back.names == p.names && back.vertices == p.vertices && back.positions == p.positions);
      FUZZ_CHECK(back.loe == p.loe && back.mesh_vertices == p.mesh_vertices && back.mesh_hash == p.mesh_hash);
    });
  });
  return 0;
}
