#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/progress.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/retarget/track_transfer.hpp"

#include <fmt/format.h>
#include <algorithm>

#include <chrono>
#include <cmath>
#include <optional>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// Feature vertex per labelled region: the labels file's own, else the feature point of that name.
std::vector<int> region_features(const RegionLabels& labels, const FeaturePoints* points, const std::string& labels_file) {
  std::vector<int> out(labels.region_names.size(), -1);
  for (size_t r = 0; r < out.size(); ++r) {
    if (r < labels.feature_vertices.size()) out[r] = labels.feature_vertices[r];
    if (points) {
      for (int i = 0; i < points->size(); ++i)
        if (points->names[static_cast<size_t>(i)] == labels.region_names[r]) {
          if (out[r] >= 0 && out[r] != points->vertices[static_cast<size_t>(i)])
            fmt::print(stderr, "warning: region {}: the labels say feature vertex {}, the points {}; using the points\n",
                       labels.region_names[r], out[r], points->vertices[static_cast<size_t>(i)]);
          out[r] = points->vertices[static_cast<size_t>(i)];
        }
    }
    if (out[r] < 0)
      throw Error(fmt::format("{}: region '{}' has no feature vertex (give --points with a point of that name)", labels_file,
                              labels.region_names[r]));
  }
  return out;
}

/// Frames of an animation file over the model's mesh.
Animation model_frames(const FaceModel& model, const std::string& anim, const std::string& weights, bool strict) {
  MeshReadOptions ro = read_options();
  ro.strict = strict;
  return read_animation(anim, weights, &model.mesh, ro);
}

void add_encode_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "encode",
      "Fit the region model (paper §3): boundary rows, mean value coordinates, the mouth on its bones, the in-span correction");
  struct Args {
    std::string mesh, anim, weights, points, labels, out, variant = "region", weights_kind = "isotropic";
    double lift = 0.25;
    bool no_rigid = false, strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--mesh", a->mesh, "rest mesh (.obj .ply .gltf .glb .x3d)")->required();
  cmd->add_option("--anim", a->anim, "training animation (.pc2, .gltf/.glb, blendshape folder)")->required();
  cmd->add_option("--weights", a->weights, "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder");
  cmd->add_option("--points", a->points, "feature points JSON (one per region)");
  cmd->add_option("--labels", a->labels, "region labels JSON (hanimface partition)")->required();
  cmd->add_option("--variant", a->variant, "region (rows over own + neighbour regions, the in-span correction) | paper")
      ->capture_default_str();
  cmd->add_option("--region-weights", a->weights_kind,
                  "region variant: isotropic (one weight per driver) | matrices (3x3 per driver)")
      ->capture_default_str();
  cmd->add_option("--apex-lift", a->lift, "cage apex height over the representative vertex, in region radii")
      ->capture_default_str();
  cmd->add_flag("--no-rigid", a->no_rigid, "do not remove rigid head motion");
  cmd->add_flag("--strict", a->strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
  cmd->add_option("-o,--output", a->out, "model file to write (.hfm)")->required();
  cmd->callback([a] {
    if (!(a->lift > 0) || !std::isfinite(a->lift))
      throw Error(fmt::format("--apex-lift {}: expected a positive number", a->lift));
    MeshReadOptions ro = read_options();
    ro.strict = a->strict;
    const Mesh mesh = read_mesh(a->mesh, ro);
    const RegionLabels labels = read_labels_json(a->labels);
    check_labels(labels, mesh, a->labels);
    std::optional<FeaturePoints> points;
    if (!a->points.empty()) {
      points = read_points_json(a->points);
      check_points(*points, mesh, a->points);
    }
    const std::vector<int> features = region_features(labels, points ? &*points : nullptr, a->labels);
    const Animation anim = read_animation(a->anim, a->weights, &mesh, ro);
    CodecOptions o;
    o.variant = parse_codec_variant(a->variant);
    o.apex_lift = a->lift;
    if (a->weights_kind != "isotropic" && a->weights_kind != "matrices")
      throw Error(fmt::format("--region-weights '{}': expected isotropic or matrices", a->weights_kind));
    o.isotropic = a->weights_kind == "isotropic";
    o.remove_rigid = !a->no_rigid;
    // The correction's modes are named after the frames they came from (a shape folder's shapes).
    o.frame_names = anim.frame_names.empty() ? &anim.shape_names : &anim.frame_names;
    Progress progress("fitting regions", static_cast<std::int64_t>(features.size()));
    o.progress = &progress;
    const auto t0 = std::chrono::steady_clock::now();
    const FaceModel model = fit_face_model(mesh, anim.frames, features, labels.labels, labels.region_names,
                                           labels.loe ? labels.loe : (points ? points->loe : 0), o);
    progress.done();
    const double fit_s = seconds_since(t0);
    write_model(a->out, model);
    // Training error: how well the model reproduces the frames it was fitted on.
    const MatrixXfR back = decode(model, tracks_from_frames(model, anim.frames));
    const double rmse =
        std::sqrt((back - anim.frames).squaredNorm() / std::max<double>(1.0, static_cast<double>(back.size()) / 3.0));
    const double diag = bounding_box(mesh.V).diagonal();
    fmt::print("{} variant: {} regions, {} frames, {} rigid vertices, fitted in {:.2f} s\n", a->variant, features.size(),
               anim.num_frames(), model.rigid_vertices.size(), fit_s);
    fmt::print("training RMSE {:.4g} ({:.3f}% of the bounding-box diagonal)\n", rmse, 100.0 * rmse / diag);
    fmt::print("wrote {} ({} bytes)\n", a->out, fs::file_size(a->out));
  });
}

void add_tracks_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("tracks", "Per-frame feature-point positions and head pose out of full frames (CSV)");
  struct Args {
    std::string model, frames, weights, out;
    bool strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("MODEL", a->model, "model file (.hfm)")->required();
  cmd->add_option("--from-frames", a->frames, "animation over the model's mesh (.pc2, .gltf/.glb, blendshape folder)")
      ->required();
  cmd->add_option("--weights", a->weights, "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder");
  cmd->add_flag("--strict", a->strict, "a weights column that names no shape is an error");
  cmd->add_option("-o,--output", a->out, "tracks CSV to write")->required();
  cmd->callback([a] {
    const FaceModel model = read_model(a->model);
    const Animation anim = model_frames(model, a->frames, a->weights, a->strict);
    const Tracks t = tracks_from_frames(model, anim.frames, anim.start_frame, anim.frame_step);
    write_tracks_csv(a->out, t);
    fmt::print("{} frames of {} feature points{}\nwrote {}\n", t.num_frames(), t.names.size(),
               t.poses.empty() ? "" : " with the head pose", a->out);
  });
}

void add_decode_command(CLI::App& app) {
  auto* cmd =
      app.add_subcommand("decode", "All vertex positions from feature-point tracks (or from the feature points of full frames)");
  struct Args {
    std::string model, tracks, frames, weights, out, retarget_from;
    bool strict = false, local_frames = false;
    GltfCompressArgs compress;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("MODEL", a->model, "model file (.hfm)")->required();
  auto* tracks = cmd->add_option("--tracks", a->tracks, "tracks CSV (hanimface tracks)");
  auto* frames =
      cmd->add_option("--from-frames", a->frames, "animation over the model's mesh: its feature points drive the decode");
  tracks->excludes(frames);
  auto* retarget_from =
      cmd->add_option("--retarget-from", a->retarget_from,
                      "the tracks are another face's (its model, .hfm): its points' motion is carried into this model's "
                      "frames and sizes, point by point, before the decode (docs/retarget.md)")
          ->needs(tracks);
  cmd->add_flag("--local-frames", a->local_frames,
                "with --retarget-from: also turn and scale each point's motion by its neighbourhood's own similarity "
                "between the faces (helps between smooth variants of one face, not between artists' faces)")
      ->needs(retarget_from);
  cmd->add_option("--weights", a->weights, "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving a blendshape folder");
  cmd->add_flag("--strict", a->strict, "a weights column that names no shape is an error");
  add_gltf_compress_options(cmd, a->compress);
  cmd->add_option("-o,--output", a->out,
                  "output: .pc2, a folder of OBJ frames (no extension), or .glb/.gltf (the "
                  "decoder as morph targets driven by the tracks: any glTF player decodes)")
      ->required();
  cmd->callback([a] {
    if (a->tracks.empty() == a->frames.empty()) throw Error("decode: give exactly one of --tracks and --from-frames");
    const FaceModel model = read_model(a->model);
    Tracks t;
    std::optional<Animation> truth;
    if (!a->retarget_from.empty()) {
      const FaceModel source = read_model(a->retarget_from);
      const Tracks theirs = read_tracks_csv(a->tracks, source.region_names);
      TrackTransferOptions to;
      to.local_frames = a->local_frames;
      TrackTransfer carried = transfer_tracks(source, model, theirs, to);
      fmt::print("retargeted the tracks of {} ({} points) onto {} ({} points): {} shared, scale {:.4g}\n", a->retarget_from,
                 source.num_features(), a->model, model.num_features(), carried.shared, carried.similarity.s);
      if (!carried.unused.empty())
        warn(fmt::format(
            "{}: {} source points the model does not have are not used ({}{})", a->retarget_from, carried.unused.size(),
            fmt::join(carried.unused.begin(), carried.unused.begin() + std::min<size_t>(carried.unused.size(), 5), ", "),
            carried.unused.size() > 5 ? ", ..." : ""));
      t = std::move(carried.tracks);
    } else if (!a->tracks.empty()) {
      t = read_tracks_csv(a->tracks, model.region_names);
    }
    if (!a->tracks.empty()) {
      if (!t.observes_all()) {
        const auto missing = std::count(t.observed.begin(), t.observed.end(), 0);
        fmt::print("{} of {} feature points not in the tracks: filled from the {} given{}\n", missing, model.num_features(),
                   model.num_features() - missing,
                   model.feature_motion.rows() > 0 ? " through the training's feature motion"
                                                   : " by interpolation (the model holds no training motion)");
      }
    } else {
      truth = model_frames(model, a->frames, a->weights, a->strict);
      t = tracks_from_frames(model, truth->frames, truth->start_frame, truth->frame_step);
    }
    const auto t0 = std::chrono::steady_clock::now();
    Animation out;
    out.rest = model.mesh.V;
    out.frames = decode(model, t);
    const double secs = seconds_since(t0);
    if (t.frames.size() >= 2) out.frame_step = t.frames[1] - t.frames[0];
    if (!t.frames.empty()) out.start_frame = t.frames[0];
    if (is_gltf_output(a->out)) write_model_gltf(a->out, model, t, truth ? truth->fps : 30.0, a->compress);
    else write_animation(a->out, out, &model.mesh);
    fmt::print("decoded {} frames of {} vertices in {:.1f} ms\n", out.num_frames(), model.num_vertices(), 1e3 * secs);
    if (truth) {
      const double rmse = std::sqrt((out.frames - truth->frames).squaredNorm() / (static_cast<double>(out.frames.size()) / 3.0));
      fmt::print("RMSE against the frames {:.4g} ({:.3f}% of the bounding-box diagonal)\n", rmse,
                 100.0 * rmse / bounding_box(model.mesh.V).diagonal());
    }
    fmt::print("wrote {}\n", a->out);
  });
}

}  // namespace

void add_codec_commands(CLI::App& app) {
  add_encode_command(app);
  add_tracks_command(app);
  add_decode_command(app);
}

}  // namespace hanimface::cli
