#pragma once
/// \file Reading and writing meshes and animations by file type, for the CLI and the pipeline.

#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

struct MeshReadOptions {
  /// A mesh without polygons (a point cloud) is an error: every algorithm here needs a surface.
  bool require_faces = true;
  /// Input defects that the readers repair with a warning (an X3D node with an index out of
  /// range, a weights column naming no shape) are errors instead.
  bool strict = false;
  /// glTF input: the mesh nodes to read by name (GltfReadOptions::mesh_names); empty: the face.
  std::vector<std::string> mesh_names;
};

/// A mesh from .obj, .ply, .gltf, .glb or .x3d (by extension; an X3D humanoid is imported and its
/// segments welded, see import_x3d, and its warnings are reported through warn()); Error listing
/// the known types otherwise. ParseError naming the file when the mesh has no vertices, no
/// polygons (unless `options.require_faces` is false), or a coordinate that is not finite or
/// beyond 1e9 in magnitude.
Mesh read_mesh(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// The checks read_mesh makes, for meshes from elsewhere (`name` is the file named in the error).
void check_mesh(const Mesh& mesh, const std::filesystem::path& name, const MeshReadOptions& options = {});

/// Write a mesh as .obj or .ply (binary little-endian; .ascii.ply for ASCII).
void write_mesh(const std::filesystem::path& path, const Mesh& mesh);

/// An animation from
/// - a .pc2 point cache (rest = `rest` when given, else the first frame),
/// - a .gltf/.glb with morph targets (its weight animation, else one frame per target),
/// - a blendshape folder (neutral OBJ plus expression OBJs, see read_blendshape_folder) driven
///   by `weights_csv` when given (a weights CSV or Rhubarb cues, read_weights_file), else one
///   frame per shape at weight 1.
/// A .csv given as `anim` is an error that says to pass the shape folder with the CSV as weights.
/// When `rest` is given its vertex count must match (Error naming both counts).
/// `options.strict` makes a weights column that names no shape an error (else it is skipped with
/// a warning).
Animation read_animation(const std::filesystem::path& anim, const std::filesystem::path& weights_csv = {},
                         const Mesh* rest = nullptr, const MeshReadOptions& options = {});

/// The expression shapes of a file: a blendshape folder (read_blendshape_folder), a .gltf/.glb's
/// morph targets (names kept), or an X3D face's displacer sets (import_x3d, its warnings reported
/// through warn()). The neutral is the file's mesh. Error for other types.
BlendshapeSet read_shapes(const std::filesystem::path& path, const MeshReadOptions& options = {});

/// Write an animation as .pc2, or as a folder of OBJ frames (`frame_0000.obj` ...; with the frame
/// names when the animation has them, `frame_0000_jawOpen.obj`) over the polygons of `topology`
/// when `path` has no extension.
void write_animation(const std::filesystem::path& path, const Animation& anim, const Mesh* topology = nullptr);

}  // namespace hanimface
