#pragma once
/// \file A blendshape set (neutral mesh plus named shape deltas) and weight curves that drive it.

#include "hanimface/mesh/mesh.hpp"

#include <string>
#include <vector>

namespace hanimface {

/// Named expression shapes of one topology: shape s moves vertex v by deltas.row(s)[3v..3v+2].
struct BlendshapeSet {
  Mesh neutral;
  std::vector<std::string> names;  ///< #shapes
  MatrixXfR deltas;                ///< #shapes by 3#V, shape minus neutral
  int num_shapes() const { return static_cast<int>(names.size()); }
  /// Index of a shape by name, -1 when absent.
  int find(const std::string& name) const;
};

/// Weights over time: W(k, s) is the weight of shape names[s] at frame k.
struct WeightCurves {
  std::vector<std::string> names;  ///< #shapes named by the curves
  MatrixXfR W;                     ///< #frames by #shapes
  std::vector<double> times;       ///< #frames, seconds
  double fps = 30.0;
};

/// frames(k) = neutral + sum_s W(k,s) * delta_s for every frame of the curves. Curve names must
/// all be shapes of the set (Error naming the first unknown one); shapes without a curve stay at 0.
Animation evaluate_blendshapes(const BlendshapeSet& set, const WeightCurves& curves);

/// One frame per shape at weight 1 (the shape itself), frame names = shape names.
Animation shapes_as_frames(const BlendshapeSet& set);

}  // namespace hanimface
