#pragma once
/// \file Baselines the region codec is measured against (docs/method.md, "How it is measured"), each fitted on training
/// frames only and then applied to frames it never saw:
/// - feature-driven (they read only the feature vertices of a frame): global ridge regression from
///   feature displacements to all vertex displacements, and RBF interpolation of the feature
///   displacements over the rest positions (mesh/space_interpolation.hpp);
/// - compression codecs (they encode the full frame): global PCA and clustered PCA (Sattler,
///   Sarlette, Klein, SCA 2005), with the number of components chosen to meet a size budget.
///
/// Shapes in libigl notation: frames #F by 3#V (x0 y0 z0 x1 ...), feature displacements #F by 3K
/// for K feature vertices (x y z per feature point, in the order given).

#include "hanimface/mesh/mesh.hpp"
#include "hanimface/mesh/space_interpolation.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <vector>

namespace hanimface {

/// #F by 3K: frames at the feature vertices minus the rest positions there. Error on an index
/// outside the frames or a rest of another vertex count.
MatrixXfR feature_displacements(const MatrixXfR& frames, const Eigen::MatrixXd& rest, const std::vector<int>& features);

/// #F by 3#V: frames minus rest.
MatrixXfR frame_displacements(const MatrixXfR& frames, const Eigen::MatrixXd& rest);

/// #F by 3#V: displacements plus rest (in place).
void add_rest(MatrixXfR& displacements, const Eigen::MatrixXd& rest);

// ---------------------------------------------------------------------------------------------

/// What ridge regression falls back to in directions the training frames never excited.
enum class RidgePrior {
  Zero,  ///< plain ridge: unseen feature motion moves nothing
  Rbf,   ///< shrink towards the RBF interpolation operator: unseen motion falls back to geometry
};

struct RidgeOptions {
  /// lambda = max(relative * trace(X^T X) / 3K, (floor * diagonal)^2): a floor in mesh units keeps
  /// a direction in which training moved a feature point by noise only from getting a huge
  /// coefficient (docs/method.md, "Design points"; the test RidgeFloorKeepsUnseenDirectionsBounded).
  double relative = 1e-3;
  double floor = 1e-3;  ///< fraction of the rest bounding-box diagonal
  RidgePrior prior = RidgePrior::Zero;
  RbfOptions rbf;  ///< the prior's kernel
};

/// Global linear regression Y = X W (no intercept, so the rest pose maps to itself), with
/// W = argmin ||X W - Y||^2 + lambda ||W - W0||^2, W0 = 0 or the RBF operator. Stored in the
/// exact low-rank form W = W0 + C R (C 3K by #F, R #F by 3#V), never as a dense 3K by 3#V matrix.
class RidgeRegression {
 public:
  /// `train` #F by 3#V absolute frames; Error without frames or with mismatched sizes.
  void fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const MatrixXfR& train,
           const RidgeOptions& options = {});
  /// #F by 3K feature displacements to #F by 3#V vertex displacements.
  MatrixXfR predict(const MatrixXfR& feature_displacements) const;
  double lambda() const { return lambda_; }
  /// float32 bytes of the smaller exact form: dense W (9 K #V) or C and R.
  std::size_t model_bytes() const;

 private:
  Eigen::MatrixXf C_;  // 3K by #F
  MatrixXfR R_;        // #F by 3#V
  bool has_prior_ = false;
  RbfInterpolator prior_;
  double lambda_ = 0.0;
  int vertices_ = 0;
};

// ---------------------------------------------------------------------------------------------

/// PCA of frames: mean + k orthonormal basis vectors; a frame is coded as k coefficients.
class PcaCodec {
 public:
  /// `frames` #F by D. Keeps min(k, numerical rank) components (eigenvalues of the Gram matrix
  /// above 1e-10 of the largest). k = 0 keeps the mean only. Error without frames or with k < 0.
  void fit(const MatrixXfR& frames, int k);
  MatrixXfR encode(const MatrixXfR& frames) const;  ///< #F by D to #F by components
  MatrixXfR decode(const MatrixXfR& coefficients) const;
  int components() const { return static_cast<int>(basis_.rows()); }
  int dimension() const { return static_cast<int>(mean_.size()); }
  std::size_t model_bytes() const { return 4 * std::size_t(dimension()) * (1 + std::size_t(components())); }
  double stream_bytes_per_frame() const { return 4.0 * components(); }
  /// Largest k whose float32 total (mean + k basis vectors of `dimension` + k coefficients per
  /// frame for `frames` frames) fits `total_bytes`; 0 when not even the mean fits.
  static int components_for_budget(double total_bytes, int dimension, int frames);

 private:
  Eigen::RowVectorXf mean_;
  MatrixXfR basis_;  // components by D, orthonormal rows
};

/// Clustered PCA: the vertices split into clusters (labels #V; -1 forms one extra cluster), a
/// PcaCodec with k components per cluster over that cluster's 3 n_c coordinates.
class ClusteredPcaCodec {
 public:
  /// `frames` #F by 3#V. Error when labels disagree with the frames or lie outside [-1, clusters-1].
  void fit(const MatrixXfR& frames, const Eigen::VectorXi& labels, int num_clusters, int k);
  /// Coefficients of all clusters side by side: #F by total_components().
  MatrixXfR encode(const MatrixXfR& frames) const;
  MatrixXfR decode(const MatrixXfR& coefficients) const;
  int total_components() const;
  int num_clusters() const { return static_cast<int>(codecs_.size()); }
  std::size_t model_bytes() const;  ///< float32 means and bases (the labels are known from the mesh)
  double stream_bytes_per_frame() const { return 4.0 * total_components(); }
  /// Largest uniform k whose total fits `total_bytes` for #V vertices in `clusters` clusters.
  static int components_for_budget(double total_bytes, int vertices, int clusters, int frames);

 private:
  std::vector<std::vector<int>> members_;  // vertices per cluster
  std::vector<PcaCodec> codecs_;
  int vertices_ = 0;
};

}  // namespace hanimface
