// The exported glTF files judged by real programs: the Khronos glTF-Validator, three.js and X_ITE in
// headless Debian chromium (each player's picture of a decoded frame against our CPU decode of it,
// drawn as a static mesh in the same page and camera), Blender's importer run headless, and the
// page `hanimface view` writes. Each skips with a message where node, chromium, the npm packages,
// blender or the real data are missing. HANIMFACE_LONG_PLAYER_TESTS=1 (scripts/test-gltf-players.sh)
// runs the larger cases: ICT-FaceKit at LOE 3 instead of LOE 1 in the players.

#include "avatar_test_support.hpp"
#include "gltf_test_support.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_export.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/gltf/gltf_view.hpp"
#include "hanimface/gltf/gltf_write.hpp"
#include "hanimface/hanim/x3d_export.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <regex>
#include <set>

namespace hanimface {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::TempDir;

bool long_run() {
  const char* v = std::getenv("HANIMFACE_LONG_PLAYER_TESTS");
  return v && std::string(v) == "1";
}

// These check the files with other programs; the sanitizer build has already run the code that
// writes them (test_gltf_write.cpp), so it skips them and keeps CI short.
#define SKIP_UNDER_SANITIZER() HANIMFACE_SKIP_WHEN_SANITIZED("the players' checks run in the Release build")

#define REQUIRE_NODE(browser) \
  SKIP_UNDER_SANITIZER();     \
  if (const std::string why = test::node_missing(browser); !why.empty()) GTEST_SKIP() << why

// ---- encoded faces ----------------------------------------------------------------------------

struct Encoded {
  std::string name;
  FaceModel model;
  Tracks tracks;  ///< a few frames, head pose removed (displacers cannot carry it)
  RegionLabels labels;
};

/// Per-vertex colours in stripes across the rest pose, so that a vertex that moves by a fraction
/// of a stripe changes the picture even where the surface is flat in colour otherwise.
void stripe_colours(Mesh& mesh) {
  const BoundingBox box = bounding_box(mesh.V);
  const double k = 2.0 * M_PI * 24.0 / box.diagonal();
  mesh.C.resize(mesh.num_vertices(), 4);
  for (int v = 0; v < mesh.num_vertices(); ++v)
    for (int c = 0; c < 3; ++c)
      mesh.C(v, c) = static_cast<std::uint8_t>(std::lround(127.5 + 127.0 * std::sin(k * mesh.V(v, c) + 1.7 * c)));
  mesh.C.col(3).setConstant(255);
}

Tracks head_frame_tracks(const FaceModel& model, const MatrixXfR& frames) {
  Tracks t = tracks_from_frames(model, frames);
  t.poses.clear();  // Kabsch on blendshape frames: the identity to rounding
  return t;
}

Encoded ict_encoded(int loe) {
  const fs::path dir = test::shared_data() / "ict-facekit" / "FaceXModel";
  static std::map<int, Encoded> cache;
  if (cache.count(loe)) return cache.at(loe);
  const BlendshapeSet set = read_blendshape_folder(dir);
  const FeaturePoints points =
      read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / fmt::format("ict-facekit-loe{}.json", loe));
  Encoded e;
  e.name = fmt::format("ict-loe{}", loe);
  e.labels = test::expansion_labels(set.neutral, points);
  e.model =
      fit_face_model(set.neutral, shapes_as_frames(set).frames, e.labels.feature_vertices, e.labels.labels, points.names, loe);
  // Five blends of the shapes the model saw, the jaw opening more in each.
  WeightCurves c;
  c.names = set.names;
  c.W = MatrixXfR::Zero(5, set.num_shapes());
  for (int k = 0; k < 5; ++k) {
    c.times.push_back(k / 30.0);
    c.W(k, set.find("jawOpen")) = 0.25f * k;
    c.W(k, set.find("mouthSmile_L")) = 0.2f * k;
    c.W(k, set.find("eyeBlink_R")) = 0.25f * (4 - k);
  }
  e.tracks = head_frame_tracks(e.model, evaluate_blendshapes(set, c).frames);
  return cache[loe] = e;
}

Encoded jin_encoded() {
  const X3dImport jin = import_x3d(test::shared_data() / "web3d-jin-loe1" / "JinJawDrop.x3d");
  Encoded e;
  e.name = "jin";
  e.labels.loe = 1;
  e.labels.labels = jin.labels;
  e.labels.region_names = jin.region_names;
  e.labels.feature_vertices = points_from_labels(jin.mesh, jin.labels, static_cast<int>(jin.region_names.size()));
  e.model = fit_face_model(jin.mesh, shapes_as_frames(jin.expressions).frames, e.labels.feature_vertices, e.labels.labels,
                           jin.region_names, 1);
  WeightCurves c;
  c.names = jin.expressions.names;
  c.W = MatrixXfR::Zero(5, jin.expressions.num_shapes());
  for (int k = 0; k < 5; ++k) {
    c.times.push_back(k / 30.0);
    c.W(k, 0) = 0.25f * k;
  }
  e.tracks = head_frame_tracks(e.model, evaluate_blendshapes(jin.expressions, c).frames);
  return e;
}

/// The X3D file's Viewpoint element (the line), for giving the static decode the same camera.
std::string viewpoint_of(const std::string& x3d) {
  const size_t a = x3d.find("<Viewpoint "), b = x3d.find("/>", a);
  return a == std::string::npos ? std::string() : x3d.substr(a, b + 2 - a);
}

/// Unlit X3D: without a Material the Color node's colours are drawn as they are.
std::string without_material(std::string x3d) { return std::regex_replace(x3d, std::regex("<Material [^>]*/>"), ""); }

// ---- Khronos glTF-Validator ------------------------------------------------------------------------

TEST(GltfValidator, ProceduralHeadInBothLayoutsAndItsCodec) {
  REQUIRE_NODE(false);
  TempDir dir;
  const ExportFace& face = test::procedural_gltf_face();
  export_gltf(dir / "head.glb", face);
  GltfExportOptions o;
  o.layout = GltfLayout::Segments;
  export_gltf(dir / "head_segments.gltf", face, o);
  EXPECT_GLTF_VALID(dir / "head.glb");
  EXPECT_GLTF_VALID(dir / "head_segments.gltf");
  // The encoded head with a moving head: weights, rotation and translation channels.
  const ProceduralHead head = make_procedural_head();
  const FaceModel model = fit_face_model(face.mesh, shapes_as_frames(head.shapes).frames, face.labels.feature_vertices,
                                         face.labels.labels, face.labels.region_names, 3);
  Tracks tracks = tracks_from_frames(model, evaluate_blendshapes(head.shapes, *face.curves).frames);
  tracks.poses.assign(static_cast<size_t>(tracks.num_frames()), RigidPose{});
  for (size_t k = 0; k < tracks.poses.size(); ++k)
    tracks.poses[k].rotation = Eigen::AngleAxisd(0.02 * static_cast<double>(k), Eigen::Vector3d::UnitY());
  export_gltf(dir / "codec.glb", export_face_of_model(model, tracks, 24.0));
  EXPECT_GLTF_VALID(dir / "codec.glb");
}

TEST(GltfValidator, IctFaceKitShapesAnimationAndEncodedModel) {
  REQUIRE_NODE(false);
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
  TempDir dir;
  const BlendshapeSet set = read_blendshape_folder(data_path);
  ExportFace face;
  face.mesh = set.neutral;
  face.points = read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / "ict-facekit-loe3.json");
  face.labels = test::expansion_labels(face.mesh, *face.points);
  face.expressions = set;
  face.curves = test::every_shape_blended(set);
  const GltfExportStats s = export_gltf(dir / "ict.glb", face);
  EXPECT_EQ(s.targets, 53);
  EXPECT_GLTF_VALID(dir / "ict.glb");
  const Encoded e = ict_encoded(3);
  ExportFace f = export_face_of_model(e.model, e.tracks, 30.0);
  f.points = face.points;
  export_gltf(dir / "ict_codec.glb", f);
  EXPECT_GLTF_VALID(dir / "ict_codec.glb");
}

TEST(GltfValidator, JinImportAndItsEncodedModel) {
  REQUIRE_NODE(false);
  HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
  TempDir dir;
  const auto imp = test::run_cli(fmt::format("import-x3d '{}' -o '{}'", data_path.string(), (dir / "jin").string()));
  ASSERT_EQ(imp.code, 0) << imp.out;
  const auto r = test::run_cli(
      fmt::format("export-gltf --from '{}' --layout segments -o '{}'", (dir / "jin").string(), (dir / "jin.glb").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_GLTF_VALID(dir / "jin.glb");
  const Encoded e = jin_encoded();
  export_gltf(dir / "jin_codec.glb", export_face_of_model(e.model, e.tracks, 30.0));
  EXPECT_GLTF_VALID(dir / "jin_codec.glb");
}

// ---- export-gltf --compress -------------------------------------------------------------------------

/// The largest distance between the frames a read-back file plays and the decode.
double played_error(const fs::path& file, const MatrixXfR& decoded) {
  const Animation played = gltf_animation(read_gltf(file));
  EXPECT_EQ(played.num_frames(), decoded.rows());
  double worst = 0;
  for (int k = 0; k < std::min<int>(played.num_frames(), static_cast<int>(decoded.rows())); ++k)
    for (int v = 0; v < played.num_vertices(); ++v)
      worst = std::max(worst, (played.frames.block(k, 3 * v, 1, 3) - decoded.block(k, 3 * v, 1, 3)).cast<double>().norm());
  return worst;
}

TEST(GltfValidator, CompressedFiles) {
  REQUIRE_NODE(false);
  TempDir dir;
  GltfExportOptions o;
  o.compress = true;
  export_gltf(dir / "head.glb", test::procedural_gltf_face(), o);
  o.layout = GltfLayout::Segments;
  export_gltf(dir / "head_segments.gltf", test::procedural_gltf_face(), o);
  EXPECT_GLTF_VALID(dir / "head.glb");
  EXPECT_GLTF_VALID(dir / "head_segments.gltf");
}

// The case: the encoded ICT-FaceKit LOE 3 model compressed, against the uncompressed
// export of its 53 shapes each in turn.
TEST(GltfCompressed, IctFaceKitLoe3EncodedIsValidWithinBudgetAndSmallerThanTheRig) {
  SKIP_UNDER_SANITIZER();
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
  TempDir dir;
  const BlendshapeSet set = read_blendshape_folder(data_path);
  const FeaturePoints points = read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / "ict-facekit-loe3.json");
  ExportFace rig = export_face_of_shapes(set, each_shape_in_turn(set, 30.0));
  rig.points = points;
  rig.labels = test::expansion_labels(rig.mesh, points);
  const GltfExportStats rig_stats = export_gltf(dir / "rig.glb", rig);
  const Encoded e = ict_encoded(3);
  ExportFace f = export_face_of_model(e.model, e.tracks, 30.0);
  f.points = points;
  GltfExportOptions o;
  o.compress = true;
  const GltfExportStats s = export_gltf(dir / "codec.glb", f, o);
  const GltfExportStats plain = export_gltf(dir / "codec_plain.glb", f);
  const double diag = bounding_box(e.model.mesh.V).diagonal();
  const double worst = played_error(dir / "codec.glb", decode(e.model, e.tracks));
  std::printf(
      "ICT LOE 3 encoded: %zu bytes compressed (%d-bit, bound %.3g, played error %.3g of the diagonal), %zu uncompressed; "
      "the 53-shape rig %zu bytes\n",
      s.bytes, s.position_bits, s.max_error, worst / diag, plain.bytes, rig_stats.bytes);
  EXPECT_LE(s.max_error, o.error_budget);
  EXPECT_LE(worst, o.error_budget * diag);
  EXPECT_LT(s.bytes, rig_stats.bytes) << "the compressed codec should be smaller than the uncompressed rig";
  if (test::node_missing(false).empty()) EXPECT_GLTF_VALID(dir / "codec.glb");
}

// The encoded face's rest mesh striped (so that any vertex moved by a fraction of a stripe shows)
// and its decode at `key` as a static mesh of the same colours.
std::pair<Mesh, Mesh> striped_rest_and_frame(const Encoded& e, int key) {
  Mesh mesh = e.model.mesh;
  stripe_colours(mesh);
  const MatrixXfR decoded = decode(e.model, e.tracks);
  Mesh frame = mesh;
  for (int v = 0; v < mesh.num_vertices(); ++v)
    for (int c = 0; c < 3; ++c) frame.V(v, c) = decoded(key, 3 * v + c);
  return {mesh, frame};
}

TEST(GltfCompressed, ThreeJsDrawsTheCompressedDecode) {
  REQUIRE_NODE(true);
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
  const Encoded e = ict_encoded(long_run() ? 3 : 1);
  const int key = 4;  // the widest open mouth
  const auto [mesh, frame] = striped_rest_and_frame(e, key);
  TempDir dir;
  ExportFace a = export_face_of_model(e.model, e.tracks, 30.0);
  a.mesh = mesh;
  GltfExportOptions o;
  o.compress = true;
  export_gltf(dir / "a.glb", a, o);
  ExportFace c;
  c.mesh = frame;
  export_gltf(dir / "c.glb", c);
  const float time = static_cast<float>(key / 30.0);
  const auto r = test::run_command(fmt::format("timeout 300 node '{}' --three '{},{}' --time {} --out '{}'",
                                               (test::gltf_node_dir() / "compare.mjs").string(), (dir / "a.glb").string(),
                                               (dir / "c.glb").string(), time, (dir / "pictures").string()));
  ASSERT_EQ(r.code, 0) << r.out.substr(0, 4000);
  const auto reports = test::node_reports(r.out);
  ASSERT_EQ(reports.size(), 1u) << r.out.substr(0, 4000);
  const json& rep = reports[0];
  const int face = rep["facePixels"], differing = rep["differing"], moved = rep["motion"]["differing"];
  std::printf(
      "%s compressed, three.js, key %d: %d of %d face pixels differ by more than 8 levels, mean %.4f, max %d; motion %d\n",
      e.name.c_str(), key, differing, face, rep["meanDiff"].get<double>(), rep["maxDiff"].get<int>(), moved);
  EXPECT_EQ(rep["errors"].size(), 0u) << rep["errors"].dump();
  EXPECT_GT(face, 20000) << "the face is not drawn";
  EXPECT_GT(moved, 1000) << "the frame does not differ from the rest pose: the check would see nothing";
  // The players' threshold (GltfPlayers).
  EXPECT_LE(differing, std::max(20, moved / 200)) << "three.js's frame of the compressed file differs from our decode";
  EXPECT_LT(rep["meanDiff"].get<double>(), 0.5);
}

// ---- three.js and X_ITE against our decode ------------------------------------------------------

class GltfPlayers : public ::testing::TestWithParam<std::string> {};

TEST_P(GltfPlayers, ThreeJsAndXiteDrawOurDecode) {
  REQUIRE_NODE(true);
  if (!fs::exists(fs::path(HANIMFACE_SOURCE_DIR) / "tests" / "x3d_browser" / "node_modules" / "x_ite"))
    GTEST_SKIP() << "tests/x3d_browser/node_modules missing (run npm ci there; scripts/test.sh does)";
  Encoded e;
  if (GetParam() == "ict") {
    HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
    e = ict_encoded(long_run() ? 3 : 1);
  } else {
    HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
    e = jin_encoded();
  }
  const int key = 4;  // the widest open mouth
  const auto [mesh, frame] = striped_rest_and_frame(e, key);
  TempDir dir;
  // (a) the codec as morph targets, (c) the decoded frame as a static mesh: glTF ...
  ExportFace a = export_face_of_model(e.model, e.tracks, 30.0);
  a.mesh = mesh;
  export_gltf(dir / "a.glb", a);
  ExportFace c;
  c.mesh = frame;
  export_gltf(dir / "c.glb", c);
  // ... and X3D (one skin, unlit, the same Viewpoint).
  ExportFace xa;
  xa.mesh = mesh;
  xa.labels = e.labels;
  xa.expressions = decoder_columns(e.model);
  xa.curves = tracks_as_weights(e.model, e.tracks, 30.0);
  X3dExportOptions xo;
  xo.layout = X3dLayout::Skin;
  const std::string xa_text = without_material(x3d_document(xa, xo));
  test::write_text(dir / "a.x3d", xa_text);
  ExportFace xc;
  xc.mesh = frame;
  xc.labels = e.labels;
  std::string xc_text = without_material(x3d_document(xc, xo));
  const std::string vp = viewpoint_of(xc_text);
  ASSERT_FALSE(vp.empty());
  xc_text.replace(xc_text.find(vp), vp.size(), viewpoint_of(xa_text));
  test::write_text(dir / "c.x3d", xc_text);
  const auto& times = xa.curves->times;
  const float time = static_cast<float>(times[key] - times[0]);
  const float fraction = static_cast<float>((times[key] - times[0]) / (times.back() - times[0]));
  const fs::path out = dir / "pictures";
  const auto r = test::run_command(
      fmt::format("timeout 300 node '{}' --three '{},{}' --time {} --x3d '{},{}' --fraction {} --out '{}'",
                  (test::gltf_node_dir() / "compare.mjs").string(), (dir / "a.glb").string(), (dir / "c.glb").string(), time,
                  (dir / "a.x3d").string(), (dir / "c.x3d").string(), fraction, out.string()));
  ASSERT_EQ(r.code, 0) << r.out.substr(0, 4000);
  const auto reports = test::node_reports(r.out);
  ASSERT_EQ(reports.size(), 2u) << r.out.substr(0, 4000);
  for (const json& rep : reports) {
    const std::string player = rep["player"];
    SCOPED_TRACE(player);
    const int face = rep["facePixels"], differing = rep["differing"], moved = rep["motion"]["differing"];
    std::printf(
        "%s %s, key %d: (a) vs (c): %d of %d face pixels differ by more than 8 levels, mean difference %.4f, "
        "max %d; the motion itself changes %d pixels (mean %.3f)\n",
        e.name.c_str(), player.c_str(), key, differing, face, rep["meanDiff"].get<double>(), rep["maxDiff"].get<int>(), moved,
        rep["motion"]["meanDiff"].get<double>());
    EXPECT_EQ(rep["errors"].size(), 0u) << rep["errors"].dump();
    EXPECT_GT(face, 20000) << "the face is not drawn";
    EXPECT_GT(moved, 1000) << "the frame does not differ from the rest pose: the check would see nothing";
    // The stated threshold: at most 20 pixels, or 0.5% of the pixels the motion changes if that is
    // more, differ by more than 8 levels, and the mean difference is under 0.5 levels. (Weights 3%
    // too small already give 4,229 such pixels on ICT-FaceKit and 34 on Jin's small jaw drop.)
    EXPECT_LE(differing, std::max(20, moved / 200)) << "the player's frame differs from our decode";
    EXPECT_LT(rep["meanDiff"].get<double>(), 0.5);
  }
}

INSTANTIATE_TEST_SUITE_P(Faces, GltfPlayers, ::testing::Values("ict", "jin"));

// ---- Blender ---------------------------------------------------------------------------------------

TEST(GltfBlender, ImportsTheEncodedModelWithItsShapeKeysAndDecodes) {
  SKIP_UNDER_SANITIZER();
  if (test::run_command("blender --version").code != 0)
    GTEST_SKIP() << "blender not installed (Debian blender; scripts/install-deps.sh)";
  Encoded e;
  if (!test::shared_data().empty() && fs::exists(test::shared_data() / "ict-facekit" / "FaceXModel")) {
    e = ict_encoded(3);
  } else {
    // Without the real data: the embedded head at LOE 1.
    const ExportFace& f = test::procedural_gltf_face();
    const ProceduralHead head = make_procedural_head();
    const FeaturePoints points = place_feature_points(f.mesh, PlacementPreset::ProceduralHead, 1);
    e.labels = test::expansion_labels(f.mesh, points);
    e.model =
        fit_face_model(f.mesh, shapes_as_frames(head.shapes).frames, e.labels.feature_vertices, e.labels.labels, points.names, 1);
    e.tracks = head_frame_tracks(e.model, evaluate_blendshapes(head.shapes, *f.curves).frames.topRows(8));
  }
  TempDir dir;
  const MatrixXfR decoded = decode(e.model, e.tracks);
  const int key = e.tracks.num_frames() - 1;
  const double diag = bounding_box(e.model.mesh.V).diagonal();
  // Blender's evaluated positions at the key against our decode, the largest coordinate difference.
  auto blender_deviation = [&](const std::string& name, const GltfExportOptions& o) {
    const fs::path file = dir / (name + ".glb"), out = dir / (name + ".bin");
    export_gltf(file, export_face_of_model(e.model, e.tracks, 30.0), o);
    const auto r = test::run_command(fmt::format(
        "timeout 600 blender --background --factory-startup --python '{}' -- '{}' '{}' 30 {}",
        (fs::path(HANIMFACE_SOURCE_DIR) / "tests" / "blender" / "check_gltf.py").string(), file.string(), out.string(), key));
    EXPECT_EQ(r.code, 0) << r.out.substr(r.out.size() > 4000 ? r.out.size() - 4000 : 0);
    const auto reports = test::node_reports(r.out);
    EXPECT_EQ(reports.size(), 1u) << r.out.substr(r.out.size() > 4000 ? r.out.size() - 4000 : 0);
    if (r.code != 0 || reports.size() != 1) return std::numeric_limits<double>::infinity();
    const json& rep = reports[0];
    // The decoder's columns and the in-span correction's modes.
    EXPECT_EQ(rep["shape_keys"].get<int>(), 3 * e.model.num_features() + static_cast<int>(e.model.correction.modes.size()));
    // Blender keeps the vertices the triangles use, in index order.
    std::set<int> used;
    for (int t = 0; t < e.model.mesh.num_triangles(); ++t)
      for (int k = 0; k < 3; ++k) used.insert(e.model.mesh.F(t, k));
    EXPECT_EQ(rep["vertices"].get<size_t>(), used.size());
    const std::string bytes = read_file_bytes(out);
    EXPECT_EQ(bytes.size(), used.size() * 3 * sizeof(float));
    if (bytes.size() != used.size() * 3 * sizeof(float)) return std::numeric_limits<double>::infinity();
    const float* p = reinterpret_cast<const float*>(bytes.data());
    double worst = 0;
    size_t i = 0;
    for (int v : used) {
      for (int c = 0; c < 3; ++c)
        worst = std::max(worst, std::abs(static_cast<double>(p[3 * i + static_cast<size_t>(c)]) - decoded(key, 3 * v + c)));
      ++i;
    }
    std::printf(
        "Blender %s, %s: %d shape keys, %zu vertices, frame %d: max deviation from our decode %.3g (%.2g of the diagonal)\n",
        rep["version"].get<std::string>().c_str(), name.c_str(), rep["shape_keys"].get<int>(), used.size(), key, worst,
        worst / diag);
    return worst;
  };
  // As a user imports it (tests/blender/check_gltf.py widens no slider): the weights within [0, 1]
  // play, the decoder's own weights as given are clamped.
  EXPECT_LT(blender_deviation("unit", GltfExportOptions{}), 1e-4 * diag);
  GltfExportOptions as_given;
  as_given.unit_weights = false;
  EXPECT_GT(blender_deviation("as_given", as_given), 1e-3 * diag) << "Blender no longer clamps: the check would see nothing";
}

// ---- hanimface view ---------------------------------------------------------------------------------

TEST(GltfView, TheViewerOpensWithoutErrorsSwitchesLoeAndPlays) {
  REQUIRE_NODE(true);
  fs::path assets;
  try {
    assets = viewer_assets_dir();
  } catch (const Error& e) {
    GTEST_SKIP() << e.what();
  }
  // The head's 4 s animation at 30 fps: the jaw opens from 0.3 s on and most at 1 s.
  ExportFace face = test::procedural_gltf_face();
  const ProceduralHead head = make_procedural_head();
  face.curves = procedural_head_curves(head);
  const FaceModel model = fit_face_model(face.mesh, shapes_as_frames(head.shapes).frames, face.labels.feature_vertices,
                                         face.labels.labels, face.labels.region_names, 3);
  const Animation truth = evaluate_blendshapes(head.shapes, *face.curves);
  Tracks tracks = head_frame_tracks(model, truth.frames);
  ViewFolder view;
  view.title = "procedural head: original and decoded";
  view.face = face;
  view.decoded = export_face_of_model(model, tracks, 30.0);
  view.decoded->labels = face.labels;
  view.decoded->points = face.points;
  const MatrixXfR decoded = decode(model, tracks);
  MatrixXfR error(truth.num_frames(), face.mesh.num_vertices());
  for (int k = 0; k < error.rows(); ++k)
    for (int v = 0; v < error.cols(); ++v)
      error(k, v) = (decoded.block(k, 3 * v, 1, 3) - truth.frames.block(k, 3 * v, 1, 3)).norm();
  view.error = error;
  view.units = "cm";
  TempDir dir;
  const ViewStats s = write_view_folder(dir / "view", view, assets);
  EXPECT_GT(s.files, 8);
  for (const char* f : {"index.html", "viewer.js", "view.json", "face.glb", "decoded.glb", "error.bin", "lib/three.module.js"})
    EXPECT_TRUE(fs::exists(dir / "view" / f)) << f;
  const fs::path shots = dir / "shots";
  const auto r =
      test::run_command(fmt::format("timeout 400 node '{}' --dir '{}' --out '{}' --mouth Center_lower_vermillion_lip --until 0.6",
                                    (test::gltf_node_dir() / "view.mjs").string(), (dir / "view").string(), shots.string()));
  ASSERT_EQ(r.code, 0) << r.out.substr(0, 4000);
  const auto reports = test::node_reports(r.out);
  ASSERT_EQ(reports.size(), 1u) << r.out.substr(0, 4000);
  const json& rep = reports[0];
  std::printf(
      "view: %d face pixels; LOE 3 -> 1 changed %d pixels; playing changed %d pixels in the mouth box, %d elsewhere; "
      "error mode %d pixels\n",
      rep["facePixels"].get<int>(), rep["loeChanged"].get<int>(), rep["playMouth"].get<int>(), rep["playElsewhere"].get<int>(),
      rep["errorChanged"].get<int>());
  EXPECT_EQ(rep["errors"].size(), 0u) << rep["errors"].dump();
  EXPECT_GT(rep["facePixels"].get<int>(), 20000) << "the face is not drawn";
  EXPECT_GT(rep["loeChanged"].get<int>(), 2000) << "the LOE switch does not change the region colours";
  EXPECT_GT(rep["playMouth"].get<int>(), 200) << "playing does not move the mouth";
  EXPECT_GT(rep["errorChanged"].get<int>(), 2000) << "the error heatmap is not drawn";
  EXPECT_EQ(rep["legend"].get<std::string>().empty(), false) << "no region named under the pointer";
  // Framed on what the faces show: side by side they fill most of the canvas, labels apart.
  const auto fb = rep["faceBox"].get<std::vector<int>>();
  const auto canvas = rep["canvas"].get<std::vector<int>>();
  std::printf("view: the faces span %d x %d of %d x %d pixels\n", fb[2] - fb[0], fb[3] - fb[1], canvas[0], canvas[1]);
  EXPECT_GT(std::max((fb[2] - fb[0]) / static_cast<double>(canvas[0]), (fb[3] - fb[1]) / static_cast<double>(canvas[1])), 0.6)
      << rep["faceBox"].dump();
  EXPECT_EQ(rep["labels"].size(), 2u);
  EXPECT_FALSE(rep["labelsOverlap"].get<bool>()) << rep["labels"].dump();
  // The folder again: a view folder is replaced, any other folder refused.
  write_view_folder(dir / "view", view, assets);
  test::write_text(dir / "other" / "notes.txt", "mine");
  EXPECT_THROW_MSG(write_view_folder(dir / "other", view, assets), Error, "is not a folder that view wrote");
  EXPECT_TRUE(fs::exists(dir / "other" / "notes.txt"));
}

TEST(GltfView, AnAvatarsFaceFillsTheCanvas) {
  REQUIRE_NODE(true);
  TempDir dir;
  const test::TestAvatar av = test::write_test_avatar(dir / "avatar.glb");
  auto r = test::run_cli(fmt::format("view --anim '{}' -o '{}'", av.path.string(), (dir / "view").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  r = test::run_command(fmt::format("timeout 400 node '{}' --dir '{}' --out '{}' --until 0.5",
                                    (test::gltf_node_dir() / "view.mjs").string(), (dir / "view").string(),
                                    (dir / "shots").string()));
  ASSERT_EQ(r.code, 0) << r.out.substr(0, 4000);
  const auto reports = test::node_reports(r.out);
  ASSERT_EQ(reports.size(), 1u) << r.out.substr(0, 4000);
  const json& rep = reports[0];
  EXPECT_EQ(rep["errors"].size(), 0u) << rep["errors"].dump();
  const auto fb = rep["faceBox"].get<std::vector<int>>();
  const auto canvas = rep["canvas"].get<std::vector<int>>();
  std::printf("view of the avatar: the face spans %d x %d of %d x %d pixels\n", fb[2] - fb[0], fb[3] - fb[1], canvas[0],
              canvas[1]);
  // A head is taller than wide: its height fills most of the canvas's.
  EXPECT_GT((fb[3] - fb[1]) / static_cast<double>(canvas[1]), 0.6) << rep["faceBox"].dump();
  EXPECT_LT((fb[3] - fb[1]) / static_cast<double>(canvas[1]), 1.0) << "the face is cut off: " << rep["faceBox"].dump();
  EXPECT_GT(rep["playElsewhere"].get<int>() + rep["playMouth"].get<int>(), 200) << "playing does not move the face";
}

}  // namespace
}  // namespace hanimface
