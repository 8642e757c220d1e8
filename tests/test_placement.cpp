#include <algorithm>
#include "hanimface/landmarks/placement.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>

#include <functional>
#include <set>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

const fs::path kLandmarks = fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks";

const ProceduralHead& head() {
  static const ProceduralHead h = make_procedural_head();
  return h;
}

std::string where(const std::vector<std::pair<std::string, std::pair<int, int>>>& parts, int v) {
  for (const auto& [name, r] : parts)
    if (v >= r.first && v <= r.second) return name;
  return "?";
}

// The part a region's point must be on: teeth, tongue, eyeball (pupil, conjunctiva), the mouth's
// lining (labial and buccal mucosa) or skin.
std::string expected_part(const Region& r) {
  const std::string n = r.hanim_name;
  if (r.area == "teeth") return n.find("upper") != std::string::npos ? "teeth_upper" : "teeth_lower";
  if (r.area == "tongue") return "tongue";
  if (n.find("mucosa") != std::string::npos) return "lining";
  if (n.find("pupil") != std::string::npos || n.find("conjunctiva") != std::string::npos)
    return r.side == Side::Left ? "eyeball_left" : "eyeball_right";
  return "skin";
}

// Shared checks of one points set: count, check_feature_points, parts, mirror symmetry, and the
// expansion partition from the points (every skin vertex labelled, skin regions connected).
void check_set(const Mesh& mesh, const FeaturePoints& p, int loe,
               const std::vector<std::pair<std::string, std::pair<int, int>>>& parts, double mirror_tol) {
  SCOPED_TRACE(fmt::format("LOE {}", loe));
  const auto& regions = regions_at_loe(loe);
  ASSERT_EQ(p.size(), static_cast<int>(regions.size()));
  const FeaturePointReport report = check_feature_points(p, mesh, loe, false, "placed");
  for (const auto& e : report.errors) ADD_FAILURE() << e;
  EXPECT_TRUE(report.warnings.empty());
  const FeaturePoints ordered = to_catalog_order(p, loe, "placed");
  for (const Region& r : regions) {
    const int v = ordered.vertices[static_cast<size_t>(r.index)];
    std::string expected = expected_part(r);
    // A mesh whose lining is one surface with the skin (the procedural head) lists no lining part.
    if (expected == "lining" && std::none_of(parts.begin(), parts.end(), [](const auto& q) { return q.first == "lining"; }))
      expected = "skin";
    EXPECT_EQ(where(parts, v), expected) << r.name << " on vertex " << v;
    const Eigen::Vector3d x = mesh.V.row(v);
    if (r.side == Side::Mid) {
      EXPECT_LT(std::abs(x.x()), mirror_tol) << r.name << " is off the midline: x = " << x.x();
    } else {
      const Region* m = mirror_of(r);
      ASSERT_NE(m, nullptr);
      Eigen::Vector3d y = mesh.V.row(ordered.vertices[static_cast<size_t>(m->index)]);
      y.x() = -y.x();
      EXPECT_LT((x - y).norm(), mirror_tol) << r.name << " and " << m->name << " are not mirror images";
      if (r.side == Side::Left) {
        EXPECT_GT(x.x(), 0.0) << r.name << " is not on the subject's left (+X)";
      } else {
        EXPECT_LT(x.x(), 0.0) << r.name << " is not on the subject's right (-X)";
      }
    }
  }
  PartitionOptions opt;
  opt.progress = false;
  const Partition part = partition_mesh(mesh, ordered.vertices, nullptr, opt);
  Eigen::VectorXi skin_labels = Eigen::VectorXi::Constant(mesh.num_vertices(), -1);
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    if (where(parts, v) != "skin") continue;
    EXPECT_GE(part.labels[v], 0) << "skin vertex " << v << " has no region";
    skin_labels[v] = part.labels[v];
  }
  // Restricted to the skin, every region seeded on the skin is one piece (teeth regions hold
  // several teeth and are not meant to be connected).
  std::vector<int> skin_regions;
  for (const Region& r : regions)
    if (expected_part(r) == "skin") skin_regions.push_back(r.index);
  Eigen::VectorXi only = skin_labels;
  std::vector<int> remap(regions.size(), -1);
  for (size_t i = 0; i < skin_regions.size(); ++i) remap[static_cast<size_t>(skin_regions[i])] = static_cast<int>(i);
  for (int v = 0; v < only.size(); ++v) only[v] = only[v] < 0 ? -1 : remap[static_cast<size_t>(only[v])];
  EXPECT_TRUE(regions_connected(mesh, only, static_cast<int>(skin_regions.size())));
}

// LOE 3 recipes are mirrored line by line: 1% of the diagonal. LOE 2/1 points are region centroids
// of an expansion that breaks ties by region order (regions are not exact mirror images) and a
// midline region's centroid may sit between two mirrored vertices (all the upper teeth): 6%.
double mirror_tolerance(const Mesh& mesh, int loe) { return (loe == 3 ? 0.01 : 0.06) * bounding_box(mesh.V).diagonal(); }

std::vector<std::pair<std::string, std::pair<int, int>>> head_parts() {
  std::vector<std::pair<std::string, std::pair<int, int>>> parts;
  for (const HeadPart& p : head().parts) parts.push_back({p.name, {p.first_vertex, p.first_vertex + p.vertex_count - 1}});
  return parts;
}

// ICT-FaceKit README ranges (0-based, inclusive); the skin is Face + Head and Neck, the lining the
// mouth socket.
std::vector<std::pair<std::string, std::pair<int, int>>> ict_parts() {
  return {{"skin", {0, 11247}},
          {"lining", {11248, 13293}},
          {"tongue", {14062, 17038}},
          {"teeth_upper", {17039, 19246}},
          {"teeth_lower", {19247, 21450}},
          {"eyeball_left", {21451, 23020}},
          {"eyeball_right", {23021, 24590}}};
}

}  // namespace

TEST(Placement, ProceduralHeadEveryLoe) {
  const Mesh& mesh = head().shapes.neutral;
  for (int loe = 1; loe <= 3; ++loe)
    check_set(mesh, place_feature_points(mesh, PlacementPreset::ProceduralHead, loe), loe, head_parts(),
              mirror_tolerance(mesh, loe));
}

TEST(Placement, ProceduralHeadLoe3Anatomy) {
  const Mesh& mesh = head().shapes.neutral;
  const FeaturePoints p = place_feature_points(mesh, PlacementPreset::ProceduralHead, 3);
  auto vertex_of = [&](const char* region) { return p.vertices[static_cast<size_t>(find_region(3, region)->index)]; };
  EXPECT_EQ(vertex_of("Nasal_tip"), head().landmark("pronasale"));
  EXPECT_EQ(vertex_of("Left_medial_canthus"), head().landmark("l_endocanthion"));
  EXPECT_EQ(vertex_of("Right_lateral_canthus"), head().landmark("r_exocanthion"));
  EXPECT_EQ(vertex_of("Left_oral_commissure"), head().landmark("l_cheilion"));
  EXPECT_EQ(vertex_of("Left_pupil"), head().landmark("l_eyeball_front"));
  EXPECT_EQ(vertex_of("Mental_protuberance"), head().landmark("pogonion"));
  // vertical order along the face
  auto y = [&](const char* r) { return mesh.V(vertex_of(r), 1); };
  EXPECT_GT(y("Parietal_scalp"), y("Mid_forehead"));
  EXPECT_GT(y("Mid_forehead"), y("Glabella"));
  EXPECT_GT(y("Left_medial_eyebrow"), y("Left_upper_pretarsal_eyelid"));
  EXPECT_GT(y("Left_upper_pretarsal_eyelid"), y("Left_lower_pretarsal_eyelid"));
  EXPECT_GT(y("Nasal_tip"), y("Philtrum"));
  EXPECT_GT(y("Mid_upper_vermillion_lip"), y("Center_lower_vermillion_lip"));
  EXPECT_GT(y("Center_lower_vermillion_lip"), y("Mental_protuberance"));
  EXPECT_GT(y("Upper_anterior_teeth"), y("Lower_anterior_teeth"));
  // the labial mucosa lies behind the vermilion it belongs to
  auto z = [&](const char* r) { return mesh.V(vertex_of(r), 2); };
  EXPECT_LT(z("Mid_upper_labial_mucosa"), z("Mid_upper_vermillion_lip"));
  EXPECT_LT(z("Center_lower_labial_mucosa"), z("Center_lower_vermillion_lip"));
  // the tongue tip is its front-most point
  EXPECT_GT(mesh.V(vertex_of("Tongue_tip"), 2), mesh.V(vertex_of("Tongue_dorsum"), 2));
}

TEST(Placement, ProceduralHeadCommittedFilesAreCurrent) {
  const Mesh& mesh = head().shapes.neutral;
  for (int loe = 1; loe <= 3; ++loe) {
    const fs::path file = kLandmarks / fmt::format("procedural-head-loe{}.json", loe);
    ASSERT_TRUE(fs::exists(file)) << file;
    const FeaturePoints committed = read_points_json(file);
    const FeaturePoints now = place_feature_points(mesh, PlacementPreset::ProceduralHead, loe);
    EXPECT_EQ(committed.loe, loe);
    EXPECT_EQ(committed.names, now.names) << file << " is stale: run landmarks place procedural-head --preset procedural-head";
    EXPECT_EQ(committed.vertices, now.vertices) << file << " is stale";
    EXPECT_EQ(committed.mesh_hash, now.mesh_hash);
    EXPECT_TRUE(check_feature_points(committed, mesh, loe, false, file).ok());
  }
}

TEST(Placement, IctFaceKitCommittedFiles) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const Mesh mesh = read_obj(data_path);
  for (int loe = 1; loe <= 3; ++loe) {
    const double tol = mirror_tolerance(mesh, loe);
    const fs::path file = kLandmarks / fmt::format("ict-facekit-loe{}.json", loe);
    ASSERT_TRUE(fs::exists(file)) << file;
    const FeaturePoints committed = read_points_json(file);
    check_set(mesh, committed, loe, ict_parts(), tol);
    const FeaturePoints now = place_feature_points(mesh, PlacementPreset::IctFaceKit, loe);
    EXPECT_EQ(committed.vertices, now.vertices) << file << " is stale: run landmarks place with --preset ict-facekit";
  }
  // LOE 3 teeth points lie on the teeth the README names (Teeth Details table).
  const FeaturePoints p = read_points_json(kLandmarks / "ict-facekit-loe3.json");
  auto on = [&](const char* region, int first, int last) {
    const int v = p.vertices[static_cast<size_t>(find_region(3, region)->index)];
    EXPECT_TRUE(v >= first && v <= last) << region << " on vertex " << v << ", expected " << first << ".." << last;
  };
  on("Upper_anterior_teeth", 17895, 18390);         // #5..#10 (canines and incisors)
  on("Left_upper_posterior_teeth", 17039, 17894);   // #0..#4 (molars and premolars)
  on("Right_upper_posterior_teeth", 18391, 19246);  // #11..#15
  on("Lower_anterior_teeth", 20073, 20624);         // #21..#26
  on("Left_lower_posterior_teeth", 19247, 20072);   // #16..#20
  on("Right_lower_posterior_teeth", 20625, 21450);  // #27..#31
  on("Left_upper_labial_mucosa", 11248, 13293);     // the mouth socket
  on("Right_posterior_buccal_mucosa", 11248, 13293);
  on("Left_pupil", 22221, 23020);               // iris left
  on("Right_pupil", 23791, 24590);              // iris right
  on("Left_bulbar_conjunctiva", 21451, 22220);  // sclera left
}

TEST(Placement, PointsFromLabelsKnownAnswer) {
  // Region 0: a square fan around its centre vertex 4. Region 1: a small triangle (5,6,7) and a
  // four times larger one (8,9,10) far apart: the area-weighted centroid (18.6, 0.6) is in empty
  // space and nearest to vertex 8; the plain mean (15.5, 0.5) would tie 6 and 8. Region 2: an
  // isolated vertex (no area: plain mean). Vertex 12 is unlabelled although nearest region 0's centroid.
  Eigen::MatrixXd V(13, 3);
  V << 0, 0, 0, 2, 0, 0, 2, 2, 0, 0, 2, 0, 1, 1, 0,  //
      10, 0, 0, 11, 0, 0, 10, 1, 0,                  //
      20, 0, 0, 22, 0, 0, 20, 2, 0,                  //
      50, 50, 0, 1, 1, 0.01;
  Eigen::MatrixXi F(6, 3);
  F << 0, 1, 4, 1, 2, 4, 2, 3, 4, 3, 0, 4, 5, 6, 7, 8, 9, 10;
  const Mesh mesh = mesh_from_triangles(V, F);
  Eigen::VectorXi labels(13);
  labels << 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 2, -1;
  EXPECT_EQ(points_from_labels(mesh, labels, 3), (std::vector<int>{4, 8, 11}));
  // a region without vertices, a label out of range, a wrong count
  EXPECT_THROW_MSG(points_from_labels(mesh, labels, 4), Error, "region 3 has no vertex");
  labels[12] = 5;
  EXPECT_THROW_MSG(points_from_labels(mesh, labels, 3), Error, "vertex 12 has label 5");
  EXPECT_THROW_MSG(points_from_labels(mesh, Eigen::VectorXi::Zero(3), 1), Error, "3 labels for 13 vertices");
}

TEST(Placement, FromLabelsNamesAndCoverage) {
  const Mesh& mesh = head().shapes.neutral;
  const FeaturePoints p3 = place_feature_points(mesh, PlacementPreset::ProceduralHead, 3);
  PartitionOptions opt;
  opt.progress = false;
  RegionLabels labels;
  labels.loe = 3;
  labels.labels = partition_mesh(mesh, p3.vertices, nullptr, opt).labels;
  for (const auto& r : regions_at_loe(3)) labels.region_names.push_back(r.hanim_name);  // the other spelling
  const FeaturePoints q = feature_points_from_labels(mesh, labels, 3);
  EXPECT_EQ(q.size(), 122);
  EXPECT_TRUE(check_feature_points(q, mesh, 3, false, "q").ok());
  labels.region_names[0] = "not_a_region";
  EXPECT_THROW_MSG(feature_points_from_labels(mesh, labels, 3), Error, "'not_a_region' is not a region of LOE 3");
}

TEST(Placement, PresetNamesAndWrongMesh) {
  EXPECT_EQ(parse_placement_preset("ict-facekit"), PlacementPreset::IctFaceKit);
  EXPECT_EQ(preset_name(parse_placement_preset("procedural-head")), "procedural-head");
  EXPECT_THROW_MSG(parse_placement_preset("jin"), Error, "ict-facekit or procedural-head");
  const Mesh small = make_procedural_head({.resolution = 40}).shapes.neutral;
  EXPECT_THROW_MSG(place_feature_points(small, PlacementPreset::ProceduralHead, 3), Error, "not the default procedural head");
  EXPECT_THROW_MSG(place_feature_points(small, PlacementPreset::IctFaceKit, 3), Error, "26719");
  // any head options: the recipes run on the head's own landmarks
  const std::vector<int> pts = place_procedural_head_loe3(make_procedural_head({.resolution = 40}));
  EXPECT_EQ(std::set<int>(pts.begin(), pts.end()).size(), 122u);
}

// Malformed points files as `landmarks check` reads them: written, read back, checked.
TEST(Placement, CheckMalformedFiles) {
  const Mesh& mesh = head().shapes.neutral;
  test::TempDir dir;
  const FeaturePoints good = place_feature_points(mesh, PlacementPreset::ProceduralHead, 1);
  auto check = [&](const std::function<void(FeaturePoints&)>& edit, bool force = false) {
    FeaturePoints p = good;
    edit(p);
    const fs::path file = dir / "p.json";
    write_points_json(file, p);
    return check_feature_points(read_points_json(file), mesh, 0, force, file);
  };
  auto has = [](const std::vector<std::string>& lines, const std::string& part) {
    for (const auto& l : lines)
      if (l.find(part) != std::string::npos) return true;
    return false;
  };
  EXPECT_TRUE(check([](FeaturePoints&) {}).ok());
  {
    const auto r = check([](FeaturePoints& p) { p.names[1] = p.names[0]; });
    EXPECT_TRUE(has(r.errors, "appears again (first at points[0])"));
    EXPECT_TRUE(has(r.warnings, "has no point (left out)"));
  }
  EXPECT_TRUE(has(check([](FeaturePoints& p) { p.names[2] = "Left_antler"; }).errors, "'Left_antler' is not a region of LOE 1"));
  {
    const auto r = check([&](FeaturePoints& p) {
      p.vertices[3] = p.vertices[4];
      p.positions.row(3) = p.positions.row(4);
    });
    EXPECT_TRUE(has(r.errors, fmt::format("are both on vertex {}", good.vertices[4])));
  }
  EXPECT_TRUE(has(check([&](FeaturePoints& p) { p.vertices[5] = mesh.num_vertices() + 7; }).errors,
                  fmt::format("vertex {} is outside 0..{}", mesh.num_vertices() + 7, mesh.num_vertices() - 1)));
  EXPECT_TRUE(has(check([&](FeaturePoints& p) { p.mesh_vertices = mesh.num_vertices() + 1; }).errors,
                  fmt::format("made for a mesh of {} vertices, this mesh has {}", mesh.num_vertices() + 1, mesh.num_vertices())));
  {
    const auto strict = check([](FeaturePoints& p) { p.mesh_hash = "0123456789abcdef"; });
    EXPECT_TRUE(has(strict.errors, "--force accepts it"));
    const auto forced = check([](FeaturePoints& p) { p.mesh_hash = "0123456789abcdef"; }, true);
    EXPECT_TRUE(forced.ok());
    EXPECT_TRUE(has(forced.warnings, "mesh hash 0123456789abcdef differs"));
  }
  EXPECT_TRUE(has(check([](FeaturePoints& p) { p.positions(6, 0) += 1.0; }).errors, "position differs from vertex"));
}

TEST(Placement, JinLoe1CentroidRule) {
  HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
  const X3dImport jin = import_x3d(data_path);
  RegionLabels labels;
  labels.loe = 1;
  labels.labels = jin.labels;
  for (const auto& r : regions_at_loe(1)) labels.region_names.push_back(r.name);
  const FeaturePoints p = feature_points_from_labels(jin.mesh, labels, 1);
  EXPECT_TRUE(check_feature_points(p, jin.mesh, 1, false, "jin").ok());
  for (int i = 0; i < p.size(); ++i)
    EXPECT_EQ(jin.labels[p.vertices[static_cast<size_t>(i)]], i) << p.names[static_cast<size_t>(i)];
  const fs::path file = kLandmarks / "jin-loe1.json";
  ASSERT_TRUE(fs::exists(file)) << file;
  EXPECT_EQ(read_points_json(file).vertices, p.vertices) << file << " is stale";
}
