#include "commands.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/hanim/x3d_export.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/formats.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <utility>

namespace hanimface::cli {

namespace fs = std::filesystem;

namespace {

// Without a weights CSV every shape plays once, in turn: one second each, weight 0 -> 1 -> 0, so
// that a browser shows all of them.
WeightCurves each_shape_in_turn(const BlendshapeSet& set, double fps) {
  WeightCurves c;
  c.names = set.names;
  c.fps = fps;
  const int per_shape = std::max(2, static_cast<int>(std::lround(fps)));
  const int frames = per_shape * set.num_shapes() + 1;
  c.W = MatrixXfR::Zero(frames, set.num_shapes());
  for (int k = 0; k < frames; ++k) {
    c.times.push_back(k / fps);
    const int s = k / per_shape;
    if (s >= set.num_shapes()) continue;
    const double u = static_cast<double>(k % per_shape) / per_shape;
    c.W(k, s) = static_cast<float>(u < 0.5 ? 2.0 * u : 2.0 - 2.0 * u);
  }
  return c;
}

// An animation of absolute frames (.pc2, glTF) as one shape per frame (frame minus rest), each at
// weight 1 at its own time and 0 at the others: the browser's linear interpolation of the weights
// then blends neighbouring frames exactly as linear interpolation of the positions would.
std::pair<BlendshapeSet, WeightCurves> frames_as_shapes(const Animation& anim, const Mesh& mesh) {
  BlendshapeSet set;
  set.neutral = mesh;
  const int nf = anim.num_frames(), nv = anim.num_vertices();
  set.deltas.resize(nf, 3 * nv);
  WeightCurves c;
  c.fps = anim.fps;
  c.W = MatrixXfR::Zero(nf, nf);
  for (int k = 0; k < nf; ++k) {
    set.names.push_back(fmt::format("frame_{:04d}", k));
    for (int v = 0; v < nv; ++v)
      for (int j = 0; j < 3; ++j)
        set.deltas(k, 3 * v + j) = anim.frames(k, 3 * v + j) - static_cast<float>(anim.rest(v, j));
    c.times.push_back((anim.start_frame + k * anim.frame_step) / anim.fps);
    c.W(k, k) = 1.0f;
  }
  c.names = set.names;
  return {std::move(set), std::move(c)};
}

}  // namespace

void add_export_x3d_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("export-x3d", "Export a face as an H-Anim X3D 4.0 humanoid: regions as segments or one "
                                               "skin, feature points as sites, expressions as displacers, animation");
  struct Args {
    std::string from, mesh, labels, points, anim, weights, layout = "segments", out, name = "face", model, tracks;
    double fps = 30.0;
    bool no_segment_coord = false, strict = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--from", a->from, "a folder written by import-x3d (mesh.obj, labels.json, points.json, "
                                     "expressions/, weights.csv): re-export it");
  cmd->add_option("--mesh", a->mesh, "mesh (.obj .ply .gltf .glb .x3d); default: the neutral of --anim");
  cmd->add_flag("--strict", a->strict, "repairable defects of the input (an unknown weights column, a bad X3D node) are errors");
  cmd->add_option("--labels", a->labels, "region labels JSON (catalog region names)");
  cmd->add_option("--points", a->points, "feature points JSON: HAnimSites <region>_pt");
  cmd->add_option("--anim", a->anim, "expression set: a blendshape folder (neutral + shape OBJs); or an animation "
                                     "(.pc2, .gltf/.glb): one displacer per frame, each frame's weight 1 at its time");
  cmd->add_option("--model", a->model, "an encoded model (.hfm): its decoder as one displacer per feature point and axis");
  cmd->add_option("--tracks", a->tracks, "tracks CSV driving --model's displacers (hanimface tracks)");
  cmd->add_option("--weights", a->weights, "weights CSV driving the expressions (default: each shape in turn, 1 s each)");
  cmd->add_option("--fps", a->fps, "frame rate of the default animation")->capture_default_str();
  cmd->add_option("--layout", a->layout, "segments | skin")->capture_default_str();
  cmd->add_option("--name", a->name, "HAnimHumanoid name")->capture_default_str();
  cmd->add_flag("--no-segment-coord", a->no_segment_coord,
                "segments layout: leave out the HAnimSegment coord field (schema-valid, but browsers then do not play "
                "segment displacers)");
  cmd->add_option("-o,--output", a->out, "X3D file to write (.x3d)")->required();
  cmd->callback([a] {
    X3dExportOptions o;
    o.layout = parse_x3d_layout(a->layout);
    o.humanoid_name = a->name;
    o.segment_coord = !a->no_segment_coord;
    if (!(a->fps > 0.0) || a->fps > 1e4) throw Error(fmt::format("--fps {}: expected a positive frame rate", a->fps));
    MeshReadOptions ro;
    ro.strict = a->strict;
    WeightMatchOptions wo;
    wo.strict = a->strict;
    if (!a->from.empty()) {
      const fs::path dir(a->from);
      if (!fs::is_directory(dir)) throw Error(fmt::format("--from {}: not a folder", a->from));
      auto in_dir = [&](std::string& field, const char* name) {
        if (field.empty() && fs::exists(dir / name)) field = (dir / name).string();
      };
      in_dir(a->mesh, "mesh.obj");
      in_dir(a->labels, "labels.json");
      in_dir(a->points, "points.json");
      if (a->anim.empty() && fs::exists(dir / "expressions" / "neutral.obj") &&
          std::distance(fs::directory_iterator(dir / "expressions"), fs::directory_iterator{}) > 1)
        a->anim = (dir / "expressions").string();
      if (!a->anim.empty()) in_dir(a->weights, "weights.csv");
      if (a->mesh.empty()) throw Error(fmt::format("--from {}: no mesh.obj (expected a folder written by import-x3d)", a->from));
    }
    if (a->labels.empty()) throw Error("export-x3d: --labels is required (or --from a folder with labels.json)");
    X3dFace face;
    std::optional<BlendshapeSet> shapes;
    std::optional<FaceModel> model;
    if (!a->model.empty()) {
      if (!a->anim.empty()) throw Error("export-x3d: give --anim or --model, not both");
      if (a->tracks.empty()) throw Error("export-x3d: --model needs --tracks (the feature tracks that drive it)");
      model = read_model(a->model);
      if (a->mesh.empty()) face.mesh = model->mesh;
    } else if (!a->tracks.empty()) {
      throw Error("export-x3d: --tracks needs --model");
    }
    const bool frames = !a->anim.empty() && !fs::is_directory(a->anim);
    if (!a->anim.empty() && !frames) shapes = read_blendshape_folder(a->anim);
    if (!a->mesh.empty()) face.mesh = read_mesh(a->mesh, ro);
    else if (shapes) face.mesh = shapes->neutral;
    else if (model) {
      // the model's own rest mesh
    } else throw Error("export-x3d: --mesh is required (or --anim with a blendshape folder, whose neutral mesh is used)");
    if (frames) {
      const Animation anim = read_animation(a->anim, a->weights, &face.mesh, ro);
      auto [set, curves] = frames_as_shapes(anim, face.mesh);
      shapes = std::move(set);
      face.curves = std::move(curves);
      a->weights.clear();  // used by read_animation
    }
    if (model) {
      if (face.mesh.num_vertices() != model->num_vertices())
        throw Error(fmt::format("--model {}: {} vertices, but the mesh has {}", a->model, model->num_vertices(), face.mesh.num_vertices()));
      shapes = decoder_columns(*model);
      face.curves = tracks_as_weights(*model, read_tracks_csv(a->tracks, model->region_names), a->fps);
    }
    face.labels = read_labels_json(a->labels);
    check_labels(face.labels, face.mesh, a->labels);
    if (!a->points.empty()) {
      FeaturePoints points = read_points_json(a->points);
      check_points(points, face.mesh, a->points);
      if (!points_hash_matches(points, face.mesh))
        fmt::print(stderr, "warning: {}: the points were placed on a mesh with other positions than the one exported\n", a->points);
      face.points = std::move(points);
    }
    if (shapes) {
      if (shapes->neutral.num_vertices() != face.mesh.num_vertices())
        throw Error(fmt::format("--anim {}: {} vertices, but the mesh has {}", a->anim, shapes->neutral.num_vertices(),
                                face.mesh.num_vertices()));
      if (face.curves) {
        // frames of an animation, already timed
      } else if (!a->weights.empty())
        face.curves = match_weights_to_shapes(read_weights_csv(a->weights, a->fps), *shapes, a->weights, wo);
      else if (shapes->num_shapes() > 0)
        face.curves = each_shape_in_turn(*shapes, a->fps);
      face.expressions = std::move(shapes);
    } else if (!a->weights.empty()) {
      throw Error("--weights needs --anim (the expression set they drive)");
    }
    const X3dExportStats s = export_x3d(a->out, face, o);
    fmt::print("{}: {} layout, {} vertices, {} polygons, {} segments, {} joints, {} sites, {} displacers ({} displaced "
               "vertex entries), {} interpolators, {} bytes\n",
               a->out, a->layout, face.mesh.num_vertices(), face.mesh.num_polygons(), s.segments, s.joints, s.sites,
               s.displacers, s.displaced_vertices, s.interpolators, s.bytes);
  });
}

}  // namespace hanimface::cli
