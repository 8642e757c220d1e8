#pragma once
// The inputs export-x3d, export-gltf and view share: a mesh, its labels and points, and either an
// expression set with weights, an animation, or an encoded model with its tracks (or a folder
// written by import-x3d).

#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_export.hpp"
#include "hanimface/gltf/gltf_write.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/tracking/calibration.hpp"
#include "hanimface/tracking/landmark_tracks.hpp"

#include <CLI/CLI.hpp>

#include <optional>
#include <string>

namespace hanimface::cli {

struct FaceArgs {
  std::string from, mesh, labels, points, anim, weights, model, tracks;
  double fps = 30.0;
  bool strict = false;  ///< repairable input defects are errors
};

/// --from --mesh --labels --points --anim --weights --model --tracks --fps --strict.
void add_face_options(CLI::App* cmd, FaceArgs& args);

struct FaceInputs {
  Mesh mesh;
  std::optional<RegionLabels> labels;
  std::optional<FeaturePoints> points;
  std::optional<BlendshapeSet> expressions;  ///< a folder's shapes, or an animation's frames as shapes
  std::optional<WeightCurves> curves;        ///< their weights (a CSV, the animation's frames, or each shape in turn)
  std::optional<FaceModel> model;            ///< with `tracks`; expressions and curves are then empty
  std::optional<Tracks> tracks;
  double fps = 30.0;  ///< --fps: the tracks' frame rate
};

/// Reads and checks what `args` names; Error naming `command` and the option otherwise.
FaceInputs load_face_inputs(FaceArgs args, const std::string& command, bool labels_required);

/// The inputs as a face to export: a model as its decoder's columns driven by the tracks
/// (export_face_of_model), with the given labels and points instead of the model's when given.
ExportFace export_face_of_inputs(FaceInputs inputs);

/// A set of shapes: a blendshape folder, a folder of Web3D Jin*.x3d action units, a glTF with
/// morph targets or an H-Anim X3D face with displacers. Error for a file without shapes.
BlendshapeSet read_shape_source(const std::string& path, bool strict);

/// The feature points of `mesh`: from `file`, else the shipped LOE 3 placement when the mesh is
/// ICT-FaceKit's or the embedded procedural head's; else Error naming `what` and `option`.
FeaturePoints points_of(const Mesh& mesh, const std::string& file, const std::string& what, const std::string& option);

/// --neutral-frame of landmark-tracks and animate: rest, typical or a frame number, into `o`;
/// Error naming `command` otherwise.
void parse_neutral_frame(const std::string& value, LandmarkTrackOptions& o, const std::string& command);

/// Tracks of every feature point through the calibration, each point kept within its training's
/// reach (clamp_to_reach); one warning naming the frames where a point was shortened.
Tracks calibrated_and_bounded(const TrackerCalibration& cal, const Eigen::MatrixXd& rest, const Tracks& observed,
                              const std::string& command);

/// True for a .glb or .gltf file name.
bool is_gltf_output(const std::string& path);

/// --compress and --error-budget of export-gltf and decode -o .glb.
struct GltfCompressArgs {
  bool compress = false;
  double budget = 1e-4;
};
void add_gltf_compress_options(CLI::App* cmd, GltfCompressArgs& a);

/// decode -o OUT.glb: the model and its tracks as glTF (export_face_of_model), with a line of stats.
void write_model_gltf(const std::string& path, const FaceModel& model, const Tracks& tracks, double fps,
                      const GltfCompressArgs& compress = {});

/// One line of what export_gltf wrote.
void print_gltf_stats(const std::string& path, const GltfExportStats& stats, double seconds);

}  // namespace hanimface::cli
