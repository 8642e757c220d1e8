#include "hanimface/mesh/blendshapes.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>

#include <algorithm>

namespace hanimface {

int BlendshapeSet::find(const std::string& name) const {
  auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}

Animation evaluate_blendshapes(const BlendshapeSet& set, const WeightCurves& curves) {
  const Eigen::Index nf = curves.W.rows();
  // Map curve columns to shape rows once, then one dense product evaluates every frame.
  MatrixXfR W = MatrixXfR::Zero(nf, set.num_shapes());
  for (size_t c = 0; c < curves.names.size(); ++c) {
    const int s = set.find(curves.names[c]);
    if (s < 0) throw Error(fmt::format("weight curve '{}' names no shape of the blendshape set", curves.names[c]));
    W.col(s) += curves.W.col(static_cast<Eigen::Index>(c));
  }
  Animation anim;
  anim.rest = set.neutral.V;
  anim.fps = curves.fps;
  anim.shape_names = set.names;
  anim.weights = W;
  Eigen::RowVectorXf rest(set.neutral.V.rows() * 3);
  for (Eigen::Index v = 0; v < set.neutral.V.rows(); ++v)
    for (int c = 0; c < 3; ++c) rest[v * 3 + c] = static_cast<float>(set.neutral.V(v, c));
  anim.frames = (W * set.deltas).rowwise() + rest;
  return anim;
}

Animation shapes_as_frames(const BlendshapeSet& set) {
  WeightCurves curves;
  curves.names = set.names;
  curves.W = MatrixXfR::Identity(set.num_shapes(), set.num_shapes());
  curves.fps = 1.0;
  Animation anim = evaluate_blendshapes(set, curves);
  anim.frame_names = set.names;
  return anim;
}

}  // namespace hanimface
