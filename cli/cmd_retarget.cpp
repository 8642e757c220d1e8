#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/eval/metrics.hpp"
#include "hanimface/eval/retarget_eval.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_write.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/export_face.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "hanimface/retarget/retarget.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <filesystem>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

// The target's points: from a file, the shipped placement of a recognised face, or the source's transferred with the usual
// confidence checks.
FeaturePoints target_points(const Mesh& source, const FeaturePoints& sp, const Mesh& target, const std::string& file,
                            const std::string& name, bool accept_poor) {
  if (!file.empty()) {
    FeaturePoints p = read_points_json(file);
    check_points(p, target, file);
    return p;
  }
  if (const auto preset = detect_placement_preset(target)) {
    fmt::print("{}: the shipped feature points of the recognised face\n", name);
    return place_feature_points(target, *preset, 3);
  }
  TransferOptions o;
  o.accept_poor = accept_poor;
  const TransferResult r = transfer_points(source, sp, target, std::nullopt, o);
  fmt::print("{}: feature points transferred from the source: {} placed, {} left out (anatomy it lacks), confidence {:.2f}\n",
             name, r.points.size(), r.left_out.size(), r.confidence);
  if (!r.poor.empty()) warn(fmt::format("{}: a poor fit, accepted: {}", name, r.poor));
  return r.points;
}

void print_correspondence(const Correspondence& c) {
  fmt::print(
      "correspondence: {} shared feature points ({} left out), scale {:.4g}; the warped source lies {:.2f}% of the face size "
      "from the target's skin (median); target anatomy: {} skin, {} eyeball, {} teeth/tongue vertices\n",
      c.names.size(), c.dropped.size(), c.scale, 100 * c.median_gap, c.target.skin_count(),
      c.target.count[static_cast<size_t>(Anatomy::LeftEye)] + c.target.count[static_cast<size_t>(Anatomy::RightEye)],
      c.target.count[static_cast<size_t>(Anatomy::UpperBone)] + c.target.count[static_cast<size_t>(Anatomy::LowerBone)]);
}

void add_retarget(CLI::App& app) {
  auto* cmd = app.add_subcommand("retarget",
                                 "Carry expression shapes from one face onto another through their feature points and "
                                 "surfaces (docs/retarget.md)");
  struct Args {
    std::string from, to, out, from_points, points, method = "surface";
    bool accept_poor = false, strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--from", a->from, "source shapes: a blendshape folder, a .gltf/.glb with morph targets, an H-Anim .x3d")
      ->required();
  cmd->add_option("--to", a->to, "target mesh (.obj .ply .gltf .glb .x3d)")->required();
  cmd->add_option("-o,--output", a->out, "a folder (neutral.obj and one OBJ per shape) or a .glb/.gltf with morph targets")
      ->required();
  cmd->add_option("--from-points", a->from_points,
                  "the source's feature points (default: shipped, for ICT-FaceKit and the "
                  "procedural head)");
  cmd->add_option("--points", a->points, "the target's feature points (default: the source's, transferred)");
  cmd->add_option("--method", a->method, "surface | deformation-transfer | rbf")->capture_default_str();
  cmd->add_flag("--accept-poor", a->accept_poor, "use a poorly fitting transfer of the points (a warning instead of an error)");
  cmd->add_flag("--strict", a->strict, "repairable defects of the input files are errors");
  cmd->callback([a] {
    const RetargetMethod method = parse_retarget_method(a->method);
    const BlendshapeSet source = read_shape_source(a->from, a->strict);
    MeshReadOptions ro = read_options();
    ro.strict = a->strict;
    const Mesh target = read_mesh(a->to, ro);
    const FeaturePoints sp = points_of(source.neutral, a->from_points, "--from " + a->from, "--from-points");
    const FeaturePoints tp = target_points(source.neutral, sp, target, a->points, a->to, a->accept_poor);
    const auto t0 = std::chrono::steady_clock::now();
    const Retargeter r(source.neutral, sp, target, tp);
    print_correspondence(r.correspondence());
    std::vector<std::string> warnings;
    Progress progress("retarget", source.num_shapes());
    BlendshapeSet out = r.carry_all(source, method, &warnings, &progress);
    progress.done();
    for (const auto& w : warnings) warn(fmt::format("{}: {}", a->to, w));
    const std::string ext = lower_extension(a->out);
    if (ext == ".glb" || ext == ".gltf") {
      export_gltf(a->out, export_face_of_shapes(std::move(out)));
    } else {
      if (!ext.empty()) throw Error(fmt::format("-o {}: expected a folder, or a .glb or .gltf file", a->out));
      write_blendshape_folder(a->out, out);
    }
    fmt::print("wrote {} ({} shapes by {} over {} vertices, {:.1f} s)\n", a->out, source.num_shapes(),
               retarget_method_name(method), target.num_vertices(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  });
}

std::string cell(double x) { return std::isfinite(x) ? fmt::format("{:.3f}", x) : std::string("–"); }

// The evaluation as a Markdown table: one row per shape, then the means and medians.
std::string eval_markdown(const RetargetEval& e) {
  std::string md = "| target shape | source | moving vertices | no motion |";
  for (auto m : e.methods) md += fmt::format(" {} | {} (skin) |", retarget_method_name(m), retarget_method_name(m));
  md += " closure: own |";
  for (auto m : e.methods) md += fmt::format(" closure: {} |", retarget_method_name(m));
  md += "\n|---|---|---|---|";
  for (size_t k = 0; k < 3 * e.methods.size() + 1; ++k) md += "---|";
  md += "\n";
  for (const auto& s : e.shapes) {
    std::string src;
    for (const auto& n : s.match.sources) src += (src.empty() ? "" : "+") + n;
    if (s.match.side) src += s.match.side > 0 ? " (left side)" : " (right side)";
    md += fmt::format("| {} | {} | {} | {:.4g} |", s.match.target, src, s.moving, s.motion);
    for (size_t k = 0; k < e.methods.size(); ++k) md += fmt::format(" {} | {} |", cell(s.ratio[k]), cell(s.skin_ratio[k]));
    md += fmt::format(" {} |", cell(s.truth_closure));
    for (double c : s.closure) md += fmt::format(" {} |", cell(c));
    md += "\n";
  }
  md += "\n| method | mean | median | skin mean | skin median |\n|---|---|---|---|---|\n";
  for (const auto& m : e.summary)
    md += fmt::format("| {} | {} | {} | {} | {} |\n", retarget_method_name(m.method), cell(m.mean), cell(m.median),
                      cell(m.skin_mean), cell(m.skin_median));
  return md;
}

nlohmann::json eval_json(const RetargetEval& e) {
  nlohmann::json j;
  auto num = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(); };
  for (const auto& m : e.summary)
    j["summary"].push_back({{"method", retarget_method_name(m.method)},
                            {"mean", num(m.mean)},
                            {"median", num(m.median)},
                            {"skin_mean", num(m.skin_mean)},
                            {"skin_median", num(m.skin_median)}});
  for (const auto& s : e.shapes) {
    nlohmann::json row = {{"target", s.match.target}, {"sources", s.match.sources}, {"side", s.match.side},
                          {"moving", s.moving},       {"motion", s.motion},         {"truth_closure", num(s.truth_closure)}};
    for (size_t k = 0; k < e.methods.size(); ++k)
      row["methods"][retarget_method_name(e.methods[k])] = {
          {"ratio", num(s.ratio[k])}, {"skin_ratio", num(s.skin_ratio[k])}, {"closure", num(s.closure[k])}};
    j["shapes"].push_back(row);
  }
  j["warnings"] = e.warnings;
  j["correspondence"] = {{"shared_points", e.correspondence.names.size()},
                         {"dropped", e.correspondence.dropped},
                         {"median_gap", e.correspondence.median_gap}};
  return j;
}

void add_retarget_eval(CLI::App& app) {
  auto* cmd = app.add_subcommand("retarget-eval",
                                 "Retarget a face's shapes onto a face that has its own shapes of the same names, and "
                                 "judge each method against them (docs/retarget.md)");
  struct Args {
    std::string from, to, out, from_points, points, match;
    bool accept_poor = false, strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--from", a->from, "source shapes (a blendshape folder, .gltf/.glb, .x3d, or a folder of Jin*.x3d)")
      ->required();
  cmd->add_option("--to", a->to, "target shapes of the same kinds: their neutral is the target, their shapes the truth")
      ->required();
  cmd->add_option("-o,--output", a->out, "folder for retarget.md and retarget.json")->required();
  cmd->add_option("--from-points", a->from_points,
                  "the source's feature points (default: shipped, for ICT-FaceKit and the "
                  "procedural head)");
  cmd->add_option("--points", a->points, "the target's feature points (default: the source's, transferred)");
  cmd->add_option("--match", a->match, "CSV of `target,source[+source...]` pairs (default: shapes of the same name)");
  cmd->add_flag("--accept-poor", a->accept_poor, "use a poorly fitting transfer of the points");
  cmd->add_flag("--strict", a->strict, "repairable defects of the input files are errors");
  cmd->callback([a] {
    const BlendshapeSet source = read_shape_source(a->from, a->strict);
    const BlendshapeSet target = read_shape_source(a->to, a->strict);
    const FeaturePoints sp = points_of(source.neutral, a->from_points, "--from " + a->from, "--from-points");
    const FeaturePoints tp = target_points(source.neutral, sp, target.neutral, a->points, a->to, a->accept_poor);
    RetargetEvalOptions o;
    o.skin = visible_skin_mask(target.neutral);
    const std::vector<ShapeMatch> matches = a->match.empty() ? std::vector<ShapeMatch>{} : read_shape_matches(a->match);
    const RetargetEval e = evaluate_retarget(source, sp, target, tp, matches, o);
    print_correspondence(e.correspondence);
    for (const auto& w : e.warnings) warn(w);
    const std::string md = eval_markdown(e);
    fs::create_directories(a->out);
    write_file_atomic(fs::path(a->out) / "retarget.md", [&](std::ostream& s) { s << md; });
    write_file_atomic(fs::path(a->out) / "retarget.json", [&](std::ostream& s) { s << eval_json(e).dump(1) << '\n'; });
    fmt::print("{}", md.substr(md.rfind("\n| method |") + 1));
    fmt::print("wrote {}/retarget.md and retarget.json ({} shapes)\n", a->out, e.shapes.size());
  });
}

}  // namespace

void add_retarget_commands(CLI::App& app) {
  add_retarget(app);
  add_retarget_eval(app);
}

}  // namespace hanimface::cli
