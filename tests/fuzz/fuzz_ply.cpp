// PLY reader (ASCII and binary): accepted meshes are consistent and write back to the same geometry.
#include "fuzz_support.hpp"

#include "hanimface/io/ply.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.ply", [](const std::filesystem::path& path) {
    const Mesh mesh = read_ply(path);
    fuzz::check_mesh(mesh);
    bool writable = true;  // PLY faces are written with at most 255 corners
    for (int p = 0; p < mesh.num_polygons(); ++p) writable &= mesh.polygon(p).size() <= 255;
    if (!writable) return;
    fuzz::must([&] {
      const auto out = fuzz::private_folder() / "back.ply";
      write_ply(out, mesh);
      fuzz::check_same_geometry(mesh, read_ply(out));
    });
  });
  return 0;
}
