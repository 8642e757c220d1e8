#pragma once
/// \file Rigid head motion: the best rotation and translation between two point sets (Kabsch) and
/// the choice of the vertices that carry only rigid motion.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

namespace hanimface {

/// x_frame = rotation * x_rest + translation.
struct RigidPose {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Vector3d apply(const Eigen::Vector3d& x) const { return rotation * x + translation; }
  Eigen::Vector3d unapply(const Eigen::Vector3d& y) const { return rotation.conjugate() * (y - translation); }
  bool is_identity() const { return rotation.coeffs() == Eigen::Quaterniond::Identity().coeffs() && translation.isZero(); }
};

/// The first pose that is not the identity beyond rounding (a micro-radian, or a millionth of
/// `diagonal` in translation: Kabsch on still vertices gives the identity only to rounding), or -1.
int first_moving_pose(const std::vector<RigidPose>& poses, double diagonal);

/// The proper rotation and translation minimising sum_i |R p_i + t - q_i|^2 (Kabsch 1976, via an
/// SVD of the cross-covariance with the reflection removed). `P`, `Q` #N by 3, N >= 3 not collinear
/// for a unique answer (otherwise a valid but arbitrary minimiser).
RigidPose kabsch(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q);

/// Kabsch between the rest positions and one frame, on the listed vertices only.
RigidPose fit_rigid_pose(const Eigen::MatrixXd& rest, const ConstFrameMap& frame, const std::vector<int>& vertices);

struct RigidVertexOptions {
  double fraction = 0.2;  ///< share of the vertices kept (those moving least beyond rigid motion)
  int min_vertices = 16;
  int rounds = 6;  ///< alternations of per-frame Kabsch and re-selection, trimming each time
};

/// Vertices that follow the head rigidly in `frames` (#F by 3#V): start from all vertices, fit a
/// pose per frame, keep the `fraction` with the smallest RMS residual, refit on those, repeat.
/// The result is sorted.
std::vector<int> choose_rigid_vertices(const Eigen::MatrixXd& rest, const MatrixXfR& frames,
                                       const RigidVertexOptions& options = {});

}  // namespace hanimface
