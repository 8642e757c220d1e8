#pragma once
/// \file The demo: the whole pipeline on the embedded procedural head, written to one folder. The
/// head and its expressions, their animation, feature points at LOE 3 and the partition they seed,
/// the region codec (the paper's variant and the improved one) trained on the shapes and judged on
/// the animation, the table against the baselines, a picture of each step and the viewer page.

#include "hanimface/core/progress.hpp"
#include "hanimface/eval/evaluate.hpp"

#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

/// Steps run_demo ticks DemoOptions::progress by.
constexpr int kDemoSteps = 12;

struct DemoOptions {
  std::filesystem::path out = "hanimface-demo";  ///< output folder
  Progress* progress = nullptr;                  ///< ticked kDemoSteps times when set
};

/// One codec variant judged on the animation (every vertex and frame, cm).
struct DemoCodecRun {
  std::string name;  ///< "paper" or "region" (parse_codec_variant)
  double rmse = 0.0;
  double max = 0.0;       ///< largest vertex error
  std::size_t bytes = 0;  ///< the model's size (model_bytes)
};

/// The head's shapes retargeted onto another identity of the head built coarser (retarget/), whose own
/// shapes are the truth: per method the mean over shapes of the RMSE over the moving vertices, as
/// a fraction of "no motion".
struct DemoRetarget {
  int target_vertices = 0;
  int shapes = 0;
  double surface = 0.0, deformation_transfer = 0.0, rbf = 0.0;
};

/// What run_demo made and measured, for its summary.
struct DemoResult {
  int vertices = 0, polygons = 0;
  std::size_t parts = 0;
  int expressions = 0;
  std::size_t landmarks = 0;
  int frames = 0;  ///< of the animation
  double fps = 0.0;
  int busiest_frame = 0;              ///< the animation's most expressive frame
  double busiest_displacement = 0.0;  ///< its largest vertex displacement, cm
  int regions = 0;                    ///< feature points at LOE 3, one region each
  int basis = 0;                      ///< PCA vectors per region of the recovery errors
  double expansion_rmse = 0.0;        ///< PCA recovery RMSE of the expansion partition, cm
  double hybrid_rmse = 0.0;           ///< the same of the hybrid partition
  std::size_t hybrid_iterations = 0;
  double diagonal = 0.0;            ///< the head's bounding-box diagonal, cm
  std::vector<DemoCodecRun> codec;  ///< the paper's variant, then the region variant
  EvalReport report;                ///< the codec beside the baselines (eval_loe3.md)
  DemoRetarget retarget;            ///< retarget/: the shapes on a coarser head
  std::string view_error;           ///< why view/ could not be written; empty when it was
};

/// Run the demo into `options.out` (head.obj, expressions/, weights.csv, animation.pc2,
/// points_loe3.json, labels_loe3.json, model_loe3.hfm, tracks_loe3.csv, decoded.pc2, eval_loe3.md,
/// eval_loe3.json, head_front.png, head_left.png, animation_frame.png, partition_loe3.png,
/// codec_error_loe3.png, error_codec_rbf_ridge.png, retarget/ (the shapes on another identity, coarser, of
/// the head: a blendshape folder, retarget.md), view/). A view/ folder that cannot be written
/// (no viewer assets) is left out and named in DemoResult::view_error; other failures are errors.
DemoResult run_demo(const DemoOptions& options = {});

}  // namespace hanimface
