#include "hanimface/retarget/deformation_transfer.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <cmath>
#include <optional>

namespace hanimface {

namespace {

// The frame [v2 - v1, v3 - v1, v4 - v1] of a triangle, or nothing for a degenerate one.
std::optional<Eigen::Matrix3d> triangle_frame(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double len = n.norm();
  if (!(len > 0.0) || !std::isfinite(len)) return std::nullopt;
  Eigen::Matrix3d F;
  F.col(0) = b - a;
  F.col(1) = c - a;
  F.col(2) = n / std::sqrt(len);
  if (!(std::abs(F.determinant()) > 1e-300)) return std::nullopt;
  return F;
}

}  // namespace

struct DeformationTransfer::Impl {
  Eigen::MatrixXd target_V, source_V;
  Eigen::MatrixXi target_F, source_F;
  std::vector<int> source_triangle, anchor_source;
  Eigen::Matrix3d rotation;
  DeformationTransferOptions options;
  std::vector<Eigen::Matrix3d> inverse_frames;  // per target triangle; zero for degenerate ones
  std::vector<char> usable;                     // per target triangle
  std::vector<std::optional<Eigen::Matrix3d>> source_frames;
  Eigen::SparseMatrix<double> AtA;  // the gradient terms, (#V + #F) squared
  Eigen::SparseMatrix<double> A;    // 3 rows per usable target triangle
  Eigen::MatrixXd rest;             // (#V + #F) by 3: vertices, then the fourth vertices
  double scale = 1.0;               // 1 / mean edge length squared: positions against gradients
};

DeformationTransfer::DeformationTransfer(const Eigen::MatrixXd& target_V, const Eigen::MatrixXi& target_F,
                                         const Eigen::MatrixXd& source_V, const Eigen::MatrixXi& source_F,
                                         std::vector<int> source_triangle, std::vector<int> anchor_source,
                                         const Eigen::Matrix3d& rotation, const DeformationTransferOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  const int nv = static_cast<int>(target_V.rows()), nt = static_cast<int>(target_F.rows());
  if (static_cast<int>(source_triangle.size()) != nt)
    throw Error(fmt::format("deformation transfer: {} source triangles for {} target triangles", source_triangle.size(), nt));
  if (static_cast<int>(anchor_source.size()) != nv)
    throw Error(fmt::format("deformation transfer: {} anchor vertices for {} target vertices", anchor_source.size(), nv));
  for (int s : source_triangle)
    if (s < -1 || s >= source_F.rows()) throw Error(fmt::format("deformation transfer: source triangle {} out of range", s));
  for (int s : anchor_source)
    if (s < -1 || s >= source_V.rows()) throw Error(fmt::format("deformation transfer: source vertex {} out of range", s));
  for (Eigen::Index i = 0; i < target_F.size(); ++i)
    if (target_F.data()[i] < 0 || target_F.data()[i] >= nv) throw Error("deformation transfer: a target corner is out of range");
  for (Eigen::Index i = 0; i < source_F.size(); ++i)
    if (source_F.data()[i] < 0 || source_F.data()[i] >= source_V.rows())
      throw Error("deformation transfer: a source corner is out of range");
  m.target_V = target_V;
  m.source_V = source_V;
  m.target_F = target_F;
  m.source_F = source_F;
  m.source_triangle = std::move(source_triangle);
  m.anchor_source = std::move(anchor_source);
  m.rotation = rotation;
  m.options = options;

  m.rest.resize(nv + nt, 3);
  m.rest.topRows(nv) = target_V;
  m.inverse_frames.assign(static_cast<size_t>(nt), Eigen::Matrix3d::Zero());
  m.usable.assign(static_cast<size_t>(nt), 0);
  double edge_sum = 0.0;
  std::vector<Eigen::Triplet<double>> rows;
  int r = 0;
  for (int t = 0; t < nt; ++t) {
    const Eigen::Vector3d a = target_V.row(target_F(t, 0)), b = target_V.row(target_F(t, 1)), c = target_V.row(target_F(t, 2));
    edge_sum += (b - a).norm() + (c - b).norm() + (a - c).norm();
    const auto frame = triangle_frame(a, b, c);
    const Eigen::Vector3d fourth = frame ? Eigen::Vector3d(a + frame->col(2)) : a;
    m.rest.row(nv + t) = fourth.transpose();
    if (!frame) continue;
    const Eigen::Matrix3d W = frame->inverse();
    m.inverse_frames[static_cast<size_t>(t)] = W;
    m.usable[static_cast<size_t>(t)] = 1;
    // Row k of T = [x_b - x_a, x_c - x_a, x_d - x_a] W, per coordinate: x_b W(0,k) + x_c W(1,k)
    // + x_d W(2,k) - x_a (W(0,k) + W(1,k) + W(2,k)).
    const int cols[4] = {target_F(t, 0), target_F(t, 1), target_F(t, 2), nv + t};
    for (int k = 0; k < 3; ++k, ++r) {
      rows.emplace_back(r, cols[0], -(W(0, k) + W(1, k) + W(2, k)));
      rows.emplace_back(r, cols[1], W(0, k));
      rows.emplace_back(r, cols[2], W(1, k));
      rows.emplace_back(r, cols[3], W(2, k));
    }
  }
  const double mean_edge = nt > 0 ? edge_sum / (3.0 * nt) : 1.0;
  m.scale = mean_edge > 0.0 ? 1.0 / (mean_edge * mean_edge) : 1.0;
  m.A.resize(r, nv + nt);
  m.A.setFromTriplets(rows.begin(), rows.end());
  m.AtA = m.A.transpose() * m.A;

  m.source_frames.resize(static_cast<size_t>(source_F.rows()));
  for (Eigen::Index t = 0; t < source_F.rows(); ++t)
    m.source_frames[static_cast<size_t>(t)] =
        triangle_frame(source_V.row(source_F(t, 0)), source_V.row(source_F(t, 1)), source_V.row(source_F(t, 2)));
}

DeformationTransfer::~DeformationTransfer() = default;
DeformationTransfer::DeformationTransfer(DeformationTransfer&&) noexcept = default;
DeformationTransfer& DeformationTransfer::operator=(DeformationTransfer&&) noexcept = default;

Eigen::MatrixXd DeformationTransfer::transfer(const Eigen::MatrixXd& source_delta) const {
  const Impl& m = *impl_;
  const int nv = static_cast<int>(m.target_V.rows()), nt = static_cast<int>(m.target_F.rows());
  if (source_delta.rows() != m.source_V.rows() || source_delta.cols() != 3)
    throw Error(fmt::format("deformation transfer: a shape of {} by {} for a source of {} vertices", source_delta.rows(),
                            source_delta.cols(), m.source_V.rows()));
  const Eigen::MatrixXd moved = m.source_V + source_delta;
  // The target gradient each usable triangle should have: its source triangle's, in target axes.
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(m.A.rows(), 3);
  int r = 0;
  for (int t = 0; t < nt; ++t) {
    if (!m.usable[static_cast<size_t>(t)]) continue;
    Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
    const int s = m.source_triangle[static_cast<size_t>(t)];
    if (s >= 0 && m.source_frames[static_cast<size_t>(s)]) {
      const auto deformed = triangle_frame(moved.row(m.source_F(s, 0)), moved.row(m.source_F(s, 1)), moved.row(m.source_F(s, 2)));
      if (deformed) G = m.rotation * (*deformed * m.source_frames[static_cast<size_t>(s)]->inverse()) * m.rotation.transpose();
    }
    // Row j of G against the three rows of this triangle (one per column k of the gradient).
    for (int k = 0; k < 3; ++k, ++r) b.row(r) = G.col(k).transpose();
  }
  double largest = 0.0;
  for (Eigen::Index v = 0; v < source_delta.rows(); ++v) largest = std::max(largest, source_delta.row(v).norm());
  Eigen::VectorXd pull = Eigen::VectorXd::Constant(nv + nt, m.options.regularisation * m.scale);
  for (int v = 0; v < nv; ++v) {
    const int s = m.anchor_source[static_cast<size_t>(v)];
    if (s >= 0 && source_delta.row(s).norm() <= m.options.static_fraction * largest) pull[v] += m.options.anchor_weight * m.scale;
  }
  Eigen::SparseMatrix<double> M = m.AtA;
  for (int i = 0; i < nv + nt; ++i) M.coeffRef(i, i) += pull[i];
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(M);
  if (solver.info() != Eigen::Success) throw Error("deformation transfer: the least-squares system could not be factorised");
  const Eigen::MatrixXd rhs = m.A.transpose() * b + pull.asDiagonal() * m.rest;
  const Eigen::MatrixXd x = solver.solve(rhs);
  return x.topRows(nv) - m.target_V;
}

}  // namespace hanimface
