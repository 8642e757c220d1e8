#pragma once
/// \file EXT_meshopt_compression for a tinygltf model the writer built (gltf_write.cpp): its buffer
/// views compressed with meshoptimizer's encoders, and the JSON that tinygltf 2.7 cannot write
/// (buffer-view and buffer extensions) put into the serialized file afterwards.

#include <tiny_gltf.h>

#include <nlohmann/json.hpp>

#include <cstddef>
#include <string>

namespace hanimface::detail {

/// What the serialized file needs beyond tinygltf's JSON.
struct MeshoptPatch {
  nlohmann::json views = nlohmann::json::object();  ///< buffer-view index -> its extension object
  int fallback = -1;                                ///< the uri-less fallback buffer
  std::size_t fallback_bytes = 0;                   ///< its byteLength: the decoded views
};

/// Compresses every buffer view of buffer 0 that an accessor reads and that gets smaller: vertex
/// data and animation keys in ATTRIBUTES mode (their element stride), triangle indices in
/// TRIANGLES mode. Compressed views move to a new fallback buffer (their decoded bytes' place);
/// buffer 0 keeps the encoded streams and the views left as they were. Adds the extension to
/// extensionsUsed and extensionsRequired (players must decode: the fallback holds no bytes).
MeshoptPatch meshopt_compress(tinygltf::Model& model);

/// The file tinygltf serialized (GLB or JSON text), with the patch's extensions and fallback buffer
/// put in. Throws Error when the bytes are not what tinygltf writes.
std::string apply_meshopt_patch(const std::string& file, bool glb, const MeshoptPatch& patch);

}  // namespace hanimface::detail
