#include "hanimface/expression/missing_points.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/space_interpolation.hpp"

#include <fmt/format.h>
#include <Eigen/Cholesky>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>

namespace hanimface {

Eigen::MatrixXf feature_motion_basis(const Eigen::MatrixXd& X) {
  if (X.rows() == 0 || X.cols() == 0) return Eigen::MatrixXf(0, X.cols());
  // The thin SVD of the #F by 3K frames (a few hundred columns at LOE 3): exact, and cheap next to
  // the region fit.
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(X / std::sqrt(static_cast<double>(X.rows())), Eigen::ComputeThinV);
  const Eigen::VectorXd& s = svd.singularValues();
  if (s.size() == 0 || !(s[0] > 0.0)) return Eigen::MatrixXf(0, X.cols());
  Eigen::Index m = 0;
  while (m < s.size() && s[m] > 1e-4 * s[0]) ++m;
  return (s.head(m).asDiagonal() * svd.matrixV().leftCols(m).transpose()).cast<float>();
}

Eigen::MatrixXd ridge_towards(const Eigen::MatrixXd& X, const Eigen::MatrixXd& Y, const Eigen::MatrixXd& W0, double lambda) {
  if (X.rows() != Y.rows() || W0.rows() != Y.cols() || W0.cols() != X.cols())
    throw Error(fmt::format("ridge: samples {} by {} and {} by {}, prior {} by {}", X.rows(), X.cols(), Y.rows(), Y.cols(),
                            W0.rows(), W0.cols()));
  const Eigen::MatrixXd E = Y - X * W0.transpose();  // what the prior misses on the samples
  if (X.rows() < X.cols()) {
    Eigen::MatrixXd K = X * X.transpose();
    K.diagonal().array() += lambda;
    return W0 + E.transpose() * K.ldlt().solve(X);
  }
  Eigen::MatrixXd G = X.transpose() * X;
  G.diagonal().array() += lambda;
  return W0 + G.ldlt().solve(X.transpose() * E).transpose();
}

MissingPointsMap missing_points_map(const FaceModel& model, const std::vector<char>& observed, const FillOptions& options) {
  const int K = model.num_features();
  if (static_cast<int>(observed.size()) != K)
    throw Error(fmt::format("decode: {} observed-point flags for a model of {} feature points", observed.size(), K));
  MissingPointsMap map;
  for (int k = 0; k < K; ++k) (observed[static_cast<size_t>(k)] ? map.observed : map.missing).push_back(k);
  const int no = static_cast<int>(map.observed.size()), nm = static_cast<int>(map.missing.size());
  if (no == 0) throw Error("decode: the tracks observe none of the model's feature points");
  map.P.setZero(3 * nm, 3 * no);
  if (nm == 0) return map;

  // Geometry: the observed points' rest positions interpolated onto the missing ones (one weight per
  // pair, the same for x, y and z).
  Eigen::MatrixXd centres(K, 3);
  for (int k = 0; k < K; ++k) centres.row(k) = model.mesh.V.row(model.feature_vertices[static_cast<size_t>(k)]);
  RbfInterpolator rbf;
  try {
    rbf.fit(centres, map.observed);
  } catch (const Error& e) {
    throw Error(
        fmt::format("decode: the {} observed feature points cannot carry the missing ones ({}); observe at "
                    "least 4 points that are not all in one plane",
                    no, e.what()));
  }
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(3 * nm, 3 * no);
  for (int i = 0; i < nm; ++i)
    for (int j = 0; j < no; ++j)
      R.block(3 * i, 3 * j, 3, 3).diagonal().setConstant(rbf.operator_matrix()(map.missing[static_cast<size_t>(i)], j));

  const Eigen::MatrixXd B = model.feature_motion.cast<double>();
  if (B.rows() == 0 || B.cols() != 3 * K) {
    map.P = R;
    return map;
  }
  Eigen::MatrixXd Bo(B.rows(), 3 * no), Bm(B.rows(), 3 * nm);
  for (int j = 0; j < no; ++j) Bo.middleCols(3 * j, 3) = B.middleCols(3 * map.observed[static_cast<size_t>(j)], 3);
  for (int i = 0; i < nm; ++i) Bm.middleCols(3 * i, 3) = B.middleCols(3 * map.missing[static_cast<size_t>(i)], 3);
  const double diag = bounding_box(model.mesh.V).diagonal();
  const double s = std::max(options.noise * Bo.squaredNorm() / (3.0 * no), std::pow(options.floor * diag, 2));
  // dr_M = Bm^T c + R (dr_O - Bo^T c), c = (Bo Bo^T + s I)^-1 Bo dr_O: the ridge towards R.
  map.P = ridge_towards(Bo, Bm, R, s);
  return map;
}

void fill_missing_points(const FaceModel& model, const std::vector<char>& observed, MatrixXfR& dr, const FillOptions& options) {
  const MissingPointsMap map = missing_points_map(model, observed, options);
  if (map.missing.empty()) return;
  const int no = static_cast<int>(map.observed.size()), nm = static_cast<int>(map.missing.size());
  Eigen::MatrixXd o(dr.rows(), 3 * no);
  for (int j = 0; j < no; ++j) o.middleCols(3 * j, 3) = dr.middleCols(3 * map.observed[static_cast<size_t>(j)], 3).cast<double>();
  const Eigen::MatrixXd m = o * map.P.transpose();
  for (int i = 0; i < nm; ++i) dr.middleCols(3 * map.missing[static_cast<size_t>(i)], 3) = m.middleCols(3 * i, 3).cast<float>();
}

}  // namespace hanimface
