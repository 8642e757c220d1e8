#pragma once
/// \file The evaluation driver: every method (the baselines here, the region codec's variants from
/// expression/) is fitted on the same training frames with the same feature points and judged on
/// the same test frames; one row per method with errors, sizes and times (docs/eval.md).
///
/// Two regimes:
/// - feature-driven rows get the test frames with every coordinate outside the feature vertices
///   set to NaN, so a row that reads anything else shows up as a non-finite error;
/// - compression rows (feature_driven() false) encode the full test frames; their size follows a
///   budget (set_budget) so that they are compared at equal size.

#include "hanimface/core/progress.hpp"
#include "hanimface/eval/baselines.hpp"
#include "hanimface/eval/metrics.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/partition/partition.hpp"

#include <nlohmann/json.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace hanimface {

/// What every method may know besides the frames: the rest mesh, the feature points and the
/// partition. labels are #V region indices (index into feature_vertices), -1 = static.
struct EvalInput {
  const Mesh& mesh;
  std::vector<int> feature_vertices;
  std::vector<std::string> feature_names;
  Eigen::VectorXi labels;
  int num_regions = 0;
  int loe = 0;
  std::vector<std::string> train_names;  ///< one per training frame, or empty
};

/// The size a compression row must meet.
struct SizeBudget {
  /// Total bytes (model + all test frames' streams) to fit; 0 = match the per-frame stream instead.
  double total_bytes = 0.0;
  /// Per-frame stream of the feature-driven rows (3 floats per feature point).
  double stream_bytes_per_frame = 0.0;
  int frames = 0;  ///< test frames the total is amortised over
};

/// One row of the table. Implementations are fitted once and then asked to reconstruct.
class EvalMethod {
 public:
  virtual ~EvalMethod() = default;
  virtual std::string name() const = 0;
  /// True: reconstruct() may read only the feature vertices' positions of the test frames.
  virtual bool feature_driven() const = 0;
  /// False for the rows that use no training frames (the table marks which rows learn from them).
  virtual bool needs_training() const { return true; }
  /// Called before fit() on compression rows; feature-driven rows ignore it.
  virtual void set_budget(const SizeBudget&) {}
  /// `train_frames` #F by 3#V absolute positions.
  virtual void fit(const EvalInput& input, const MatrixXfR& train_frames) = 0;
  /// #F by 3#V absolute positions in, the same out.
  virtual MatrixXfR reconstruct(const MatrixXfR& test_frames) = 0;
  virtual std::size_t model_bytes() const = 0;
  virtual double stream_bytes_per_frame() const = 0;
  /// Free-form settings shown in the table's notes (k, lambda, kernel ...), valid after fit().
  virtual std::string details() const { return {}; }
};

struct MethodResult {
  std::string name;
  bool feature_driven = true;
  bool trains = true;  ///< fitted on the training frames (EvalMethod::needs_training)
  std::string details;
  ErrorMetrics error;
  SizeMetrics size;
  double fit_ms = 0.0;
  double decode_ms_per_frame = 0.0;  ///< reconstruct() time / test frames (compression: encode + decode)
  Eigen::VectorXd region_rmse;       ///< #regions
  Eigen::VectorXd vertex_rms;        ///< #V
  std::string failure;               ///< non-empty when fit or reconstruct threw; the figures are then unset
};

struct EvalReport {
  std::string dataset;
  std::string split;
  int vertices = 0;
  int feature_points = 0;
  int loe = 0;
  int regions = 0;
  int train_frames = 0;
  int test_frames = 0;
  double diagonal = 0.0;
  double moving_threshold = 0.0;
  int moving_vertices = 0;
  int skin_vertices = 0;  ///< moving vertices in the skin mask (0: no mask)
  std::string skin_mask;  ///< what the mask is, for the report
  SizeBudget budget;
  std::vector<std::string> region_names;
  std::vector<MethodResult> rows;
};

struct EvalOptions {
  MetricsOptions metrics;
  /// Budget for the compression rows: explicit total bytes, or the total bytes of the row with this
  /// name (run first), or neither: equal per-frame stream.
  double budget_bytes = 0.0;
  std::string budget_like;
  std::string dataset;           ///< label for the report
  std::string split;             ///< label for the report
  Progress* progress = nullptr;  ///< ticked once per method fitted and judged, when set
  std::string skin_mask_name;    ///< how metrics.mask was made, for the report
};

/// Fit and judge every method. A method that throws gets a row with `failure` set (the run goes
/// on). Error when the frames do not match the mesh or a feature vertex is out of range.
EvalReport evaluate(const EvalInput& input, const MatrixXfR& train, const MatrixXfR& test,
                    std::vector<std::unique_ptr<EvalMethod>>& methods, const EvalOptions& options = {});

/// How the baseline rows are set up.
struct BaselineOptions {
  RidgeOptions ridge;                ///< the plain ridge row (prior Zero)
  bool ridge_with_rbf_prior = true;  ///< also a ridge row shrunk towards the RBF operator
  RbfOptions rbf;
  bool thin_plate_too = false;  ///< also a thin-plate RBF row
  /// Clustered PCA clusters: Sattler's iteration (partition_mesh ClusteredPca on the training
  /// frames, seeded at the feature points) or the given labels.
  bool cpca_sattler = true;
  int cpca_iterations = 10;  ///< cap on Sattler's iterations (each costs a PCA per cluster)
  bool raw_float32 = true;   ///< the "raw float32" row: the frames as they are, 96 bpvf
};

/// The rows every table has: "no motion" (the rest pose: the floor to beat), "ridge",
/// "ridge+rbf-prior", "rbf-biharmonic" (and "rbf-thin-plate"), then the compression rows
/// "raw float32", "pca" and "cpca". Append codec rows to the returned list.
std::vector<std::unique_ptr<EvalMethod>> baseline_methods(const BaselineOptions& options = {});

/// The report as JSON (per-region RMSE with names; per-vertex errors left out).
nlohmann::json report_json(const EvalReport& report);
/// One Markdown table with a heading and a line of setup.
std::string report_markdown(const EvalReport& report);

/// One colour range for the heatmaps of several rows, so that they compare: the largest 99th
/// percentile of their per-vertex RMS errors (rather than the maximum, or a few teeth or lip-seam
/// vertices leave the face one dark colour). Failed rows and rows without per-vertex errors are
/// skipped; 0 when none is left.
double shared_heatmap_max(const std::vector<const MethodResult*>& rows);

/// Per-vertex heatmap pictures of one row: `<dir>/<prefix><row>-regions.png` (each vertex coloured
/// by its region's RMSE) and `-vertices.png` (its own RMS error), all with the range
/// [0, value_max] (value_max <= 0: the row's own maximum). Returns the files written.
std::vector<std::filesystem::path> write_error_heatmaps(const std::filesystem::path& dir, const std::string& prefix,
                                                        const Mesh& mesh, const EvalReport& report, const MethodResult& row,
                                                        const Eigen::VectorXi& labels, double value_max = 0.0);

}  // namespace hanimface
