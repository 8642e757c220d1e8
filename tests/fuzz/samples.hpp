#pragma once
// Small valid inputs of every format the readers take, made with the library's own writers where
// there is one, so that the seed corpora follow the formats as they change (an .hfm seed is
// whatever model_bytes writes today). Used by the seed generator and by the tests.

#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/hanim/x3d_export.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/partition/partition.hpp"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

namespace hanimface::fuzz {

/// A quad and a triangle with UVs, normals, colours and two parts.
inline Mesh sample_mesh() {
  Mesh m;
  m.V.resize(5, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.25, 0.5, 1.5, 0.125;
  m.UV.resize(5, 2);
  m.UV << 0, 0, 1, 0, 1, 1, 0, 1, 0.5, 0.75;
  m.N = Eigen::MatrixXd::Zero(5, 3);
  m.N.col(2).setOnes();
  m.C.resize(5, 4);
  for (int v = 0; v < 5; ++v) m.C.row(v) << static_cast<std::uint8_t>(50 * v), 128, 255, 255;
  m.parts = {{"face", "skin", "mat"}, {"face", "lips", "mat"}};
  const int quad[] = {0, 1, 2, 3}, tri[] = {3, 2, 4};
  m.add_polygon(quad, quad, quad);
  m.add_polygon(tri, tri, tri);
  m.poly_part = {0, 1};
  triangulate(m);
  return m;
}

inline Animation sample_animation() {
  Animation a;
  a.rest = sample_mesh().V;
  a.frames.resize(3, 15);
  for (int f = 0; f < 3; ++f)
    for (int i = 0; i < 15; ++i) a.frames(f, i) = static_cast<float>(a.rest(i / 3, i % 3) + 0.125 * f * (i % 3 == 2));
  a.start_frame = 1;
  a.frame_step = 1;
  return a;
}

inline WeightCurves sample_curves() {
  WeightCurves c;
  c.names = {"jawOpen", "mouthSmile_L"};
  c.W.resize(3, 2);
  c.W << 0, 0, 0.5f, 0.25f, 1, 0.75f;
  c.times = {0.0, 1.0 / 30, 2.0 / 30};
  return c;
}

/// A curved 9 x 9 grid with a hole (as in the codec tests), four regions, 24 training frames.
struct SampleFit {
  Mesh mesh;
  std::vector<int> features;
  Eigen::VectorXi labels;
  MatrixXfR frames;
};

inline SampleFit sample_fit() {
  // Vertex v is grid point (v / n, v % n) on a cylinder; quad q's two triangles, except one quad
  // left out (a hole, as the mouth and eyes make).
  const int n = 9;
  Eigen::MatrixXd V(n * n, 3);
  for (int v = 0; v < n * n; ++v) {
    const double a = 1.2 * ((v / n) / (n - 1.0) - 0.5), h = (v % n) / (n - 1.0) - 0.5;
    V.row(v) << std::sin(a), h, std::cos(a);
  }
  const int quads = (n - 1) * (n - 1), hole = 4 * (n - 1) + 4;
  Eigen::MatrixXi F(2 * (quads - 1), 3);
  for (int q = 0, t = 0; q < quads; ++q) {
    if (q == hole) continue;
    const int corner = (q / (n - 1)) * n + q % (n - 1);
    F.row(t++) << corner, corner + n, corner + 1;
    F.row(t++) << corner + 1, corner + n, corner + n + 1;
  }
  SampleFit s;
  s.mesh = mesh_from_triangles(V, F);
  s.features = {10, 16, 60, 70};
  s.labels = partition_mesh(s.mesh, s.features, nullptr).labels;
  s.frames.resize(24, 3 * n * n);
  for (int f = 0; f < 24; ++f)
    for (int v = 0; v < n * n; ++v) {
      const Eigen::Vector3d p = V.row(v);
      const double w0 = std::sin(1.3 * f), w1 = std::cos(0.7 * f), w2 = std::sin(0.3 * f + 1);
      const Eigen::Vector3d d(w2 * 0.03 * std::sin(3 * p.y()), w1 * 0.04 * std::max(0.0, p.x()),
                              w0 * 0.05 * std::exp(-8 * (p.x() * p.x() + p.y() * p.y())));
      s.frames.block(f, 3 * v, 1, 3) = (p + d).transpose().cast<float>();
    }
  return s;
}

inline FaceModel sample_model(bool isotropic = true) {
  const SampleFit s = sample_fit();
  CodecOptions options;
  options.isotropic = isotropic;
  options.parallel = false;
  return fit_face_model(s.mesh, s.frames, s.features, s.labels, {"a", "b", "c", "d"}, 1, options);
}

inline Tracks sample_tracks(const FaceModel& model) {
  Tracks t = tracks_from_frames(model, sample_fit().frames.topRows(3));
  t.poses.resize(static_cast<size_t>(t.num_frames()));
  t.poses[1].rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()));
  t.poses[1].translation = {0.5, -0.25, 2};
  return t;
}

inline FeaturePoints sample_points() {
  FeaturePoints p;
  p.loe = 1;
  p.mesh_vertices = 5;
  p.mesh_hash = position_hash_hex(sample_mesh().V);
  p.names = {"Left_cheek", "Right_cheek"};
  p.vertices = {1, 3};
  p.positions = sample_mesh().V({1, 3}, Eigen::all);
  return p;
}

inline std::string sample_labels_json() {
  return R"({"loe": 1, "method": "expansion", "labels": [0, 0, 1, -1, 1],
  "regions": [{"name": "Left_cheek", "feature_vertex": 1}, {"name": "Right_cheek", "feature_vertex": null}]})"
         "\n";
}

inline std::string sample_values_text() { return "# one value per vertex\n0\n0.5\n+1.25\n-2e-3\n\n7\n"; }

/// The quad of sample_mesh over two LOE 1 regions with one expression and a weight curve, as
/// export_x3d writes it (with its hanimface metadata: the exact import path).
inline std::string sample_x3d_export() {
  ExportFace face;
  face.mesh = sample_mesh();
  face.labels.loe = 1;
  face.labels.region_names = {"Left_cheek", "Right_cheek"};
  face.labels.labels.resize(5);
  face.labels.labels << 0, 0, 1, 1, 1;
  face.labels.feature_vertices = {1, 3};
  face.points = sample_points();
  BlendshapeSet shapes;
  shapes.names = {"jawOpen", "mouthSmile_L"};
  shapes.deltas = MatrixXfR::Zero(2, 15);
  shapes.deltas(0, 2) = 0.5f;
  shapes.deltas(1, 13) = -0.25f;
  face.expressions = shapes;
  face.curves = sample_curves();
  return x3d_document(face);
}

/// A Web3D-style split face without hanimface metadata: two segments sharing an edge, DEF/USE,
/// displacers, a clock and an interpolator routed to their weights (the weld and mapping path),
/// under transforms.
inline std::string sample_x3d_segments() {
  std::string x =
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<X3D profile='Immersive' version='3.3'><Scene>\n"
      "<TimeSensor DEF='T' cycleInterval='3' loop='true'/>\n"
      "<ScalarInterpolator DEF='S' key='0 0.25 1' keyValue='0 0.5 1'/>\n"
      "<Transform translation='0 1 0' rotation='0 0 1 0.25'><HAnimHumanoid DEF='H' name='jin' version='2.0'>\n"
      "<HAnimJoint DEF='J' name='skullbase' containerField='skeleton' center='0 1 0' scale='1 1 2'>\n";
  // Two segments meeting along x = 1; the second one's triangles by index, its points USE'd.
  x += "<HAnimSegment DEF='hanim_Nasal_tip' name='nasal_tip'><Shape><IndexedFaceSet coordIndex='3 2 1 0 -1' ccw='false' "
       "texCoordIndex='0 1 2 3 -1'><Coordinate DEF='C1' point='0 0 0 1 0 0 1 1 0 0 1 0'/>"
       "<TextureCoordinate point='0 0, 1 0, 1 1, 0 1'/></IndexedFaceSet></Shape>"
       "<Coordinate USE='C1' containerField='coord'/>"
       "<HAnimDisplacer DEF='D1' name='nasal_tip_wrinkle' coordIndex='0 1' displacements='0 0 0.5 0 0 0.25'/></HAnimSegment>\n";
  x += "<HAnimSegment DEF='hanim_Chin' name='Chin'><Group><Shape><IndexedTriangleSet index='0 1 2 0 2 3'>"
       "<Coordinate DEF='C2' point='1 0 0, 2 0 0, 2 1 0, 1 1 0'/></IndexedTriangleSet></Shape></Group>"
       "<Coordinate USE='C2' containerField='coord'/>"
       "<HAnimDisplacer DEF='D2' name='chin_wrinkle' coordIndex='3' displacements='0 0.125 0'/></HAnimSegment>\n";
  x += "<HAnimSite DEF='hanim_Chin_pt' name='Chin_pt' translation='1.5 0.5 0'/>\n</HAnimJoint>\n"
       "<HAnimJoint USE='J' containerField='joints'/><HAnimSegment USE='hanim_Chin' containerField='segments'/>\n"
       "</HAnimHumanoid></Transform>\n"
       "<ROUTE fromNode='T' fromField='fraction_changed' toNode='S' toField='set_fraction'/>\n"
       "<ROUTE fromNode='S' fromField='value_changed' toNode='D1' toField='weight'/>\n"
       "<ROUTE fromNode='S' fromField='value_changed' toNode='D2' toField='set_weight'/>\n</Scene></X3D>\n";
  return x;
}

inline std::string base64(std::string_view bytes) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    std::uint32_t v = static_cast<std::uint8_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<std::uint32_t>(static_cast<std::uint8_t>(bytes[i + 1])) << 8;
    if (i + 2 < bytes.size()) v |= static_cast<std::uint8_t>(bytes[i + 2]);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? k[(v >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? k[v & 63] : '=';
  }
  return out;
}

/// Appends `n` bytes to `buffer` (4-byte aligned) as a bufferView and an accessor over them;
/// returns the accessor's index.
inline size_t append_accessor(std::string& buffer, nlohmann::json& views, nlohmann::json& accessors, const void* data, size_t n,
                              int component, const char* type, size_t count) {
  while (buffer.size() % 4) buffer += '\0';
  views.push_back({{"buffer", 0}, {"byteOffset", buffer.size()}, {"byteLength", n}});
  buffer.append(static_cast<const char*>(data), n);
  accessors.push_back({{"bufferView", views.size() - 1}, {"componentType", component}, {"type", type}, {"count", count}});
  return accessors.size() - 1;
}

/// The glTF JSON of a quad with UVs, two named morph targets (one sparse) and a 3-key weights
/// animation, over `buffer` (filled here); `uri` is the buffer's URI ("" for a GLB's BIN chunk).
inline nlohmann::json sample_gltf_json(std::string& buffer) {
  using nlohmann::json;
  buffer.clear();
  json views = json::array(), accessors = json::array();
  const auto add = [&](const void* data, size_t n, int component, const char* type, size_t count) {
    return append_accessor(buffer, views, accessors, data, n, component, type, count);
  };
  const float pos[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0.25f}, uv[] = {0, 0, 1, 0, 1, 1, 0, 1};
  const std::uint16_t idx[] = {0, 1, 2, 0, 2, 3};
  const float d0[] = {0, 0, 0, 0, 0, 0, 0, 0, 1, 0.5f, 0, 0}, times[] = {0, 0.5f, 1}, w[] = {0, 0, 1, 0.5f, 0.25f, 1};
  const std::uint8_t sparse_index[] = {1, 3, 0, 0};
  const float sparse_values[] = {-1, 0, 0, 0, -0.75f, 0};
  const size_t a_pos = add(pos, sizeof pos, 5126, "VEC3", 4);
  accessors[a_pos]["min"] = {0, 0, 0};
  accessors[a_pos]["max"] = {1, 1, 0.25};
  const size_t a_uv = add(uv, sizeof uv, 5126, "VEC2", 4), a_idx = add(idx, sizeof idx, 5123, "SCALAR", 6);
  const size_t a_d0 = add(d0, sizeof d0, 5126, "VEC3", 4);
  const size_t a_times = add(times, sizeof times, 5126, "SCALAR", 3), a_w = add(w, sizeof w, 5126, "SCALAR", 6);
  accessors[a_times]["min"] = {0};
  accessors[a_times]["max"] = {1};
  add(sparse_index, sizeof sparse_index, 5121, "SCALAR", 2);
  add(sparse_values, sizeof sparse_values, 5126, "VEC3", 2);
  accessors.push_back({{"componentType", 5126},
                       {"type", "VEC3"},
                       {"count", 4},
                       {"sparse",
                        {{"count", 2},
                         {"indices", {{"bufferView", views.size() - 2}, {"componentType", 5121}}},
                         {"values", {{"bufferView", views.size() - 1}}}}}});
  const size_t a_d1 = accessors.size() - 1;
  json doc = {
      {"asset", {{"version", "2.0"}, {"generator", "hanimface fuzz seeds"}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0}}}}},
      {"nodes", {{{"name", "head"}, {"mesh", 0}}}},
      {"materials", {{{"name", "skin"}}}},
      {"meshes",
       {{{"name", "face"},
         {"weights", {0, 0}},
         {"extras", {{"targetNames", {"jawOpen", "smile"}}}},
         {"primitives",
          {{{"attributes", {{"POSITION", a_pos}, {"TEXCOORD_0", a_uv}}},
            {"indices", a_idx},
            {"material", 0},
            {"mode", 4},
            {"targets", {{{"POSITION", a_d0}}, {{"POSITION", a_d1}}}}}}}}}},
      {"animations",
       {{{"name", "talk"},
         {"samplers", {{{"input", a_times}, {"output", a_w}, {"interpolation", "LINEAR"}}}},
         {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "weights"}}}}}}}}},
      {"accessors", accessors},
      {"bufferViews", views},
  };
  while (buffer.size() % 4) buffer += '\0';
  doc["buffers"] = {{{"byteLength", buffer.size()}}};
  return doc;
}

/// The quad as an avatar: a skinned head and eye sharing its targets, a body without any, under a
/// two-joint skeleton whose rest pose is not its bind pose (the avatar readers' paths).
inline nlohmann::json sample_avatar_gltf_json(std::string& buffer) {
  using nlohmann::json;
  json doc = sample_gltf_json(buffer);
  json& views = doc["bufferViews"];
  json& accessors = doc["accessors"];
  const auto add = [&](const void* data, size_t n, int component, const char* type, size_t count) {
    return append_accessor(buffer, views, accessors, data, n, component, type, count);
  };
  const std::uint8_t joints[] = {0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0};
  const float weights[] = {0.5f, 0.5f, 0, 0, 1, 0, 0, 0, 0.25f, 0.75f, 0, 0, 0.5f, 0.5f, 0, 0};
  const float ibm[] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -1, 0, 1};
  const size_t a_j = add(joints, sizeof joints, 5121, "VEC4", 4), a_w = add(weights, sizeof weights, 5126, "VEC4", 4);
  const size_t a_ibm = add(ibm, sizeof ibm, 5126, "MAT4", 2);
  json head = doc["meshes"][0];
  head["primitives"][0]["attributes"]["JOINTS_0"] = a_j;
  head["primitives"][0]["attributes"]["WEIGHTS_0"] = a_w;
  json eye = head;
  eye["name"] = "eye";
  json body = head;
  body["name"] = "body";
  body.erase("weights");
  body.erase("extras");
  body["primitives"][0].erase("targets");
  doc["meshes"] = {head, eye, body};
  doc["nodes"] = {{{"name", "Head"}, {"mesh", 0}, {"skin", 0}},
                  {{"name", "EyeLeft"}, {"mesh", 1}, {"skin", 0}},
                  {{"name", "Body"}, {"mesh", 2}, {"skin", 0}},
                  {{"name", "Hips"}, {"translation", {0, 1, 0}}, {"children", {4}}},
                  {{"name", "Neck"}, {"translation", {0, 1, 0}}, {"rotation", {0.0697565, 0, 0, 0.9975641}}}};
  doc["scenes"] = {{{"nodes", {0, 1, 2, 3}}}};
  doc["skins"] = {{{"joints", {3, 4}}, {"inverseBindMatrices", a_ibm}, {"skeleton", 3}}};
  while (buffer.size() % 4) buffer += '\0';
  doc["buffers"] = {{{"byteLength", buffer.size()}}};
  return doc;
}

/// A .gltf with its buffer as a data URI.
inline std::string sample_gltf() {
  std::string buffer;
  nlohmann::json doc = sample_gltf_json(buffer);
  doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64(buffer);
  return doc.dump(1);
}

/// A .glb: header, JSON chunk, BIN chunk (both padded to 4 bytes).
inline std::string sample_glb(std::string json_text = {}, std::string buffer = {}) {
  if (json_text.empty()) json_text = sample_gltf_json(buffer).dump();
  while (json_text.size() % 4) json_text += ' ';
  while (buffer.size() % 4) buffer += '\0';
  const auto u32 = [](std::uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  const std::uint32_t total = static_cast<std::uint32_t>(12 + 8 + json_text.size() + 8 + buffer.size());
  return "glTF" + u32(2) + u32(total) + u32(static_cast<std::uint32_t>(json_text.size())) + u32(0x4E4F534Au) + json_text +
         u32(static_cast<std::uint32_t>(buffer.size())) + u32(0x004E4942u) + buffer;
}

}  // namespace hanimface::fuzz
