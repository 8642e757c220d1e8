#pragma once
/// \file Decoding from the feature points a tracker sees. A camera never sees the teeth, the tongue,
/// the mouth's lining, the ears or the back of the head, so tracks may give only some of a model's
/// feature points. The missing points' displacements are filled from the observed ones before the
/// decode, by one linear map per set of observed points:
///   dr_M = B_M^T c + R (dr_O - B_O^T c),   c = (B_O B_O^T + s I)^-1 B_O dr_O,
/// where B (FaceModel::feature_motion) holds the principal directions of the training frames'
/// feature displacements scaled by their RMS, so that B_M^T c is the conditional mean of the
/// missing points given the observed ones under the training's second moment with noise s (what
/// training taught), and R interpolates what training cannot explain (the residual on the observed points)
/// from the observed points' rest positions by a radial basis (phi = r, constant term): geometry,
/// where training has nothing. Without training B is empty and the fill is the interpolation alone.

#include "hanimface/expression/codec.hpp"

#include <Eigen/Core>

#include <vector>

namespace hanimface {

/// B for fit_face_model: X (#F by 3#K) the training frames' feature displacements in the head frame.
/// Rows: the right singular vectors of X / sqrt(#F) times their singular values, down to a
/// ten-thousandth of the largest (B^T B = X^T X / #F up to those: directions with under 1e-8 of
/// the energy are float noise and the rigid fit's, not motion).
Eigen::MatrixXf feature_motion_basis(const Eigen::MatrixXd& X);

/// W (q by p) = argmin |X W^T - Y|^2 + lambda |W - W0|^2 for samples X (n by p), Y (n by q) and a
/// prior W0 (q by p): ridge regression shrunk towards W0, so that directions the samples never
/// excite keep the prior (docs/method.md, "Design points"). Solved in the smaller form: p by p, or n by n through
/// (X^T X + lambda I)^-1 X^T = X^T (X X^T + lambda I)^-1. The fill below is this with X the
/// observed points' columns of B, Y the missing ones', W0 the interpolation and lambda = s; the
/// tracker's fill (tracking/tracker_fill.hpp) with training frames as the samples.
Eigen::MatrixXd ridge_towards(const Eigen::MatrixXd& X, const Eigen::MatrixXd& Y, const Eigen::MatrixXd& W0, double lambda);

struct FillOptions {
  /// Noise variance s of the observed coordinates relative to their mean training second moment: the
  /// ridge that keeps the fill bounded where the observed points barely see a training direction.
  double noise = 1e-3;
  /// Absolute floor of s, as a fraction of the rest bounding-box diagonal (s >= (floor diag)^2).
  double floor = 1e-4;
};

/// The fill as a matrix: coordinates of the missing points (3#missing) from those of the observed
/// points (3#observed), the points in ascending order.
struct MissingPointsMap {
  std::vector<int> observed, missing;
  Eigen::MatrixXd P;  ///< 3#missing by 3#observed
};

/// `observed`: #K flags. Throws Error when no point is observed or the size is not #K.
MissingPointsMap missing_points_map(const FaceModel& model, const std::vector<char>& observed, const FillOptions& options = {});

/// Overwrites the missing points' columns of dr (#F by 3#K) with the fill from the observed ones.
void fill_missing_points(const FaceModel& model, const std::vector<char>& observed, MatrixXfR& dr,
                         const FillOptions& options = {});

}  // namespace hanimface
