#pragma once
// What both glTF targets check on an accepted scene.
#include "fuzz_support.hpp"

#include "hanimface/gltf/gltf_read.hpp"

namespace hanimface::fuzz {

inline void check_gltf(const std::uint8_t* data, size_t size, const std::string& name) {
  with_input_file(data, size, name, [](const std::filesystem::path& path) {
    const GltfScene scene = read_gltf(path);
    check_shapes(scene.shapes);
    FUZZ_CHECK(scene.shapes.neutral.num_polygons() > 0);
    if (scene.curves) {
      check_curves(*scene.curves);
      FUZZ_CHECK(scene.curves->names == scene.shapes.names);
    }
    // The frames the CLI would make from it, when that is small enough to be quick.
    const double frames = scene.curves ? static_cast<double>(scene.curves->W.rows()) : scene.shapes.num_shapes();
    if (frames * scene.shapes.neutral.num_vertices() < 1e6) {
      const Animation anim = gltf_animation(scene);
      FUZZ_CHECK(anim.frames.rows() == static_cast<Eigen::Index>(frames));
    }
  });
}

}  // namespace hanimface::fuzz
