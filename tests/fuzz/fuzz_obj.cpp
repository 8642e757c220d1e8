// OBJ reader: accepted meshes are consistent and write back to the same geometry.
#include "fuzz_support.hpp"

#include "hanimface/io/obj.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  const std::string_view text = fuzz::bytes(data, size);
  fuzz::run(
      [&] {
        const Mesh mesh = parse_obj(text, "in.obj");
        fuzz::check_mesh(mesh);
        fuzz::must([&] { fuzz::check_same_geometry(mesh, parse_obj(obj_text(mesh, mesh.V), "back.obj")); });
      },
      "in.obj");
  fuzz::run(
      [&] {
        const ObjPositions p = parse_obj_positions(text, "in.obj");
        FUZZ_CHECK(fuzz::all_finite(p.V) && p.num_faces >= 0);
      },
      "in.obj");
  return 0;
}
