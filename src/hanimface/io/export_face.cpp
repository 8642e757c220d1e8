#include "hanimface/io/export_face.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace hanimface {

ExportFace export_face_of_shapes(BlendshapeSet shapes, std::optional<WeightCurves> curves) {
  ExportFace f;
  f.mesh = shapes.neutral;
  f.expressions = std::move(shapes);
  f.curves = std::move(curves);
  return f;
}

WeightCurves each_shape_in_turn(const BlendshapeSet& set, double fps) {
  WeightCurves c;
  c.names = set.names;
  c.fps = fps;
  const int per_shape = std::max(2, static_cast<int>(std::lround(fps)));
  const int frames = per_shape * set.num_shapes() + 1;
  c.W = MatrixXfR::Zero(frames, set.num_shapes());
  for (int k = 0; k < frames; ++k) {
    c.times.push_back(k / fps);
    const int s = k / per_shape;
    if (s >= set.num_shapes()) continue;
    const double u = static_cast<double>(k % per_shape) / per_shape;
    c.W(k, s) = static_cast<float>(u < 0.5 ? 2.0 * u : 2.0 - 2.0 * u);
  }
  return c;
}

std::pair<BlendshapeSet, WeightCurves> frames_as_shapes(const Animation& anim, const Mesh& mesh) {
  BlendshapeSet set;
  set.neutral = mesh;
  const int nf = anim.num_frames(), nv = anim.num_vertices();
  set.deltas.resize(nf, 3 * nv);
  WeightCurves c;
  c.fps = anim.fps;
  c.W = MatrixXfR::Zero(nf, nf);
  for (int k = 0; k < nf; ++k) {
    set.names.push_back(fmt::format("frame_{:04d}", k));
    for (int v = 0; v < nv; ++v)
      for (int j = 0; j < 3; ++j) set.deltas(k, 3 * v + j) = anim.frames(k, 3 * v + j) - static_cast<float>(anim.rest(v, j));
    c.times.push_back((anim.start_frame + k * anim.frame_step) / anim.fps);
    c.W(k, k) = 1.0f;
  }
  c.names = set.names;
  return {std::move(set), std::move(c)};
}

}  // namespace hanimface
