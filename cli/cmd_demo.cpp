#include "commands.hpp"

#include "hanimface/core/progress.hpp"
#include "hanimface/eval/demo.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

void print_demo_summary(const DemoResult& r, const fs::path& dir, double secs) {
  fmt::print("procedural head: {} vertices, {} polygons, {} parts, {} expressions, {} landmarks\n", r.vertices, r.polygons,
             r.parts, r.expressions, r.landmarks);
  fmt::print("animation: {} frames at {} fps; frame {} moves up to {:.3g} cm\n", r.frames, r.fps, r.busiest_frame,
             r.busiest_displacement);
  fmt::print(
      "partition at LOE 3 ({} regions): PCA recovery RMSE with {} vectors per region: expansion {:.4g} cm, "
      "hybrid {:.4g} cm after {} iterations\n",
      r.regions, r.basis, r.expansion_rmse, r.hybrid_rmse, r.hybrid_iterations);
  fmt::print("codec at LOE 3, trained on the {} shapes, tested on the {} animation frames (unseen blends):\n", r.expressions,
             r.frames);
  for (const auto& run : r.codec)
    fmt::print("  {:7} RMSE over all vertices {:.4f} cm ({:.3f}% of the diagonal), max {:.3f} cm, model {} bytes\n", run.name,
               run.rmse, 100 * run.rmse / r.diagonal, run.max, run.bytes);
  fmt::print(
      "against the baselines on the same frames (RMSE in cm over the moving vertices and over the moving skin; "
      "\"trained\": fitted on the 11 shapes; eval_loe3.md, error_codec_rbf_ridge.png):\n");
  size_t width = 0;
  for (const MethodResult& row : r.report.rows) width = std::max(width, row.name.size());
  fmt::print("  {:{}} {:>7}  {:>8}  {:>8}\n", "", width, "", "moving", "skin");
  for (const MethodResult& row : r.report.rows)
    if (row.failure.empty())
      fmt::print("  {:{}} {:>7}  {:8.3g}  {:8.3g}\n", row.name, width, row.trains ? "trained" : "", row.error.moving_rmse,
                 row.error.mask_rmse);
    else fmt::print("  {:{}} failed: {}\n", row.name, width, row.failure);
  fmt::print(
      "retarget: the {} shapes onto another identity of the head, built coarser ({} vertices), against its own shapes (of no "
      "motion): surface "
      "{:.3f}, deformation transfer {:.3f}, rbf {:.3f} (retarget/)\n",
      r.retarget.shapes, r.retarget.target_vertices, r.retarget.surface, r.retarget.deformation_transfer, r.retarget.rbf);
  fmt::print(
      "wrote {} (head.obj, expressions/, weights.csv, animation.pc2, points_loe3.json, labels_loe3.json, "
      "model_loe3.hfm, tracks_loe3.csv, decoded.pc2, eval_loe3.md, eval_loe3.json, head_front.png, "
      "head_left.png, animation_frame.png, partition_loe3.png, codec_error_loe3.png, error_codec_rbf_ridge.png, retarget/, "
      "view/) in "
      "{:.2f} s\n",
      dir.string(), secs);
}

}  // namespace

void add_demo_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the pipeline on the embedded procedural head and write its results");
  auto out = std::make_shared<std::string>("hanimface-demo");
  cmd->add_option("--out", *out, "output folder")->capture_default_str();
  cmd->callback([=] {
    const auto t0 = std::chrono::steady_clock::now();
    Progress progress("demo", kDemoSteps);
    DemoOptions options;
    options.out = *out;
    options.progress = &progress;
    const DemoResult result = run_demo(options);
    progress.done();
    if (!result.view_error.empty()) fmt::print(stderr, "warning: demo: no view/ folder: {}\n", result.view_error);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    print_demo_summary(result, options.out, secs);
  });
}

}  // namespace hanimface::cli
