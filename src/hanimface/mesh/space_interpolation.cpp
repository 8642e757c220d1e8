#include "hanimface/mesh/space_interpolation.hpp"

#include "hanimface/core/error.hpp"

#include <Eigen/LU>

#include <fmt/format.h>

#include <cmath>

namespace hanimface {

namespace {

double kernel(RbfKernel k, double r) {
  if (k == RbfKernel::Biharmonic) return r;
  return r > 0 ? r * r * std::log(r) : 0.0;
}

}  // namespace

void RbfInterpolator::fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const RbfOptions& o) {
  for (size_t i = 0; i < features.size(); ++i)
    if (features[i] < 0 || features[i] >= rest.rows())
      throw Error(fmt::format("RBF: feature point {} is vertex {}, outside the mesh's {} vertices", i, features[i], rest.rows()));
  const Eigen::Index K = static_cast<Eigen::Index>(features.size());
  if (K < 4) throw Error(fmt::format("RBF: {} feature points, the affine part needs at least 4", K));
  Eigen::MatrixXd c(K, 3);
  for (Eigen::Index k = 0; k < K; ++k) c.row(k) = rest.row(features[k]);
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(K + 4, K + 4);
  for (Eigen::Index i = 0; i < K; ++i) {
    for (Eigen::Index j = 0; j < K; ++j) M(i, j) = kernel(o.kernel, (c.row(i) - c.row(j)).norm());
    M(i, i) += o.smoothing;
    M(i, K) = M(K, i) = 1.0;
    for (int d = 0; d < 3; ++d) M(i, K + 1 + d) = M(K + 1 + d, i) = c(i, d);
  }
  Eigen::FullPivLU<Eigen::MatrixXd> lu(M);
  if (!lu.isInvertible())
    throw Error(
        fmt::format("RBF: the {} feature points' rest positions make a singular system (coincident "
                    "points, or all in one plane)",
                    K));
  // Only the right-hand side's first K rows are non-zero, so the first K columns of M^-1 suffice.
  const Eigen::MatrixXd Minv = lu.inverse().leftCols(K);
  B_.resize(rest.rows(), K);
  Eigen::RowVectorXd row(K + 4);
  for (Eigen::Index v = 0; v < rest.rows(); ++v) {
    for (Eigen::Index k = 0; k < K; ++k) row[k] = kernel(o.kernel, (rest.row(v) - c.row(k)).norm());
    row[K] = 1.0;
    for (int d = 0; d < 3; ++d) row[K + 1 + d] = rest(v, d);
    B_.row(v) = (row * Minv).cast<float>();
  }
}

MatrixXfR RbfInterpolator::predict(const MatrixXfR& X) const {
  const Eigen::Index K = B_.cols();
  if (X.cols() != 3 * K) throw Error(fmt::format("RBF: {} feature columns, expected {} (3 per feature point)", X.cols(), 3 * K));
  return apply_point_operator(B_, X);
}

MatrixXfR apply_point_operator(const Eigen::MatrixXf& B, const MatrixXfR& X) {
  const Eigen::Index K = B.cols(), V = B.rows();
  MatrixXfR Y(X.rows(), 3 * V);
  for (Eigen::Index f = 0; f < X.rows(); ++f) {
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>> xf(X.row(f).data(), K, 3);
    Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>> yf(Y.row(f).data(), V, 3);
    yf.noalias() = B * xf;
  }
  return Y;
}

}  // namespace hanimface
