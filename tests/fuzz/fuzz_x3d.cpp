// X3D H-Anim import: accepted humanoids give a consistent welded mesh, labels in range, finite
// expressions and curves, and maps between the unwelded and welded vertices.
#include "fuzz_support.hpp"

#include "hanimface/hanim/x3d_import.hpp"

using namespace hanimface;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  fuzz::with_input_file(data, size, "in.x3d", [](const std::filesystem::path& path) {
    const X3dImport x = import_x3d(path);
    fuzz::check_mesh(x.mesh);
    const int nv = x.mesh.num_vertices();
    FUZZ_CHECK(x.labels.size() == nv);
    for (Eigen::Index v = 0; v < x.labels.size(); ++v)
      FUZZ_CHECK(x.labels[v] >= -1 && x.labels[v] < static_cast<int>(x.region_names.size()));
    for (Eigen::Index v = 0; v < x.unwelded_to_welded.size(); ++v)
      FUZZ_CHECK(x.unwelded_to_welded[v] >= 0 && x.unwelded_to_welded[v] < nv);
    for (const X3dSite& s : x.sites) {
      FUZZ_CHECK(s.position.allFinite());
      FUZZ_CHECK(s.vertex >= -1 && s.vertex < nv);
    }
    FUZZ_CHECK(x.expressions.deltas.rows() == x.expressions.num_shapes());
    FUZZ_CHECK(x.expressions.deltas.rows() == 0 || x.expressions.deltas.cols() == 3 * nv);
    FUZZ_CHECK(fuzz::all_finite(x.expressions.deltas));
    if (x.curves) fuzz::check_curves(*x.curves);
  });
  return 0;
}
