#pragma once
// A glTF avatar built the way Ready Player Me, VRM and the three.js facecap files are: several
// skinned meshes (head, teeth with the tongue, two eyes, a body) under one skeleton whose rest pose
// differs from its bind pose; the head, teeth and eyes carry the same morph targets (ARKit names
// and the Oculus visemes), the body none; the head's tongueOut moves nothing (its tongue is in the
// teeth mesh), and viseme_sil moves nothing anywhere, as in real avatars. Metres, Y up.
//
// Written with tinygltf, so the tests and the fuzz seeds read a file no hanimface writer made.

#include "hanimface/procedural/head.hpp"

#include <tiny_gltf.h>

#include <Eigen/Geometry>

#include <array>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

namespace hanimface::test {

/// The avatar's target names: the procedural head's shapes in ARKit spelling, tongueOut, then
/// the 15 Oculus visemes.
inline std::vector<std::string> avatar_target_names() {
  return {"jawOpen",     "mouthSmileLeft",  "mouthSmileRight",  "mouthPucker",  "cheekPuffLeft", "cheekPuffRight",
          "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "eyeBlinkLeft", "eyeBlinkRight", "tongueOut",
          "viseme_sil",  "viseme_PP",       "viseme_FF",        "viseme_TH",    "viseme_DD",     "viseme_kk",
          "viseme_CH",   "viseme_SS",       "viseme_nn",        "viseme_RR",    "viseme_aa",     "viseme_E",
          "viseme_I",    "viseme_O",        "viseme_U"};
}

struct TestAvatar {
  std::filesystem::path path;
  ProceduralHead head;  ///< the face as made (centimetres, the procedural head's frame)
  /// What a viewer shows at rest, per avatar vertex of the face in the file's mesh order (head,
  /// teeth, left eye, right eye): the head's vertex it came from, placed (metres, rest pose).
  std::vector<int> face_vertex;           ///< procedural head vertex of each face vertex
  Eigen::Matrix4d head_rest_from_head;    ///< procedural head cm -> avatar rest metres
  std::vector<std::string> target_names;  ///< in file order
  /// Per target (file order), the procedural head's weights that make it: #targets by 11.
  Eigen::MatrixXd recipe;
  int body_vertices = 0;
};

namespace avatar_detail {

/// A model being built: raw bytes appended to buffer 0 as bufferViews (4-byte aligned) with an
/// accessor over each.
struct Writer {
  tinygltf::Model m;
  Writer() { m.buffers.resize(1); }
  int add(const void* data, size_t bytes, int component_type, int type, size_t count, int target = 0) {
    auto& buf = m.buffers[0].data;
    while (buf.size() % 4) buf.push_back(0);
    tinygltf::BufferView bv;
    bv.buffer = 0;
    bv.byteOffset = buf.size();
    bv.byteLength = bytes;
    if (target) bv.target = target;
    const auto* p = static_cast<const unsigned char*>(data);
    buf.insert(buf.end(), p, p + bytes);
    m.bufferViews.push_back(bv);
    tinygltf::Accessor a;
    a.bufferView = static_cast<int>(m.bufferViews.size()) - 1;
    a.componentType = component_type;
    a.type = type;
    a.count = count;
    m.accessors.push_back(a);
    return static_cast<int>(m.accessors.size()) - 1;
  }
  int vec3(const std::vector<float>& v, bool bounds) {
    const int a = add(v.data(), v.size() * 4, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, v.size() / 3, 34962);
    if (bounds) {
      std::vector<double> lo(3, 1e30), hi(3, -1e30);
      for (size_t i = 0; i < v.size(); ++i) {
        lo[i % 3] = std::min(lo[i % 3], static_cast<double>(v[i]));
        hi[i % 3] = std::max(hi[i % 3], static_cast<double>(v[i]));
      }
      m.accessors[static_cast<size_t>(a)].minValues = lo;
      m.accessors[static_cast<size_t>(a)].maxValues = hi;
    }
    return a;
  }
};

inline Eigen::Matrix4d translation(double x, double y, double z) {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topRightCorner<3, 1>() = Eigen::Vector3d(x, y, z);
  return t;
}

}  // namespace avatar_detail

/// Writes the avatar to `path` (.glb or .gltf). `resolution` is the procedural head's
/// (HeadOptions::resolution).
inline TestAvatar write_test_avatar(const std::filesystem::path& path, int resolution = 48) {
  using avatar_detail::translation;
  TestAvatar av;
  av.path = path;
  HeadOptions ho;
  ho.resolution = resolution;
  av.head = make_procedural_head(ho);
  const ProceduralHead& head = av.head;
  const Mesh& neutral = head.shapes.neutral;
  av.target_names = avatar_target_names();
  const int nshapes = head.shapes.num_shapes();  // 11, in head_shapes.cpp's order
  av.recipe = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(av.target_names.size()), nshapes);
  for (int s = 0; s < nshapes; ++s) av.recipe(s, s) = 1;
  // Visemes as blends of jawOpen (0), mouthSmile_L/R (1, 2) and mouthPucker (3).
  const std::map<std::string, std::array<double, 4>> visemes{
      {"viseme_PP", {0.0, 0, 0, 0.3}},   {"viseme_FF", {0.1, 0.2, 0.2, 0}}, {"viseme_TH", {0.15, 0, 0, 0}},
      {"viseme_DD", {0.2, 0, 0, 0}},     {"viseme_kk", {0.25, 0, 0, 0}},    {"viseme_CH", {0.15, 0, 0, 0.4}},
      {"viseme_SS", {0.1, 0.3, 0.3, 0}}, {"viseme_nn", {0.15, 0, 0, 0}},    {"viseme_RR", {0.15, 0, 0, 0.3}},
      {"viseme_aa", {0.7, 0, 0, 0}},     {"viseme_E", {0.4, 0.4, 0.4, 0}},  {"viseme_I", {0.3, 0.5, 0.5, 0}},
      {"viseme_O", {0.5, 0, 0, 0.6}},    {"viseme_U", {0.2, 0, 0, 0.9}}};
  for (size_t t = 0; t < av.target_names.size(); ++t) {
    auto it = visemes.find(av.target_names[t]);
    if (it != visemes.end())
      for (int k = 0; k < 4; ++k) av.recipe(static_cast<Eigen::Index>(t), k) = it->second[static_cast<size_t>(k)];
  }
  const size_t tongue_out = 11;

  // The skeleton. Bind pose: the head joint at the head's centre, 1.55 m up; at rest the neck is
  // bent forward by 8 degrees, so the rest pose is not the bind pose (the mesh data is in bind pose).
  const Eigen::Matrix4d armature = translation(0.3, 0, 0);
  const Eigen::Matrix4d hips = translation(0, 1.0, 0), spine = translation(0, 0.3, 0), neck = translation(0, 0.15, 0);
  const Eigen::Matrix4d head_bind = translation(0, 0.1, 0);
  Eigen::Matrix4d bend = Eigen::Matrix4d::Identity();
  bend.topLeftCorner<3, 3>() = Eigen::AngleAxisd(8.0 * M_PI / 180.0, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix4d neck_rest = neck * bend;
  const Eigen::Matrix4d head_world_bind = armature * hips * spine * neck * head_bind;
  const Eigen::Matrix4d head_world_rest = armature * hips * spine * neck_rest * head_bind;
  // Data: cm -> m, placed at the head joint's bind position.
  Eigen::Matrix4d data_from_head = Eigen::Matrix4d::Identity();
  data_from_head.topLeftCorner<3, 3>() *= 0.01;
  data_from_head = head_world_bind * data_from_head;
  av.head_rest_from_head = head_world_rest * head_world_bind.inverse() * data_from_head;

  avatar_detail::Writer w;
  tinygltf::Model& m = w.m;
  m.asset.version = "2.0";
  m.asset.generator = "hanimface tests (avatar)";
  tinygltf::Material skin_mat;
  skin_mat.name = "Wolf3D_Skin";
  m.materials.push_back(skin_mat);

  // Joints: nodes 0..4 (Armature is their root and a joint too).
  const std::vector<std::pair<std::string, Eigen::Matrix4d>> joints{
      {"Armature", armature}, {"Hips", hips}, {"Spine", spine}, {"Neck", neck_rest}, {"Head", head_bind}};
  for (size_t j = 0; j < joints.size(); ++j) {
    tinygltf::Node n;
    n.name = joints[j].first;
    const Eigen::Matrix4d& T = joints[j].second;
    n.translation = {T(0, 3), T(1, 3), T(2, 3)};
    const Eigen::Quaterniond q(Eigen::Matrix3d(T.topLeftCorner<3, 3>()));
    if (!q.toRotationMatrix().isIdentity(1e-12)) n.rotation = {q.x(), q.y(), q.z(), q.w()};
    if (j + 1 < joints.size()) n.children = {static_cast<int>(j) + 1};
    m.nodes.push_back(n);
  }
  const std::vector<Eigen::Matrix4d> bind_world{armature, armature * hips, armature * hips * spine,
                                                armature * hips * spine * neck, head_world_bind};
  std::vector<float> ibm;
  for (const auto& B : bind_world) {
    const Eigen::Matrix4d inv = B.inverse();
    for (int i = 0; i < 16; ++i) ibm.push_back(static_cast<float>(inv(i % 4, i / 4)));
  }
  tinygltf::Skin skin;
  skin.name = "Armature";
  skin.joints = {0, 1, 2, 3, 4};
  skin.skeleton = 0;
  skin.inverseBindMatrices =
      w.add(ibm.data(), ibm.size() * 4, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_MAT4, bind_world.size());
  m.skins.push_back(skin);

  tinygltf::Value::Array names;
  for (const auto& n : av.target_names) names.push_back(tinygltf::Value(n));

  // One skinned mesh node from a set of procedural parts (or the body), weighted to `joint`.
  auto add_mesh = [&](const std::string& name, const std::vector<int>& verts, const std::vector<std::array<int, 3>>& tris,
                      const std::vector<float>& positions, bool targets, int joint) {
    const size_t nv = positions.size() / 3;
    tinygltf::Primitive prim;
    prim.attributes["POSITION"] = w.vec3(positions, true);
    std::vector<std::uint32_t> idx;
    for (const auto& t : tris) idx.insert(idx.end(), t.begin(), t.end());
    prim.indices =
        w.add(idx.data(), idx.size() * 4, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, idx.size(), 34963);
    std::vector<std::uint8_t> jv(4 * nv, 0);
    std::vector<float> wv(4 * nv, 0.0f);
    for (size_t v = 0; v < nv; ++v) {
      // The body is split between two joints, so a weighted sum is exercised.
      jv[4 * v] = static_cast<std::uint8_t>(joint);
      jv[4 * v + 1] = static_cast<std::uint8_t>(joint == 4 ? 4 : joint + 1);
      wv[4 * v] = joint == 4 ? 1.0f : 0.5f;
      wv[4 * v + 1] = joint == 4 ? 0.0f : 0.5f;
    }
    prim.attributes["JOINTS_0"] =
        w.add(jv.data(), jv.size(), TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4, nv, 34962);
    prim.attributes["WEIGHTS_0"] = w.add(wv.data(), wv.size() * 4, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, nv, 34962);
    prim.material = 0;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    tinygltf::Mesh mesh;
    mesh.name = name;
    if (targets) {
      for (size_t t = 0; t < av.target_names.size(); ++t) {
        std::vector<float> d(3 * nv, 0.0f);
        for (size_t i = 0; i < verts.size(); ++i)
          for (int s = 0; s < nshapes; ++s) {
            const double r = av.recipe(static_cast<Eigen::Index>(t), s);
            if (r == 0) continue;
            for (int c = 0; c < 3; ++c)
              d[3 * i + static_cast<size_t>(c)] += static_cast<float>(0.01 * r * head.shapes.deltas(s, 3 * verts[i] + c));
          }
        if (t == tongue_out && name == "Wolf3D_Teeth") {
          const HeadPart* tongue = head.part("tongue");
          for (size_t i = 0; i < verts.size(); ++i)
            if (verts[i] >= tongue->first_vertex && verts[i] < tongue->first_vertex + tongue->vertex_count)
              d[3 * i + 2] += 0.012f;  // the tongue slides out 1.2 cm
        }
        prim.targets.push_back({{"POSITION", w.vec3(d, true)}});
        mesh.weights.push_back(0);
      }
      tinygltf::Value::Object extras;
      extras["targetNames"] = tinygltf::Value(names);
      mesh.extras = tinygltf::Value(extras);
    }
    mesh.primitives.push_back(prim);
    m.meshes.push_back(mesh);
    tinygltf::Node node;
    node.name = name;
    node.mesh = static_cast<int>(m.meshes.size()) - 1;
    node.skin = 0;
    m.nodes.push_back(node);
  };

  // The face's meshes, each from procedural parts, in bind-pose metres.
  const std::vector<std::pair<std::string, std::vector<std::string>>> face_meshes{
      {"Wolf3D_Head", {"skin"}},
      {"Wolf3D_Teeth", {"teeth_upper", "teeth_lower", "tongue"}},
      {"EyeLeft", {"eyeball_left"}},
      {"EyeRight", {"eyeball_right"}}};
  for (const auto& [name, parts] : face_meshes) {
    std::vector<int> verts;
    std::map<int, int> local;
    for (const std::string& p : parts) {
      const HeadPart* part = head.part(p);
      for (int v = part->first_vertex; v < part->first_vertex + part->vertex_count; ++v) {
        local[v] = static_cast<int>(verts.size());
        verts.push_back(v);
      }
    }
    std::vector<std::array<int, 3>> tris;
    for (Eigen::Index f = 0; f < neutral.F.rows(); ++f) {
      auto a = local.find(neutral.F(f, 0)), b = local.find(neutral.F(f, 1)), c = local.find(neutral.F(f, 2));
      if (a != local.end() && b != local.end() && c != local.end()) tris.push_back({a->second, b->second, c->second});
    }
    std::vector<float> pos;
    for (int v : verts) {
      const Eigen::Vector4d p = data_from_head * neutral.V.row(v).transpose().homogeneous();
      for (int c = 0; c < 3; ++c) pos.push_back(static_cast<float>(p(c)));
    }
    av.face_vertex.insert(av.face_vertex.end(), verts.begin(), verts.end());
    add_mesh(name, verts, tris, pos, true, 4);
  }

  // The body: a closed cylinder below the neck with more vertices than the head, no targets.
  {
    const int rings = 60, around = 120;
    std::vector<float> pos;
    for (int r = 0; r < rings; ++r)
      for (int a = 0; a < around; ++a) {
        const double t = 2 * M_PI * a / around;
        pos.push_back(static_cast<float>(0.3 + 0.18 * std::cos(t)));
        pos.push_back(static_cast<float>(0.1 + 1.35 * r / (rings - 1)));
        pos.push_back(static_cast<float>(0.12 * std::sin(t)));
      }
    std::vector<std::array<int, 3>> tris;
    for (int r = 0; r + 1 < rings; ++r)
      for (int a = 0; a < around; ++a) {
        const int i = r * around + a, j = r * around + (a + 1) % around;
        tris.push_back({i, i + around, j});
        tris.push_back({j, i + around, j + around});
      }
    av.body_vertices = rings * around;
    add_mesh("Wolf3D_Body", {}, tris, pos, false, 1);
  }

  tinygltf::Scene scene;
  scene.nodes = {0};
  for (size_t n = 5; n < m.nodes.size(); ++n) scene.nodes.push_back(static_cast<int>(n));
  m.scenes.push_back(scene);
  m.defaultScene = 0;

  tinygltf::TinyGLTF writer;
  const bool glb = path.extension() == ".glb";
  writer.WriteGltfSceneToFile(&m, path.string(), true, true, !glb, glb);
  return av;
}

/// The face of the avatar at rest as a viewer shows it, in the file's vertex order (metres).
inline Eigen::MatrixXd test_avatar_face_rest(const TestAvatar& av) {
  Eigen::MatrixXd V(static_cast<Eigen::Index>(av.face_vertex.size()), 3);
  for (size_t i = 0; i < av.face_vertex.size(); ++i)
    V.row(static_cast<Eigen::Index>(i)) =
        (av.head_rest_from_head * av.head.shapes.neutral.V.row(av.face_vertex[i]).transpose().homogeneous())
            .head<3>()
            .transpose();
  return V;
}

}  // namespace hanimface::test
