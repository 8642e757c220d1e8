#pragma once
// Each subcommand lives in its own cli/cmd_*.cpp and only wires library calls.

#include "hanimface/formats/formats.hpp"

#include <CLI/CLI.hpp>

namespace hanimface::cli {

void add_info_command(CLI::App& app);
void add_convert_command(CLI::App& app);
void add_render_command(CLI::App& app);
void add_demo_command(CLI::App& app);
void add_partition_command(CLI::App& app);
void add_import_x3d_command(CLI::App& app);
/// encode, tracks and decode (the region codec).
void add_codec_commands(CLI::App& app);
void add_eval_command(CLI::App& app);
void add_export_x3d_command(CLI::App& app);
void add_export_gltf_command(CLI::App& app);
void add_view_command(CLI::App& app);
void add_landmarks_command(CLI::App& app);
/// Adds `check` and `place` to the `landmarks` subcommand.
void add_landmark_points_commands(CLI::App& landmarks);
void add_landmark_transfer_command(CLI::App& landmarks);
/// track, landmark-map, landmark-tracks and track-eval (faces driven from video, docs/tracking.md).
void add_track_commands(CLI::App& app);
/// animate: a video to an animated face in one step (docs/tracking.md).
void add_animate_command(CLI::App& app);
/// retarget and retarget-eval (shapes carried between faces, docs/retarget.md).
void add_retarget_commands(CLI::App& app);

/// Adds `--mesh-name NAME` (repeatable: the glTF mesh nodes to read) to every command under `app`
/// that reads a mesh.
void add_mesh_name_option(CLI::App& app);
/// Read options for this run: the defaults with the `--mesh-name` choice.
MeshReadOptions read_options();

}  // namespace hanimface::cli
