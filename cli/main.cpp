#include "commands.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <exception>

int main(int argc, char** argv) {
  CLI::App app{"hanimface: region-based 3D facial expression modeling (Choi, Yoo, Lee, Brutzman, Web3D 2016)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "hanimface 0.1.0");
  hanimface::cli::add_info_command(app);
  hanimface::cli::add_convert_command(app);
  hanimface::cli::add_render_command(app);
  hanimface::cli::add_landmarks_command(app);
  hanimface::cli::add_landmark_points_commands(*app.get_subcommand("landmarks"));
  hanimface::cli::add_landmark_transfer_command(*app.get_subcommand("landmarks"));
  hanimface::cli::add_partition_command(app);
  hanimface::cli::add_import_x3d_command(app);
  hanimface::cli::add_codec_commands(app);
  hanimface::cli::add_eval_command(app);
  hanimface::cli::add_export_x3d_command(app);
  hanimface::cli::add_export_gltf_command(app);
  hanimface::cli::add_view_command(app);
  hanimface::cli::add_demo_command(app);
  hanimface::cli::add_track_commands(app);
  hanimface::cli::add_animate_command(app);
  hanimface::cli::add_retarget_commands(app);
  hanimface::cli::add_mesh_name_option(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    // One line, non-zero exit: the library's messages already name the file and place.
    fmt::print(stderr, "hanimface: error: {}\n", hanimface::printable(e.what()));
    return 1;
  }
  return 0;
}
