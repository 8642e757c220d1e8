// A multi-mesh skinned avatar (tests/avatar_test_support.hpp) read as users bring them: the face
// found among the meshes, posed at rest through the skin, its shapes kept by name.

#include "avatar_test_support.hpp"
#include "fuzz/samples.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/core/warning.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <set>

#include <unistd.h>

using namespace hanimface;
namespace fs = std::filesystem;
using hanimface::test::CliRun;
using hanimface::test::TempDir;

namespace {

// The avatar file, written once per process into its own folder (a test's TempDir is named after
// the test and would be replaced by the next one's), removed at exit.
struct AvatarFile {
  fs::path dir = fs::temp_directory_path() / fmt::format("hanimface_test_avatar_{}", ::getpid());
  test::TestAvatar av;
  AvatarFile() {
    fs::create_directories(dir);
    av = test::write_test_avatar(dir / "avatar.glb");
  }
  ~AvatarFile() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

const test::TestAvatar& avatar() {
  static const AvatarFile file;
  return file.av;
}

int part_vertices(const test::TestAvatar& av, std::initializer_list<const char*> parts) {
  int n = 0;
  for (const char* p : parts) n += av.head.part(p)->vertex_count;
  return n;
}

double max_abs(const Eigen::MatrixXd& a) { return a.size() ? a.cwiseAbs().maxCoeff() : 0.0; }

}  // namespace

TEST(GltfAvatar, TheFaceIsTheMeshesSharingTheHeadsTargetsPosedAtRestThroughTheSkin) {
  const test::TestAvatar& av = avatar();
  WarningCollector warnings;
  const GltfScene scene = read_gltf(av.path);

  // Every mesh node listed; the body, the largest mesh, is not part of the face.
  ASSERT_EQ(scene.mesh_nodes.size(), 5u);
  std::vector<std::string> read;
  for (const auto& n : scene.mesh_nodes) {
    EXPECT_TRUE(n.skinned) << n.name;
    if (n.read) read.push_back(n.name);
  }
  EXPECT_EQ(read, (std::vector<std::string>{"Wolf3D_Head", "Wolf3D_Teeth", "EyeLeft", "EyeRight"}));
  EXPECT_TRUE(scene.mesh_nodes[0].head);
  EXPECT_EQ(scene.mesh_nodes[4].vertices, static_cast<size_t>(av.body_vertices));
  EXPECT_GT(scene.mesh_nodes[4].vertices, scene.mesh_nodes[0].vertices);

  // One line states the choice; one names the target that moves nothing anywhere.
  ASSERT_EQ(warnings.warnings().size(), 2u);
  EXPECT_NE(warnings.warnings()[0].find("Wolf3D_Head"), std::string::npos) << warnings.warnings()[0];
  EXPECT_NE(warnings.warnings()[0].find("not read: Wolf3D_Body"), std::string::npos) << warnings.warnings()[0];
  EXPECT_NE(warnings.warnings()[0].find("--mesh-name"), std::string::npos);
  EXPECT_NE(warnings.warnings()[1].find("viseme_sil"), std::string::npos) << warnings.warnings()[1];
  EXPECT_EQ(scene.empty_targets, std::vector<std::string>{"viseme_sil"});

  // Positions: the rest pose (neck bent by 8 degrees), not the bind pose the file stores.
  const Mesh& mesh = scene.shapes.neutral;
  const Eigen::MatrixXd rest = test::test_avatar_face_rest(av);
  ASSERT_EQ(mesh.num_vertices(), rest.rows());
  EXPECT_LT(max_abs(mesh.V - rest), 1e-6);
  // Parts are named after the nodes, so eyes and teeth stay recognisable.
  std::set<std::string> objects;
  for (const auto& p : mesh.parts) objects.insert(p.object);
  EXPECT_EQ(objects, (std::set<std::string>{"Wolf3D_Head", "Wolf3D_Teeth", "EyeLeft", "EyeRight"}));

  // Targets: the names kept, tongueOut kept (the teeth mesh moves the tongue), deltas turned with
  // the bent neck.
  std::vector<std::string> expected = test::avatar_target_names();
  expected.erase(std::find(expected.begin(), expected.end(), "viseme_sil"));
  EXPECT_EQ(scene.shapes.names, expected);
  const Eigen::Matrix3d L = av.head_rest_from_head.topLeftCorner<3, 3>();
  const auto jaw = std::find(scene.shapes.names.begin(), scene.shapes.names.end(), "jawOpen") - scene.shapes.names.begin();
  double worst = 0, largest = 0;
  for (Eigen::Index v = 0; v < mesh.num_vertices(); ++v) {
    const Eigen::Vector3d want =
        L * av.head.shapes.deltas.block(0, 3 * av.face_vertex[static_cast<size_t>(v)], 1, 3).transpose().cast<double>();
    const Eigen::Vector3d got = scene.shapes.deltas.block(jaw, 3 * v, 1, 3).transpose().cast<double>();
    worst = std::max(worst, (got - want).norm());
    largest = std::max(largest, want.norm());
  }
  EXPECT_GT(largest, 0.005);  // jawOpen moves the chin by centimetres
  EXPECT_LT(worst, 1e-6 * std::max(1.0, largest));
}

TEST(GltfAvatar, MeshNamesChooseAndATargetEmptyOnThemIsDropped) {
  const test::TestAvatar& av = avatar();
  WarningCollector warnings;
  GltfReadOptions o;
  o.mesh_names = {"Wolf3D_Head"};
  const GltfScene head = read_gltf(av.path, o);
  EXPECT_EQ(head.shapes.neutral.num_vertices(), part_vertices(av, {"skin"}));
  // The head alone: its tongueOut moves nothing, like viseme_sil.
  EXPECT_EQ(head.empty_targets, (std::vector<std::string>{"tongueOut", "viseme_sil"}));
  EXPECT_EQ(std::count(head.shapes.names.begin(), head.shapes.names.end(), "tongueOut"), 0);
  EXPECT_EQ(warnings.warnings().size(), 1u);  // no choice to state: the user made it

  o.mesh_names = {"EyeLeft", "EyeRight"};
  const GltfScene eyes = read_gltf(av.path, o);
  EXPECT_EQ(eyes.shapes.neutral.num_vertices(), part_vertices(av, {"eyeball_left", "eyeball_right"}));

  // The body has no targets; read alone it is a plain skinned mesh.
  o.mesh_names = {"Wolf3D_Body"};
  const GltfScene body = read_gltf(av.path, o);
  EXPECT_EQ(body.shapes.neutral.num_vertices(), av.body_vertices);
  EXPECT_EQ(body.shapes.num_shapes(), 0);

  o.mesh_names = {"Wolf3D_Hair"};
  EXPECT_THROW_MSG(read_gltf(av.path, o), ParseError, "avatar.glb", "no mesh node is named 'Wolf3D_Hair'", "Wolf3D_Head",
                   "Wolf3D_Body");

  // Through the readers every command uses.
  MeshReadOptions ro;
  ro.mesh_names = {"Wolf3D_Teeth"};
  EXPECT_EQ(read_mesh(av.path, ro).num_vertices(), part_vertices(av, {"teeth_upper", "teeth_lower", "tongue"}));
}

TEST(GltfAvatar, ABrokenSkinIsRefusedNamingIt) {
  TempDir dir;
  const test::TestAvatar av = test::write_test_avatar(dir / "a.gltf", 32);
  std::ifstream in(av.path);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  auto broken = [&](const std::string& from, const std::string& to, const std::string& name) {
    std::string t = text;
    const size_t at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) t.replace(at, from.size(), to);
    test::write_text(dir / name, t);
    return dir / name;
  };
  // A joint list naming a node that does not exist.
  EXPECT_THROW_MSG(read_gltf(broken("\"joints\": [\n        0,", "\"joints\": [\n        40,", "joint.gltf")), ParseError,
                   "joint.gltf", "skin 0", "joint 0 is node 40");
  // A skin the node names but the file lacks.
  EXPECT_THROW_MSG(read_gltf(broken("\"skin\": 0", "\"skin\": 3", "skin.gltf")), ParseError, "skin.gltf",
                   "refers to skin 3, but there are 1");
}

TEST(GltfAvatar, TheCommandsFindTheFace) {
  const test::TestAvatar& av = avatar();
  TempDir dir;
  const std::string file = av.path.string();

  // info lists the meshes and marks the face.
  CliRun r = test::run_cli(fmt::format("info '{}'", file));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("mesh nodes: 5"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("F* Wolf3D_Head"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("F  EyeLeft"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("   Wolf3D_Body"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("the face (F; * its head): 4 meshes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(fmt::format("vertices:   {}", fmt::group_digits(static_cast<int>(av.face_vertex.size())))),
            std::string::npos)
      << r.out;

  // render draws the face with its eyes and teeth; --mesh-name picks another mesh.
  r = test::run_cli(fmt::format("render '{}' -o '{}'", file, (dir / "face.png").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(dir / "face.png"));
  r = test::run_cli(fmt::format("convert '{}' '{}' --mesh-name EyeLeft", file, (dir / "eye.obj").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_mesh(dir / "eye.obj").num_vertices(), part_vertices(av, {"eyeball_left"}));
  r = test::run_cli(fmt::format("info '{}' --mesh-name Nose", file));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("no mesh node is named 'Nose'"), std::string::npos) << r.out;

  // convert to a folder writes the blendshape set, which reads back as the same set.
  r = test::run_cli(fmt::format("convert '{}' '{}'", file, (dir / "shapes").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const BlendshapeSet back = read_blendshape_folder(dir / "shapes");
  const GltfScene scene = read_gltf(av.path, {{}, false});
  ASSERT_EQ(back.neutral.num_vertices(), scene.shapes.neutral.num_vertices());
  std::vector<std::string> a = back.names, b = scene.shapes.names;
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  EXPECT_EQ(a, b);
  EXPECT_LT(max_abs(back.neutral.V - scene.shapes.neutral.V), 1e-6);
  for (int s = 0; s < back.num_shapes(); ++s) {
    const auto t = std::find(scene.shapes.names.begin(), scene.shapes.names.end(), back.names[static_cast<size_t>(s)]) -
                   scene.shapes.names.begin();
    EXPECT_LT((back.deltas.row(s) - scene.shapes.deltas.row(t)).cwiseAbs().maxCoeff(), 2e-6f)
        << back.names[static_cast<size_t>(s)];
  }
}

TEST(GltfAvatar, ExportKeepsTheAvatarsTargetsAndWritesTheCurves) {
  const test::TestAvatar& av = avatar();
  TempDir dir;
  test::write_text(dir / "w.csv", "time,jawOpen,viseme_aa,eyeBlinkLeft\n0,0,0,0\n0.5,0.5,0.2,1\n1,1,0,0\n1.5,0,1,0\n");
  const CliRun r = test::run_cli(fmt::format("export-gltf --anim '{}' --weights '{}' -o '{}'", av.path.string(),
                                             (dir / "w.csv").string(), (dir / "out.glb").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const GltfScene out = read_gltf(dir / "out.glb");
  const GltfScene in = read_gltf(av.path, {{}, false});
  // The avatar's targets (not one per key of the CSV), with the CSV as the curves.
  EXPECT_EQ(out.shapes.names, in.shapes.names);
  ASSERT_TRUE(out.curves.has_value());
  EXPECT_EQ(out.curves->times.size(), 4u);
  const auto col = [&](const std::string& n) {
    return std::find(out.curves->names.begin(), out.curves->names.end(), n) - out.curves->names.begin();
  };
  EXPECT_FLOAT_EQ(out.curves->W(3, col("viseme_aa")), 1.0f);
  EXPECT_FLOAT_EQ(out.curves->W(1, col("eyeBlinkLeft")), 1.0f);
  EXPECT_FLOAT_EQ(out.curves->W(2, col("mouthPucker")), 0.0f);
}

TEST(GltfAvatar, LandmarkTransferOntoTheWholeAvatarUsesOnlyTheFace) {
  HANIMFACE_SKIP_WHEN_SANITIZED("the transfer's fit runs for minutes under the sanitizers; the readers are covered above");
  const test::TestAvatar& av = avatar();
  TempDir dir;
  const ProceduralHead source = make_procedural_head();
  write_obj(dir / "source.obj", source.shapes.neutral);
  write_points_json(dir / "source.json", place_feature_points(source.shapes.neutral, PlacementPreset::ProceduralHead, 3));
  const CliRun r =
      test::run_cli(fmt::format("landmarks transfer --from '{}' --points '{}' --to '{}' -o '{}'", (dir / "source.obj").string(),
                                (dir / "source.json").string(), av.path.string(), (dir / "avatar.json").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const FeaturePoints points = read_points_json(dir / "avatar.json");
  EXPECT_GE(points.names.size(), 110u) << r.out;
  const size_t last = r.out.rfind("confidence ");
  ASSERT_NE(last, std::string::npos);
  EXPECT_GE(std::stod(r.out.substr(last + 11)), 0.9) << r.out.substr(last, 40);
  // Every point lies on the face (head, teeth, eyes), none on the body.
  const Mesh face = read_mesh(av.path);
  for (size_t i = 0; i < points.names.size(); ++i) EXPECT_LT(points.vertices[i], face.num_vertices()) << points.names[i];
  // Onto the body alone the fit fails, and the message says which meshes were read.
  const CliRun body = test::run_cli(
      fmt::format("landmarks transfer --from '{}' --points '{}' --to '{}' --mesh-name Wolf3D_Body -o '{}'",
                  (dir / "source.obj").string(), (dir / "source.json").string(), av.path.string(), (dir / "body.json").string()));
  EXPECT_NE(body.code, 0);
  EXPECT_NE(body.out.find("poor fit"), std::string::npos) << body.out;
  EXPECT_NE(body.out.find("avatar.glb: Wolf3D_Body (its mesh nodes: Wolf3D_Head"), std::string::npos) << body.out;
  EXPECT_FALSE(fs::exists(dir / "body.json"));
}

TEST(GltfAvatar, TheFuzzSeedAvatarReadsAsItsSkinSays) {
  // The fuzz corpus's avatar (tests/fuzz/samples.hpp), so its seed exercises the skin paths.
  TempDir dir;
  std::string buffer;
  const std::string json_text = fuzz::sample_avatar_gltf_json(buffer).dump();
  test::write_text(dir / "a.glb", fuzz::sample_glb(json_text, buffer));
  WarningCollector warnings;
  const GltfScene scene = read_gltf(dir / "a.glb");
  ASSERT_EQ(scene.mesh_nodes.size(), 3u);
  EXPECT_TRUE(scene.mesh_nodes[0].read && scene.mesh_nodes[1].read && !scene.mesh_nodes[2].read);
  ASSERT_EQ(scene.shapes.neutral.num_vertices(), 8);
  // Vertex 1, (1, 0, 0), hangs from the hips alone: their rest transform moves it up by 1.
  EXPECT_LT((scene.shapes.neutral.V.row(1) - Eigen::RowVector3d(1, 1, 0)).norm(), 1e-6);
  // Vertex 0 is half hips, half neck (whose bind is one up, and whose rest is bent by 8 degrees
  // about x at two up): the average of the two placements.
  const Eigen::Vector3d neck = Eigen::Vector3d(0, 2, 0) + Eigen::AngleAxisd(8 * M_PI / 180, Eigen::Vector3d::UnitX()) *
                                                              (Eigen::Vector3d(0, 0, 0) - Eigen::Vector3d(0, 1, 0));
  const Eigen::Vector3d want = 0.5 * (Eigen::Vector3d(0, 1, 0) + neck);
  EXPECT_LT((scene.shapes.neutral.V.row(0).transpose() - want).norm(), 1e-6);
  EXPECT_EQ(scene.shapes.names, (std::vector<std::string>{"jawOpen", "smile"}));
  ASSERT_TRUE(scene.curves.has_value());
  EXPECT_EQ(scene.curves->W.cols(), 2);
}

TEST(GltfAvatar, RhubarbCuesDriveItsVisemes) {
  // What a talking-avatar project ships next to its audio: Rhubarb's JSON, played on the avatar's
  // Oculus viseme targets (its viseme_sil moves nothing and is dropped: rest shows the neutral).
  const test::TestAvatar& av = avatar();
  TempDir dir;
  test::write_text(dir / "cues.json", R"({"metadata": {"soundFile": "hello.wav", "duration": 1.2},
    "mouthCues": [{"start": 0.00, "end": 0.30, "value": "X"}, {"start": 0.30, "end": 0.60, "value": "D"},
                  {"start": 0.60, "end": 0.90, "value": "F"}, {"start": 0.90, "end": 1.20, "value": "X"}]})");
  const CliRun r = test::run_cli(fmt::format("export-gltf --anim '{}' --weights '{}' -o '{}'", av.path.string(),
                                             (dir / "cues.json").string(), (dir / "talk.glb").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const GltfScene out = read_gltf(dir / "talk.glb");
  ASSERT_TRUE(out.curves.has_value());
  const WeightCurves& c = *out.curves;
  const auto col = [&](const std::string& n) {
    const auto at = std::find(c.names.begin(), c.names.end(), n) - c.names.begin();
    EXPECT_LT(at, static_cast<long>(c.names.size())) << n;
    return at;
  };
  const auto key_at = [&](double t) {
    return std::min_element(c.times.begin(), c.times.end(), [&](double a, double b) { return std::abs(a - t) < std::abs(b - t); }) -
           c.times.begin();
  };
  // D (wide open) is viseme_aa, F (puckered) viseme_U; the ARKit shapes stay at rest.
  EXPECT_NEAR(c.W(key_at(0.45), col("viseme_aa")), 1.0f, 1e-6);
  EXPECT_NEAR(c.W(key_at(0.45), col("viseme_U")), 0.0f, 1e-6);
  EXPECT_NEAR(c.W(key_at(0.75), col("viseme_U")), 1.0f, 1e-6);
  EXPECT_NEAR(c.W(key_at(0.15), col("viseme_aa")), 0.0f, 1e-6);
  for (Eigen::Index k = 0; k < c.W.rows(); ++k) EXPECT_EQ(c.W(k, col("jawOpen")), 0.0f);
}
