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

namespace {

// The (K+4) system of centres `c` (#K by 3): kernel values, the smoothing on the diagonal, the
// affine part and its side conditions; Error when singular.
Eigen::FullPivLU<Eigen::MatrixXd> rbf_system(const Eigen::MatrixXd& c, const RbfOptions& o, const Eigen::VectorXd* smoothing) {
  const Eigen::Index K = c.rows();
  if (K < 4) throw Error(fmt::format("RBF: {} feature points, the affine part needs at least 4", K));
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(K + 4, K + 4);
  for (Eigen::Index i = 0; i < K; ++i) {
    for (Eigen::Index j = 0; j < K; ++j) M(i, j) = kernel(o.kernel, (c.row(i) - c.row(j)).norm());
    M(i, i) += smoothing ? (*smoothing)[i] : o.smoothing;
    M(i, K) = M(K, i) = 1.0;
    for (int d = 0; d < 3; ++d) M(i, K + 1 + d) = M(K + 1 + d, i) = c(i, d);
  }
  Eigen::FullPivLU<Eigen::MatrixXd> lu(M);
  if (!lu.isInvertible())
    throw Error(
        fmt::format("RBF: the {} feature points' rest positions make a singular system (coincident "
                    "points, or all in one plane)",
                    K));
  return lu;
}

// Kernel values against the centres, then 1, x, y, z: one row of the interpolant at x.
void rbf_row(RbfKernel k, const Eigen::MatrixXd& c, const Eigen::RowVector3d& x, Eigen::RowVectorXd& row) {
  const Eigen::Index K = c.rows();
  for (Eigen::Index i = 0; i < K; ++i) row[i] = kernel(k, (x - c.row(i)).norm());
  row[K] = 1.0;
  for (int d = 0; d < 3; ++d) row[K + 1 + d] = x[d];
}

}  // namespace

void RbfInterpolator::fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const RbfOptions& o) {
  for (size_t i = 0; i < features.size(); ++i)
    if (features[i] < 0 || features[i] >= rest.rows())
      throw Error(fmt::format("RBF: feature point {} is vertex {}, outside the mesh's {} vertices", i, features[i], rest.rows()));
  const Eigen::Index K = static_cast<Eigen::Index>(features.size());
  Eigen::MatrixXd c(K, 3);
  for (Eigen::Index k = 0; k < K; ++k) c.row(k) = rest.row(features[static_cast<size_t>(k)]);
  const Eigen::FullPivLU<Eigen::MatrixXd> lu = rbf_system(c, o, nullptr);
  // Only the right-hand side's first K rows are non-zero, so the first K columns of M^-1 suffice.
  const Eigen::MatrixXd Minv = lu.inverse().leftCols(K);
  B_.resize(rest.rows(), K);
  Eigen::RowVectorXd row(K + 4);
  for (Eigen::Index v = 0; v < rest.rows(); ++v) {
    rbf_row(o.kernel, c, rest.row(v), row);
    B_.row(v) = (row * Minv).cast<float>();
  }
}

void RbfField::fit(const Eigen::MatrixXd& centres, const Eigen::MatrixXd& values, const RbfOptions& options,
                   const Eigen::VectorXd* smoothing) {
  if (values.rows() != centres.rows() || centres.cols() != 3)
    throw Error(fmt::format("RBF: {} values for {} centres", values.rows(), centres.rows()));
  if (smoothing && smoothing->size() != centres.rows())
    throw Error(fmt::format("RBF: {} smoothing terms for {} centres", smoothing->size(), centres.rows()));
  const Eigen::Index K = centres.rows();
  const Eigen::FullPivLU<Eigen::MatrixXd> lu = rbf_system(centres, options, smoothing);
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(K + 4, values.cols());
  rhs.topRows(K) = values;
  coefficients_ = lu.solve(rhs);
  centres_ = centres;
  kernel_ = options.kernel;
}

Eigen::MatrixXd RbfField::operator()(const Eigen::MatrixXd& X) const {
  const Eigen::Index K = centres_.rows();
  Eigen::MatrixXd out(X.rows(), coefficients_.cols());
  Eigen::RowVectorXd row(K + 4);
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    rbf_row(kernel_, centres_, X.row(i), row);
    out.row(i) = row * coefficients_;
  }
  return out;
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
