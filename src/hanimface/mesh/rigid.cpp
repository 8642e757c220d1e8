#include "hanimface/mesh/rigid.hpp"

#include "hanimface/core/error.hpp"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace hanimface {

RigidPose kabsch(const Eigen::MatrixXd& P, const Eigen::MatrixXd& Q) {
  if (P.rows() != Q.rows() || P.cols() != 3 || Q.cols() != 3 || P.rows() == 0)
    throw Error("kabsch: point sets must both be #N by 3 with N > 0");
  const Eigen::RowVector3d cp = P.colwise().mean(), cq = Q.colwise().mean();
  const Eigen::Matrix3d H = (P.rowwise() - cp).transpose() * (Q.rowwise() - cq);
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1.0;
  const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();
  RigidPose pose;
  pose.rotation = Eigen::Quaterniond(R).normalized();
  pose.translation = cq.transpose() - pose.rotation * cp.transpose();
  return pose;
}

RigidPose fit_rigid_pose(const Eigen::MatrixXd& rest, const ConstFrameMap& frame, const std::vector<int>& vertices) {
  Eigen::MatrixXd P(vertices.size(), 3), Q(vertices.size(), 3);
  for (size_t i = 0; i < vertices.size(); ++i) {
    P.row(static_cast<Eigen::Index>(i)) = rest.row(vertices[i]);
    Q.row(static_cast<Eigen::Index>(i)) = frame.row(vertices[i]).cast<double>();
  }
  return kabsch(P, Q);
}

std::vector<int> choose_rigid_vertices(const Eigen::MatrixXd& rest, const MatrixXfR& frames, const RigidVertexOptions& options) {
  const int n = static_cast<int>(rest.rows());
  std::vector<int> chosen(n);
  std::iota(chosen.begin(), chosen.end(), 0);
  if (frames.rows() == 0 || n <= options.min_vertices) return chosen;
  for (int round = 0; round < options.rounds; ++round) {
    // Trim gradually (all -> fraction, geometrically): a first fit on every vertex is pulled by the
    // expression, so one hard cut keeps moving vertices that happened to fit that first pose.
    const double share = std::pow(options.fraction, static_cast<double>(round + 1) / options.rounds);
    const int keep = std::min(n, std::max(options.min_vertices, static_cast<int>(share * n)));
    Eigen::VectorXd residual = Eigen::VectorXd::Zero(n);
    for (int k = 0; k < frames.rows(); ++k) {
      const ConstFrameMap f(frames.row(k).data(), n, 3);
      const RigidPose pose = fit_rigid_pose(rest, f, chosen);
      for (int v = 0; v < n; ++v)
        residual[v] += (pose.apply(rest.row(v).transpose()) - f.row(v).transpose().cast<double>()).squaredNorm();
    }
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    // Ties (many exactly still vertices) break by index: the same frames give the same set.
    std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return residual[a] < residual[b]; });
    chosen.assign(order.begin(), order.begin() + keep);
    std::sort(chosen.begin(), chosen.end());
  }
  return chosen;
}

int first_moving_pose(const std::vector<RigidPose>& poses, double diagonal) {
  for (size_t k = 0; k < poses.size(); ++k)
    if (poses[k].rotation.angularDistance(Eigen::Quaterniond::Identity()) > 1e-6 || poses[k].translation.norm() > 1e-6 * diagonal)
      return static_cast<int>(k);
  return -1;
}

}  // namespace hanimface
