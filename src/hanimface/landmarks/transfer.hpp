#pragma once
/// \file Moving feature points from one face mesh to another of different topology, in any
/// orientation: a similarity alignment of the source's face surface to the target (searched over
/// orientations, or from named anchor points, or from the target's known up and front), a
/// non-rigid fit of that surface to the target, and a closest-point projection, with a confidence
/// per point and overall.
///
/// The alignment uses the source mesh, not the point set: the source's face surface is the part of
/// its skin within a sphere around the face centre, sized by the face (the mid-point of the pupils
/// to the chin), which the points only locate. Any level of points on the same mesh therefore
/// gives the same alignment. Candidate orientations are the 24 proper rotations taking the face's
/// left, up and front axes onto the target's principal axes, each also tilted by ±30° about the
/// left-right axis (a principal axis of any face: the normal of its symmetry plane); each is fitted
/// by a trimmed similarity ICP (from two size hypotheses: the target is a whole head like the
/// source, or only a face) and scored by the share of face samples that land on the target surface
/// with agreeing normals. The best few are refined, then the scale is searched for the best share.
/// No reflection is ever considered, and a result whose left points land on the target's right is
/// refused.

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>
#include <vector>

namespace hanimface {

struct TransferOptions {
  int icp_iterations = 30;      ///< similarity ICP rounds when refining the chosen orientation
  int nonrigid_iterations = 6;  ///< rounds of the smooth non-rigid fit
  int samples = 1500;           ///< source face-surface vertices used for the fits
  double smoothing = 0.08;      ///< Gaussian radius of the non-rigid field, fraction of the target diagonal
  /// Refuse (Error) when the median face-area residual exceeds this fraction of the target diagonal.
  double max_median_residual = 0.02;
  /// Face-area points whose residual exceeds this fraction are reported as poor.
  double poor_residual = 0.05;
  /// Refuse (Error) when the overall confidence is below this (0..1).
  double min_confidence = 0.5;
  /// Write the result anyway when the fit is poor (a mirrored, low-confidence or high-residual
  /// fit): the refusal becomes TransferResult::poor and the caller warns.
  bool accept_poor = false;
  /// The target's up and front directions when the user knows them (unit vectors, orthogonal):
  /// only orientations that agree (within 35°) are tried. Either may be given alone.
  std::optional<Eigen::Vector3d> target_up, target_front;
  /// A point of a region the target may lack is left out when its fitted position has no fitting
  /// target surface within this fraction of the face size (pupils to chin), so that the output
  /// has no point on the wrong anatomy. For the eyeballs, ears, scalp and neck any surface fits.
  /// For the parts inside the face (teeth, tongue, the mouth's lining: every area that is neither
  /// skin nor eyeball) only surface away from the skin fits: the skin is the target surface within one and a
  /// half sample spacings (along the mesh) of where the fitted face samples land. On a face
  /// without a mouth cavity the surface nearest a tooth is the lips: skin, so the tooth is left
  /// out.
  double absent_distance = 0.06;
  /// An ear, scalp or neck point with no surface that near is looked for outwards: where the ray
  /// from the fitted source head's centre through the point leaves the target (its outermost
  /// crossing), if that lies within this fraction of the face size of the point. A head whose
  /// skull or hair is shaped unlike the source's keeps its scalp regions; a face mask, which has
  /// no surface out there, still leaves them out. 0: never.
  double outer_reach = 1.5;
};

struct TransferredPoint {
  std::string region;
  int vertex = -1;        ///< on the target
  double residual = 0.0;  ///< distance from the fitted source point to the target surface, target units
  bool face_area = true;  ///< region area is eye, eyebrow, nose, mouth, forehead, cheek, chin or temple
  /// 1 / (1 + (residual / (3% of the face size))^2): 1 on the surface, 0.5 at 3% of the face away.
  double confidence = 1.0;
  /// Placed where the ray from the head's centre leaves the target (TransferOptions::outer_reach);
  /// the residual is then the distance along that ray.
  bool outward = false;
};

/// A point not transferred because the target lacks that anatomy.
struct LeftOutPoint {
  std::string region;
  double distance = 0.0;  ///< from its fitted position to the nearest target surface, target units
};

struct TransferResult {
  FeaturePoints points;                  ///< on the target, the input's regions and order minus left_out
  std::vector<TransferredPoint> report;  ///< one per point of `points`
  std::vector<LeftOutPoint> left_out;
  double scale = 1.0;                                      ///< of the similarity
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< of the similarity (source to target)
  double median_face_residual = 0.0;                       ///< target units
  double max_face_residual = 0.0;
  double target_diagonal = 0.0;
  bool used_anchors = false;
  /// Share of the source face samples on the target surface (within 5% of the face size, normals
  /// within 60°) after the rigid fit.
  double coverage = 0.0;
  /// The same share for the best orientation more than 30° away from the chosen one (0 when none
  /// fits at all): near `coverage` means the orientation is ambiguous.
  double runner_up_coverage = 0.0;
  /// The share of the face samples on the target surface after the non-rigid fit.
  double fitted_coverage = 0.0;
  /// min(fitted_coverage, orientation margin, coverage / 0.65), at most 1: 0 (no fit) .. 1 (an
  /// unambiguous fit covering the face). The margin is 4 (1 - runner_up / coverage): a runner-up
  /// at three quarters of the chosen orientation's coverage or less leaves no doubt. 0 when even
  /// the best fit shrinks the face below 3/4 of both size hypotheses or grows it beyond 4/3.
  double confidence = 0.0;
  /// More than half of the face samples face the other way from the target surface they land on:
  /// the target's polygons are wound the other way (or it is inside out).
  bool flipped_winding = false;
  /// Why the fit is poor (empty when it is not); only set with TransferOptions::accept_poor,
  /// otherwise transfer_points throws with this text.
  std::string poor;
};

/// Transfer `points` (on `source`) to `target`. `target_anchors`, when given, names some regions
/// of the same level on the target (at least 3, e.g. eye corners, nasal tip, mouth corners, chin,
/// tragi) for the initial alignment instead of the orientation search. The source points must
/// include the pupils and the chin at some level (they locate the face); Error otherwise, and
/// Error when the fit is poor (see TransferOptions) unless `accept_poor` is set.
TransferResult transfer_points(const Mesh& source, const FeaturePoints& points, const Mesh& target,
                               const std::optional<FeaturePoints>& target_anchors = std::nullopt,
                               const TransferOptions& options = {});

/// Closest point on the triangles of `mesh` to `p`; `triangle` receives the triangle index.
/// Brute force over all triangles (transfer_points uses a k-d tree).
Eigen::Vector3d closest_point_on_mesh(const Mesh& mesh, const Eigen::Vector3d& p, int* triangle = nullptr);

/// Similarity (s, R, t) minimising sum |s R a_i + t - b_i|^2 (Umeyama 1991); A, B are #P by 3.
struct Similarity {
  double s = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return s * R * p + t; }
};
Similarity fit_similarity(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, bool with_scale = true);

/// An axis given as "+x", "-y", "z", ... (case-insensitive); Error naming `option` otherwise.
Eigen::Vector3d parse_axis(const std::string& text, const std::string& option);

}  // namespace hanimface
