#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/eval/codec_method.hpp"
#include "hanimface/eval/evaluate.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_export.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_view.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"
#include "hanimface/render/render.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>

namespace hanimface::cli {

namespace fs = std::filesystem;

void add_demo_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Run the pipeline on the embedded procedural head and write its results");
  auto out = std::make_shared<std::string>("hanimface-demo");
  cmd->add_option("--out", *out, "output folder")->capture_default_str();
  cmd->callback([=] {
    const auto t0 = std::chrono::steady_clock::now();
    const fs::path dir(*out);
    Progress progress("demo", 11);
    const ProceduralHead head = make_procedural_head();
    const Mesh& mesh = head.shapes.neutral;
    progress.tick();

    // The head and its expressions in the blendshape-folder layout any reader of ours takes back.
    write_obj(dir / "head.obj", mesh);
    write_blendshape_folder(dir / "expressions", head.shapes);
    progress.tick();

    const WeightCurves curves = procedural_head_curves(head);
    write_weights_csv(dir / "weights.csv", curves);
    const Animation anim = evaluate_blendshapes(head.shapes, curves);
    write_pc2(dir / "animation.pc2", anim);
    progress.tick();

    RenderLayers layers;
    for (const auto& [name, vertex] : head.landmarks) layers.points.push_back({vertex, name});
    RenderOptions options;
    options.title = "procedural head (front)";
    write_png(dir / "head_front.png", render_mesh(mesh, mesh.V, layers, options));
    progress.tick();
    options.view = View::Left;
    options.title = "procedural head (left side)";
    write_png(dir / "head_left.png", render_mesh(mesh, mesh.V, layers, options));
    progress.tick();

    // The most expressive frame of the animation, framed like the rest pose.
    int busiest = 0;
    double most = -1;
    for (int k = 0; k < anim.num_frames(); ++k) {
      const double m = (anim.frame(k).cast<double>() - anim.rest).rowwise().norm().sum();
      if (m > most) most = m, busiest = k;
    }
    Eigen::MatrixXd frame = anim.frame(busiest).cast<double>();
    RenderLayers motion;
    motion.values = (frame - anim.rest).rowwise().norm();
    options.view = View::Front;
    options.fit_box = bounding_box(mesh.V);
    options.title = fmt::format("animation frame {} (colour: displacement)", busiest);
    RenderInfo info;
    write_png(dir / "animation_frame.png", render_mesh(mesh, frame, motion, options, &info));
    progress.tick();

    // Feature points at LOE 3 and the partition they seed: expansion, then the paper's hybrid
    // refined by the animation.
    const FeaturePoints points = place_feature_points(mesh, PlacementPreset::ProceduralHead, 3);
    write_points_json(dir / "points_loe3.json", points);
    PartitionOptions po;
    po.progress = false;
    const Partition expanded = partition_mesh(mesh, points.vertices, &anim, po);
    po.method = PartitionMethod::Hybrid;
    const Partition hybrid = partition_mesh(mesh, points.vertices, &anim, po);
    write_labels_json(dir / "labels_loe3.json", mesh, hybrid.labels, points.names, hybrid.feature_vertices, 3, "hybrid");
    progress.tick();
    RenderLayers regions;
    regions.labels = hybrid.labels;
    regions.region_names = points.names;
    for (int v : points.vertices) regions.points.push_back({v, ""});
    RenderOptions ro;
    ro.title = fmt::format("procedural head: LOE 3 hybrid partition, {} regions", points.size());
    ro.draw_point_names = false;
    write_png(dir / "partition_loe3.png", render_mesh(mesh, mesh.V, regions, ro));
    progress.tick();

    // The codec (paper §3): trained on the 11 expression shapes alone, judged on the animation's
    // blends of them, which it never saw; the paper's method and the improved variant side by side.
    const Animation shapes = shapes_as_frames(head.shapes);
    struct CodecRun {
      const char* name;
      double rmse = 0, max = 0;
      size_t bytes = 0;
    };
    std::vector<CodecRun> runs{{"paper"}, {"region"}};
    Eigen::VectorXd region_error;
    for (auto& run : runs) {
      CodecOptions co;
      co.variant = parse_codec_variant(run.name);
      const FaceModel model = fit_face_model(mesh, shapes.frames, hybrid.feature_vertices, hybrid.labels, points.names, 3, co);
      const Tracks tracks = tracks_from_frames(model, anim.frames, anim.start_frame, anim.frame_step);
      const MatrixXfR decoded = decode(model, tracks);
      const MatrixXfR diff = decoded - anim.frames;
      Eigen::VectorXd per_vertex = Eigen::VectorXd::Zero(mesh.num_vertices());
      for (int k = 0; k < diff.rows(); ++k)
        for (int v = 0; v < mesh.num_vertices(); ++v) {
          const double e = diff.block(k, 3 * v, 1, 3).squaredNorm();
          per_vertex[v] += e;
          run.max = std::max(run.max, std::sqrt(e));
        }
      run.rmse = std::sqrt(per_vertex.sum() / (static_cast<double>(diff.rows()) * mesh.num_vertices()));
      run.bytes = model_bytes(model).size();
      if (co.variant == CodecVariant::Region) {
        write_model(dir / "model_loe3.hfm", model);
        write_tracks_csv(dir / "tracks_loe3.csv", tracks);
        Animation decoded_anim = anim;
        decoded_anim.frames = decoded;
        write_pc2(dir / "decoded.pc2", decoded_anim);
        region_error = (per_vertex / static_cast<double>(diff.rows())).cwiseSqrt();
        // The page that shows the head, its regions and the decode beside the original (view/).
        ViewFolder view;
        view.title = "hanimface demo: the procedural head, original and decoded (LOE 3)";
        view.face.mesh = mesh;
        view.face.labels = {3, "hybrid", hybrid.labels, points.names, hybrid.feature_vertices};
        view.face.points = points;
        view.face.expressions = head.shapes;
        view.face.curves = curves;
        view.decoded = export_face_of_model(model, tracks, anim.fps);
        view.decoded->labels = view.face.labels;
        view.decoded->points = points;
        view.error = MatrixXfR(diff.rows(), mesh.num_vertices());
        for (int k = 0; k < diff.rows(); ++k)
          for (int v = 0; v < mesh.num_vertices(); ++v) (*view.error)(k, v) = diff.block(k, 3 * v, 1, 3).norm();
        view.units = "cm";
        try {
          write_view_folder(dir / "view", view, viewer_assets_dir());
        } catch (const Error& e) {
          fmt::print(stderr, "warning: demo: no view/ folder: {}\n", e.what());
        }
      }
    }
    progress.tick();
    RenderLayers heat;
    heat.values = region_error;
    RenderOptions ho;
    ho.title = "codec error per vertex (RMS over the animation, cm), region variant, LOE 3";
    write_png(dir / "codec_error_loe3.png", render_mesh(mesh, mesh.V, heat, ho));
    progress.tick();
    // The same split judged against the baselines a user would pick instead (docs/eval.md), with
    // the same regions and feature points: one table, as Markdown and JSON.
    auto methods = baseline_methods();
    for (auto& m : codec_methods()) methods.push_back(std::move(m));
    const EvalInput eval_in{mesh, hybrid.feature_vertices, points.names, hybrid.labels, points.size(), 3, head.shapes.names};
    EvalOptions eo;
    eo.dataset = "procedural head LOE 3 (demo)";
    eo.split = "the 120 animation frames, trained on the 11 shapes";
    eo.metrics.mask = visible_skin_mask(mesh);
    eo.skin_mask_name = "the parts named face or skin";
    const EvalReport report = evaluate(eval_in, shapes.frames, anim.frames, methods, eo);
    // The codec's error beside RBF's (needs no training) and ridge's (trained on the same shapes),
    // per vertex on one colour range: where each one is wrong, at a glance.
    {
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
    write_file_atomic(dir / "eval_loe3.md", [&](std::ostream& os) { os << report_markdown(report); });
    write_file_atomic(dir / "eval_loe3.json", [&](std::ostream& os) { os << report_json(report).dump(2) << "\n"; });
    progress.tick();
    progress.done();

    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fmt::print("procedural head: {} vertices, {} polygons, {} parts, {} expressions, {} landmarks\n", mesh.num_vertices(),
               mesh.num_polygons(), head.parts.size(), head.shapes.num_shapes(), head.landmarks.size());
    fmt::print("animation: {} frames at {} fps; frame {} moves up to {:.3g} cm\n", anim.num_frames(), anim.fps, busiest,
               info.value_range ? info.value_range->max : 0.0);
    fmt::print(
        "partition at LOE 3 ({} regions): PCA recovery RMSE with {} vectors per region: expansion {:.4g} cm, "
        "hybrid {:.4g} cm after {} iterations\n",
        points.size(), po.basis, expanded.recovery_rmse, hybrid.recovery_rmse, hybrid.history.size());
    const double diag = bounding_box(mesh.V).diagonal();
    fmt::print("codec at LOE 3, trained on the {} shapes, tested on the {} animation frames (unseen blends):\n",
               head.shapes.num_shapes(), anim.num_frames());
    for (const auto& run : runs)
      fmt::print("  {:7} RMSE over all vertices {:.4f} cm ({:.3f}% of the diagonal), max {:.3f} cm, model {} bytes\n", run.name,
                 run.rmse, 100 * run.rmse / diag, run.max, run.bytes);
    fmt::print(
        "against the baselines on the same frames (RMSE in cm over the moving vertices and over the moving skin; "
        "\"trained\": fitted on the 11 shapes; eval_loe3.md, error_codec_rbf_ridge.png):\n");
    size_t width = 0;
    for (const MethodResult& row : report.rows) width = std::max(width, row.name.size());
    fmt::print("  {:{}} {:>7}  {:>8}  {:>8}\n", "", width, "", "moving", "skin");
    for (const MethodResult& row : report.rows)
      if (row.failure.empty())
        fmt::print("  {:{}} {:>7}  {:8.3g}  {:8.3g}\n", row.name, width, row.trains ? "trained" : "", row.error.moving_rmse,
                   row.error.mask_rmse);
      else fmt::print("  {:{}} failed: {}\n", row.name, width, row.failure);
    fmt::print(
        "wrote {} (head.obj, expressions/, weights.csv, animation.pc2, points_loe3.json, labels_loe3.json, "
        "model_loe3.hfm, tracks_loe3.csv, decoded.pc2, eval_loe3.md, eval_loe3.json, head_front.png, "
        "head_left.png, animation_frame.png, partition_loe3.png, codec_error_loe3.png, error_codec_rbf_ridge.png, view/) in "
        "{:.2f} s\n",
        dir.string(), secs);
  });
}

}  // namespace hanimface::cli
