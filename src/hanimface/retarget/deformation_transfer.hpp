#pragma once
/// \file Deformation transfer (Sumner and Popović, "Deformation transfer for triangle meshes",
/// SIGGRAPH 2004): the deformation gradient of each source triangle is applied to the target
/// triangles that correspond to it, and the target's vertices are solved for in the least-squares
/// sense. It is the anchor a user would pick for carrying a shape between faces, and the baseline
/// docs/retarget.md measures the retarget against.
///
/// Each triangle (v1, v2, v3) gets a fourth vertex v4 = v1 + n / sqrt(|n|), n = (v2 - v1) x (v3 - v1),
/// so that its frame [v2 - v1, v3 - v1, v4 - v1] is invertible. The source gradient of a shape is
/// Q = Ṽ V^-1 (Ṽ: the deformed frame). The target's deformed vertices, and one fourth vertex per
/// target triangle, minimise sum_t |T_t - R Q_c(t) R^T|_F^2, where T_t is the target triangle's
/// gradient (linear in the unknowns), c(t) its source triangle and R the rotation from the source's
/// frame to the target's. Target triangles without a source triangle keep the identity. The
/// solution is fixed in space by soft anchors on the target vertices whose source correspondent
/// does not move in the shape (and a tiny pull of every vertex to its rest position, so that a
/// shape that moves everything still has one solution).

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <memory>
#include <vector>

namespace hanimface {

struct DeformationTransferOptions {
  /// Weight of an anchor (a target vertex whose source correspondent moves less than
  /// `static_fraction` of the shape's largest source displacement), relative to a gradient term of
  /// a triangle of mean edge length.
  double anchor_weight = 1.0;
  double static_fraction = 0.01;
  /// Pull of every vertex to its rest position, relative to the same scale.
  double regularisation = 1e-6;
};

/// The part of deformation transfer that does not depend on the shape: the target's frames and
/// the map from target triangles to source triangles.
class DeformationTransfer {
 public:
  /// `source_triangle`: per target triangle (#F_target), the index of its source triangle in
  /// `source_F`, or -1. `rotation` maps source directions to target directions. `anchor_source`:
  /// per target vertex, a source vertex whose displacement decides whether it is anchored (-1: never).
  /// Error when the sizes disagree or an index is out of range.
  DeformationTransfer(const Eigen::MatrixXd& target_V, const Eigen::MatrixXi& target_F, const Eigen::MatrixXd& source_V,
                      const Eigen::MatrixXi& source_F, std::vector<int> source_triangle, std::vector<int> anchor_source,
                      const Eigen::Matrix3d& rotation, const DeformationTransferOptions& options = {});
  ~DeformationTransfer();
  DeformationTransfer(DeformationTransfer&&) noexcept;
  DeformationTransfer& operator=(DeformationTransfer&&) noexcept;

  /// Target displacements (#V_target by 3) for the source shape `source_delta` (#V_source by 3,
  /// displacements from source_V).
  Eigen::MatrixXd transfer(const Eigen::MatrixXd& source_delta) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hanimface
