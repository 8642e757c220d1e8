#pragma once
/// \file Error and size measures for comparing approximated animation frames with the truth
/// (docs/method.md, "How it is measured"): RMSE and maximum per-vertex error, in mesh units and in % of the bounding-box
/// diagonal, over all vertices and over the vertices that move; the KG error (Karni & Gotsman
/// 2004); per-region and per-vertex errors; bytes and bits per vertex per frame.
///
/// Frames are #F by 3#V row-major (MatrixXfR, as in Animation::frames), absolute positions.
/// Sums are taken in double precision.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <vector>

namespace hanimface {

struct MetricsOptions {
  /// A vertex "moves" when its displacement from the rest position exceeds this fraction of the
  /// rest bounding-box diagonal in at least one truth frame (1e-4: 0.05 mm on a 47.5 cm head).
  double moving_threshold = 1e-4;
  /// #V or empty: the vertices a viewer sees (the visible skin; visible_skin_mask). The mask
  /// figures are over the vertices that are both in it and moving.
  std::vector<char> mask;
};

/// The visible skin of a mesh: the vertices of the polygons whose material (else group) name
/// contains "face" or "skin", case-insensitive (ICT-FaceKit: M_Face, vertices 0-9408; the
/// procedural head: material skin, without the eye sockets, the mouth's lining and the nostrils).
/// Empty when no part is so named (every vertex then counts as skin).
std::vector<char> visible_skin_mask(const Mesh& mesh);

/// Errors of one approximation. The per-vertex error of a frame is the Euclidean distance between
/// the true and the approximated position; RMSE is the root of its square averaged over vertices
/// and frames; max is its largest value over vertices and frames.
struct ErrorMetrics {
  double diagonal = 0.0;          ///< rest bounding-box diagonal, mesh units
  double rmse = 0.0;              ///< all vertices, mesh units
  double max_error = 0.0;         ///< all vertices, mesh units
  double rmse_pct = 0.0;          ///< rmse in % of the diagonal
  double max_pct = 0.0;           ///< max_error in % of the diagonal
  double kg = 0.0;                ///< 100 ||A - A'||_F / ||A - E(A)||_F, E(A) = each frame's centroid repeated
  int moving_vertices = 0;        ///< vertices moving in the truth (MetricsOptions::moving_threshold)
  double moving_threshold = 0.0;  ///< that threshold in mesh units
  double moving_rmse = 0.0;       ///< over the moving vertices only (0 when none moves)
  double moving_max = 0.0;
  double moving_rmse_pct = 0.0;
  double moving_max_pct = 0.0;
  int mask_vertices = 0;   ///< vertices in MetricsOptions::mask and moving (0: no mask given)
  double mask_rmse = 0.0;  ///< over those vertices ("skin RMSE"); the moving RMSE without a mask
  double mask_max = 0.0;
  double mask_rmse_pct = 0.0;
};

/// Compare `approx` with `truth` (both #F by 3#V, same shape; Error otherwise). `rest` (#V by 3)
/// gives the diagonal and the displacements that decide which vertices move.
ErrorMetrics compare_frames(const MatrixXfR& truth, const MatrixXfR& approx, const Eigen::MatrixXd& rest,
                            const MetricsOptions& options = {});

/// The KG error alone: 100 ||truth - approx||_F / ||truth - E(truth)||_F (0/0 = 0, x/0 = inf).
double kg_error(const MatrixXfR& truth, const MatrixXfR& approx);

/// #V: root mean square over the frames of each vertex's error (for heatmaps).
Eigen::VectorXd vertex_rms_error(const MatrixXfR& truth, const MatrixXfR& approx);

/// #regions: RMSE over the vertices labelled r (labels #V, -1 skipped) and all frames; 0 for an
/// empty region. Error when a label is outside [-1, num_regions-1] or sizes disagree.
Eigen::VectorXd region_rmse(const MatrixXfR& truth, const MatrixXfR& approx, const Eigen::VectorXi& labels, int num_regions);

/// The same from per-vertex RMS errors (vertex_rms_error), so both need one pass over the frames.
Eigen::VectorXd region_rmse_from_vertex_rms(const Eigen::VectorXd& vertex_rms, const Eigen::VectorXi& labels, int num_regions);

/// Size of a coded animation: a static model plus a per-frame stream.
struct SizeMetrics {
  double model_bytes = 0.0;
  double stream_bytes_per_frame = 0.0;
  double stream_bpvf = 0.0;  ///< 8 stream_bytes_per_frame / #V
  double total_bpvf = 0.0;   ///< 8 (model_bytes + #F stream_bytes_per_frame) / (#V #F): the model amortised
  double total_bytes = 0.0;  ///< model_bytes + #F stream_bytes_per_frame
};

/// Error when vertices or frames < 1 or a size is negative. Raw float32 frames give 96 bpvf.
SizeMetrics size_metrics(double model_bytes, double stream_bytes_per_frame, int vertices, int frames);

}  // namespace hanimface
