#pragma once
/// \file Interpolation of feature-point displacements through space: per-point operators (each
/// vertex moves by a fixed combination of the feature points' displacements, the same for x, y
/// and z) and the radial basis function interpolant that gives one. The region codec uses the RBF
/// as the prior of the mouth's lining (expression/jaw.hpp), the evaluation as a baseline.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <vector>

namespace hanimface {

/// Vertex displacements of a per-point operator B (#V by K: vertex v moves by sum_k B(v,k) times
/// feature k's displacement, the same for x, y and z): #F by 3K in, #F by 3#V out.
MatrixXfR apply_point_operator(const Eigen::MatrixXf& B, const MatrixXfR& feature_displacements);

enum class RbfKernel {
  Biharmonic,  ///< phi(r) = r, the biharmonic spline in 3D
  ThinPlate,   ///< phi(r) = r^2 log r
};

struct RbfOptions {
  RbfKernel kernel = RbfKernel::Biharmonic;
  /// Added to the kernel matrix's diagonal, in the kernel's units; 0 interpolates exactly.
  double smoothing = 0.0;
};

/// RBF interpolation of K feature displacements over the rest positions, with an affine part:
/// d(x) = sum_k w_k phi(|x - c_k|) + a0 + A x, with sum w_k = 0 and sum w_k c_k = 0, per axis.
/// The (K+4) system is solved once; since d is linear in the feature displacements, fit() folds
/// the solve into a #V by K matrix B and decoding one frame is one product B (K by 3).
/// Reproduces affine displacement fields exactly and interpolates at the centres.
class RbfInterpolator {
 public:
  /// Centres = rest positions of `features` (rest #V by 3). Error with fewer than 4 feature
  /// points, an index out of range, or centres that are coincident or all in one plane (the
  /// system is then singular).
  void fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const RbfOptions& options = {});
  /// #F by 3K feature displacements to #F by 3#V vertex displacements.
  MatrixXfR predict(const MatrixXfR& feature_displacements) const;
  /// #V by K: vertex v moves by sum_k B(v,k) times feature k's displacement.
  const Eigen::MatrixXf& operator_matrix() const { return B_; }
  int num_features() const { return static_cast<int>(B_.cols()); }

 private:
  Eigen::MatrixXf B_;
};

/// The same interpolant for given values at arbitrary centres: a field through space, such as a
/// warp of one face onto another (its values the offsets at corresponding points).
class RbfField {
 public:
  /// Centres #K by 3, values #K by D. `smoothing`, when given, is each centre's diagonal term
  /// instead of options.smoothing: a soft centre is approximated, not interpolated. Error as for
  /// RbfInterpolator::fit, or when the counts differ.
  void fit(const Eigen::MatrixXd& centres, const Eigen::MatrixXd& values, const RbfOptions& options = {},
           const Eigen::VectorXd* smoothing = nullptr);
  /// The field at the rows of X (#X by 3): #X by D.
  Eigen::MatrixXd operator()(const Eigen::MatrixXd& X) const;
  bool empty() const { return centres_.rows() == 0; }

 private:
  Eigen::MatrixXd centres_, coefficients_;
  RbfKernel kernel_ = RbfKernel::Biharmonic;
};

}  // namespace hanimface
