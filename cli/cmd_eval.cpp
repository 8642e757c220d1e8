#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/eval/codec_method.hpp"
#include "hanimface/eval/evaluate.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <optional>
#include <sstream>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

struct EvalArgs {
  std::string mesh, anim, weights, points, labels, partition = "expand", split = "combos", out, md, heatmap;
  std::string dataset, budget_like, heatmap_rows, mask = "auto";
  double budget_bytes = 0, train_fraction = 0.5, moving_threshold = 1e-4;
  unsigned seed = 1;
  int test_frames = 40, train_mixes = 100, max_active = 4;
  bool force = false, thin_plate = false, cpca_labels = false;
};

// ============================================================================================
// THE ROWS OF THE TABLE. Baselines first; append further EvalMethod rows (the region codec's
// variants) here, so that every table has them in the same run with the same feature points.
// ============================================================================================
std::vector<std::unique_ptr<EvalMethod>> eval_methods(const EvalArgs& a) {
  BaselineOptions o;
  o.thin_plate_too = a.thin_plate;
  o.cpca_sattler = !a.cpca_labels;
  std::vector<std::unique_ptr<EvalMethod>> methods = baseline_methods(o);
  for (auto& m : codec_methods()) methods.push_back(std::move(m));
  return methods;
}

bool has_x3d_files(const fs::path& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && lower_extension(e.path()) == ".x3d") return true;
  return false;
}

std::string safe_prefix(const std::string& s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-') ? c : '-';
  return out;
}

void check_eval_args(const EvalArgs& a) {
  if (a.test_frames < 1) throw Error(fmt::format("--test-frames {}: expected at least 1", a.test_frames));
  if (a.train_mixes < 0) throw Error(fmt::format("--train-mixes {}: expected 0 or more", a.train_mixes));
  if (a.max_active < 1) throw Error(fmt::format("--max-active {}: expected at least 1", a.max_active));
  if (!(a.train_fraction > 0 && a.train_fraction < 1))
    throw Error(fmt::format("--train-fraction {}: expected a fraction between 0 and 1", a.train_fraction));
  if (!(a.moving_threshold >= 0 && a.moving_threshold < 1))
    throw Error(fmt::format("--moving-threshold {}: expected a fraction of the diagonal in 0..1", a.moving_threshold));
  if (a.budget_bytes < 0) throw Error(fmt::format("--budget-bytes {}: expected 0 or more", a.budget_bytes));
}

// What --mesh and --anim give: the rest mesh (triangulated), and the shapes (combos, leave-out)
// or the animation (temporal).
struct EvalData {
  Mesh mesh;
  std::optional<BlendshapeSet> set;
  std::optional<Animation> anim;
};

EvalData read_eval_data(const EvalArgs& a) {
  const fs::path anim_path(a.anim);
  std::optional<Mesh> mesh;
  if (!a.mesh.empty()) mesh = read_mesh(a.mesh, read_options());
  EvalData d;
  std::optional<BlendshapeSet>& set = d.set;
  if (a.split == "temporal") {
    if (!mesh) {
      if (fs::is_directory(anim_path)) mesh = read_mesh(find_neutral_mesh(anim_path), read_options());
      else throw Error("--split temporal: give --mesh for the rest pose");
    }
    d.anim = read_animation(anim_path, a.weights, &*mesh, read_options());
  } else {
    if (!fs::is_directory(anim_path))
      throw Error(
          fmt::format("--anim {}: --split {} needs a blendshape folder (or a folder of Jin*.x3d files)", a.anim, a.split));
    if (has_x3d_files(anim_path)) {
      JinExpressions jin = load_jin_expressions(anim_path);
      for (const auto& s : jin.skipped) fmt::print(stderr, "warning: {}\n", printable(s));
      set = std::move(jin.set);
    } else {
      set = read_blendshape_folder(anim_path);
    }
    if (!mesh) mesh = set->neutral;
    if (mesh->num_vertices() != set->neutral.num_vertices())
      throw Error(fmt::format("--mesh {} has {} vertices, the shapes of {} {}", a.mesh, mesh->num_vertices(), a.anim,
                              set->neutral.num_vertices()));
    const double diff = (mesh->V - set->neutral.V).cwiseAbs().maxCoeff();
    if (diff > 1e-6 * bounding_box(mesh->V).diagonal())
      throw Error(fmt::format("--mesh {} is not the neutral of {} (positions differ by up to {:.3g})", a.mesh, a.anim, diff));
  }
  if (mesh->F.rows() == 0) triangulate(*mesh);
  d.mesh = std::move(*mesh);
  return d;
}

FeaturePoints read_eval_points(const EvalArgs& a, const Mesh& mesh) {
  FeaturePoints points = read_points_json(a.points);
  check_points(points, mesh, a.points);
  if (!points_hash_matches(points, mesh)) {
    if (!a.force)
      throw Error(
          fmt::format("{}: the feature points were placed on a mesh with other positions (hash differs); "
                      "pass --force to use them anyway",
                      a.points));
    fmt::print(stderr, "warning: {}: mesh hash differs, used because of --force\n", a.points);
  }
  return points;
}

// The rows --heatmap-rows names, each checked to be one of `methods`.
std::vector<std::string> wanted_heatmap_rows(const std::string& heatmap_rows,
                                             const std::vector<std::unique_ptr<EvalMethod>>& methods) {
  std::vector<std::string> wanted;
  std::stringstream ss(heatmap_rows);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) wanted.push_back(item);
  std::string known;
  for (const auto& m : methods) known += (known.empty() ? "" : ", ") + m->name();
  for (const auto& w : wanted)
    if (std::none_of(methods.begin(), methods.end(), [&](const auto& m) { return m->name() == w; }))
      throw Error(fmt::format("--heatmap-rows: no row named '{}' (rows: {})", w, known));
  return wanted;
}

Split make_split(const EvalArgs& a, const EvalData& d) {
  ComboOptions co;
  co.seed = a.seed;
  co.test_frames = a.test_frames;
  co.train_mixes = a.train_mixes;
  co.max_active = a.max_active;
  co.min_active = std::min(co.min_active, std::max(a.max_active, 1));
  if (a.split == "combos") return combination_split(*d.set, co);
  if (a.split.rfind("leave-out:", 0) == 0) return leave_out_split(*d.set, a.split.substr(10), co);
  if (a.split == "temporal") return temporal_split(*d.anim, a.train_fraction);
  throw Error(fmt::format("--split '{}': expected combos, leave-out:GROUP or temporal", a.split));
}

// The region labels and where they came from: --labels, else a partition of the training frames.
struct EvalLabels {
  Eigen::VectorXi labels;
  std::string source;
};

EvalLabels eval_labels(const EvalArgs& a, const Mesh& mesh, const FeaturePoints& points, const Split& split) {
  EvalLabels l;
  if (!a.labels.empty()) {
    const RegionLabels rl = read_labels_json(a.labels);
    check_labels(rl, mesh, a.labels);
    if (rl.num_regions() != points.size())
      throw Error(fmt::format("{}: {} regions, but {} has {} feature points: the regions must be the points", a.labels,
                              rl.num_regions(), a.points, points.size()));
    for (int i = 0; i < points.size(); ++i)
      if (rl.region_names[i] != points.names[i])
        throw Error(
            fmt::format("{}: region {} is '{}', but feature point {} of {} is '{}': the regions must be "
                        "the points, in their order",
                        a.labels, i, rl.region_names[i], i, a.points, points.names[i]));
    l.labels = rl.labels;
    l.source = a.labels;
  } else {
    // Fitted on the training frames only: the test frames must not shape the regions.
    Animation train;
    train.rest = mesh.V;
    train.frames = split.train;
    PartitionOptions po;
    po.method = parse_partition_method(a.partition);
    po.progress = false;
    po.measure_recovery = false;
    l.labels = partition_mesh(mesh, points.vertices, &train, po).labels;
    l.source = a.partition + " partition of the training frames";
  }
  return l;
}

// The table's options: the skin mask of --mask, the thresholds and budgets, the names shown.
EvalOptions eval_options(const EvalArgs& a, const Mesh& mesh, const Split& split) {
  EvalOptions eo;
  if (a.mask == "auto") {
    eo.metrics.mask = visible_skin_mask(mesh);
    eo.skin_mask_name = "the parts named face or skin";
  } else if (a.mask != "none") {
    const Eigen::VectorXd values = read_values_text(a.mask);
    check_values(values, mesh, a.mask);
    eo.metrics.mask.resize(static_cast<size_t>(values.size()));
    for (Eigen::Index v = 0; v < values.size(); ++v) eo.metrics.mask[static_cast<size_t>(v)] = values[v] != 0.0;
    eo.skin_mask_name = a.mask;
  }
  eo.metrics.moving_threshold = a.moving_threshold;
  eo.budget_bytes = a.budget_bytes;
  eo.budget_like = a.budget_like;
  eo.dataset = a.dataset.empty() ? fs::path(a.anim).filename().string() : a.dataset;
  eo.split = split.name;
  return eo;
}

// The per-region and per-vertex error pictures of the wanted rows (all when none is named), on
// one colour range.
void write_heatmaps(const fs::path& dir, const std::vector<std::string>& wanted, const Mesh& mesh, const EvalReport& report,
                    const Eigen::VectorXi& labels, const std::string& prefix) {
  std::vector<const MethodResult*> rows;
  for (const auto& row : report.rows)
    if (wanted.empty() || std::find(wanted.begin(), wanted.end(), row.name) != wanted.end()) rows.push_back(&row);
  const double top = shared_heatmap_max(rows);
  for (const MethodResult* r : rows)
    for (const auto& p : write_error_heatmaps(dir, prefix, mesh, report, *r, labels, top)) fmt::print("wrote {}\n", p.string());
}

}  // namespace

void add_eval_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "eval", "Evaluate feature-driven reconstruction and compression methods on a train/test split (docs/eval.md)");
  auto a = std::make_shared<EvalArgs>();
  cmd->add_option("--mesh", a->mesh, "rest mesh (.obj .ply .gltf .glb .x3d); default: the blendshape folder's neutral");
  cmd->add_option("--anim", a->anim,
                  "blendshape folder (ICT layout), a folder of Jin*.x3d action units, or any animation for --split "
                  "temporal (.pc2, .gltf/.glb, folder with --weights)")
      ->required();
  cmd->add_option("--weights", a->weights,
                  "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving the blendshape folder (temporal split)");
  cmd->add_option("--points", a->points, "feature points JSON: one per region")->required();
  cmd->add_option("--labels", a->labels, "region labels JSON whose regions are the feature points, in their order");
  cmd->add_option("--partition", a->partition,
                  "without --labels: partition on the TRAINING frames: expand | geodesic | hybrid | cpca")
      ->capture_default_str();
  cmd->add_option("--split", a->split, "combos | leave-out:GROUP (mouth, brow, eye, cheek, nose) | temporal")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "seed of the random mixes")->capture_default_str();
  cmd->add_option("--test-frames", a->test_frames, "random test mixes (combos, leave-out)")->capture_default_str();
  cmd->add_option("--train-mixes", a->train_mixes, "random training mixes added to the shapes")->capture_default_str();
  cmd->add_option("--max-active", a->max_active, "most shapes active in one mix")->capture_default_str();
  cmd->add_option("--train-fraction", a->train_fraction, "temporal: share of the frames that train")->capture_default_str();
  cmd->add_option("--moving-threshold", a->moving_threshold,
                  "a vertex moves when displaced by more than this fraction of the diagonal")
      ->capture_default_str();
  cmd->add_option("--budget-bytes", a->budget_bytes, "total bytes for the compression rows (default: equal stream)");
  cmd->add_option("--budget-like", a->budget_like, "size the compression rows like this feature-driven row's total");
  cmd->add_option("--mask", a->mask,
                  "the visible skin for the skin RMSE: auto (the mesh parts whose material or group is named "
                  "face or skin), none (every vertex), or a values file with one number per vertex (nonzero = skin)")
      ->capture_default_str();
  cmd->add_flag("--thin-plate", a->thin_plate, "also a thin-plate RBF row");
  cmd->add_flag("--cpca-labels", a->cpca_labels, "clustered PCA on the labels instead of Sattler's clusters");
  cmd->add_option("--dataset", a->dataset, "name shown in the tables (default: the animation's file name)");
  cmd->add_flag("--force", a->force, "accept feature points made for a mesh with other positions");
  cmd->add_option("-o,--output", a->out, "results JSON to write")->required();
  cmd->add_option("--md", a->md, "also write the Markdown table here");
  cmd->add_option("--heatmap", a->heatmap, "folder for per-region and per-vertex error pictures");
  cmd->add_option("--heatmap-rows", a->heatmap_rows, "comma-separated rows to draw (default: all)");
  cmd->callback([a] {
    check_eval_args(*a);
    const EvalData data = read_eval_data(*a);
    const Mesh& mesh = data.mesh;
    const FeaturePoints points = read_eval_points(*a, mesh);

    // Checked before the long part of the run.
    auto methods = eval_methods(*a);
    const std::vector<std::string> wanted = wanted_heatmap_rows(a->heatmap_rows, methods);

    const Split split = make_split(*a, data);
    const EvalLabels labels = eval_labels(*a, mesh, points, split);
    EvalInput in{mesh, points.vertices, points.names, labels.labels, points.size(), points.loe, split.train_names};
    EvalOptions eo = eval_options(*a, mesh, split);
    Progress progress(fmt::format("eval: {} rows", methods.size()), static_cast<std::int64_t>(methods.size()));
    eo.progress = &progress;
    const EvalReport report = evaluate(in, split.train, split.test, methods, eo);
    progress.done();

    nlohmann::json j = report_json(report);
    j["labels"] = labels.source;
    j["points"] = a->points;
    j["seed"] = a->seed;
    write_file_atomic(a->out, [&](std::ostream& os) { os << j.dump(2) << "\n"; });
    const std::string md = report_markdown(report);
    if (!a->md.empty()) write_file_atomic(a->md, [&](std::ostream& os) { os << md; });
    fmt::print("{}", md);
    if (!a->heatmap.empty())
      write_heatmaps(a->heatmap, wanted, mesh, report, labels.labels, safe_prefix(eo.dataset + "-" + split.name + "-"));
    fmt::print("wrote {}{}\n", a->out, a->md.empty() ? "" : " and " + a->md);
  });
}

}  // namespace hanimface::cli
