#pragma once
/// \file Moving feature points from one face mesh to another of different topology: a similarity
/// alignment (from named anchor points, or from the nose tip and the face's size), a non-rigid
/// fit of the source face surface to the target, and a closest-point projection.

#include "hanimface/io/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <optional>
#include <string>
#include <vector>

namespace hanimface {

struct TransferOptions {
  int icp_iterations = 30;        ///< similarity ICP rounds after the initial alignment
  int nonrigid_iterations = 6;    ///< rounds of the smooth non-rigid fit
  int samples = 1500;             ///< source face-area vertices used for the fits
  double smoothing = 0.08;        ///< Gaussian radius of the non-rigid field, fraction of the target diagonal
  /// Refuse (Error) when the median face-area residual exceeds this fraction of the target diagonal.
  double max_median_residual = 0.02;
  /// Face-area points whose residual exceeds this fraction are reported as poor.
  double poor_residual = 0.05;
};

struct TransferredPoint {
  std::string region;
  int vertex = -1;          ///< on the target
  double residual = 0.0;    ///< distance from the fitted source point to the target surface, target units
  bool face_area = true;    ///< region area is eye, nose, mouth, forehead or cheek
};

struct TransferResult {
  FeaturePoints points;                 ///< on the target, same regions and order as the input
  std::vector<TransferredPoint> report;
  double scale = 1.0;                   ///< of the similarity
  double median_face_residual = 0.0;    ///< target units
  double max_face_residual = 0.0;
  double target_diagonal = 0.0;
  bool used_anchors = false;
};

/// Transfer `points` (on `source`) to `target`. Both meshes are in the project convention (Y up,
/// face toward +Z). `target_anchors`, when given, names some regions of the same level on the
/// target (at least 3, e.g. eye corners, nasal tip, mouth corners, chin, tragi) for the initial
/// alignment. Error when the fit is poor (median face-area residual above the option's limit).
TransferResult transfer_points(const Mesh& source, const FeaturePoints& points, const Mesh& target,
                               const std::optional<FeaturePoints>& target_anchors = std::nullopt,
                               const TransferOptions& options = {});

/// Closest point on the triangles of `mesh` to `p`; `triangle` receives the triangle index.
Eigen::Vector3d closest_point_on_mesh(const Mesh& mesh, const Eigen::Vector3d& p, int* triangle = nullptr);

/// Similarity (s, R, t) minimising sum |s R a_i + t - b_i|^2 (Umeyama 1991); A, B are #P by 3.
struct Similarity {
  double s = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return s * R * p + t; }
};
Similarity fit_similarity(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, bool with_scale = true);

}  // namespace hanimface
