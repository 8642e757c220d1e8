#include "face_inputs.hpp"
#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/placement.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <utility>

namespace hanimface::cli {

namespace {

std::vector<std::string>& mesh_name_choice() {
  static std::vector<std::string> names;
  return names;
}

void add_mesh_name_to(CLI::App& cmd) {
  const auto subs = cmd.get_subcommands([](CLI::App*) { return true; });
  if (!subs.empty()) {
    for (CLI::App* sub : subs) add_mesh_name_to(*sub);
    return;
  }
  if (cmd.get_name() == "demo") return;  // reads only the embedded head
  cmd.add_option("--mesh-name", mesh_name_choice(),
                 "glTF input: read the mesh node of this name (node or mesh name; repeat to merge several); default: "
                 "the face, the meshes sharing the largest mesh's morph targets");
}

}  // namespace

void add_mesh_name_option(CLI::App& app) { add_mesh_name_to(app); }

MeshReadOptions read_options() {
  MeshReadOptions o;
  o.mesh_names = mesh_name_choice();
  return o;
}

namespace fs = std::filesystem;

BlendshapeSet read_shape_source(const std::string& path, bool strict) {
  const fs::path p(path);
  if (fs::is_directory(p))
    for (const auto& e : fs::directory_iterator(p))
      if (e.path().filename().string().starts_with("Jin") && e.path().extension() == ".x3d") return load_jin_expressions(p).set;
  MeshReadOptions o = read_options();
  o.strict = strict;
  BlendshapeSet set = read_shapes(p, o);
  if (set.num_shapes() == 0 && !fs::is_directory(p))
    throw Error(fmt::format("{}: no expression shapes (morph targets, displacers) in the file", path));
  return set;
}

FeaturePoints points_of(const Mesh& mesh, const std::string& file, const std::string& what, const std::string& option) {
  if (!file.empty()) {
    FeaturePoints p = read_points_json(file);
    check_points(p, mesh, file);
    return p;
  }
  if (const auto preset = detect_placement_preset(mesh)) return place_feature_points(mesh, *preset, 3);
  throw Error(fmt::format("{}: give its feature points with {} (hanimface landmarks transfer places them)", what, option));
}

void parse_neutral_frame(const std::string& value, LandmarkTrackOptions& o, const std::string& command) {
  if (value == "rest") {
    o.neutral = NeutralReference::Rest;
  } else if (value == "typical") {
    o.neutral = NeutralReference::Typical;
  } else {
    o.neutral = NeutralReference::Frame;
    const char* end = value.data() + value.size();
    const auto [at, ec] = std::from_chars(value.data(), end, o.neutral_frame);
    if (ec != std::errc() || at != end)
      throw Error(fmt::format("{}: --neutral-frame '{}': expected rest, typical or a frame number", command, value));
  }
}

Tracks calibrated_and_bounded(const TrackerCalibration& cal, const Eigen::MatrixXd& rest, const Tracks& observed,
                              const std::string& command) {
  Tracks t = calibrated_tracks(cal, rest, observed);
  const std::vector<double> clamped = clamp_to_reach(t, cal, rest);
  if (!clamped.empty()) {
    std::string list;
    for (size_t i = 0; i < clamped.size(); ++i) list += fmt::format("{}{:g}", i ? ", " : "", clamped[i]);
    warn(
        fmt::format("{}: in {} of {} frames ({}) feature points move beyond 1.25 times the farthest the face's training "
                    "moves them: shortened to that",
                    command, clamped.size(), t.num_frames(), excerpt(list, 200)));
  }
  return t;
}

void add_face_options(CLI::App* cmd, FaceArgs& a) {
  cmd->add_option("--from", a.from,
                  "a folder written by import-x3d (mesh.obj, labels.json, points.json, "
                  "expressions/, weights.csv): export it");
  cmd->add_option("--mesh", a.mesh, "mesh (.obj .ply .gltf .glb .x3d); default: the neutral of --anim, or the model's");
  cmd->add_option("--labels", a.labels, "region labels JSON (catalog region names)");
  cmd->add_option("--points", a.points, "feature points JSON");
  cmd->add_option("--anim", a.anim,
                  "expression set: a blendshape folder (neutral + shape OBJs) or a .gltf/.glb's morph targets (names "
                  "kept); or a .pc2 animation: one shape per frame, each frame's weight 1 at its time");
  cmd->add_option("--model", a.model, "an encoded model (.hfm): its decoder as one shape per feature point and axis");
  cmd->add_option("--tracks", a.tracks, "tracks CSV driving --model (hanimface tracks)");
  cmd->add_option("--weights", a.weights,
                  "weights CSV or Rhubarb lip-sync cues (.json, .tsv) driving the expressions (default: a glTF's own "
                  "animation, else each shape in turn, 1 s each)");
  cmd->add_option("--fps", a.fps, "frame rate of the default animation, of the tracks and of Rhubarb cues given as --weights")
      ->capture_default_str();
  cmd->add_flag("--strict", a.strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
}

FaceInputs load_face_inputs(FaceArgs a, const std::string& command, bool labels_required) {
  if (!(a.fps > 0.0) || a.fps > 1e4) throw Error(fmt::format("--fps {}: expected a positive frame rate", a.fps));
  MeshReadOptions ro = read_options();
  ro.strict = a.strict;
  WeightMatchOptions wo;
  wo.strict = a.strict;
  if (!a.from.empty()) {
    const fs::path dir(a.from);
    if (!fs::is_directory(dir)) throw Error(fmt::format("--from {}: not a folder", a.from));
    auto in_dir = [&](std::string& field, const char* name) {
      if (field.empty() && fs::exists(dir / name)) field = (dir / name).string();
    };
    in_dir(a.mesh, "mesh.obj");
    in_dir(a.labels, "labels.json");
    in_dir(a.points, "points.json");
    if (a.anim.empty() && fs::exists(dir / "expressions" / "neutral.obj") &&
        std::distance(fs::directory_iterator(dir / "expressions"), fs::directory_iterator{}) > 1)
      a.anim = (dir / "expressions").string();
    if (!a.anim.empty()) in_dir(a.weights, "weights.csv");
    if (a.mesh.empty()) throw Error(fmt::format("--from {}: no mesh.obj (expected a folder written by import-x3d)", a.from));
  }
  if (labels_required && a.labels.empty())
    throw Error(fmt::format("{}: --labels is required (or --from a folder with labels.json)", command));
  FaceInputs in;
  in.fps = a.fps;
  if (!a.model.empty()) {
    if (!a.anim.empty()) throw Error(fmt::format("{}: give --anim or --model, not both", command));
    if (a.tracks.empty()) throw Error(fmt::format("{}: --model needs --tracks (the feature tracks that drive it)", command));
    in.model = read_model(a.model);
  } else if (!a.tracks.empty()) {
    throw Error(fmt::format("{}: --tracks needs --model", command));
  }
  // A glTF's morph targets are a blendshape set (names kept), driven by --weights or its own
  // animation; other files are animations of absolute frames.
  const std::string anim_ext = a.anim.empty() ? std::string() : lower_extension(a.anim);
  const bool gltf_shapes = anim_ext == ".gltf" || anim_ext == ".glb";
  const bool frames = !a.anim.empty() && !fs::is_directory(a.anim) && !gltf_shapes;
  if (!a.anim.empty() && fs::is_directory(a.anim)) in.expressions = read_blendshape_folder(a.anim);
  if (gltf_shapes) {
    GltfReadOptions go;
    go.mesh_names = ro.mesh_names;
    GltfScene scene = read_gltf(a.anim, go);
    check_mesh(scene.shapes.neutral, a.anim, ro);
    in.expressions = std::move(scene.shapes);
    if (a.weights.empty() && scene.curves) in.curves = std::move(scene.curves);
  }
  if (!a.mesh.empty()) in.mesh = read_mesh(a.mesh, ro);
  else if (in.expressions) in.mesh = in.expressions->neutral;
  else if (in.model) in.mesh = in.model->mesh;
  else
    throw Error(fmt::format("{}: --mesh is required (or --anim with a blendshape folder, whose neutral mesh is used, or --model)",
                            command));
  if (frames) {
    const Animation anim = read_animation(a.anim, a.weights, &in.mesh, ro);
    auto [set, curves] = frames_as_shapes(anim, in.mesh);
    in.expressions = std::move(set);
    in.curves = std::move(curves);
    a.weights.clear();  // used by read_animation
  }
  if (in.model) {
    if (in.mesh.num_vertices() != in.model->num_vertices())
      throw Error(
          fmt::format("--model {}: {} vertices, but the mesh has {}", a.model, in.model->num_vertices(), in.mesh.num_vertices()));
    in.tracks = read_tracks_csv(a.tracks, in.model->region_names);
  }
  if (!a.labels.empty()) {
    in.labels = read_labels_json(a.labels);
    check_labels(*in.labels, in.mesh, a.labels);
  }
  if (!a.points.empty()) {
    FeaturePoints points = read_points_json(a.points);
    check_points(points, in.mesh, a.points);
    if (!points_hash_matches(points, in.mesh))
      fmt::print(stderr, "warning: {}: the points were placed on a mesh with other positions than the one exported\n", a.points);
    in.points = std::move(points);
  }
  if (in.expressions) {
    if (in.expressions->neutral.num_vertices() != in.mesh.num_vertices())
      throw Error(fmt::format("--anim {}: {} vertices, but the mesh has {}", a.anim, in.expressions->neutral.num_vertices(),
                              in.mesh.num_vertices()));
    if (in.curves) {
      // frames of an animation, already timed
    } else if (!a.weights.empty()) {
      in.curves = read_weights_file(a.weights, *in.expressions, a.fps, wo);
    } else if (in.expressions->num_shapes() > 0) {
      in.curves = each_shape_in_turn(*in.expressions, a.fps);
    }
  } else if (!a.weights.empty()) {
    throw Error("--weights needs --anim (the expression set they drive)");
  }
  return in;
}

ExportFace export_face_of_inputs(FaceInputs in) {
  ExportFace face;
  if (in.model) {
    face = export_face_of_model(*in.model, *in.tracks, in.fps);
    face.mesh = std::move(in.mesh);  // the model's rest mesh, or --mesh with the same vertices
  } else {
    face.mesh = std::move(in.mesh);
    face.expressions = std::move(in.expressions);
    face.curves = std::move(in.curves);
  }
  if (in.labels) face.labels = std::move(*in.labels);
  if (in.points) face.points = std::move(in.points);
  return face;
}

}  // namespace hanimface::cli
