#pragma once
/// \file Reading and writing meshes and animations by file type, for the CLI and the pipeline.

#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <filesystem>

namespace hanimface {

/// A mesh from .obj, .ply, .gltf or .glb (by extension); Error listing the known types otherwise.
Mesh read_mesh(const std::filesystem::path& path);

/// Write a mesh as .obj or .ply (binary little-endian; .ascii.ply for ASCII).
void write_mesh(const std::filesystem::path& path, const Mesh& mesh);

/// An animation from
/// - a .pc2 point cache (rest = `rest` when given, else the first frame),
/// - a .gltf/.glb with morph targets (its weight animation, else one frame per target),
/// - a blendshape folder (neutral OBJ plus expression OBJs, see read_blendshape_folder) driven
///   by `weights_csv` when given, else one frame per shape at weight 1.
/// A .csv given as `anim` is an error that says to pass the shape folder with the CSV as weights.
/// When `rest` is given its vertex count must match (Error naming both counts).
Animation read_animation(const std::filesystem::path& anim, const std::filesystem::path& weights_csv = {},
                         const Mesh* rest = nullptr);

/// Write an animation as .pc2, or as a folder of OBJ frames (`frame_0000.obj` ...) over the
/// polygons of `topology` when `path` has no extension.
void write_animation(const std::filesystem::path& path, const Animation& anim, const Mesh* topology = nullptr);

}  // namespace hanimface
