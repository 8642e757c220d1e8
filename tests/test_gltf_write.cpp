// glTF export: round trips through our reader, what the file holds (tinygltf's view of it), an
// encoded model played as morph targets, malformed input, and the Khronos validator.

#include "hanimface/expression/model_export.hpp"
#include "hanimface/gltf/gltf_write.hpp"

#include "gltf_test_support.hpp"
#include "hanimface/catalog/catalog.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/gltf/gltf_read.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <tiny_gltf.h>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>

namespace hanimface {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

tinygltf::Model load(const fs::path& p) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model m;
  std::string err, warn;
  const bool ok = p.extension() == ".glb" ? loader.LoadBinaryFromFile(&m, &err, &warn, p.string())
                                          : loader.LoadASCIIFromFile(&m, &err, &warn, p.string());
  EXPECT_TRUE(ok) << err << warn;
  return m;
}

// Accessor as doubles (plain float or unsigned short data, no sparse), with its bufferView's stride.
std::vector<double> plain(const tinygltf::Model& m, int index) {
  const tinygltf::Accessor& a = m.accessors[static_cast<size_t>(index)];
  const tinygltf::BufferView& bv = m.bufferViews[static_cast<size_t>(a.bufferView)];
  const unsigned char* p = m.buffers[0].data.data() + bv.byteOffset + a.byteOffset;
  const size_t nc = a.type == TINYGLTF_TYPE_SCALAR ? 1 : a.type == TINYGLTF_TYPE_VEC3 ? 3 : 4;
  const size_t cs = a.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT ? 4 : 2;
  const size_t stride = bv.byteStride ? bv.byteStride : nc * cs;
  std::vector<double> out;
  for (size_t i = 0; i < a.count; ++i)
    for (size_t c = 0; c < nc; ++c) {
      const unsigned char* q = p + i * stride + c * cs;
      if (cs == 4) {
        float f;
        std::memcpy(&f, q, 4);
        out.push_back(f);
      } else {
        std::uint16_t u;
        std::memcpy(&u, q, 2);
        out.push_back(u);
      }
    }
  return out;
}

// The JSON chunk of a GLB (tinygltf 2.7 cannot load a meshopt fallback buffer).
nlohmann::json glb_json(const fs::path& p) {
  const std::string bytes = read_file_bytes(p);
  std::uint32_t len = 0;
  EXPECT_GT(bytes.size(), 20u);
  std::memcpy(&len, bytes.data() + 12, 4);
  return nlohmann::json::parse(bytes.substr(20, len));
}

// Triangles with their smallest corner first, as a set: meshopt's index codec may rotate corners.
std::multiset<std::array<int, 3>> rotated_triangles(const Eigen::MatrixXi& F) {
  std::multiset<std::array<int, 3>> out;
  for (Eigen::Index t = 0; t < F.rows(); ++t) {
    int k = 0;
    for (int j = 1; j < 3; ++j)
      if (F(t, j) < F(t, k)) k = j;
    out.insert({F(t, k), F(t, (k + 1) % 3), F(t, (k + 2) % 3)});
  }
  return out;
}

Eigen::MatrixXd triangle_corners(const Mesh& m) {
  Eigen::MatrixXd out(3 * m.num_triangles(), 3);
  for (int t = 0; t < m.num_triangles(); ++t)
    for (int k = 0; k < 3; ++k) out.row(3 * t + k) = m.V.row(m.F(t, k));
  return out;
}

}  // namespace

TEST(GltfWrite, ProceduralHeadRoundTripsThroughTheReader) {
  const ExportFace& face = test::procedural_gltf_face();
  TempDir dir;
  for (const char* name : {"head.glb", "head.gltf"}) {
    SCOPED_TRACE(name);
    const GltfExportStats s = export_gltf(dir / name, face);
    EXPECT_EQ(s.primitives, 1);
    EXPECT_EQ(s.vertices, face.mesh.num_vertices());
    EXPECT_EQ(s.nodes, 1 + 122);
    EXPECT_EQ(s.bytes, fs::file_size(dir / name));
    const GltfScene back = read_gltf(dir / name);
    const Mesh& m = back.shapes.neutral;
    ASSERT_EQ(m.num_vertices(), face.mesh.num_vertices());
    EXPECT_TRUE(m.V.cast<float>() == face.mesh.V.cast<float>()) << "positions differ from float(V)";
    ASSERT_EQ(m.num_triangles(), face.mesh.num_triangles());
    EXPECT_TRUE(m.F == face.mesh.F) << "triangles differ";
    EXPECT_EQ(back.shapes.names, face.expressions->names);
    EXPECT_TRUE(back.shapes.deltas == face.expressions->deltas) << "morph targets differ from the shapes";
    ASSERT_TRUE(back.curves.has_value());
    EXPECT_TRUE(back.curves->W == face.curves->W) << "weights differ";
    ASSERT_EQ(back.curves->times.size(), face.curves->times.size());
    for (size_t k = 0; k < back.curves->times.size(); ++k)
      EXPECT_FLOAT_EQ(static_cast<float>(back.curves->times[k]),
                      static_cast<float>(face.curves->times[k] - face.curves->times[0]));
  }
}

TEST(GltfWrite, TheFileHoldsRegionsPointsBoundsAndSparseTargets) {
  const ExportFace& face = test::procedural_gltf_face();
  TempDir dir;
  export_gltf(dir / "head.glb", face);
  const tinygltf::Model m = load(dir / "head.glb");
  ASSERT_EQ(m.meshes.size(), 1u);
  const tinygltf::Primitive& prim = m.meshes[0].primitives.at(0);
  EXPECT_EQ(prim.mode, TINYGLTF_MODE_TRIANGLES);
  ASSERT_TRUE(prim.attributes.count("NORMAL"));
  ASSERT_TRUE(prim.attributes.count("COLOR_0"));  // the head's vertex colours
  // _REGION: the labels, 65535 where there is none.
  ASSERT_TRUE(prim.attributes.count("_REGION"));
  const tinygltf::Accessor& reg = m.accessors[static_cast<size_t>(prim.attributes.at("_REGION"))];
  EXPECT_EQ(reg.componentType, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
  const std::vector<double> regions = plain(m, prim.attributes.at("_REGION"));
  ASSERT_EQ(regions.size(), static_cast<size_t>(face.mesh.num_vertices()));
  for (int v = 0; v < face.mesh.num_vertices(); ++v)
    ASSERT_EQ(regions[static_cast<size_t>(v)], face.labels.labels[v] < 0 ? kGltfNoRegion : face.labels.labels[v]) << v;
  // min/max on POSITION, every morph target and the animation input.
  const tinygltf::Accessor& pos = m.accessors[static_cast<size_t>(prim.attributes.at("POSITION"))];
  ASSERT_EQ(pos.minValues.size(), 3u);
  const BoundingBox box = bounding_box(face.mesh.V);
  for (int c = 0; c < 3; ++c) {
    EXPECT_EQ(pos.minValues[static_cast<size_t>(c)], static_cast<float>(box.min[c]));
    EXPECT_EQ(pos.maxValues[static_cast<size_t>(c)], static_cast<float>(box.max[c]));
  }
  ASSERT_EQ(prim.targets.size(), static_cast<size_t>(face.expressions->num_shapes()));
  int sparse = 0;
  for (const auto& t : prim.targets) {
    const tinygltf::Accessor& a = m.accessors[static_cast<size_t>(t.at("POSITION"))];
    EXPECT_EQ(a.minValues.size(), 3u);
    EXPECT_EQ(a.maxValues.size(), 3u);
    sparse += a.sparse.isSparse;
  }
  EXPECT_GT(sparse, 0) << "local expressions should be sparse";
  ASSERT_EQ(m.animations.size(), 1u);
  const tinygltf::Accessor& input = m.accessors[static_cast<size_t>(m.animations[0].samplers[0].input)];
  EXPECT_EQ(input.minValues, std::vector<double>{0.0});
  EXPECT_EQ(input.maxValues.size(), 1u);
  EXPECT_EQ(m.animations[0].channels[0].target_path, "weights");
  EXPECT_EQ(m.animations[0].samplers[0].interpolation, "LINEAR");
  // Region extras with the three levels, coarser levels naming the ancestors.
  const tinygltf::Value& h = m.meshes[0].extras.Get("hanimface");
  ASSERT_TRUE(h.IsObject());
  EXPECT_EQ(h.Get("loe").GetNumberAsInt(), 3);
  EXPECT_EQ(h.Get("catalog_version").GetNumberAsInt(), kCatalogVersion);
  const tinygltf::Value& levels = h.Get("levels");
  ASSERT_EQ(levels.ArrayLen(), 3u);
  EXPECT_EQ(levels.Get(0).Get("regions").ArrayLen(), 43u);
  EXPECT_EQ(levels.Get(1).Get("regions").ArrayLen(), 70u);
  EXPECT_EQ(levels.Get(2).Get("regions").ArrayLen(), 122u);
  const tinygltf::Value& of = levels.Get(0).Get("of_region");
  for (int r = 0; r < face.labels.num_regions(); ++r) {
    const Region* fine = find_region(3, face.labels.region_names[static_cast<size_t>(r)]);
    const std::string coarse = levels.Get(0).Get("regions").Get(of.Get(r).GetNumberAsInt()).Get<std::string>();
    EXPECT_EQ(coarse, ancestor_at(*fine, 1).name) << fine->name;
  }
  // Feature points: child nodes named after their regions, at their positions.
  ASSERT_EQ(m.nodes.size(), 123u);
  EXPECT_EQ(m.nodes[0].children.size(), 122u);
  for (int i = 0; i < 122; ++i) {
    const tinygltf::Node& n = m.nodes[static_cast<size_t>(i + 1)];
    EXPECT_EQ(n.name, face.points->names[static_cast<size_t>(i)]);
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(n.translation[static_cast<size_t>(c)], static_cast<float>(face.points->positions(i, c)));
    EXPECT_EQ(n.extras.Get("vertex").GetNumberAsInt(), face.points->vertices[static_cast<size_t>(i)]);
  }
}

TEST(GltfWrite, SegmentsLayoutHasOnePrimitivePerRegionAndTheSameSurface) {
  const ExportFace& face = test::procedural_gltf_face();
  GltfExportOptions o;
  o.layout = GltfLayout::Segments;
  TempDir dir;
  const GltfExportStats s = export_gltf(dir / "segments.glb", face, o);
  EXPECT_EQ(s.primitives, face.labels.num_regions());
  EXPECT_GT(s.vertices, face.mesh.num_vertices());  // border vertices are copied
  const GltfScene back = read_gltf(dir / "segments.glb");
  // The same triangles in region order: compare corner positions as sets of triangles.
  ASSERT_EQ(back.shapes.neutral.num_triangles(), face.mesh.num_triangles());
  std::multiset<std::vector<float>> a, b;
  const Eigen::MatrixXd ca = triangle_corners(face.mesh), cb = triangle_corners(back.shapes.neutral);
  for (int t = 0; t < face.mesh.num_triangles(); ++t) {
    std::vector<float> ta, tb;
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) {
        ta.push_back(static_cast<float>(ca(3 * t + k, c)));
        tb.push_back(static_cast<float>(cb(3 * t + k, c)));
      }
    a.insert(ta);
    b.insert(tb);
  }
  EXPECT_TRUE(a == b) << "the segments do not draw the mesh's triangles";
  // Every copy of a vertex moves with it.
  const tinygltf::Model m = load(dir / "segments.glb");
  const auto pieces = split_by_labels(face.mesh, face.labels.labels, face.labels.num_regions());
  ASSERT_EQ(pieces.size(), m.meshes[0].primitives.size());
  int offset = 0;
  const int jaw = face.expressions->find("jawOpen");
  for (const LabelPiece& p : pieces) {
    for (size_t i = 0; i < p.vertices.size(); ++i)
      for (int c = 0; c < 3; ++c)
        ASSERT_EQ(back.shapes.deltas(jaw, 3 * (offset + static_cast<int>(i)) + c),
                  face.expressions->deltas(jaw, 3 * p.vertices[i] + c));
    offset += static_cast<int>(p.vertices.size());
  }
  EXPECT_EQ(m.meshes[0].primitives[0].extras.Get("region").Get<std::string>(),
            face.labels.region_names[static_cast<size_t>(pieces[0].label)]);
}

TEST(GltfWrite, EncodedModelPlaysAsMorphTargetsWithTheHeadPoseOnTheNode) {
  const ProceduralHead head = make_procedural_head();
  const Mesh& mesh = head.shapes.neutral;
  const FeaturePoints points = place_feature_points(mesh, PlacementPreset::ProceduralHead, 1);
  const RegionLabels part = hanimface::test::expansion_labels(mesh, points);
  const FaceModel model =
      fit_face_model(mesh, shapes_as_frames(head.shapes).frames, points.vertices, part.labels, points.names, 1);
  const Animation anim = evaluate_blendshapes(head.shapes, procedural_head_curves(head));
  Tracks tracks = tracks_from_frames(model, anim.frames.topRows(10));
  // A head that turns and moves: the decode applies it, so the file must too.
  tracks.poses.assign(10, RigidPose{});
  for (int k = 0; k < 10; ++k) {
    tracks.poses[static_cast<size_t>(k)].rotation = Eigen::AngleAxisd(0.03 * k, Eigen::Vector3d(0.2, 1, 0).normalized());
    tracks.poses[static_cast<size_t>(k)].translation = Eigen::Vector3d(0.1 * k, 0, -0.05 * k);
    for (int j = 0; j < model.num_features(); ++j) {
      const Eigen::Vector3d p = tracks.positions.block(k, 3 * j, 1, 3).transpose().cast<double>();
      tracks.positions.block(k, 3 * j, 1, 3) = tracks.poses[static_cast<size_t>(k)].apply(p).transpose().cast<float>();
    }
  }
  const MatrixXfR decoded = decode(model, tracks);
  const ExportFace face = export_face_of_model(model, tracks, 30.0);
  EXPECT_EQ(face.expressions->num_shapes(), 3 * model.num_features() + static_cast<int>(model.correction.modes.size()));
  ASSERT_EQ(face.poses.size(), 10u);
  TempDir dir;
  GltfExportOptions o;
  const GltfExportStats sparse = export_gltf(dir / "codec.glb", face, o);
  o.sparse = false;
  const GltfExportStats dense = export_gltf(dir / "dense.glb", face, o);
  EXPECT_LT(sparse.bytes * 3, dense.bytes) << "decoder columns touch few vertices: sparse should be far smaller";
  EXPECT_GT(sparse.sparse_targets, 0);
  const GltfScene back = read_gltf(dir / "codec.glb");
  EXPECT_TRUE(back.shapes.deltas == read_gltf(dir / "dense.glb").shapes.deltas);
  ASSERT_TRUE(back.curves.has_value());
  const Animation played = gltf_animation(back);  // in the node's frame
  ASSERT_EQ(played.num_frames(), 10);
  // The node's animation: rotation and translation keys equal to the poses.
  const tinygltf::Model m = load(dir / "codec.glb");
  std::vector<double> rot, tr;
  for (const auto& ch : m.animations[0].channels) {
    const std::vector<double> values = plain(m, m.animations[0].samplers[static_cast<size_t>(ch.sampler)].output);
    if (ch.target_path == "rotation") rot = values;
    if (ch.target_path == "translation") tr = values;
  }
  ASSERT_EQ(rot.size(), 40u);
  ASSERT_EQ(tr.size(), 30u);
  const double diag = bounding_box(mesh.V).diagonal();
  double worst = 0;
  for (int k = 0; k < 10; ++k) {
    const Eigen::Quaterniond q(rot[4 * k + 3], rot[4 * k], rot[4 * k + 1], rot[4 * k + 2]);
    const Eigen::Vector3d t(tr[3 * k], tr[3 * k + 1], tr[3 * k + 2]);
    for (int v = 0; v < mesh.num_vertices(); ++v) {
      const Eigen::Vector3d local = played.frames.block(k, 3 * v, 1, 3).transpose().cast<double>();
      const Eigen::Vector3d world = q.normalized() * local + t;
      worst = std::max(worst, (world - decoded.block(k, 3 * v, 1, 3).transpose().cast<double>()).norm());
    }
  }
  EXPECT_LT(worst, 1e-5 * diag) << "the player's positions differ from decode()";
}

// Weights outside [0, 1] (a decoder column's are displacements) are written within it, with the
// deltas scaled and the offsets in the base: the player's sum, the reader's frames and the rest pose
// under the default weights are those of the weights as given.
TEST(GltfWrite, WeightsOutsideTheUnitRangeAreWrittenWithinIt) {
  const ExportFace& head = test::procedural_gltf_face();
  ExportFace face;
  face.mesh = head.mesh;
  BlendshapeSet set;
  set.neutral = head.mesh;
  set.names = {"spans", "within", "above", "constant", "unused"};
  set.deltas = head.expressions->deltas.topRows(5);
  face.expressions = set;
  WeightCurves c;
  c.names = {"spans", "within", "above", "constant"};  // "unused" stays at 0
  const int keys = 6;
  c.W.resize(keys, 4);
  for (int k = 0; k < keys; ++k) {
    c.times.push_back(k / 24.0);
    const float t = static_cast<float>(k) / (keys - 1);
    c.W(k, 0) = -2.0f + 5.0f * t;  // [-2, 3]
    c.W(k, 1) = 0.2f + 0.6f * t;   // [0.2, 0.8]: as given
    c.W(k, 2) = 1.5f + 1.5f * t;   // [1.5, 3]: widened to hold 0, no offset
    c.W(k, 3) = -1.5f;             // constant: [-1.5, 0]
  }
  face.curves = c;
  TempDir dir;
  const GltfExportStats s = export_gltf(dir / "unit.glb", face);
  EXPECT_EQ(s.rescaled_targets, 3);
  // Every weight in the file, animated and default, within [0, 1].
  const tinygltf::Model m = load(dir / "unit.glb");
  const std::vector<double> written = plain(m, m.animations.at(0).samplers.at(0).output);
  ASSERT_EQ(written.size(), static_cast<size_t>(keys * 5));
  for (double w : written) {
    EXPECT_GE(w, 0.0);
    EXPECT_LE(w, 1.0);
  }
  EXPECT_EQ(*std::min_element(written.begin(), written.end()), 0.0);
  EXPECT_EQ(*std::max_element(written.begin(), written.end()), 1.0);
  ASSERT_EQ(m.meshes[0].weights.size(), 5u);
  const std::vector<double> expected_default = {0.4, 0.0, 0.0, 1.0, 0.0};
  for (size_t t = 0; t < 5; ++t) EXPECT_NEAR(m.meshes[0].weights[t], expected_default[t], 1e-7) << t;
  // The reader's frames are the frames of the weights as given.
  const GltfScene back = read_gltf(dir / "unit.glb");
  const Animation truth = evaluate_blendshapes(set, c);
  const Animation played = gltf_animation(back);
  ASSERT_EQ(played.num_frames(), keys);
  const double diag = bounding_box(face.mesh.V).diagonal();
  const double worst = (played.frames - truth.frames).cwiseAbs().maxCoeff();
  EXPECT_LT(worst, 1e-6 * diag) << "the rescaled file does not play the weights as given";
  EXPECT_TRUE(back.shapes.deltas.row(1) == set.deltas.row(1)) << "a target within [0, 1] changed";
  EXPECT_TRUE(back.shapes.deltas.row(4) == set.deltas.row(4)) << "a target without a curve changed";
  // The written base holds the offsets; with the default weights' sum it is the rest pose, which
  // the reader gives as the neutral.
  const std::vector<double> base = plain(m, m.meshes[0].primitives[0].attributes.at("POSITION"));
  Eigen::MatrixXd rest(face.mesh.num_vertices(), 3);
  for (int v = 0; v < rest.rows(); ++v)
    for (int k = 0; k < 3; ++k) rest(v, k) = base[3 * static_cast<size_t>(v) + static_cast<size_t>(k)];
  EXPECT_GT((rest - face.mesh.V).cwiseAbs().maxCoeff(), 1e-3 * diag) << "no offset in the base";
  for (int t = 0; t < 5; ++t)
    for (int v = 0; v < rest.rows(); ++v)
      for (int k = 0; k < 3; ++k) rest(v, k) += m.meshes[0].weights[static_cast<size_t>(t)] * back.shapes.deltas(t, 3 * v + k);
  EXPECT_LT((rest - face.mesh.V).cwiseAbs().maxCoeff(), 1e-6 * diag) << "the default weights do not show the rest pose";
  EXPECT_LT((back.shapes.neutral.V - face.mesh.V).cwiseAbs().maxCoeff(), 1e-6 * diag) << "the reader's neutral is not the rest";
  // Without the option the weights are written as given.
  GltfExportOptions o;
  o.unit_weights = false;
  EXPECT_EQ(export_gltf(dir / "signed.glb", face, o).rescaled_targets, 0);
  const tinygltf::Model signed_model = load(dir / "signed.glb");
  const std::vector<double> raw = plain(signed_model, signed_model.animations.at(0).samplers.at(0).output);
  EXPECT_EQ(*std::min_element(raw.begin(), raw.end()), -2.0);
  EXPECT_EQ(*std::max_element(raw.begin(), raw.end()), 3.0);
}

TEST(GltfWrite, WeightsWithinTheUnitRangeLeaveTheFileAsItWas) {
  const ExportFace& face = test::procedural_gltf_face();
  ASSERT_GE(face.curves->W.minCoeff(), 0.0f);
  ASSERT_LE(face.curves->W.maxCoeff(), 1.0f);
  TempDir dir;
  EXPECT_EQ(export_gltf(dir / "unit.glb", face).rescaled_targets, 0);
  GltfExportOptions o;
  o.unit_weights = false;
  export_gltf(dir / "as_given.glb", face, o);
  EXPECT_TRUE(read_file_bytes(dir / "unit.glb") == read_file_bytes(dir / "as_given.glb"));
  const tinygltf::Model m = load(dir / "unit.glb");
  for (double w : m.meshes[0].weights) EXPECT_EQ(w, 0.0);
}

// --compress: the file read back plays within the budget, the bound the writer states holds, a
// looser budget takes fewer bits, and one that 16 bits cannot meet is an Error with no file.
TEST(GltfWrite, CompressedFilesPlayWithinTheErrorBudget) {
  const ExportFace& head = test::procedural_gltf_face();
  // The head's shapes, and the same with weights in [-2, 3] as a decoder's are.
  ExportFace spans = head;
  for (Eigen::Index k = 0; k < spans.curves->W.rows(); ++k)
    spans.curves->W.row(k) = (5.0f * spans.curves->W.row(k).array() - 2.0f).matrix();
  const double diag = bounding_box(head.mesh.V).diagonal();
  TempDir dir;
  for (const ExportFace* face : {&head, static_cast<const ExportFace*>(&spans)}) {
    SCOPED_TRACE(face == &head ? "weights in [0, 1]" : "weights in [-2, 3]");
    GltfExportOptions o;
    o.compress = true;
    const GltfExportStats s = export_gltf(dir / "small.glb", *face, o);
    EXPECT_EQ(s.position_bits, 16);
    EXPECT_GT(s.max_error, 0.0);
    EXPECT_LE(s.max_error, o.error_budget);
    const GltfExportStats plain_stats = export_gltf(dir / "plain.glb", *face);
    EXPECT_LT(s.bytes * 2, plain_stats.bytes) << "compression should at least halve the file";
    const GltfScene back = read_gltf(dir / "small.glb");
    ASSERT_EQ(back.shapes.neutral.num_vertices(), face->mesh.num_vertices());
    EXPECT_TRUE(rotated_triangles(back.shapes.neutral.F) == rotated_triangles(face->mesh.F)) << "other triangles";
    const Animation truth = evaluate_blendshapes(*face->expressions, *face->curves);
    const Animation played = gltf_animation(back);
    ASSERT_EQ(played.num_frames(), truth.num_frames());
    double worst = 0;
    for (int k = 0; k < truth.num_frames(); ++k)
      for (int v = 0; v < face->mesh.num_vertices(); ++v)
        worst = std::max(worst, (played.frames.block(k, 3 * v, 1, 3) - truth.frames.block(k, 3 * v, 1, 3)).cast<double>().norm());
    EXPECT_LE(worst, s.max_error * diag * (1 + 1e-3) + 1e-6 * diag) << "the stated bound does not hold";
    EXPECT_GT(worst, 1e-8 * diag) << "no quantization error at all: the positions are not quantized";
    // The grid's scale is on a node of the mesh's own; the points stay at their rest positions.
    const nlohmann::json m = glb_json(dir / "small.glb");
    for (const char* e : {"KHR_mesh_quantization", "EXT_meshopt_compression"}) {
      EXPECT_NE(m["extensionsRequired"].dump().find(e), std::string::npos) << e;
      EXPECT_NE(m["extensionsUsed"].dump().find(e), std::string::npos) << e;
    }
    ASSERT_EQ(m["buffers"].size(), 2u);
    EXPECT_TRUE(m["buffers"][1]["extensions"]["EXT_meshopt_compression"]["fallback"].get<bool>());
    EXPECT_FALSE(m["buffers"][1].contains("uri"));
    const nlohmann::json& nodes = m["nodes"];
    ASSERT_GE(nodes.size(), 3u);
    EXPECT_FALSE(nodes[0].contains("mesh"));
    EXPECT_EQ(nodes[1]["mesh"].get<int>(), 0);
    EXPECT_EQ(nodes[1]["scale"].size(), 3u);
    EXPECT_EQ(nodes[0]["children"].size(), 1u + face->points->names.size());
    EXPECT_EQ(nodes[2]["translation"][0].get<double>(), static_cast<float>(face->points->positions(0, 0)));
    EXPECT_EQ(m["animations"][0]["channels"][0]["target"]["node"].get<int>(), 1);
    int compressed = 0;
    for (const auto& bv : m["bufferViews"]) compressed += bv.contains("extensions");
    EXPECT_GT(compressed, 3) << "few buffer views compressed";
  }
  GltfExportOptions loose;
  loose.compress = true;
  loose.error_budget = 0.05;
  const GltfExportStats s8 = export_gltf(dir / "loose.glb", spans, loose);
  EXPECT_EQ(s8.position_bits, 8);
  EXPECT_LE(s8.max_error, 0.05);
  GltfExportOptions tight;
  tight.compress = true;
  tight.error_budget = 1e-9;
  EXPECT_THROW_MSG(export_gltf(dir / "tight.glb", spans, tight), Error, "more than the budget 1e-09");
  EXPECT_FALSE(fs::exists(dir / "tight.glb"));
}

TEST(GltfWrite, MalformedInputsGiveClearErrorsAndNoFile) {
  const ExportFace& good = test::procedural_gltf_face();
  TempDir dir;
  const fs::path out = dir / "bad.glb";
  auto expect_error = [&](const ExportFace& f, const char* expected, GltfExportOptions o = {}) {
    EXPECT_THROW_MSG(export_gltf(out, f, o), Error, expected);
    EXPECT_FALSE(fs::exists(out)) << "an output file was left after: " << expected;
  };
  {
    ExportFace f = good;
    f.labels.labels.conservativeResize(f.labels.labels.size() - 1);
    expect_error(f, "region labels for a mesh of");
  }
  {
    ExportFace f = good;
    f.labels.labels[3] = f.labels.num_regions();
    expect_error(f, "label 122 of vertex 3 out of range");
  }
  {
    ExportFace f = good;
    f.points->vertices[0] = f.mesh.num_vertices();
    expect_error(f, "out of range");
  }
  {
    ExportFace f = good;
    f.expressions->deltas.conservativeResize(Eigen::NoChange, f.expressions->deltas.cols() - 3);
    expect_error(f, "expression deltas are");
  }
  {
    ExportFace f = good;
    f.expressions->deltas(2, 5) = std::numeric_limits<float>::quiet_NaN();
    expect_error(f, "expression delta is NaN");
  }
  {
    ExportFace f = good;
    f.curves->names[0] = "smile_that_is_not_there";
    expect_error(f, "weight curve 'smile_that_is_not_there' names no expression");
  }
  {
    ExportFace f = good;
    f.curves->times[2] = f.curves->times[1];
    expect_error(f, "times do not increase at frame 2");
  }
  {
    ExportFace f = good;
    f.curves->W(0, 0) = std::nanf("");
    expect_error(f, "weight is NaN");
  }
  {
    ExportFace f = good;
    f.mesh.V(0, 0) = std::numeric_limits<double>::infinity();
    expect_error(f, "NaN or infinite position");
  }
  {
    ExportFace f = good;
    f.poses.resize(3);
    expect_error(f, "3 head poses for");
  }
  {
    ExportFace f = good;
    f.labels = RegionLabels{};
    GltfExportOptions o;
    o.layout = GltfLayout::Segments;
    expect_error(f, "segments layout needs region labels", o);
  }
  EXPECT_THROW_MSG(export_gltf(dir / "head.obj", good), Error, "expected a .glb or .gltf");
  EXPECT_THROW_MSG(parse_gltf_layout("layers"), Error, "unknown glTF layout 'layers'", "single or segments");
  // A mesh alone is a valid export.
  ExportFace plain_mesh;
  plain_mesh.mesh = good.mesh;
  const GltfExportStats s = export_gltf(dir / "plain.glb", plain_mesh);
  EXPECT_EQ(s.targets, 0);
  EXPECT_EQ(read_gltf(dir / "plain.glb").shapes.neutral.num_vertices(), good.mesh.num_vertices());
}

}  // namespace hanimface

namespace hanimface {

TEST(GltfCli, ExportGltfDecodeToGlbAndView) {
  const ExportFace& face = test::procedural_gltf_face();
  test::TempDir dir;
  const std::string d = dir.path().string();
  write_obj(dir / "head.obj", face.mesh);
  write_labels_json(dir / "labels.json", face.mesh, face.labels.labels, face.labels.region_names, face.labels.feature_vertices, 3,
                    "expand");
  write_points_json(dir / "points.json", *face.points);
  write_blendshape_folder(dir / "shapes", *face.expressions);
  write_weights_csv(dir / "weights.csv", *face.curves);
  const auto r =
      test::run_cli(fmt::format("export-gltf --mesh {0}/head.obj --labels {0}/labels.json --points {0}/points.json "
                                "--anim {0}/shapes --weights {0}/weights.csv -o {0}/head.glb",
                                d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("11 morph targets"), std::string::npos) << r.out;
  const GltfScene back = read_gltf(dir / "head.glb");
  EXPECT_EQ(back.shapes.neutral.num_vertices(), face.mesh.num_vertices());
  ASSERT_TRUE(back.curves.has_value());
  EXPECT_EQ(back.curves->W.rows(), face.curves->W.rows());

  // encode, tracks, decode to .pc2 and to .glb: the glb's morph targets play the pc2's frames.
  ASSERT_EQ(test::run_cli(fmt::format("encode --mesh {0}/head.obj --anim {0}/shapes --labels {0}/labels.json "
                                      "--points {0}/points.json -o {0}/face.hfm",
                                      d))
                .code,
            0);
  ASSERT_EQ(
      test::run_cli(fmt::format("tracks {0}/face.hfm --from-frames {0}/shapes --weights {0}/weights.csv -o {0}/t.csv", d)).code,
      0);
  ASSERT_EQ(test::run_cli(fmt::format("decode {0}/face.hfm --tracks {0}/t.csv -o {0}/decoded.pc2", d)).code, 0);
  const auto dec = test::run_cli(fmt::format("decode {0}/face.hfm --tracks {0}/t.csv -o {0}/decoded.glb", d));
  ASSERT_EQ(dec.code, 0) << dec.out;
  // The decoder's 3 x 122 columns and one correction mode per trained shape.
  const FaceModel encoded = read_model(dir / "face.hfm");
  EXPECT_EQ(encoded.correction.modes.size(), 11u);
  EXPECT_NE(dec.out.find(fmt::format("{} morph targets", 366 + encoded.correction.modes.size())), std::string::npos) << dec.out;
  const Animation pc2 = read_animation(dir / "decoded.pc2", {}, &face.mesh);
  const Animation played = gltf_animation(read_gltf(dir / "decoded.glb"));  // the node's frame: poses are ~identity here
  ASSERT_EQ(played.num_frames(), pc2.num_frames());
  EXPECT_LT((played.frames - pc2.frames).cwiseAbs().maxCoeff(), 1e-4 * bounding_box(face.mesh.V).diagonal());
  // --compress: smaller, within its budget, and a budget 16 bits cannot meet is one line and no file.
  const auto small = test::run_cli(fmt::format("decode {0}/face.hfm --tracks {0}/t.csv --compress -o {0}/small.glb", d));
  ASSERT_EQ(small.code, 0) << small.out;
  EXPECT_NE(small.out.find("16-bit positions and morph deltas, error at most"), std::string::npos) << small.out;
  EXPECT_LT(fs::file_size(dir / "small.glb") * 2, fs::file_size(dir / "decoded.glb"));
  const Animation small_played = gltf_animation(read_gltf(dir / "small.glb"));
  ASSERT_EQ(small_played.num_frames(), pc2.num_frames());
  EXPECT_LT((small_played.frames - pc2.frames).cwiseAbs().maxCoeff(), 1e-4 * bounding_box(face.mesh.V).diagonal());
  const auto tight = test::run_cli(
      fmt::format("export-gltf --model {0}/face.hfm --tracks {0}/t.csv --compress --error-budget 1e-12 -o {0}/bad.glb", d));
  EXPECT_NE(tight.code, 0);
  EXPECT_NE(tight.out.find("more than the budget 1e-12"), std::string::npos) << tight.out;
  EXPECT_FALSE(fs::exists(dir / "bad.glb"));

  // view: a folder with both faces and the error, or a clear message without the viewer's files.
  const auto v =
      test::run_cli(fmt::format("view --mesh {0}/head.obj --labels {0}/labels.json --anim {0}/shapes --weights "
                                "{0}/weights.csv --model {0}/face.hfm -o {0}/view",
                                d));
  if (v.code == 0) {
    for (const char* f : {"index.html", "viewer.js", "view.json", "face.glb", "decoded.glb", "error.bin", "lib/three.module.js"})
      EXPECT_TRUE(fs::exists(dir / "view" / f)) << f;
    const nlohmann::json j = nlohmann::json::parse(read_file_bytes(dir / "view" / "view.json"));
    EXPECT_EQ(j["models"].size(), 2u);
    EXPECT_EQ(j["error"]["keys"].get<int>(), face.curves->W.rows());
    EXPECT_EQ(fs::file_size(dir / "view" / "error.bin"),
              static_cast<std::uintmax_t>(face.curves->W.rows()) * face.mesh.num_vertices() * 4);
  } else {
    EXPECT_NE(v.out.find("the viewer's files are not in"), std::string::npos) << v.out;
  }
  EXPECT_FALSE(fs::exists(dir / ".view.view")) << "a temporary folder was left";

  // Bad input: one line naming the problem, non-zero exit, no output file.
  for (const auto& [args, expected] : std::vector<std::pair<std::string, std::string>>{
           {fmt::format("export-gltf --mesh {0}/head.obj --layout layers -o {0}/bad.glb", d), "single or segments"},
           {fmt::format("export-gltf --mesh {0}/head.obj -o {0}/bad.obj", d), "expected a .glb or .gltf"},
           {fmt::format("export-gltf --mesh {0}/head.obj --tracks {0}/t.csv -o {0}/bad.glb", d), "--tracks needs --model"},
           {fmt::format("export-gltf --mesh {0}/head.obj --layout segments -o {0}/bad.glb", d),
            "segments layout needs region labels"},
           {fmt::format("export-gltf --mesh {0}/nothing.obj -o {0}/bad.glb", d), "nothing.obj"}}) {
    const auto e = test::run_cli(args);
    EXPECT_NE(e.code, 0) << args;
    EXPECT_NE(e.out.find(expected), std::string::npos) << e.out;
    EXPECT_FALSE(fs::exists(dir / "bad.glb"));
  }
}

}  // namespace hanimface
