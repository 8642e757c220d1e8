#include "hanimface/gltf/gltf_meshopt_write.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <meshoptimizer.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <vector>

namespace hanimface::detail {

namespace {

constexpr const char* kExt = "EXT_meshopt_compression";

size_t element_bytes(const tinygltf::Accessor& a) {
  return static_cast<size_t>(tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(a.componentType)) *
                             tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(a.type)));
}

void pad4(std::vector<unsigned char>& b) {
  while (b.size() % 4) b.push_back(0);
}

void add_unique(std::vector<std::string>& list, const std::string& name) {
  if (std::find(list.begin(), list.end(), name) == list.end()) list.push_back(name);
}

// The encoded stream of one view, or empty when the view is not one meshopt takes or would grow.
std::vector<unsigned char> encode(const unsigned char* data, size_t bytes, size_t stride, bool triangles) {
  std::vector<unsigned char> out;
  if (triangles) {
    const size_t count = bytes / stride;
    std::vector<unsigned int> idx(count);
    for (size_t i = 0; i < count; ++i) {
      if (stride == 2) {
        std::uint16_t v;
        std::memcpy(&v, data + 2 * i, 2);
        idx[i] = v;
      } else {
        std::memcpy(&idx[i], data + 4 * i, 4);
      }
    }
    const unsigned int vertices = count ? *std::max_element(idx.begin(), idx.end()) + 1 : 0;
    out.resize(meshopt_encodeIndexBufferBound(count, vertices));
    out.resize(meshopt_encodeIndexBuffer(out.data(), out.size(), idx.data(), count));
  } else {
    out.resize(meshopt_encodeVertexBufferBound(bytes / stride, stride));
    out.resize(meshopt_encodeVertexBuffer(out.data(), out.size(), data, bytes / stride, stride));
  }
  if (out.empty() || out.size() >= bytes) out.clear();
  return out;
}

}  // namespace

MeshoptPatch meshopt_compress(tinygltf::Model& model) {
  MeshoptPatch patch;
  const size_t nviews = model.bufferViews.size();
  // Per view: the stride of the accessors reading it (0: none, or they disagree) and whether
  // they are triangle indices.
  std::vector<size_t> stride(nviews, 0);
  std::vector<int> readers(nviews, 0);
  std::vector<bool> triangles(nviews, false);
  for (const tinygltf::Accessor& a : model.accessors) {
    if (a.bufferView < 0 || a.byteOffset != 0) continue;
    const size_t v = static_cast<size_t>(a.bufferView);
    const tinygltf::BufferView& bv = model.bufferViews[v];
    const size_t s = bv.byteStride ? bv.byteStride : element_bytes(a);
    stride[v] = readers[v]++ == 0 ? s : (stride[v] == s ? s : 0);
  }
  for (const tinygltf::Mesh& m : model.meshes)
    for (const tinygltf::Primitive& p : m.primitives)
      if (p.indices >= 0 && p.mode == TINYGLTF_MODE_TRIANGLES) {
        const tinygltf::Accessor& a = model.accessors[static_cast<size_t>(p.indices)];
        if (a.bufferView >= 0 && a.count % 3 == 0) triangles[static_cast<size_t>(a.bufferView)] = true;
      }
  const std::vector<unsigned char> old = std::move(model.buffers[0].data);
  std::vector<unsigned char> packed;
  packed.reserve(old.size() / 2);
  patch.fallback = static_cast<int>(model.buffers.size());
  size_t fallback = 0;
  for (size_t v = 0; v < nviews; ++v) {
    tinygltf::BufferView& bv = model.bufferViews[v];
    const unsigned char* src = old.data() + bv.byteOffset;
    const size_t s = stride[v];
    const bool tri = triangles[v] && readers[v] == 1 && (s == 2 || s == 4);
    const bool attr = !tri && s > 0 && s % 4 == 0 && s <= 256 && bv.byteLength % s == 0;
    std::vector<unsigned char> enc;
    if (bv.buffer == 0 && (tri || attr)) enc = encode(src, bv.byteLength, s, tri);
    if (enc.empty()) {
      pad4(packed);
      const size_t at = packed.size();
      packed.insert(packed.end(), src, src + bv.byteLength);
      bv.byteOffset = at;
      continue;
    }
    pad4(packed);
    patch.views[std::to_string(v)] = {
        {"buffer", 0},     {"byteOffset", packed.size()}, {"byteLength", enc.size()},
        {"byteStride", s}, {"count", bv.byteLength / s},  {"mode", tri ? "TRIANGLES" : "ATTRIBUTES"}};
    packed.insert(packed.end(), enc.begin(), enc.end());
    fallback = (fallback + 3) / 4 * 4;
    bv.buffer = patch.fallback;
    bv.byteOffset = fallback;
    fallback += bv.byteLength;
  }
  model.buffers[0].data = std::move(packed);
  tinygltf::Buffer fb;
  fb.name = "meshopt fallback";
  model.buffers.push_back(fb);
  patch.fallback_bytes = fallback;
  add_unique(model.extensionsUsed, kExt);
  add_unique(model.extensionsRequired, kExt);
  return patch;
}

std::string apply_meshopt_patch(const std::string& file, bool glb, const MeshoptPatch& patch) {
  auto u32 = [&](size_t at) {
    std::uint32_t v;
    std::memcpy(&v, file.data() + at, 4);
    return v;
  };
  std::string json_text = file, bin;
  if (glb) {
    if (file.size() < 20 || u32(0) != 0x46546C67u || u32(16) != 0x4E4F534Au)
      throw Error("export-gltf: tinygltf's GLB output has no JSON chunk");
    const size_t json_len = u32(12);
    if (20 + json_len > file.size()) throw Error("export-gltf: tinygltf's GLB JSON chunk is truncated");
    json_text = file.substr(20, json_len);
    bin = file.substr(20 + json_len);
  }
  nlohmann::json j = nlohmann::json::parse(json_text);
  for (const auto& [v, ext] : patch.views.items()) j["bufferViews"][std::stoul(v)]["extensions"][kExt] = ext;
  if (patch.fallback >= 0)
    j["buffers"][static_cast<size_t>(patch.fallback)] = {
        {"name", "meshopt fallback"}, {"byteLength", patch.fallback_bytes}, {"extensions", {{kExt, {{"fallback", true}}}}}};
  std::string out_json = j.dump();
  if (!glb) return out_json;
  while (out_json.size() % 4) out_json.push_back(' ');
  std::string out;
  auto put = [&](std::uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  put(0x46546C67u);
  put(2);
  put(static_cast<std::uint32_t>(12 + 8 + out_json.size() + bin.size()));
  put(static_cast<std::uint32_t>(out_json.size()));
  put(0x4E4F534Au);
  out += out_json;
  out += bin;  // the BIN chunk as tinygltf wrote it (length, type, padded data)
  return out;
}

}  // namespace hanimface::detail
