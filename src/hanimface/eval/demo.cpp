#include "hanimface/eval/demo.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/eval/codec_method.hpp"
#include "hanimface/eval/metrics.hpp"
#include "hanimface/eval/retarget_eval.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_export.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/gltf/gltf_view.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"
#include "hanimface/render/render.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <tuple>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

void tick(Progress* progress) {
  if (progress) progress->tick();
}

// The head's animation and its most expressive frame.
struct DemoMotion {
  WeightCurves curves;
  Animation anim;
  int busiest = 0;
  double busiest_displacement = 0.0;
};

// The head, its expressions and their animation, written with pictures of the head and of the
// animation's most expressive frame.
DemoMotion write_head_and_motion(const fs::path& dir, const ProceduralHead& head, Progress* progress) {
  const Mesh& mesh = head.shapes.neutral;
  // The head and its expressions in the blendshape-folder layout any reader of ours takes back.
  write_obj(dir / "head.obj", mesh);
  write_blendshape_folder(dir / "expressions", head.shapes);
  tick(progress);

  DemoMotion motion;
  motion.curves = procedural_head_curves(head);
  write_weights_csv(dir / "weights.csv", motion.curves);
  motion.anim = evaluate_blendshapes(head.shapes, motion.curves);
  const Animation& anim = motion.anim;
  write_pc2(dir / "animation.pc2", anim);
  tick(progress);

  RenderLayers layers;
  for (const auto& [name, vertex] : head.landmarks) layers.points.push_back({vertex, name});
  RenderOptions options;
  options.title = "procedural head (front)";
  write_png(dir / "head_front.png", render_mesh(mesh, mesh.V, layers, options));
  tick(progress);
  options.view = View::Left;
  options.title = "procedural head (left side)";
  write_png(dir / "head_left.png", render_mesh(mesh, mesh.V, layers, options));
  tick(progress);

  // The most expressive frame of the animation, framed like the rest pose.
  int busiest = 0;
  double most = -1;
  for (int k = 0; k < anim.num_frames(); ++k) {
    const double m = (anim.frame(k).cast<double>() - anim.rest).rowwise().norm().sum();
    if (m > most) most = m, busiest = k;
  }
  Eigen::MatrixXd frame = anim.frame(busiest).cast<double>();
  RenderLayers motion_layers;
  motion_layers.values = (frame - anim.rest).rowwise().norm();
  options.view = View::Front;
  options.fit_box = bounding_box(mesh.V);
  options.title = fmt::format("animation frame {} (colour: displacement)", busiest);
  RenderInfo info;
  write_png(dir / "animation_frame.png", render_mesh(mesh, frame, motion_layers, options, &info));
  tick(progress);
  motion.busiest = busiest;
  motion.busiest_displacement = info.value_range ? info.value_range->max : 0.0;
  return motion;
}

// The feature points and the regions they seed.
struct DemoRegions {
  FeaturePoints points;
  Partition expanded, hybrid;
  int basis = 0;  // PCA vectors per region of the recovery errors
};

// Feature points at LOE 3 and the partition they seed: expansion, then the paper's hybrid
// refined by the animation.
DemoRegions write_partition(const fs::path& dir, const Mesh& mesh, const Animation& anim, Progress* progress) {
  DemoRegions result;
  result.points = place_feature_points(mesh, PlacementPreset::ProceduralHead, 3);
  const FeaturePoints& points = result.points;
  write_points_json(dir / "points_loe3.json", points);
  PartitionOptions po;
  po.progress = false;
  result.expanded = partition_mesh(mesh, points.vertices, &anim, po);
  po.method = PartitionMethod::Hybrid;
  result.hybrid = partition_mesh(mesh, points.vertices, &anim, po);
  result.basis = po.basis;
  const Partition& hybrid = result.hybrid;
  write_labels_json(dir / "labels_loe3.json", mesh, hybrid.labels, points.names, hybrid.feature_vertices, 3, "hybrid");
  tick(progress);
  RenderLayers regions;
  regions.labels = hybrid.labels;
  regions.region_names = points.names;
  for (int v : points.vertices) regions.points.push_back({v, ""});
  RenderOptions ro;
  ro.title = fmt::format("procedural head: LOE 3 hybrid partition, {} regions", points.size());
  ro.draw_point_names = false;
  write_png(dir / "partition_loe3.png", render_mesh(mesh, mesh.V, regions, ro));
  tick(progress);
  return result;
}

// The page that shows the head, its regions and the decode beside the original (view/). Returns
// why it could not be written, empty when it was.
std::string write_demo_view(const fs::path& dir, const ProceduralHead& head, const DemoMotion& motion, const DemoRegions& regions,
                            const FaceModel& model, const Tracks& tracks, const MatrixXfR& decoded) {
  const Mesh& mesh = head.shapes.neutral;
  const FeaturePoints& points = regions.points;
  const Partition& hybrid = regions.hybrid;
  const MatrixXfR diff = decoded - motion.anim.frames;
  ViewFolder view;
  view.title = "hanimface demo: the procedural head, original and decoded (LOE 3)";
  view.face.mesh = mesh;
  view.face.labels = {3, "hybrid", hybrid.labels, points.names, hybrid.feature_vertices};
  view.face.points = points;
  view.face.expressions = head.shapes;
  view.face.curves = motion.curves;
  view.decoded = export_face_of_model(model, tracks, motion.anim.fps);
  view.decoded->labels = view.face.labels;
  view.decoded->points = points;
  view.error = MatrixXfR(diff.rows(), mesh.num_vertices());
  for (int k = 0; k < diff.rows(); ++k)
    for (int v = 0; v < mesh.num_vertices(); ++v) (*view.error)(k, v) = diff.block(k, 3 * v, 1, 3).norm();
  view.units = "cm";
  try {
    write_view_folder(dir / "view", view, viewer_assets_dir());
  } catch (const Error& e) {
    return e.what();
  }
  return {};
}

// The codec (paper §3): trained on the 11 expression shapes alone, judged on the animation's
// blends of them, which it never saw; the paper's method and the improved variant side by side.
std::vector<DemoCodecRun> run_codecs(const fs::path& dir, const ProceduralHead& head, const DemoMotion& motion,
                                     const Animation& shapes, const DemoRegions& regions, std::string& view_error,
                                     Progress* progress) {
  const Mesh& mesh = head.shapes.neutral;
  const Animation& anim = motion.anim;
  const Partition& hybrid = regions.hybrid;
  std::vector<DemoCodecRun> runs{{"paper"}, {"region"}};
  Eigen::VectorXd region_error;
  for (auto& run : runs) {
    CodecOptions co;
    co.variant = parse_codec_variant(run.name);
    const FaceModel model =
        fit_face_model(mesh, shapes.frames, hybrid.feature_vertices, hybrid.labels, regions.points.names, 3, co);
    const Tracks tracks = tracks_from_frames(model, anim.frames, anim.start_frame, anim.frame_step);
    const MatrixXfR decoded = decode(model, tracks);
    const ErrorMetrics error = compare_frames(anim.frames, decoded, anim.rest);
    run.rmse = error.rmse;
    run.max = error.max_error;
    run.bytes = model_bytes(model).size();
    if (co.variant == CodecVariant::Region) {
      write_model(dir / "model_loe3.hfm", model);
      write_tracks_csv(dir / "tracks_loe3.csv", tracks);
      Animation decoded_anim = anim;
      decoded_anim.frames = decoded;
      write_pc2(dir / "decoded.pc2", decoded_anim);
      region_error = vertex_rms_error(anim.frames, decoded);
      view_error = write_demo_view(dir, head, motion, regions, model, tracks, decoded);
    }
  }
  tick(progress);
  RenderLayers heat;
  heat.values = region_error;
  RenderOptions ho;
  ho.title = "codec error per vertex (RMS over the animation, cm), region variant, LOE 3";
  write_png(dir / "codec_error_loe3.png", render_mesh(mesh, mesh.V, heat, ho));
  tick(progress);
  return runs;
}

// The codec's error beside RBF's (needs no training) and ridge's (trained on the same shapes),
// per vertex on one colour range: where each one is wrong, at a glance.
void write_error_sheet(const fs::path& dir, const Mesh& mesh, const EvalReport& report) {
  std::vector<const MethodResult*> shown;
  for (const char* name : {"region codec (improved)", "rbf-biharmonic", "ridge"})
    for (const MethodResult& row : report.rows)
      if (row.name == name && row.failure.empty() && row.vertex_rms.size() == mesh.num_vertices()) shown.push_back(&row);
  const double top = std::max(shared_heatmap_max(shown), 1e-12);
  std::vector<Image> panels;
  for (const MethodResult* r : shown) {
    RenderLayers panel_layers;
    panel_layers.values = r->vertex_rms;
    RenderOptions po_panel;
    po_panel.width = po_panel.height = 512;
    po_panel.value_min = 0.0;
    po_panel.value_max = top;
    po_panel.title = fmt::format("{}{}: {:.3g} cm", r->name, r->trains ? " (trained)" : "", r->error.moving_rmse);
    panels.push_back(render_mesh(mesh, mesh.V, panel_layers, po_panel));
  }
  if (!panels.empty()) write_png(dir / "error_codec_rbf_ridge.png", join_side_by_side(panels));
}

// The same split judged against the baselines a user would pick instead (docs/eval.md), with
// the same regions and feature points: one table, as Markdown and JSON.
EvalReport write_evaluation(const fs::path& dir, const ProceduralHead& head, const Animation& anim, const Animation& shapes,
                            const DemoRegions& regions, Progress* progress) {
  const Mesh& mesh = head.shapes.neutral;
  const FeaturePoints& points = regions.points;
  const Partition& hybrid = regions.hybrid;
  auto methods = baseline_methods();
  for (auto& m : codec_methods()) methods.push_back(std::move(m));
  const EvalInput eval_in{mesh, hybrid.feature_vertices, points.names, hybrid.labels, points.size(), 3, head.shapes.names};
  EvalOptions eo;
  eo.dataset = "procedural head LOE 3 (demo)";
  eo.split = "the 120 animation frames, trained on the 11 shapes";
  eo.metrics.mask = visible_skin_mask(mesh);
  eo.skin_mask_name = "the parts named face or skin";
  EvalReport report = evaluate(eval_in, shapes.frames, anim.frames, methods, eo);
  write_error_sheet(dir, mesh, report);
  write_file_atomic(dir / "eval_loe3.md", [&](std::ostream& os) { os << report_markdown(report); });
  write_file_atomic(dir / "eval_loe3.json", [&](std::ostream& os) { os << report_json(report).dump(2) << "\n"; });
  tick(progress);
  return report;
}

}  // namespace

// The shapes onto another identity of the head (a wider face, a longer jaw, a larger nose, thicker
// lips, eyes further apart) built coarser (other vertices, other triangles): a retarget with a
// known answer, the identity's own shapes, none of which the retarget reads. Its points lie on
// the same anatomical vertices as the head's at that resolution (the generator knows them; its
// own recipe would place some by distances the proportions change, docs/retarget.md).
DemoRetarget write_retarget(const fs::path& dir, const ProceduralHead& head, const FeaturePoints& points, Progress* progress) {
  HeadOptions coarse_options;
  coarse_options.resolution = 72;
  const ProceduralHead same_coarse = make_procedural_head(coarse_options);
  const ProceduralHead coarse = make_procedural_head(second_identity(coarse_options));
  const FeaturePoints coarse_points = make_feature_points(coarse.shapes.neutral, 3, place_procedural_head_loe3(same_coarse));
  const RetargetEval e = evaluate_retarget(head.shapes, points, coarse.shapes, coarse_points);
  fs::create_directories(dir / "retarget");
  write_blendshape_folder(dir / "retarget" / "shapes", e.predicted.front());
  write_file_atomic(dir / "retarget" / "retarget.md", [&](std::ostream& os) {
    os << "# The demo head's shapes on another identity of it, built coarser\n\n"
       << "The identity: face width 1.1, jaw length 1.2, nose size 1.2, lip thickness 1.3, eye spacing 1.1 "
          "(`second_identity`); its own shapes are the answer, and the retarget reads none of them.\n\n"
       << fmt::format("{} shapes onto {} vertices; mean over shapes of the RMSE over the moving vertices / no motion:\n\n",
                      e.shapes.size(), coarse.shapes.neutral.num_vertices())
       << "| method | mean | median |\n|---|---|---|\n";
    for (const auto& m : e.summary)
      os << fmt::format("| {} | {:.3f} | {:.3f} |\n", retarget_method_name(m.method), m.mean, m.median);
    os << "\n| shape | moving vertices |";
    for (RetargetMethod m : e.methods) os << " " << retarget_method_name(m) << " |";
    os << "\n|---|---|";
    for (size_t k = 0; k < e.methods.size(); ++k) os << "---|";
    os << "\n";
    for (const auto& x : e.shapes) {
      os << fmt::format("| {} | {} |", x.match.target, x.moving);
      for (double v : x.ratio) os << fmt::format(" {:.3f} |", v);
      os << "\n";
    }
  });
  // The source's jawOpen and smile, then the identity's own and the retargeted ones.
  write_obj(dir / "retarget" / "identity.obj", coarse.shapes.neutral);
  std::vector<Image> panels;
  std::vector<std::string> captions;
  RenderOptions ro;
  ro.width = ro.height = 320;
  const auto moved_by = [](const BlendshapeSet& set, int k) {
    Mesh moved = set.neutral;
    for (int v = 0; v < moved.num_vertices(); ++v)
      for (int j = 0; j < 3; ++j) moved.V(v, j) += set.deltas(k, 3 * v + j);
    return moved;
  };
  for (const char* name : {"jawOpen", "mouthSmile_L"}) {
    const int source = head.shapes.find(name), own = coarse.shapes.find(name), carried = e.predicted.front().find(name);
    if (source < 0 || own < 0 || carried < 0) continue;
    const Mesh from = moved_by(head.shapes, source);
    panels.push_back(render_mesh(from, from.V, {}, ro));
    captions.push_back(fmt::format("{}: source", name));
    const std::tuple<const BlendshapeSet*, int, const char*> sides[] = {{&coarse.shapes, own, "its own"},
                                                                        {&e.predicted.front(), carried, "retargeted"}};
    for (const auto& [set, k, caption] : sides) {
      const Mesh moved = moved_by(*set, k);
      panels.push_back(render_mesh(moved, moved.V, {}, ro));
      captions.push_back(fmt::format("{}: {}", name, caption));
    }
  }
  if (!panels.empty()) write_png(dir / "retarget" / "identity.png", join_side_by_side(panels, captions));
  DemoRetarget r;
  r.target_vertices = coarse.shapes.neutral.num_vertices();
  r.shapes = static_cast<int>(e.shapes.size());
  for (const auto& m : e.summary) {
    if (m.method == RetargetMethod::Surface) r.surface = m.mean;
    if (m.method == RetargetMethod::DeformationTransfer) r.deformation_transfer = m.mean;
    if (m.method == RetargetMethod::RbfWarp) r.rbf = m.mean;
  }
  tick(progress);
  return r;
}

DemoResult run_demo(const DemoOptions& options) {
  const fs::path& dir = options.out;
  const ProceduralHead head = make_procedural_head();
  const Mesh& mesh = head.shapes.neutral;
  tick(options.progress);
  const DemoMotion motion = write_head_and_motion(dir, head, options.progress);
  const DemoRegions regions = write_partition(dir, mesh, motion.anim, options.progress);
  const Animation shapes = shapes_as_frames(head.shapes);

  DemoResult r;
  r.codec = run_codecs(dir, head, motion, shapes, regions, r.view_error, options.progress);
  r.report = write_evaluation(dir, head, motion.anim, shapes, regions, options.progress);
  r.retarget = write_retarget(dir, head, make_feature_points(mesh, 3, place_procedural_head_loe3(head)), options.progress);
  r.vertices = mesh.num_vertices();
  r.polygons = mesh.num_polygons();
  r.parts = head.parts.size();
  r.expressions = head.shapes.num_shapes();
  r.landmarks = head.landmarks.size();
  r.frames = motion.anim.num_frames();
  r.fps = motion.anim.fps;
  r.busiest_frame = motion.busiest;
  r.busiest_displacement = motion.busiest_displacement;
  r.regions = regions.points.size();
  r.basis = regions.basis;
  r.expansion_rmse = regions.expanded.recovery_rmse;
  r.hybrid_rmse = regions.hybrid.recovery_rmse;
  r.hybrid_iterations = regions.hybrid.history.size();
  r.diagonal = bounding_box(mesh.V).diagonal();
  return r;
}

}  // namespace hanimface
