#include "commands.hpp"
#include "face_inputs.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/gltf/gltf_view.hpp"

#include <fmt/format.h>

#include <utility>

namespace hanimface::cli {

namespace {

/// The original frames, the model's decode of their tracks (or of --tracks) and the distance per
/// vertex and key between the two.
ViewFolder original_and_decoded(const FaceArgs& args) {
  FaceArgs original_args = args;
  original_args.model.clear();
  original_args.tracks.clear();
  FaceInputs original = load_face_inputs(original_args, "view", false);
  const FaceModel model = read_model(args.model);
  if (model.num_vertices() != original.mesh.num_vertices())
    throw Error(fmt::format("--model {}: {} vertices, but --anim has {}", args.model, model.num_vertices(),
                            original.mesh.num_vertices()));
  if (!original.curves) throw Error("view: --anim has no frames to compare the decode with");
  const Animation truth = evaluate_blendshapes(*original.expressions, *original.curves);
  Tracks tracks;
  if (!args.tracks.empty()) {
    tracks = read_tracks_csv(args.tracks, model.region_names);
    if (tracks.num_frames() != truth.num_frames())
      throw Error(fmt::format("--tracks {}: {} frames, but --anim has {}", args.tracks, tracks.num_frames(), truth.num_frames()));
  } else {
    tracks = tracks_from_frames(model, truth.frames);
  }
  // The decode keyed at the original's times, so both play in step.
  const double t0 = original.curves->times.front();
  for (int k = 0; k < tracks.num_frames(); ++k)
    tracks.frames[static_cast<size_t>(k)] = (original.curves->times[static_cast<size_t>(k)] - t0) * args.fps;
  ViewFolder view;
  view.decoded = export_face_of_model(model, tracks, args.fps);
  const MatrixXfR decoded = decode(model, tracks);
  MatrixXfR error(truth.num_frames(), model.num_vertices());
  for (int k = 0; k < truth.num_frames(); ++k)
    for (int v = 0; v < model.num_vertices(); ++v)
      error(k, v) = (decoded.block(k, 3 * v, 1, 3) - truth.frames.block(k, 3 * v, 1, 3)).norm();
  view.error = std::move(error);
  if (original.labels) view.decoded->labels = *original.labels;
  if (original.points) view.decoded->points = *original.points;
  view.face = export_face_of_inputs(std::move(original));
  if (view.face.labels.labels.size() == 0) view.face.labels = view.decoded->labels;
  if (!view.face.points) view.face.points = view.decoded->points;
  return view;
}

}  // namespace

void add_view_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("view",
                                 "Write a folder that shows the face in a web browser (three.js, no network): "
                                 "regions, LOE switch, feature points, animation; with --model and --anim the "
                                 "original and the decoded face side by side with the error as a heatmap");
  struct Args {
    FaceArgs face;
    std::string out, title, units;
  };
  auto a = std::make_shared<Args>();
  add_face_options(cmd, a->face);
  cmd->add_option("--title", a->title, "title of the page (default: what is shown)");
  cmd->add_option("--units", a->units, "unit of the positions, for the error's colour bar (e.g. cm)");
  cmd->add_option("-o,--output", a->out, "folder to write (index.html, the .glb files, the JavaScript)")->required();
  cmd->callback([a] {
    const std::filesystem::path assets = viewer_assets_dir();
    ViewFolder view;
    if (!a->face.model.empty() && !a->face.anim.empty()) {
      view = original_and_decoded(a->face);
      view.title = fmt::format("{}: original and decoded by {}", a->face.anim, a->face.model);
    } else {
      view.face = export_face_of_inputs(load_face_inputs(a->face, "view", false));
      view.title = !a->face.model.empty() ? a->face.model : !a->face.anim.empty() ? a->face.anim : a->face.mesh;
    }
    if (!a->title.empty()) view.title = a->title;
    view.units = a->units;
    const ViewStats s = write_view_folder(a->out, view, assets);
    fmt::print(
        "wrote {} ({} files, {} bytes); it loads its files over HTTP: python3 -m http.server -d '{}' 8000, "
        "then open http://localhost:8000/\n",
        a->out, s.files, s.bytes, a->out);
  });
}

}  // namespace hanimface::cli
