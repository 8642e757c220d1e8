#pragma once
/// \file Interpolation over the surface instead of through space: the smoothest displacement
/// field (least biharmonic energy, cotangent Laplacian) that takes given values at chosen vertices.
/// Unlike a Euclidean RBF it does not couple points that are near in space but far apart on the
/// surface (upper and lower lip across the mouth opening, the eyelids, the teeth and the gums).

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <vector>

namespace hanimface {

struct SurfaceInterpolationOptions {
  /// Cotangents are clamped to +-this, so sliver triangles do not dominate the Laplacian.
  double max_cotangent = 1e3;
};

/// W (#V by K): vertex v's value is sum_k W(v, k) f_k for values f_k at `anchors[k]`. W minimises
/// the discrete biharmonic energy u^T L^T M^-1 L u of every column (L cotangent Laplacian of the
/// triangles, M lumped barycentric areas) with u(anchors[j]) = [j == k]. Rows sum to one (constants
/// are reproduced) on every connected component holding an anchor; vertices of components without
/// one get zero rows (they do not move). Throws Error on an anchor out of range or given twice.
Eigen::MatrixXf surface_biharmonic_weights(const Mesh& mesh, const std::vector<int>& anchors,
                                           const SurfaceInterpolationOptions& options = {});

}  // namespace hanimface
