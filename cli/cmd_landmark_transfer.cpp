#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/formats.hpp"
#include "hanimface/landmarks/transfer.hpp"

#include <fmt/format.h>

namespace hanimface::cli {

void add_landmark_transfer_command(CLI::App& landmarks) {
  auto* cmd = landmarks.add_subcommand("transfer", "Move feature points to a face mesh of other topology "
                                                   "(similarity alignment, non-rigid fit, closest-point projection)");
  struct Args {
    std::string from, points, to, out, anchors;
    double max_median = 2.0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--from", a->from, "source mesh the points are on")->required();
  cmd->add_option("--points", a->points, "feature points JSON on the source")->required();
  cmd->add_option("--to", a->to, "target mesh")->required();
  cmd->add_option("-o,--output", a->out, "feature points JSON to write for the target")->required();
  cmd->add_option("--anchors", a->anchors, "points JSON naming a few regions on the target (eye corners, nasal tip, "
                                           "mouth corners, chin, tragi) for the initial alignment");
  cmd->add_option("--max-median-residual", a->max_median, "refuse when the median face-area residual exceeds this "
                                                          "percentage of the target diagonal")->capture_default_str();
  cmd->callback([a] {
    const Mesh source = read_mesh(a->from);
    const FeaturePoints points = read_points_json(a->points);
    check_points(points, source, a->points);
    const Mesh target = read_mesh(a->to);
    std::optional<FeaturePoints> anchors;
    if (!a->anchors.empty()) {
      anchors = read_points_json(a->anchors);
      check_points(*anchors, target, a->anchors);
    }
    TransferOptions o;
    o.max_median_residual = a->max_median / 100.0;
    const TransferResult r = transfer_points(source, points, target, anchors, o);
    const double diag = r.target_diagonal;
    fmt::print("{:<40} {:>7} {:>10} {:>8}\n", "region", "vertex", "residual", "% diag");
    for (const auto& p : r.report)
      fmt::print("{:<40} {:>7} {:>10.4g} {:>7.2f}%{}\n", p.region, p.vertex, p.residual, 100 * p.residual / diag,
                 !p.face_area ? "  (outside the face area)" : p.residual > o.poor_residual * diag ? "  POOR" : "");
    fmt::print("alignment: {}, scale {:.4g}; face-area residual median {:.4g} ({:.2f}%), max {:.4g} ({:.2f}%) of the "
               "target diagonal {:.4g}\n",
               r.used_anchors ? "anchors" : "nose tip and size", r.scale, r.median_face_residual,
               100 * r.median_face_residual / diag, r.max_face_residual, 100 * r.max_face_residual / diag, diag);
    write_points_json(a->out, r.points);
    fmt::print("wrote {}\n", a->out);
  });
}

}  // namespace hanimface::cli
