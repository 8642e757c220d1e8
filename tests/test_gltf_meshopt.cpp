// Reading what three.js users have: EXT_meshopt_compression and KHR_mesh_quantization (the layout
// gltfpack writes, as in three.js's facecap.glb), made here with meshoptimizer's encoder, and node
// transforms applied to the mesh.

#include "hanimface/core/error.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <meshoptimizer.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <cmath>
#include <cstring>

namespace hanimface {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::TempDir;

std::string glb(const json& doc, const std::string& bin) {
  std::string text = doc.dump();
  while (text.size() % 4) text += ' ';
  std::string b = bin;
  while (b.size() % 4) b += '\0';
  std::string out = "glTF";
  auto u32 = [&](std::uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
  u32(2);
  u32(static_cast<std::uint32_t>(12 + 8 + text.size() + 8 + b.size()));
  u32(static_cast<std::uint32_t>(text.size()));
  u32(0x4E4F534Au);
  out += text;
  u32(static_cast<std::uint32_t>(b.size()));
  u32(0x004E4942u);
  out += b;
  return out;
}

/// A quantized, meshopt-compressed head: positions as unsigned shorts dequantized by the node's
/// scale and translation, UVs as normalized unsigned shorts, morph-target deltas as floats with the
/// exponential filter, triangles with the index codec, an uncompressed weights animation.
struct Packed {
  json doc;
  std::string bin;
  Eigen::MatrixXd V;   // what the reader must give back: translation + scale * q
  Eigen::MatrixXd UV;  // OBJ convention
  MatrixXfR deltas;    // world deltas after the lossy filter
  Eigen::MatrixXi F;
  std::vector<std::string> names;
};

Packed pack(const BlendshapeSet& set) {
  Packed p;
  const Mesh& m = set.neutral;
  const int nv = m.num_vertices();
  const BoundingBox box = bounding_box(m.V);
  const Eigen::Vector3d scale = (box.max - box.min) / 65535.0;
  std::vector<std::uint16_t> pos(4 * static_cast<size_t>(nv), 0), uv(2 * static_cast<size_t>(nv), 0);
  p.V.resize(nv, 3);
  p.UV.resize(nv, 2);
  for (int v = 0; v < nv; ++v) {
    for (int c = 0; c < 3; ++c) {
      const auto q = static_cast<std::uint16_t>(std::lround((m.V(v, c) - box.min[c]) / scale[c]));
      pos[4 * static_cast<size_t>(v) + static_cast<size_t>(c)] = q;
      p.V(v, c) = box.min[c] + scale[c] * q;
    }
    for (int c = 0; c < 2; ++c) {
      const double t = 0.5 + 0.4 * std::sin(0.1 * v + c);
      const auto q = static_cast<std::uint16_t>(std::lround(t * 65535.0));
      uv[2 * static_cast<size_t>(v) + static_cast<size_t>(c)] = q;
      p.UV(v, c) = c == 0 ? q / 65535.0 : 1.0 - q / 65535.0;
    }
  }
  std::vector<unsigned> idx;
  for (int t = 0; t < m.num_triangles(); ++t)
    for (int k = 0; k < 3; ++k) idx.push_back(static_cast<unsigned>(m.F(t, k)));
  p.F = m.F;

  std::string& bin = p.bin;  // buffer 0: the compressed streams, then plain data
  size_t fallback = 0;       // buffer 1: the uncompressed layout
  json views = json::array(), accessors = json::array();
  auto compressed = [&](const void* data, size_t count, size_t stride, const char* mode, const char* filter) {
    std::vector<unsigned char> enc;
    if (std::string(mode) == "ATTRIBUTES") {
      enc.resize(meshopt_encodeVertexBufferBound(count, stride));
      enc.resize(meshopt_encodeVertexBuffer(enc.data(), enc.size(), data, count, stride));
    } else {
      enc.resize(meshopt_encodeIndexBufferBound(count, static_cast<size_t>(nv)));
      enc.resize(meshopt_encodeIndexBuffer(enc.data(), enc.size(), static_cast<const unsigned*>(data), count));
    }
    while (bin.size() % 4) bin += '\0';
    json ext = {{"buffer", 0},          {"byteOffset", bin.size()}, {"byteLength", enc.size()},
                {"byteStride", stride}, {"count", count},           {"mode", mode}};
    if (std::string(filter) != "NONE") ext["filter"] = filter;
    bin.append(reinterpret_cast<const char*>(enc.data()), enc.size());
    json view = {{"buffer", 1},
                 {"byteOffset", fallback},
                 {"byteLength", count * stride},
                 {"extensions", {{"EXT_meshopt_compression", ext}}}};
    if (std::string(mode) == "ATTRIBUTES") view["byteStride"] = stride;
    fallback += (count * stride + 3) / 4 * 4;
    views.push_back(view);
    return static_cast<int>(views.size()) - 1;
  };
  auto plain = [&](const void* data, size_t bytes) {
    while (bin.size() % 4) bin += '\0';
    views.push_back({{"buffer", 0}, {"byteOffset", bin.size()}, {"byteLength", bytes}});
    bin.append(static_cast<const char*>(data), bytes);
    return static_cast<int>(views.size()) - 1;
  };
  auto accessor = [&](json a) {
    accessors.push_back(std::move(a));
    return static_cast<int>(accessors.size()) - 1;
  };
  const int pos_a = accessor({{"bufferView", compressed(pos.data(), static_cast<size_t>(nv), 8, "ATTRIBUTES", "NONE")},
                              {"componentType", 5123},
                              {"count", nv},
                              {"type", "VEC3"},
                              {"min", {0, 0, 0}},
                              {"max", {65535, 65535, 65535}}});
  const int uv_a = accessor({{"bufferView", compressed(uv.data(), static_cast<size_t>(nv), 4, "ATTRIBUTES", "NONE")},
                             {"componentType", 5123},
                             {"normalized", true},
                             {"count", nv},
                             {"type", "VEC2"}});
  const int idx_a = accessor({{"bufferView", compressed(idx.data(), idx.size(), 2, "TRIANGLES", "NONE")},
                              {"componentType", 5123},
                              {"count", idx.size()},
                              {"type", "SCALAR"}});
  // Targets in node space (world delta / scale), exponential filter: 24-bit mantissas.
  json targets = json::array();
  p.deltas.resize(set.num_shapes(), 3 * nv);
  for (int s = 0; s < set.num_shapes(); ++s) {
    std::vector<float> local(3 * static_cast<size_t>(nv));
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c)
        local[3 * static_cast<size_t>(v) + static_cast<size_t>(c)] = static_cast<float>(set.deltas(s, 3 * v + c) / scale[c]);
    std::vector<std::uint32_t> exp(local.size());
    meshopt_encodeFilterExp(exp.data(), static_cast<size_t>(nv), 12, 24, local.data());
    std::vector<std::uint32_t> back = exp;
    meshopt_decodeFilterExp(back.data(), static_cast<size_t>(nv), 12);
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) {
        float f;
        std::memcpy(&f, &back[3 * static_cast<size_t>(v) + static_cast<size_t>(c)], 4);
        p.deltas(s, 3 * v + c) = static_cast<float>(scale[c] * f);
      }
    const int a = accessor({{"bufferView", compressed(exp.data(), static_cast<size_t>(nv), 12, "ATTRIBUTES", "EXPONENTIAL")},
                            {"componentType", 5126},
                            {"count", nv},
                            {"type", "VEC3"}});
    targets.push_back({{"POSITION", a}});
    p.names.push_back(set.names[static_cast<size_t>(s)]);
  }
  const float times[2] = {0.0f, 1.0f};
  std::vector<float> weights(2 * static_cast<size_t>(set.num_shapes()), 0.0f);
  weights[static_cast<size_t>(set.num_shapes())] = 1.0f;
  const int in_a = accessor({{"bufferView", plain(times, sizeof times)},
                             {"componentType", 5126},
                             {"count", 2},
                             {"type", "SCALAR"},
                             {"min", {0.0}},
                             {"max", {1.0}}});
  const int out_a = accessor({{"bufferView", plain(weights.data(), weights.size() * 4)},
                              {"componentType", 5126},
                              {"count", weights.size()},
                              {"type", "SCALAR"}});
  json& d = p.doc;
  d["asset"] = {{"version", "2.0"}, {"generator", "hanimface tests (gltfpack layout)"}};
  d["extensionsUsed"] = {"EXT_meshopt_compression", "KHR_mesh_quantization"};
  d["extensionsRequired"] = {"EXT_meshopt_compression", "KHR_mesh_quantization"};
  json fallback_buffer = {{"byteLength", fallback}};
  fallback_buffer["extensions"]["EXT_meshopt_compression"]["fallback"] = true;
  d["buffers"] = json::array({json{{"byteLength", 0}}, fallback_buffer});
  d["bufferViews"] = views;
  d["accessors"] = accessors;
  json prim;
  prim["attributes"] = {{"POSITION", pos_a}, {"TEXCOORD_0", uv_a}};
  prim["indices"] = idx_a;
  prim["targets"] = targets;
  json mesh;
  mesh["name"] = "face";
  mesh["extras"]["targetNames"] = p.names;
  mesh["primitives"] = json::array({prim});
  d["meshes"] = json::array({mesh});
  json node;
  node["name"] = "head";
  node["mesh"] = 0;
  node["translation"] = {box.min.x(), box.min.y(), box.min.z()};
  node["scale"] = {scale.x(), scale.y(), scale.z()};
  d["nodes"] = json::array({node});
  d["scenes"] = json::array({json{{"nodes", {0}}}});
  d["scene"] = 0;
  json anim;
  anim["samplers"] = json::array({json{{"input", in_a}, {"output", out_a}, {"interpolation", "LINEAR"}}});
  json channel;
  channel["sampler"] = 0;
  channel["target"] = {{"node", 0}, {"path", "weights"}};
  anim["channels"] = json::array({channel});
  d["animations"] = json::array({anim});
  p.doc["buffers"][0]["byteLength"] = (bin.size() + 3) / 4 * 4;
  return p;
}

const BlendshapeSet& small_head() {
  static const BlendshapeSet set = [] {
    HeadOptions o;
    o.resolution = 40;
    return make_procedural_head(o).shapes;
  }();
  return set;
}

fs::path write(const TempDir& dir, const std::string& name, const std::string& bytes) {
  test::write_text(dir / name, bytes);
  return dir / name;
}

}  // namespace

TEST(GltfMeshopt, QuantizedCompressedFileReadsAsItsAuthorSawIt) {
  const Packed p = pack(small_head());
  TempDir dir;
  const fs::path file = write(dir, "facecap-like.glb", glb(p.doc, p.bin));
  const GltfScene s = read_gltf(file);
  const Mesh& m = s.shapes.neutral;
  ASSERT_EQ(m.num_vertices(), p.V.rows());
  EXPECT_LT((m.V - p.V).cwiseAbs().maxCoeff(), 1e-9 * bounding_box(p.V).diagonal()) << "node transform not applied";
  // The index codec keeps each triangle and its winding but may start it at another corner.
  auto canonical = [](const Eigen::MatrixXi& F) {
    Eigen::MatrixXi out = F;
    for (int t = 0; t < F.rows(); ++t) {
      int k = 0;
      for (int j = 1; j < 3; ++j)
        if (F(t, j) < F(t, k)) k = j;
      for (int j = 0; j < 3; ++j) out(t, j) = F(t, (k + j) % 3);
    }
    return out;
  };
  ASSERT_EQ(m.F.rows(), p.F.rows());
  EXPECT_TRUE(canonical(m.F) == canonical(p.F)) << "the index codec's triangles differ";
  ASSERT_EQ(m.UV.rows(), p.UV.rows());
  EXPECT_LT((m.UV - p.UV).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(s.shapes.names, p.names);
  ASSERT_EQ(s.shapes.deltas.rows(), p.deltas.rows());
  EXPECT_LT((s.shapes.deltas - p.deltas).cwiseAbs().maxCoeff(), 1e-6f * p.deltas.cwiseAbs().maxCoeff());
  ASSERT_TRUE(s.curves.has_value());
  EXPECT_EQ(s.curves->W(1, 0), 1.0f);
  // `hanimface info` reads it too.
  const auto r = test::run_cli(fmt::format("info '{}'", file.string()));
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find(fmt::format("vertices:   {},{:03d}", m.num_vertices() / 1000, m.num_vertices() % 1000)), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find(fmt::format("morph targets: {}", p.names.size())), std::string::npos) << r.out;
}

TEST(GltfMeshopt, BrokenCompressedDataIsRejectedWithItsPlace) {
  const Packed good = pack(small_head());
  TempDir dir;
  auto error_of = [&](const json& doc, const std::string& bin) {
    const fs::path f = write(dir, "bad.glb", glb(doc, bin));
    try {
      read_gltf(f);
    } catch (const ParseError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  auto ext = [](json& doc, int view) -> json& { return doc["bufferViews"][view]["extensions"]["EXT_meshopt_compression"]; };
  {
    json d = good.doc;  // the compressed position stream cut short
    ext(d, 0)["byteLength"] = ext(d, 0)["byteLength"].get<int>() / 2;
    const std::string e = error_of(d, good.bin);
    EXPECT_NE(e.find("bad.glb"), std::string::npos) << e;
    EXPECT_NE(e.find("bufferView 0 EXT_meshopt_compression"), std::string::npos) << e;
    EXPECT_NE(e.find("does not decode"), std::string::npos) << e;
  }
  {
    json d = good.doc;
    ext(d, 0)["count"] = ext(d, 0)["count"].get<int>() + 1;
    EXPECT_NE(error_of(d, good.bin).find("but the bufferView's byteLength is"), std::string::npos);
  }
  {
    json d = good.doc;
    ext(d, 1)["byteStride"] = 6;
    EXPECT_NE(error_of(d, good.bin).find("byteStride 6 must be a multiple of 4"), std::string::npos);
  }
  {
    json d = good.doc;
    ext(d, 0)["byteOffset"] = 1u << 30;
    EXPECT_NE(error_of(d, good.bin).find("out of range of buffer 0"), std::string::npos);
  }
  {
    json d = good.doc;
    ext(d, 2)["mode"] = "STRIPS";
    EXPECT_NE(error_of(d, good.bin).find("unknown mode 'STRIPS'"), std::string::npos);
  }
  {
    json d = good.doc;
    ext(d, 0)["count"] = 1u << 30;
    EXPECT_NE(error_of(d, good.bin).find("too large"), std::string::npos);
  }
  {
    json d = good.doc;
    d["extensionsRequired"].push_back("KHR_draco_mesh_compression");
    EXPECT_NE(error_of(d, good.bin).find("KHR_draco_mesh_compression"), std::string::npos);
  }
  // Every truncation of the file: an error naming it, never a crash.
  const std::string bytes = glb(good.doc, good.bin);
  for (size_t n = 0; n < bytes.size(); n += std::max<size_t>(1, bytes.size() / 97)) {
    const fs::path f = write(dir, "cut.glb", bytes.substr(0, n));
    try {
      read_gltf(f);
      ADD_FAILURE() << "a prefix of " << n << " bytes was read";
    } catch (const ParseError& e) {
      EXPECT_NE(std::string(e.what()).find("cut.glb"), std::string::npos) << e.what();
    }
  }
}

TEST(GltfMeshopt, NodeTransformsAreAppliedThroughTheHierarchy) {
  // A triangle under a parent: parent rotates 90 degrees about z and moves, the child scales by
  // -1 in x (a mirror), so corners come back transformed and in reversed order.
  json doc = {{"asset", {{"version", "2.0"}}}};
  const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 2, 0};
  const float delta[9] = {0, 0, 1, 0, 0, 0, 1, 0, 0};
  std::string bin(reinterpret_cast<const char*>(pos), sizeof pos);
  bin.append(reinterpret_cast<const char*>(delta), sizeof delta);
  doc["buffers"] = json::array({json{{"byteLength", bin.size()}}});
  doc["bufferViews"] = json::array(
      {json{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 36}}, json{{"buffer", 0}, {"byteOffset", 36}, {"byteLength", 36}}});
  doc["accessors"] = json::array({json{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}},
                                  json{{"bufferView", 1}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}}});
  json prim;
  prim["attributes"]["POSITION"] = 0;
  prim["targets"] = json::array({json{{"POSITION", 1}}});
  doc["meshes"] = json::array({json{{"primitives", json::array({prim})}}});
  const double s = std::sqrt(0.5);
  json parent, child;
  parent["children"] = {1};
  parent["rotation"] = {0, 0, s, s};
  parent["translation"] = {10, 0, 0};
  child["mesh"] = 0;
  child["scale"] = {-1, 1, 1};
  doc["nodes"] = json::array({parent, child});
  doc["scenes"] = json::array({json{{"nodes", {0}}}});
  TempDir dir;
  const GltfScene g = read_gltf(write(dir, "tree.glb", glb(doc, bin)));
  const Mesh& m = g.shapes.neutral;
  // world = T(10,0,0) R_z(90) S(-1,1,1): (x, y, z) -> (10 - y, -x, z)
  const Eigen::Matrix<double, 3, 3> want = (Eigen::Matrix3d() << 10, 0, 0, 10, -1, 0, 8, 0, 0).finished();
  ASSERT_EQ(m.num_vertices(), 3);
  EXPECT_LT((m.V - want).cwiseAbs().maxCoeff(), 1e-12) << m.V;
  EXPECT_EQ(m.poly_vertices, (std::vector<int>{0, 2, 1}));  // mirrored: corners reversed
  // deltas by the linear part only: (0,0,1) stays, (1,0,0) -> (0,-1,0)
  EXPECT_NEAR(g.shapes.deltas(0, 2), 1.0f, 1e-6f);
  EXPECT_NEAR(g.shapes.deltas(0, 7), -1.0f, 1e-6f);
  EXPECT_NEAR(g.shapes.deltas(0, 6), 0.0f, 1e-6f);
  // A cycle of ancestors and a singular matrix are errors, not hangs.
  json cyc = doc;
  cyc["nodes"][1]["children"] = {0};
  cyc["scenes"] = json::array({json{{"nodes", json::array()}}});
  EXPECT_THROW_MSG(read_gltf(write(dir, "cycle.glb", glb(cyc, bin))), ParseError, "cycle.glb");
  json flat = doc;
  flat["nodes"][1]["scale"] = {0, 1, 1};
  EXPECT_THROW_MSG(read_gltf(write(dir, "flat.glb", glb(flat, bin))), ParseError, "flat.glb", "singular");
}

}  // namespace hanimface
