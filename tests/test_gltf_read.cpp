#include "avatar_test_support.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/gltf/gltf_read.hpp"

#include <tiny_gltf.h>

#include <gtest/gtest.h>

#include <unistd.h>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

fs::path gltf_dir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("hanimface_test_gltf_" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

fs::path write_bytes(const std::string& name, const std::string& content) {
  const fs::path p = gltf_dir() / name;
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  return p;
}

// The test quad: 4 vertices, 2 triangles, 2 morph targets, 3 animation keys.
const float kPos[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0.25f}};
const float kUv[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
const std::uint16_t kIdx[6] = {0, 1, 2, 0, 2, 3};
const float kD0[4][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 1}, {0.5f, 0, 0}};
const float kD1[4][3] = {{0.1f, 0.2f, 0.3f}, {-1, 0, 0}, {0, 0, 0}, {0, -0.75f, 0}};
const float kTimes[3] = {0.0f, 0.5f, 1.0f};
const float kW[3][2] = {{0, 0}, {1, 0.5f}, {0.25f, 1}};

// The tests' glTF builder (buffer 0, a bufferView and an accessor per add()).
using Builder = test::avatar_detail::Writer;

/// A quad with two named morph targets and a 3-key LINEAR weights animation.
tinygltf::Model quad_model() {
  Builder b;
  tinygltf::Model& m = b.m;
  m.asset.version = "2.0";
  m.asset.generator = "hanimface tests";
  const int pos = b.add(kPos, sizeof kPos, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4);
  m.accessors[pos].minValues = {0, 0, 0};
  m.accessors[pos].maxValues = {1, 1, 0.25};
  const int uv = b.add(kUv, sizeof kUv, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, 4);
  const int idx = b.add(kIdx, sizeof kIdx, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, 6);
  const int d0 = b.add(kD0, sizeof kD0, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4);
  const int d1 = b.add(kD1, sizeof kD1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, 4);
  const int times = b.add(kTimes, sizeof kTimes, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, 3);
  m.accessors[times].minValues = {0};
  m.accessors[times].maxValues = {1};
  const int w = b.add(kW, sizeof kW, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, 6);
  m.buffers[0].name = "data";

  tinygltf::Material mat;
  mat.name = "skin";
  m.materials.push_back(mat);

  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = pos;
  prim.attributes["TEXCOORD_0"] = uv;
  prim.indices = idx;
  prim.material = 0;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.targets.push_back({{"POSITION", d0}});
  prim.targets.push_back({{"POSITION", d1}});
  tinygltf::Mesh mesh;
  mesh.name = "face";
  mesh.primitives.push_back(prim);
  mesh.weights = {0, 0};
  tinygltf::Value::Array names{tinygltf::Value(std::string("jawOpen")), tinygltf::Value(std::string("smile"))};
  tinygltf::Value::Object extras;
  extras["targetNames"] = tinygltf::Value(names);
  mesh.extras = tinygltf::Value(extras);
  m.meshes.push_back(mesh);

  tinygltf::Node node;
  node.name = "head";
  node.mesh = 0;
  m.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  m.scenes.push_back(scene);
  m.defaultScene = 0;

  tinygltf::Animation anim;
  anim.name = "talk";
  tinygltf::AnimationSampler s;
  s.input = times;
  s.output = w;
  s.interpolation = "LINEAR";
  anim.samplers.push_back(s);
  tinygltf::AnimationChannel ch;
  ch.sampler = 0;
  ch.target_node = 0;
  ch.target_path = "weights";
  anim.channels.push_back(ch);
  m.animations.push_back(anim);
  return m;
}

fs::path save(const tinygltf::Model& model, const std::string& name) {
  const fs::path p = gltf_dir() / name;
  const bool glb = p.extension() == ".glb";
  tinygltf::TinyGLTF writer;
  EXPECT_TRUE(writer.WriteGltfSceneToFile(&model, p.string(), /*embedImages=*/true, /*embedBuffers=*/true,
                                          /*prettyPrint=*/true, /*writeBinary=*/glb));
  return p;
}

template <class F>
std::string parse_error_of(F&& f) {
  try {
    f();
  } catch (const ParseError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected ParseError, got: " << e.what();
    return {};
  }
  ADD_FAILURE() << "no ParseError thrown";
  return {};
}

void check_quad(const GltfScene& s) {
  const Mesh& m = s.shapes.neutral;
  ASSERT_EQ(m.num_vertices(), 4);
  for (int v = 0; v < 4; ++v)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(m.V(v, c), kPos[v][c]);
  EXPECT_EQ(m.num_polygons(), 2);
  EXPECT_EQ(m.poly_vertices, (std::vector<int>{0, 1, 2, 0, 2, 3}));
  EXPECT_EQ(m.num_triangles(), 2);
  ASSERT_EQ(m.UV.rows(), 4);
  for (int v = 0; v < 4; ++v) {
    EXPECT_EQ(m.UV(v, 0), kUv[v][0]);
    EXPECT_EQ(m.UV(v, 1), 1.0 - kUv[v][1]);  // OBJ convention
  }
  EXPECT_EQ(m.poly_uv, m.poly_vertices);
  ASSERT_EQ(m.parts.size(), 1u);
  EXPECT_EQ(m.parts[0], (PolygonPart{"head", "face", "skin"}));
  EXPECT_EQ(m.poly_part, (std::vector<int>{0, 0}));

  EXPECT_EQ(s.shapes.names, (std::vector<std::string>{"jawOpen", "smile"}));
  ASSERT_EQ(s.shapes.deltas.rows(), 2);
  ASSERT_EQ(s.shapes.deltas.cols(), 12);
  for (int v = 0; v < 4; ++v)
    for (int c = 0; c < 3; ++c) {
      EXPECT_EQ(s.shapes.deltas(0, 3 * v + c), kD0[v][c]);
      EXPECT_EQ(s.shapes.deltas(1, 3 * v + c), kD1[v][c]);
    }

  ASSERT_TRUE(s.curves.has_value());
  const WeightCurves& wc = *s.curves;
  EXPECT_EQ(wc.names, s.shapes.names);
  ASSERT_EQ(wc.times.size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(wc.times[k], kTimes[k]);
  EXPECT_EQ(wc.fps, 2.0);
  ASSERT_EQ(wc.W.rows(), 3);
  ASSERT_EQ(wc.W.cols(), 2);
  for (int k = 0; k < 3; ++k)
    for (int t = 0; t < 2; ++t) EXPECT_EQ(wc.W(k, t), kW[k][t]);

  const Animation a = gltf_animation(s);
  ASSERT_EQ(a.num_frames(), 3);
  ASSERT_EQ(a.num_vertices(), 4);
  for (int k = 0; k < 3; ++k)
    for (int v = 0; v < 4; ++v)
      for (int c = 0; c < 3; ++c) {
        const float expected = kPos[v][c] + kW[k][0] * kD0[v][c] + kW[k][1] * kD1[v][c];
        EXPECT_NEAR(a.frames(k, 3 * v + c), expected, 1e-6f) << "frame " << k << " vertex " << v;
      }
}

}  // namespace

TEST(GltfRead, EmbeddedGltfRoundTrip) {
  const fs::path p = save(quad_model(), "quad.gltf");
  EXPECT_NE(read_all(p).find("data:application/octet-stream;base64"), std::string::npos);
  check_quad(read_gltf(p));
}

TEST(GltfRead, GlbRoundTrip) {
  const fs::path p = save(quad_model(), "quad.glb");
  EXPECT_EQ(read_all(p).substr(0, 4), "glTF");
  check_quad(read_gltf(p));
}

TEST(GltfRead, WithoutAnimationOneFramePerTarget) {
  tinygltf::Model m = quad_model();
  m.animations.clear();
  const GltfScene s = read_gltf(save(m, "still.glb"));
  EXPECT_FALSE(s.curves.has_value());
  const Animation a = gltf_animation(s);
  ASSERT_EQ(a.num_frames(), 2);
  EXPECT_EQ(a.frame_names, (std::vector<std::string>{"jawOpen", "smile"}));
  for (int v = 0; v < 4; ++v)
    for (int c = 0; c < 3; ++c) {
      EXPECT_FLOAT_EQ(a.frames(0, 3 * v + c), kPos[v][c] + kD0[v][c]);
      EXPECT_FLOAT_EQ(a.frames(1, 3 * v + c), kPos[v][c] + kD1[v][c]);
    }
}

TEST(GltfRead, DefaultTargetNamesAndCubicSpline) {
  tinygltf::Model m = quad_model();
  m.meshes[0].extras = tinygltf::Value();
  // CUBICSPLINE: per key (in-tangents, values, out-tangents), 2 targets each.
  const float cubic[3][3][2] = {{{9, 9}, {0, 0}, {9, 9}}, {{9, 9}, {1, 0.5f}, {9, 9}}, {{9, 9}, {0.25f, 1}, {9, 9}}};
  auto& buf = m.buffers[0].data;
  tinygltf::BufferView bv;
  bv.buffer = 0;
  bv.byteOffset = buf.size();
  bv.byteLength = sizeof cubic;
  const auto* p = reinterpret_cast<const unsigned char*>(cubic);
  buf.insert(buf.end(), p, p + sizeof cubic);
  m.bufferViews.push_back(bv);
  tinygltf::Accessor a;
  a.bufferView = static_cast<int>(m.bufferViews.size()) - 1;
  a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  a.type = TINYGLTF_TYPE_SCALAR;
  a.count = 18;
  m.accessors.push_back(a);
  m.animations[0].samplers[0].output = static_cast<int>(m.accessors.size()) - 1;
  m.animations[0].samplers[0].interpolation = "CUBICSPLINE";
  const GltfScene s = read_gltf(save(m, "cubic.gltf"));
  EXPECT_EQ(s.shapes.names, (std::vector<std::string>{"target_0", "target_1"}));
  ASSERT_TRUE(s.curves);
  for (int k = 0; k < 3; ++k)
    for (int t = 0; t < 2; ++t) EXPECT_EQ(s.curves->W(k, t), kW[k][t]);
}

TEST(GltfRead, MergesPrimitivesWithOffsetIndices) {
  tinygltf::Model m = quad_model();
  // A second, non-indexed triangle primitive reusing the positions (vertices 0..2 of its own).
  tinygltf::Primitive second = m.meshes[0].primitives[0];
  second.indices = -1;
  second.attributes.erase("TEXCOORD_0");
  // Separate 3-vertex accessors over the first three positions and deltas.
  tinygltf::Accessor a3 = m.accessors[second.attributes["POSITION"]];
  a3.count = 3;
  m.accessors.push_back(a3);
  second.attributes["POSITION"] = static_cast<int>(m.accessors.size()) - 1;
  tinygltf::Accessor d3 = m.accessors[second.targets[0]["POSITION"]];
  d3.count = 3;
  m.accessors.push_back(d3);
  second.targets[0]["POSITION"] = static_cast<int>(m.accessors.size()) - 1;
  second.targets[1] = {{"NORMAL", second.targets[0]["POSITION"]}};  // no POSITION: zero deltas
  tinygltf::Material other;
  other.name = "teeth";
  m.materials.push_back(other);
  second.material = 1;
  m.meshes[0].primitives.push_back(second);
  const GltfScene s = read_gltf(save(m, "two.glb"));
  const Mesh& mesh = s.shapes.neutral;
  ASSERT_EQ(mesh.num_vertices(), 7);
  EXPECT_EQ(mesh.poly_vertices, (std::vector<int>{0, 1, 2, 0, 2, 3, 4, 5, 6}));
  for (int c = 0; c < 3; ++c) EXPECT_EQ(mesh.V(6, c), kPos[2][c]);
  ASSERT_EQ(mesh.parts.size(), 2u);
  EXPECT_EQ(mesh.parts[1].material, "teeth");
  EXPECT_EQ(mesh.poly_part, (std::vector<int>{0, 0, 1}));
  ASSERT_EQ(mesh.UV.rows(), 7);  // second primitive padded with (0, 0)
  EXPECT_EQ(mesh.UV(5, 0), 0.0);
  EXPECT_EQ(s.shapes.deltas(0, 3 * 6 + 2), kD0[2][2]);
  EXPECT_EQ(s.shapes.deltas(1, 3 * 5 + 0), 0.0f);
  EXPECT_EQ(s.shapes.deltas(1, 3 * 1 + 0), kD1[1][0]);
}

TEST(GltfRead, TruncatedGlbIsRejected) {
  const std::string bytes = read_all(save(quad_model(), "full.glb"));
  const fs::path p = write_bytes("cut.glb", bytes);
  for (size_t n = bytes.size(); n-- > 0;) {
    fs::resize_file(p, n);
    const std::string msg = parse_error_of([&] { read_gltf(p); });
    EXPECT_NE(msg.find("cut.glb"), std::string::npos) << "prefix " << n << ": " << msg;
  }
}

TEST(GltfRead, GarbageJsonIsRejected) {
  for (const std::string& text : {std::string("{ this is not json"), std::string(""), std::string("[1, 2, 3]"),
                                  std::string("{\"asset\": {\"version\": \"2.0\"}}")}) {
    const fs::path p = write_bytes("garbage.gltf", text);
    const std::string msg = parse_error_of([&] { read_gltf(p); });
    EXPECT_NE(msg.find("garbage.gltf"), std::string::npos) << msg;
  }
  // The last one is valid JSON and glTF, but has no mesh.
  EXPECT_NE(parse_error_of([&] { read_gltf(gltf_dir() / "garbage.gltf"); }).find("no mesh"), std::string::npos);
}

TEST(GltfRead, MissingFileAndUnknownExtension) {
  EXPECT_THROW(read_gltf(gltf_dir() / "missing.glb"), IoError);
  const fs::path p = write_bytes("mesh.gltx", "{}");
  EXPECT_NE(parse_error_of([&] { read_gltf(p); }).find(".gltf or .glb"), std::string::npos);
}

// A buffer URI that climbs out of the glTF's folder is refused, even when the file it names
// exists and would parse: the reader must not hand another file's bytes back as a mesh.
TEST(GltfRead, ABufferOutsideTheFilesFolderIsRefusedEvenWhenItExists) {
  write_bytes("outside.bin", std::string(48, '\0'));
  const fs::path dir = gltf_dir() / "confined";
  fs::create_directories(dir);
  const fs::path p = dir / "model.gltf";
  std::ofstream(p) << R"({"asset": {"version": "2.0"}, "buffers": [{"uri": "../outside.bin", "byteLength": 48}]})";
  const std::string msg = parse_error_of([&] { read_gltf(p); });
  EXPECT_NE(msg.find("leads outside the glTF's folder"), std::string::npos) << msg;
  EXPECT_NE(msg.find("buffers[0].uri"), std::string::npos) << msg;
}

TEST(GltfRead, IndexOutOfRange) {
  // Edit the index buffer in the written GLB: the fourth index (0) becomes 7.
  const std::string bytes = read_all(save(quad_model(), "idx.glb"));
  const std::string pattern(reinterpret_cast<const char*>(kIdx), sizeof kIdx);
  const size_t at = bytes.find(pattern);
  ASSERT_NE(at, std::string::npos);
  std::string bad = bytes;
  bad[at + 6] = 7;
  const std::string msg = parse_error_of([&] { read_gltf(write_bytes("idx_bad.glb", bad)); });
  EXPECT_NE(msg.find("index 7"), std::string::npos) << msg;
  EXPECT_NE(msg.find("out of range for 4 vertices"), std::string::npos) << msg;
  EXPECT_NE(msg.find("idx_bad.glb"), std::string::npos) << msg;
}

TEST(GltfRead, AccessorOutOfRange) {
  tinygltf::Model m = quad_model();
  m.accessors[m.meshes[0].primitives[0].targets[1]["POSITION"]].byteOffset = 8;  // 4 * 12 bytes + 8 > 48
  const std::string msg = parse_error_of([&] { read_gltf(save(m, "acc.gltf")); });
  EXPECT_NE(msg.find("runs past the end"), std::string::npos) << msg;

  m = quad_model();
  m.meshes[0].primitives[0].attributes["POSITION"] = 99;
  EXPECT_NE(parse_error_of([&] { read_gltf(save(m, "acc2.gltf")); }).find("accessor 99"), std::string::npos);
}

TEST(GltfRead, MismatchedWeightsOutputCount) {
  tinygltf::Model m = quad_model();
  m.accessors[m.animations[0].samplers[0].output].count = 5;
  const std::string msg = parse_error_of([&] { read_gltf(save(m, "wcount.glb")); });
  EXPECT_NE(msg.find("5 values, expected 3 keys x 2 targets"), std::string::npos) << msg;
}

TEST(GltfRead, TargetCountMismatchBetweenPrimitives) {
  tinygltf::Model m = quad_model();
  tinygltf::Primitive second = m.meshes[0].primitives[0];
  second.targets.pop_back();
  m.meshes[0].primitives.push_back(second);
  const std::string msg = parse_error_of([&] { read_gltf(save(m, "targets.glb")); });
  EXPECT_NE(msg.find("1 morph targets, but the first triangle primitive has 2"), std::string::npos) << msg;
}

TEST(GltfRead, NonFiniteValuesAreRejected) {
  tinygltf::Model m = quad_model();
  const float nan = std::numeric_limits<float>::quiet_NaN();
  auto& buf = m.buffers[0].data;
  const auto& pv = m.bufferViews[m.accessors[m.meshes[0].primitives[0].attributes["POSITION"]].bufferView];
  std::memcpy(buf.data() + pv.byteOffset + 4, &nan, 4);
  EXPECT_NE(parse_error_of([&] { read_gltf(save(m, "nan.glb")); }).find("not finite"), std::string::npos);

  m = quad_model();
  const float inf = std::numeric_limits<float>::infinity();
  const auto& wv = m.bufferViews[m.accessors[m.animations[0].samplers[0].output].bufferView];
  std::memcpy(m.buffers[0].data.data() + wv.byteOffset + 8, &inf, 4);
  EXPECT_NE(parse_error_of([&] { read_gltf(save(m, "inf.glb")); }).find("not finite"), std::string::npos);
}

TEST(GltfRead, NoMesh) {
  tinygltf::Model m = quad_model();
  m.meshes.clear();
  m.nodes[0].mesh = -1;
  m.animations.clear();
  EXPECT_NE(parse_error_of([&] { read_gltf(save(m, "nomesh.glb")); }).find("no mesh"), std::string::npos);
}

TEST(GltfRead, SparseMorphTargetAndNormalizedWeights) {
  tinygltf::Model m = quad_model();
  // Target 0 as a sparse accessor without bufferView: zeros except vertices 2 and 3.
  auto& buf = m.buffers[0].data;
  auto add_view = [&](const void* data, size_t bytes) {
    while (buf.size() % 4) buf.push_back(0);
    tinygltf::BufferView bv;
    bv.buffer = 0;
    bv.byteOffset = buf.size();
    bv.byteLength = bytes;
    const auto* p = static_cast<const unsigned char*>(data);
    buf.insert(buf.end(), p, p + bytes);
    m.bufferViews.push_back(bv);
    return static_cast<int>(m.bufferViews.size()) - 1;
  };
  const std::uint8_t sparse_idx[2] = {2, 3};
  const float sparse_val[2][3] = {{kD0[2][0], kD0[2][1], kD0[2][2]}, {kD0[3][0], kD0[3][1], kD0[3][2]}};
  tinygltf::Accessor sp;
  sp.bufferView = -1;
  sp.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  sp.type = TINYGLTF_TYPE_VEC3;
  sp.count = 4;
  sp.sparse.isSparse = true;
  sp.sparse.count = 2;
  sp.sparse.indices.bufferView = add_view(sparse_idx, sizeof sparse_idx);
  sp.sparse.indices.byteOffset = 0;
  sp.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
  sp.sparse.values.bufferView = add_view(sparse_val, sizeof sparse_val);
  sp.sparse.values.byteOffset = 0;
  m.accessors.push_back(sp);
  m.meshes[0].primitives[0].targets[0]["POSITION"] = static_cast<int>(m.accessors.size()) - 1;
  // Weights as normalized unsigned bytes, STEP interpolation.
  const std::uint8_t wq[6] = {0, 0, 255, 51, 0, 255};
  tinygltf::Accessor wa;
  wa.bufferView = add_view(wq, sizeof wq);
  wa.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE;
  wa.normalized = true;
  wa.type = TINYGLTF_TYPE_SCALAR;
  wa.count = 6;
  m.accessors.push_back(wa);
  m.animations[0].samplers[0].output = static_cast<int>(m.accessors.size()) - 1;
  m.animations[0].samplers[0].interpolation = "STEP";
  const GltfScene s = read_gltf(save(m, "sparse.glb"));
  for (int v = 0; v < 4; ++v)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(s.shapes.deltas(0, 3 * v + c), kD0[v][c]);
  ASSERT_TRUE(s.curves);
  EXPECT_FLOAT_EQ(s.curves->W(1, 0), 1.0f);
  EXPECT_FLOAT_EQ(s.curves->W(1, 1), 0.2f);
  EXPECT_FLOAT_EQ(s.curves->W(2, 1), 1.0f);

  // A sparse index beyond the accessor count is an error.
  const std::uint8_t bad_idx[2] = {2, 9};
  m.accessors[m.meshes[0].primitives[0].targets[0]["POSITION"]].sparse.indices.bufferView = add_view(bad_idx, sizeof bad_idx);
  const std::string msg = parse_error_of([&] { read_gltf(save(m, "sparse_bad.glb")); });
  EXPECT_NE(msg.find("sparse index 9"), std::string::npos) << msg;
}
