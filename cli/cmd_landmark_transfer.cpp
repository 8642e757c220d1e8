#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/transfer.hpp"

#include <fmt/format.h>

#include <cmath>

namespace hanimface::cli {

namespace {

// The transfer, with what was read of a multi-mesh glTF target named when the fit fails: a poor fit
// onto an avatar is most often the wrong mesh (a body, an eyeball), not a want of anchors.
TransferResult transfer_onto(const Mesh& source, const FeaturePoints& points, const Mesh& target,
                             const std::optional<FeaturePoints>& anchors, const TransferOptions& o, const std::string& to) {
  try {
    return transfer_points(source, points, target, anchors, o);
  } catch (const Error& e) {
    const std::string ext = lower_extension(to);
    if (ext != ".gltf" && ext != ".glb") throw;
    GltfReadOptions go;
    go.mesh_names = read_options().mesh_names;
    go.report = false;
    const GltfScene scene = read_gltf(to, go);
    if (scene.mesh_nodes.size() < 2) throw;
    std::string read, all;
    bool targets = false;
    for (const GltfMeshNode& n : scene.mesh_nodes) {
      all += (all.empty() ? "" : ", ") + n.name;
      if (n.read) read += (read.empty() ? "" : ", ") + n.name;
      targets = targets || !n.target_names.empty();
    }
    const std::string why = !go.mesh_names.empty() ? std::string("the meshes named with --mesh-name")
                            : targets              ? std::string("the meshes that share the largest mesh's morph targets")
                                                   : std::string("no mesh has morph targets, so the largest mesh");
    throw Error(fmt::format("{}; the target was {} of {}: {} (its mesh nodes: {}); name the face's meshes with --mesh-name",
                            e.what(), why, to, read, all));
  }
}

}  // namespace

void add_landmark_transfer_command(CLI::App& landmarks) {
  auto* cmd = landmarks.add_subcommand("transfer",
                                       "Move feature points to a face mesh of other topology in any orientation "
                                       "(orientation search and similarity fit, non-rigid fit, closest-point "
                                       "projection), with a confidence per point and overall");
  struct Args {
    std::string from, points, to, out, anchors, up, front;
    double max_median = 2.0, min_confidence = 0.5, absent = 6.0, outer_reach = 150.0;
    bool accept_poor = false, strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--from", a->from, "source mesh the points are on (.obj .ply .gltf .glb .x3d)")->required();
  cmd->add_option("--points", a->points, "feature points JSON on the source (any level; must include the pupils and the chin)")
      ->required();
  cmd->add_option("--to", a->to, "target mesh, in any orientation")->required();
  cmd->add_option("-o,--output", a->out, "feature points JSON to write for the target")->required();
  cmd->add_option("--anchors", a->anchors,
                  "points JSON naming a few regions on the target (eye corners, nasal tip, "
                  "mouth corners, chin, tragi) for the initial alignment");
  cmd->add_option("--up", a->up, "the target's up axis when known: +x, -x, +y, -y, +z or -z");
  cmd->add_option("--front", a->front, "the target's front axis (where the face looks) when known");
  cmd->add_option("--max-median-residual", a->max_median,
                  "poor when the median face-area residual exceeds this "
                  "percentage of the target diagonal")
      ->capture_default_str();
  cmd->add_option("--min-confidence", a->min_confidence, "poor when the overall confidence is below this (0..1)")
      ->capture_default_str();
  cmd->add_option("--absent-distance", a->absent,
                  "leave out a point of teeth, tongue, mouth lining, eyeballs, ears, scalp "
                  "or neck whose fitted position is further than this percentage of the "
                  "face size from the target surface")
      ->capture_default_str();
  cmd->add_option("--outer-reach", a->outer_reach,
                  "an ear, scalp or neck point with no surface that near is placed where "
                  "the ray from the head's centre through it leaves the target, if that "
                  "is within this percentage of the face size (0: never)")
      ->capture_default_str();
  cmd->add_flag("--accept-poor", a->accept_poor, "write the points even when the fit is poor (a warning instead of an error)");
  cmd->add_flag("--strict", a->strict, "repairable defects of the input files are errors");
  cmd->callback([a] {
    TransferOptions o;
    if (!(a->max_median > 0)) throw Error(fmt::format("--max-median-residual {}: expected a positive percentage", a->max_median));
    if (!(a->min_confidence >= 0 && a->min_confidence <= 1))
      throw Error(fmt::format("--min-confidence {}: expected a number in 0..1", a->min_confidence));
    if (!(a->absent > 0)) throw Error(fmt::format("--absent-distance {}: expected a positive percentage", a->absent));
    if (!(a->outer_reach >= 0)) throw Error(fmt::format("--outer-reach {}: expected a percentage of 0 or more", a->outer_reach));
    if (!a->up.empty()) o.target_up = parse_axis(a->up, "--up");
    if (!a->front.empty()) o.target_front = parse_axis(a->front, "--front");
    if (o.target_up && o.target_front && std::abs(o.target_up->dot(*o.target_front)) > 0.5)
      throw Error(fmt::format("--up {} and --front {}: the axes must be perpendicular", a->up, a->front));
    o.max_median_residual = a->max_median / 100.0;
    o.min_confidence = a->min_confidence;
    o.absent_distance = a->absent / 100.0;
    o.outer_reach = a->outer_reach / 100.0;
    o.accept_poor = a->accept_poor;
    MeshReadOptions ro = read_options();
    ro.strict = a->strict;
    const Mesh source = read_mesh(a->from, ro);
    const FeaturePoints points = read_points_json(a->points);
    check_points(points, source, a->points);
    const Mesh target = read_mesh(a->to, ro);
    std::optional<FeaturePoints> anchors;
    if (!a->anchors.empty()) {
      anchors = read_points_json(a->anchors);
      check_points(*anchors, target, a->anchors);
    }
    const TransferResult r = transfer_onto(source, points, target, anchors, o, a->to);
    const double diag = r.target_diagonal;
    fmt::print("{:<40} {:>7} {:>10} {:>8} {:>10}\n", "region", "vertex", "residual", "% diag", "confidence");
    for (const auto& p : r.report)
      fmt::print("{:<40} {:>7} {:>10.4g} {:>7.2f}% {:>10.2f}{}\n", p.region, p.vertex, p.residual, 100 * p.residual / diag,
                 p.confidence,
                 p.outward                             ? "  (outside the face area, found outwards from the head's centre)"
                 : !p.face_area                        ? "  (outside the face area)"
                 : p.residual > o.poor_residual * diag ? "  POOR"
                                                       : "");
    if (!r.left_out.empty()) {
      std::string names;
      for (const auto& l : r.left_out)
        names += fmt::format("{}{} ({})", names.empty() ? "" : ", ", l.region,
                             std::isfinite(l.distance) ? fmt::format("{:.2g}% of the diagonal away", 100 * l.distance / diag)
                                                       : std::string("no such surface"));
      warn(fmt::format("{}: {} points left out: the target has no surface near them (anatomy it lacks): {}", a->to,
                       r.left_out.size(), names));
    }
    if (r.flipped_winding)
      warn(fmt::format("{}: its polygons face the other way from the source's (wound the other way, or inside out)", a->to));
    fmt::print(
        "alignment: {}, scale {:.4g}; {:.0f}% of the face on the target surface rigidly (best other orientation "
        "{:.0f}%), {:.0f}% after the non-rigid fit; confidence {:.2f}\n",
        r.used_anchors ? "anchors" : "orientation search", r.scale, 100 * r.coverage, 100 * r.runner_up_coverage,
        100 * r.fitted_coverage, r.confidence);
    fmt::print(
        "face-area residual median {:.4g} ({:.2f}%), max {:.4g} ({:.2f}%) of the target diagonal {:.4g}; {} points "
        "written, {} left out\n",
        r.median_face_residual, 100 * r.median_face_residual / diag, r.max_face_residual, 100 * r.max_face_residual / diag, diag,
        r.points.size(), r.left_out.size());
    if (!r.poor.empty()) warn(fmt::format("poor fit, written because of --accept-poor: {}", r.poor));
    write_points_json(a->out, r.points);
    fmt::print("wrote {}\n", a->out);
  });
}

}  // namespace hanimface::cli
