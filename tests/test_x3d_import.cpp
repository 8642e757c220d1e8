#include "hanimface/hanim/x3d_import.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "test_support.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>
#include <set>

namespace hanimface {
namespace {

using test::TempDir;

std::string x3d40(const std::string& scene) {
  return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
         "<!DOCTYPE X3D PUBLIC \"ISO//Web3D//DTD X3D 4.0//EN\" \"https://www.web3d.org/specifications/x3d-4.0.dtd\">\n"
         "<X3D profile='Immersive' version='4.0' xmlns:xsd='http://www.w3.org/2001/XMLSchema-instance' "
         "xsd:noNamespaceSchemaLocation='https://www.web3d.org/specifications/x3d-4.0.xsd'>\n"
         "<head><component name='HAnim' level='1'/></head>\n"
         "<Scene>\n" +
         scene + "</Scene>\n</X3D>\n";
}

std::string x3d33(const std::string& scene) {
  return "<?xml version='1.0' encoding='UTF-8'?>\n"
         "<X3D profile='Immersive' version='3.3'>\n"
         "<Scene>\n" +
         scene + "</Scene>\n</X3D>\n";
}

std::filesystem::path write(const TempDir& dir, const std::string& name, const std::string& text) {
  const auto path = dir / name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

/// 1-based line of the first occurrence of `marker` in `text`.
int line_of(const std::string& text, const std::string& marker) {
  const size_t at = text.find(marker);
  EXPECT_NE(at, std::string::npos) << marker;
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n'));
}

int region(const char* name) {
  const Region* r = find_region(1, name);
  EXPECT_NE(r, nullptr) << name;
  return r ? r->index : -2;
}

bool has_warning(const X3dImport& x, const std::string& part) {
  return std::any_of(x.warnings.begin(), x.warnings.end(),
                     [&](const std::string& w) { return w.find(part) != std::string::npos; });
}

// Two unit squares sharing the edge x = 1; a displacer each (one set "smile"), a clock and an
// interpolator driving both weights.
const char* kTwoSegments = R"(
<TimeSensor DEF='Clock' cycleInterval='2' loop='true'/>
<ScalarInterpolator DEF='Adapter' key='0 0.5 1' keyValue='0 1 0'/>
<HAnimHumanoid DEF='hanim_humanoid' name='humanoid' version='2.0'>
 <HAnimJoint DEF='hanim_root' name='humanoid_root' containerField='skeleton'>
  <HAnimJoint DEF='hanim_skullbase' name='skullbase'>
   <HAnimSegment DEF='hanim_Left_cheek' name='left_cheek'>
    <Shape>
     <IndexedFaceSet DEF='A-FACES' coordIndex='0 1 2 3 -1'>
      <Coordinate DEF='A_COORD' point='0 0 0, 1 0 0, 1 1 0, 0 1 0'/>
     </IndexedFaceSet>
    </Shape>
    <Coordinate USE='A_COORD' containerField='coord'/>
    <HAnimDisplacer DEF='A_smile' name='left_cheek_smile' weight='0' coordIndex='1 2' displacements='0 0 1, 0 0 1'/>
   </HAnimSegment>
   <HAnimSegment DEF='hanim_Right_cheek' name='Right_Cheek'>
    <Shape>
     <IndexedFaceSet coordIndex='0 1 2 3'>
      <Coordinate DEF='B_COORD' point='1 0 0 2 0 0 2 1 0 1 1 0'/>
     </IndexedFaceSet>
    </Shape>
    <Coordinate USE='B_COORD' containerField='coord'/>
    <HAnimDisplacer DEF='B_smile' name='right_cheek_smile' coordIndex='0 3 1' displacements='0 0 1 0 0 1 0 0 2'/>
   </HAnimSegment>
  </HAnimJoint>
 </HAnimJoint>
 <HAnimJoint USE='hanim_root' containerField='joints'/>
 <HAnimJoint USE='hanim_skullbase' containerField='joints'/>
 <HAnimSegment USE='hanim_Left_cheek' containerField='segments'/>
</HAnimHumanoid>
<ROUTE fromNode='Clock' fromField='fraction_changed' toNode='Adapter' toField='set_fraction'/>
<ROUTE fromNode='Adapter' fromField='value_changed' toNode='A_smile' toField='weight'/>
<ROUTE fromNode='Adapter' fromField='value_changed' toNode='B_smile' toField='set_weight'/>
)";

void expect_two_segments(const X3dImport& x) {
  ASSERT_EQ(x.segments.size(), 2u);
  EXPECT_EQ(x.segments[0].name, "left_cheek");
  EXPECT_EQ(x.segments[0].region, "Left_cheek");
  EXPECT_EQ(x.segments[1].name, "Right_Cheek");
  EXPECT_EQ(x.segments[1].region, "Right_cheek");
  EXPECT_EQ(x.segments[0].first_vertex, 0);
  EXPECT_EQ(x.segments[0].vertex_count, 4);
  EXPECT_EQ(x.segments[1].first_vertex, 4);
  EXPECT_EQ(x.segments[1].vertex_count, 4);

  // B's (1,0,0) and (1,1,0) weld onto A's; B's own corners follow.
  ASSERT_EQ(x.unwelded_to_welded.size(), 8);
  const std::vector<int> expected_map{0, 1, 2, 3, 1, 4, 5, 2};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(x.unwelded_to_welded[i], expected_map[static_cast<size_t>(i)]) << i;
  ASSERT_EQ(x.mesh.num_vertices(), 6);
  EXPECT_EQ(x.mesh.V.row(4), Eigen::RowVector3d(2, 0, 0));
  EXPECT_EQ(x.mesh.V.row(5), Eigen::RowVector3d(2, 1, 0));
  EXPECT_EQ(x.mesh.num_polygons(), 2);
  EXPECT_EQ(x.mesh.num_triangles(), 4);
  EXPECT_EQ(x.components, 1);

  // Shared vertices take the region of the smaller segment, ties by file order: Left_cheek.
  const int l = region("Left_cheek"), r = region("Right_cheek");
  const std::vector<int> expected_labels{l, l, l, l, r, r};
  for (int v = 0; v < 6; ++v) EXPECT_EQ(x.labels[v], expected_labels[static_cast<size_t>(v)]) << v;

  ASSERT_EQ(x.expressions.num_shapes(), 1);
  EXPECT_EQ(x.expressions.names[0], "smile");
  EXPECT_EQ(x.expressions.neutral.V, x.mesh.V);
  Eigen::RowVectorXf delta = Eigen::RowVectorXf::Zero(18);
  delta[3 * 1 + 2] = 1.0f;  // both copies moved by 1
  delta[3 * 2 + 2] = 1.0f;
  delta[3 * 4 + 2] = 2.0f;
  EXPECT_EQ(x.expressions.deltas.row(0), delta);

  ASSERT_TRUE(x.curves.has_value());
  EXPECT_EQ(x.curves->names, std::vector<std::string>{"smile"});
  EXPECT_EQ(x.curves->times, (std::vector<double>{0.0, 1.0, 2.0}));
  ASSERT_EQ(x.curves->W.rows(), 3);
  EXPECT_EQ(x.curves->W(0, 0), 0.0f);
  EXPECT_EQ(x.curves->W(1, 0), 1.0f);
  EXPECT_EQ(x.curves->W(2, 0), 0.0f);
  EXPECT_DOUBLE_EQ(x.curves->fps, 1.0);
  // The curves drive the shapes: at t = 1 s the set's own evaluation moves vertex 4 by 2.
  const Animation anim = evaluate_blendshapes(x.expressions, *x.curves);
  EXPECT_FLOAT_EQ(anim.frame(1)(4, 2), 2.0f);
  EXPECT_FLOAT_EQ(anim.frame(2)(4, 2), 0.0f);
}

TEST(X3dImport, TwoSegmentsShareABorderX3d40) {
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "two.x3d", x3d40(kTwoSegments)));
  expect_two_segments(x);
  EXPECT_TRUE(x.warnings.empty()) << x.warnings.front();
}

TEST(X3dImport, TwoSegmentsShareABorderX3d33WithoutDoctype) {
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "two33.x3d", x3d33(kTwoSegments)));
  expect_two_segments(x);
}

TEST(X3dImport, WithoutWeldingKeepsTheConcatenation) {
  TempDir dir;
  X3dImportOptions options;
  options.weld = false;
  const X3dImport x = import_x3d(write(dir, "two.x3d", x3d40(kTwoSegments)), options);
  ASSERT_EQ(x.mesh.num_vertices(), 8);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(x.unwelded_to_welded[i], i);
  EXPECT_EQ(x.components, 2);
  EXPECT_EQ(x.labels[4], region("Right_cheek"));
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 3 * 4 + 2), 1.0f);  // B's (1,0,0)
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 3 * 5 + 2), 2.0f);  // B's (2,0,0)
}

TEST(X3dImport, DisagreeingCopiesAreAveragedWithAWarning) {
  std::string scene = kTwoSegments;
  const std::string from = "coordIndex='0 3 1' displacements='0 0 1 0 0 1 0 0 2'";
  scene.replace(scene.find(from), from.size(), "coordIndex='0' displacements='0 0 0.5'");
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "disagree.x3d", x3d40(scene)));
  // welded 1: copies 1 and 0.5; welded 2: A's copy 1, B's copy not listed (0).
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 3 * 1 + 2), 0.75f);
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 3 * 2 + 2), 0.5f);
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 3 * 4 + 2), 0.0f);
  EXPECT_TRUE(has_warning(x, "2 welded vertices whose copies have disagreeing displacements"))
      << ::testing::PrintToString(x.warnings);
}

TEST(X3dImport, AnUnroutedDisplacerJoinsTheSetOfItsName) {
  std::string scene = kTwoSegments;
  const std::string route = "<ROUTE fromNode='Adapter' fromField='value_changed' toNode='B_smile' toField='set_weight'/>";
  scene.erase(scene.find(route), route.size());
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "unrouted.x3d", x3d40(scene)));
  expect_two_segments(x);
  EXPECT_TRUE(has_warning(x, "has no ROUTE to its weight")) << ::testing::PrintToString(x.warnings);
}

TEST(X3dImport, TransformsAreAppliedToPositionsAndDisplacements) {
  // A segment under a joint with a translation and a Transform with translation, rotation (90°
  // about z) and scale 2; an HAnimSite under the joint.
  const std::string scene = R"(
<Transform translation='0 0 100'>
<HAnimHumanoid name='h' translation='0 10 0'>
 <HAnimJoint name='humanoid_root' containerField='skeleton' translation='1 0 0'>
  <HAnimSite DEF='S' name='nose_tip_pt' translation='3 0 0'/>
  <HAnimSegment name='Nasal_tip'>
   <Transform translation='5 0 0' rotation='0 0 1 1.5707963267948966' scale='2 2 2'>
    <Shape><IndexedTriangleSet index='0 1 2'><Coordinate point='0 0 0 1 0 0 0 1 0'/></IndexedTriangleSet></Shape>
   </Transform>
   <HAnimDisplacer name='nasal_tip_wrinkle' coordIndex='1' displacements='1 0 0'/>
  </HAnimSegment>
 </HAnimJoint>
 <HAnimSite USE='S' containerField='sites'/>
</HAnimHumanoid>
</Transform>
)";
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "xf.x3d", x3d40(scene)));
  ASSERT_EQ(x.mesh.num_vertices(), 3);
  const double eps = 1e-12;
  EXPECT_TRUE(x.mesh.V.row(0).isApprox(Eigen::RowVector3d(6, 10, 100), eps)) << x.mesh.V.row(0);
  EXPECT_TRUE(x.mesh.V.row(1).isApprox(Eigen::RowVector3d(6, 12, 100), eps)) << x.mesh.V.row(1);
  EXPECT_TRUE(x.mesh.V.row(2).isApprox(Eigen::RowVector3d(4, 10, 100), eps)) << x.mesh.V.row(2);
  EXPECT_EQ(x.mesh.num_triangles(), 1);
  // The displacement (1,0,0) is rotated and scaled like the coordinates: (0,2,0).
  ASSERT_EQ(x.expressions.num_shapes(), 1);
  EXPECT_EQ(x.expressions.names[0], "wrinkle");
  EXPECT_NEAR(x.expressions.deltas(0, 3), 0.0f, 1e-6);
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 4), 2.0f);
  EXPECT_FALSE(x.curves.has_value());
  // The site (USE'd in the sites list: read once) at joint + site translation.
  ASSERT_EQ(x.sites.size(), 1u);
  EXPECT_EQ(x.sites[0].name, "nose_tip_pt");
  EXPECT_TRUE(x.sites[0].position.isApprox(Eigen::Vector3d(4, 10, 100), eps));
  EXPECT_EQ(x.sites[0].vertex, 2);
  EXPECT_EQ(x.labels[0], region("Nasal_tip"));
}

TEST(X3dImport, UseOfADefdCoordinateSharesOrInstancesIt) {
  // Two faces of one segment share one Coordinate (vertices not duplicated); another segment
  // instances the same Coordinate under a translation (a copy of its own). Texture coordinates
  // with their own index.
  const std::string scene = R"(
<HAnimHumanoid name='h'>
 <HAnimJoint name='humanoid_root' containerField='skeleton'>
  <HAnimSegment name='Chin'>
   <Shape><IndexedFaceSet coordIndex='0 1 2 -1' texCoordIndex='2 1 0 -1'>
    <Coordinate DEF='C' point='0,0,0, 1,0,0, 0,1,0, 1,1,0'/>
    <TextureCoordinate point='0 0 1 0 0 1'/>
   </IndexedFaceSet></Shape>
   <Shape><IndexedFaceSet coordIndex='1 3 2 -1' texCoordIndex='0 1 2 -1'>
    <Coordinate USE='C'/>
    <TextureCoordinate point='0.5 0.5 1 1 0 0'/>
   </IndexedFaceSet></Shape>
  </HAnimSegment>
  <HAnimSegment name='Neck'>
   <Transform translation='0 0 5'>
    <Shape><IndexedFaceSet coordIndex='0 1 2 -1 1 3 2 -1'><Coordinate USE='C'/>
     <TextureCoordinate point='0 0 1 0 0 1 1 1'/></IndexedFaceSet></Shape>
   </Transform>
  </HAnimSegment>
 </HAnimJoint>
</HAnimHumanoid>
)";
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "use.x3d", x3d33(scene)));
  ASSERT_EQ(x.segments.size(), 2u);
  EXPECT_EQ(x.segments[0].vertex_count, 4);
  EXPECT_EQ(x.segments[1].vertex_count, 4);
  EXPECT_EQ(x.segments[1].first_vertex, 4);
  ASSERT_EQ(x.mesh.num_vertices(), 8);  // 5 units apart: nothing welds
  EXPECT_EQ(x.mesh.V.row(7), Eigen::RowVector3d(1, 1, 5));
  ASSERT_EQ(x.mesh.num_polygons(), 4);
  EXPECT_EQ(std::vector<int>(x.mesh.polygon(1).begin(), x.mesh.polygon(1).end()), (std::vector<int>{1, 3, 2}));
  EXPECT_EQ(std::vector<int>(x.mesh.polygon(3).begin(), x.mesh.polygon(3).end()), (std::vector<int>{5, 7, 6}));
  ASSERT_EQ(x.mesh.UV.rows(), 10);
  ASSERT_EQ(x.mesh.poly_uv.size(), 12u);
  EXPECT_EQ(x.mesh.UV.row(x.mesh.poly_uv[0]), Eigen::RowVector2d(0, 1));  // texCoordIndex 2 of the first
  EXPECT_EQ(x.mesh.UV.row(x.mesh.poly_uv[3]), Eigen::RowVector2d(0.5, 0.5));
  EXPECT_EQ(x.mesh.UV.row(x.mesh.poly_uv[11]), Eigen::RowVector2d(0, 1));  // coordIndex as texCoordIndex
  EXPECT_EQ(x.components, 2);
  EXPECT_EQ(x.mesh.parts.size(), 2u);
  EXPECT_EQ(x.mesh.parts[1].object, "Neck");
  EXPECT_EQ(x.mesh.poly_part, (std::vector<int>{0, 0, 1, 1}));
}

TEST(X3dImport, GlitchSegmentNamesAreRepairedWithWarnings) {
  // A copy-suffix name on the mirror side, and a meaningless name at the mirrored position of the
  // left lower lip: Right_upper_vermillion_lip and Right_lower_vermillion_lip, with warnings.
  const std::string scene = R"(
<HAnimHumanoid name='h'>
 <HAnimJoint name='humanoid_root' containerField='skeleton'>
  <HAnimSegment name='left_upper_vermillion_lip'><Shape><IndexedFaceSet coordIndex='0 1 2'>
   <Coordinate point='1 1 0 2 1 0 2 2 0'/></IndexedFaceSet></Shape></HAnimSegment>
  <HAnimSegment name='left_upper_vermillion_lip001'><Shape><IndexedFaceSet coordIndex='0 1 2'>
   <Coordinate point='-1 1 0 -2 1 0 -2 2 0'/></IndexedFaceSet></Shape></HAnimSegment>
  <HAnimSegment name='Left_lower_vermillion_lip'><Shape><IndexedFaceSet coordIndex='0 1 2'>
   <Coordinate point='1 -1 0 2 -1 0 2 -2 0'/></IndexedFaceSet></Shape></HAnimSegment>
  <HAnimSegment name='__0'><Shape><IndexedFaceSet coordIndex='0 1 2'>
   <Coordinate point='-1 -1 0 -2 -1 0 -2 -2 0'/></IndexedFaceSet></Shape></HAnimSegment>
  <HAnimSegment name='right_lower_vermillion_lip'/>
  <HAnimSegment name='__4'/>
 </HAnimJoint>
</HAnimHumanoid>
)";
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "glitch.x3d", x3d40(scene)));
  ASSERT_EQ(x.segments.size(), 6u);
  EXPECT_EQ(x.segments[1].region, "Right_upper_vermillion_lip");
  EXPECT_EQ(x.segments[3].region, "Right_lower_vermillion_lip");
  EXPECT_EQ(x.segments[4].region, "Right_lower_vermillion_lip");  // by name, empty
  EXPECT_EQ(x.segments[5].region, "");
  EXPECT_EQ(x.segments[5].vertex_count, 0);
  EXPECT_TRUE(has_warning(x, "'left_upper_vermillion_lip001'"));
  EXPECT_TRUE(has_warning(x, "'__0'"));
  EXPECT_TRUE(has_warning(x, "ignored: __4"));
  EXPECT_EQ(x.labels[3], region("Right_upper_vermillion_lip"));
  EXPECT_EQ(x.labels[9], region("Right_lower_vermillion_lip"));
  for (int v = 0; v < x.labels.size(); ++v) EXPECT_GE(x.labels[v], 0);
}

TEST(X3dImport, SkinCoordAndJointDisplacers) {
  // The humanoid skin form (shared skinCoord, displacers on a joint index into it).
  const std::string scene = R"(
<HAnimHumanoid name='h'>
 <HAnimJoint DEF='root' name='humanoid_root' containerField='skeleton'>
  <HAnimDisplacer name='jaw_drop_config' coordIndex='2' displacements='0 -1 0'/>
 </HAnimJoint>
 <Coordinate DEF='SkinC' containerField='skinCoord' point='0 0 0 1 0 0 0 1 0'/>
 <Shape containerField='skin'><IndexedFaceSet coordIndex='0 1 2 -1'><Coordinate USE='SkinC'/></IndexedFaceSet></Shape>
</HAnimHumanoid>
)";
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "skin.x3d", x3d40(scene)));
  ASSERT_EQ(x.mesh.num_vertices(), 3);
  EXPECT_TRUE(x.segments.empty());
  ASSERT_EQ(x.expressions.num_shapes(), 1);
  EXPECT_EQ(x.expressions.names[0], "jaw_drop_config");
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 7), -1.0f);
  EXPECT_EQ(x.labels[0], -1);
}

// ---- malformed input: ParseError naming the file and the line ----------------------------------

void expect_parse_error(const std::string& text, const std::string& marker, const std::string& what, bool strict = false) {
  TempDir dir;
  const auto path = write(dir, "bad.x3d", text);
  const std::string where = "line " + std::to_string(line_of(text, marker));
  X3dImportOptions o;
  o.strict = strict;
  EXPECT_THROW_MSG(import_x3d(path, o), ParseError, "bad.x3d", where.c_str(), what.c_str());
}

// Without --strict, the same defect drops what it spoils, with a warning naming the line.
X3dImport expect_dropped(const std::string& text, const std::string& marker, const std::string& what) {
  TempDir dir;
  const auto path = write(dir, "bad.x3d", text);
  const std::string where = "line " + std::to_string(line_of(text, marker)) + ":";
  X3dImport x = import_x3d(path);
  EXPECT_TRUE(
      std::any_of(x.warnings.begin(), x.warnings.end(),
                  [&](const std::string& w) { return w.find(where) != std::string::npos && w.find(what) != std::string::npos; }))
      << "no warning with '" << where << "' and '" << what << "'";
  return x;
}

const char* kOneSegment = R"(
<HAnimHumanoid name='h'>
 <HAnimJoint name='humanoid_root' containerField='skeleton'>
  <HAnimSegment name='Chin'>
   <Shape><IndexedFaceSet coordIndex='0 1 2 -1'>
    <Coordinate point='0 0 0
                       1 0 0
                       0 1 0'/>
   </IndexedFaceSet></Shape>
   <HAnimDisplacer name='chin_up' coordIndex='0' displacements='0 1 0'/>
  </HAnimSegment>
 </HAnimJoint>
</HAnimHumanoid>
)";

std::string one_segment(const std::string& from, const std::string& to) {
  std::string s = kOneSegment;
  s.replace(s.find(from), from.size(), to);
  return x3d40(s);
}

TEST(X3dImport, TheOneSegmentDocumentIsValid) {
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "ok.x3d", one_segment("0 1 0'/>", "0 1 0'/>")));
  EXPECT_EQ(x.mesh.num_vertices(), 3);
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 1), 1.0f);
}

TEST(X3dImport, MalformedXmlGivesTheLine) {
  expect_parse_error(one_segment("<Shape>", "<Shape><Oops a=1/>"), "<Oops", "malformed XML");
  expect_parse_error(one_segment("</HAnimSegment>", "</HAnimSegmentX>"), "</HAnimSegmentX>", "malformed XML");
}

TEST(X3dImport, CoordIndexOutOfRange) {
  const std::string text = one_segment("coordIndex='0 1 2 -1'", "coordIndex='0 1 2 -1 0 1 3 -1'");
  expect_parse_error(text, "0 1 3 -1", "index 3 out of range", true);
  const X3dImport x = expect_dropped(text, "0 1 3 -1", "index 3 out of range");
  EXPECT_EQ(x.mesh.num_polygons(), 1);  // the sound triangle stays
  EXPECT_TRUE(has_warning(x, "1 polygon with an index out of range dropped"));
}

TEST(X3dImport, TexCoordIndexOutOfRangeDropsTheTextureCoordinates) {
  std::string bad = one_segment("</IndexedFaceSet>", "<TextureCoordinate point='0 0 1 0 0 1'/></IndexedFaceSet>");
  bad.replace(bad.find("coordIndex='0 1 2 -1'"), 21, "coordIndex='0 1 2 -1' texCoordIndex='0 1 5 -1'");
  expect_parse_error(bad, "texCoordIndex", "value 5", true);
  const X3dImport x = expect_dropped(bad, "texCoordIndex", "value 5");
  EXPECT_EQ(x.mesh.num_polygons(), 1);
  EXPECT_EQ(x.mesh.UV.rows(), 0);
}

TEST(X3dImport, DisplacerIndexOutOfRange) {
  const std::string text = one_segment("coordIndex='0' displacements='0 1 0'", "coordIndex='0 7' displacements='0 1 0 0 0 1'");
  expect_parse_error(text, "coordIndex='0 7'", "index 7 out of range", true);
  const X3dImport x = expect_dropped(text, "coordIndex='0 7'", "index 7 out of range");
  EXPECT_TRUE(has_warning(x, "1 of its 2 displacements dropped"));
  ASSERT_EQ(x.expressions.num_shapes(), 1);
  EXPECT_FLOAT_EQ(x.expressions.deltas(0, 1), 1.0f);  // index 0's displacement kept
}

TEST(X3dImport, DisplacementsNotMatchingCoordIndex) {
  const std::string text = one_segment("displacements='0 1 0'", "displacements='0 1 0 0 0 1'");
  expect_parse_error(text, "<HAnimDisplacer", "2 displacements for 1 coordIndex", true);
  const X3dImport x = expect_dropped(text, "<HAnimDisplacer", "displacer dropped");
  EXPECT_EQ(x.expressions.num_shapes(), 0);
}

TEST(X3dImport, DisplacerWithoutCoordinatesIsDropped) {
  // A second segment with a displacer but no geometry (MultiFacialAnimationMenu has six).
  const std::string text = one_segment("</HAnimJoint>",
                                       "<HAnimSegment name='Neck'><HAnimDisplacer name='neck_x' "
                                       "coordIndex='0' displacements='1 0 0'/></HAnimSegment></HAnimJoint>");
  expect_parse_error(text, "<HAnimDisplacer name='neck_x'", "no coordinates to displace", true);
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "empty_segment.x3d", text));
  EXPECT_TRUE(has_warning(x, "1 displacer in segments without geometry dropped"));
  ASSERT_EQ(x.expressions.num_shapes(), 1);  // chin_up stays
}

TEST(X3dImport, HumanoidsInsideGroupingNodesAndLayersAreFound) {
  TempDir dir;
  for (const auto& [open, close] : std::vector<std::pair<std::string, std::string>>{
           {"<LayerSet><Layer>", "</Layer></LayerSet>"},
           {"<Group><Switch whichChoice='0'><Collision>", "</Collision></Switch></Group>"},
           {"<Anchor url='\"x.html\"'><Transform translation='1 0 0'>", "</Transform></Anchor>"}}) {
    SCOPED_TRACE(open);
    const X3dImport x = import_x3d(write(dir, "nested.x3d", x3d40(open + kOneSegment + close)));
    EXPECT_EQ(x.mesh.num_vertices(), 3);
    if (open.find("translation") != std::string::npos) {
      EXPECT_DOUBLE_EQ(x.mesh.V(1, 0), 2.0);
    }
  }
}

TEST(X3dImport, AnInlinedHumanoidInTheSameFolderIsRead) {
  TempDir dir;
  write(dir, "face.x3d", x3d40(kOneSegment));
  const X3dImport x = import_x3d(write(dir, "scene.x3d",
                                       x3d40("<Transform translation='0 0 5'><Inline url='\"face.x3d\" "
                                             "\"https://example.org/face.x3d\"'/></Transform>")));
  EXPECT_EQ(x.mesh.num_vertices(), 3);
  EXPECT_DOUBLE_EQ(x.mesh.V(0, 2), 5.0);
  EXPECT_TRUE(has_warning(x, "Inline'd file face.x3d"));
  // A url with a folder is not followed.
  EXPECT_THROW_MSG(import_x3d(write(dir, "far.x3d", x3d40("<Inline url='\"../face.x3d\"'/>"))), ParseError, "no HAnimHumanoid");
  // Files that inline each other stop.
  write(dir, "a.x3d", x3d40("<Inline url='\"b.x3d\"'/>"));
  write(dir, "b.x3d", x3d40("<Inline url='\"a.x3d\"'/>"));
  EXPECT_THROW_MSG(import_x3d(dir / "a.x3d"), ParseError, "inline each other");
}

TEST(X3dImport, GenericDisplacerNamesGiveWayToTheDriversOrTheFile) {
  // Two expressions whose displacers are all "<segment>_morphinterpolator", told apart by their
  // drivers (as in MultiFacialAnimationMenu.x3d): named after the drivers without their common
  // prefix. One such expression alone: named after the file.
  const std::string two = R"(
<TimeSensor DEF='Clock' cycleInterval='1'/>
<ScalarInterpolator DEF='AnimationAdapter_JinBlink' key='0 1' keyValue='0 1'/>
<ScalarInterpolator DEF='AnimationAdapter_JinWink' key='0 1' keyValue='1 0'/>
<HAnimHumanoid name='h'>
 <HAnimJoint name='humanoid_root' containerField='skeleton'>
  <HAnimSegment name='chin'>
   <Shape><IndexedFaceSet coordIndex='0 1 2 -1'><Coordinate point='0 0 0 1 0 0 0 1 0'/></IndexedFaceSet></Shape>
   <HAnimDisplacer DEF='Chin_MorphInterpolator_JinBlink' name='chin_morphinterpolator' coordIndex='0' displacements='0 1 0'/>
   <HAnimDisplacer DEF='Chin_MorphInterpolator_JinWink' name='chin_morphinterpolator' coordIndex='1' displacements='0 1 0'/>
  </HAnimSegment>
 </HAnimJoint>
</HAnimHumanoid>
<ROUTE fromNode='Clock' fromField='fraction_changed' toNode='AnimationAdapter_JinBlink' toField='set_fraction'/>
<ROUTE fromNode='Clock' fromField='fraction_changed' toNode='AnimationAdapter_JinWink' toField='set_fraction'/>
<ROUTE fromNode='AnimationAdapter_JinBlink' fromField='value_changed' toNode='Chin_MorphInterpolator_JinBlink' toField='weight'/>
<ROUTE fromNode='AnimationAdapter_JinWink' fromField='value_changed' toNode='Chin_MorphInterpolator_JinWink' toField='weight'/>
)";
  TempDir dir;
  const X3dImport x = import_x3d(write(dir, "menu.x3d", x3d40(two)));
  EXPECT_EQ(x.expressions.names, (std::vector<std::string>{"JinBlink", "JinWink"}));
  ASSERT_TRUE(x.curves.has_value());
  EXPECT_EQ(x.curves->names, x.expressions.names);
  std::string one = two;
  one.erase(one.find("   <HAnimDisplacer DEF='Chin_MorphInterpolator_JinWink'"),
            one.find("  </HAnimSegment>") - one.find("   <HAnimDisplacer DEF='Chin_MorphInterpolator_JinWink'"));
  EXPECT_EQ(import_x3d(write(dir, "JinBlink.x3d", x3d40(one))).expressions.names, std::vector<std::string>{"JinBlink"});
}

TEST(X3dImport, PointCountNotAMultipleOfThree) {
  expect_parse_error(one_segment("0 1 0'/>", "0 1'/>"), "0 1'/>", "not a multiple of 3");
}

TEST(X3dImport, NonNumbersNaNAndInfinity) {
  // The bad token is on the third line of a multi-line attribute: that line is reported.
  expect_parse_error(one_segment("0 1 0'/>", "0 x 0'/>"), "0 x 0'/>", "'x' is not a number");
  expect_parse_error(one_segment("0 1 0'/>", "0 nan 0'/>"), "0 nan 0'/>", "NaN or infinite");
  expect_parse_error(one_segment("0 1 0'/>", "0 inf 0'/>"), "0 inf 0'/>", "NaN or infinite");
  expect_parse_error(one_segment("coordIndex='0 1 2 -1'", "coordIndex='0 1 2.5 -1'"), "coordIndex='0 1 2.5",
                     "'2.5' is not an integer");
}

TEST(X3dImport, UnresolvedUse) {
  expect_parse_error(one_segment("<Shape>", "<Shape USE='Nothing'/><Shape>"), "USE='Nothing'", "names no DEF");
}

TEST(X3dImport, MissingHumanoid) {
  TempDir dir;
  const auto path = write(dir, "nohuman.x3d", x3d40("<Transform><Shape/></Transform>\n"));
  EXPECT_THROW_MSG(import_x3d(path), ParseError, "nohuman.x3d", "no HAnimHumanoid");
  const auto not_x3d = write(dir, "html.x3d", "<html/>");
  EXPECT_THROW_MSG(import_x3d(not_x3d), ParseError, "html.x3d", "not an X3D document");
  EXPECT_THROW(import_x3d(dir / "absent.x3d"), IoError);
}

// ---- the Web3D Jin LOE 1 files -----------------------------------------------------------------

std::vector<std::filesystem::path> jin_files(const std::filesystem::path& folder) {
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(folder)) {
    const std::string name = e.path().filename().string();
    if (e.path().extension() == ".x3d" && (name.rfind("Jin", 0) == 0 || name == "Tongue.x3d")) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

#define REQUIRE_JIN()                                                                                             \
  const std::filesystem::path jin = std::filesystem::path(HANIMFACE_SOURCE_DIR "/../shared/data/web3d-jin-loe1"); \
  if (!std::filesystem::exists(jin / "JinJawDrop.x3d"))                                                           \
  GTEST_SKIP() << "Web3D Jin LOE 1 files not found under " << jin.string() << " (../shared/data/web3d-jin-loe1)"

struct JinStats {
  int regions = 0;
  std::set<int> region_set;
  int unlabelled = 0;
  int displaced = 0;
  int displacers = 0;
  int same_segment_merges = 0;
};

JinStats stats_of(const X3dImport& x) {
  JinStats s;
  for (int v = 0; v < x.labels.size(); ++v) {
    if (x.labels[v] < 0) ++s.unlabelled;
    else s.region_set.insert(x.labels[v]);
  }
  s.regions = static_cast<int>(s.region_set.size());
  for (int v = 0; v < x.mesh.num_vertices(); ++v) {
    bool moved = false;
    for (int k = 0; k < x.expressions.num_shapes(); ++k)
      for (int c = 0; c < 3; ++c) moved |= x.expressions.deltas(k, 3 * v + c) != 0.0f;
    s.displaced += moved;
  }
  // Two vertices of one segment welded together.
  for (const X3dSegment& seg : x.segments) {
    std::set<int> seen;
    for (int i = seg.first_vertex; i < seg.first_vertex + seg.vertex_count; ++i)
      if (!seen.insert(x.unwelded_to_welded[i]).second) ++s.same_segment_merges;
  }
  return s;
}

TEST(X3dImport, JinJawDropHas2874PointsIn43Regions) {
  REQUIRE_JIN();
  const X3dImport x = import_x3d(jin / "JinJawDrop.x3d");
  EXPECT_EQ(x.unwelded_to_welded.size(), 2874);
  const JinStats s = stats_of(x);
  EXPECT_EQ(s.regions, 43);
  EXPECT_EQ(s.unlabelled, 0);
  EXPECT_EQ(s.same_segment_merges, 0);
  EXPECT_LT(x.mesh.num_vertices(), 2874);
  ASSERT_EQ(x.expressions.num_shapes(), 1);
  ASSERT_TRUE(x.curves.has_value());
  EXPECT_EQ(x.curves->times.size(), 5u);
  EXPECT_NEAR(x.curves->times.back(), 0.99, 1e-12);
  EXPECT_FLOAT_EQ(x.curves->W(2, 0), 1.0f);
  // A jaw drop moves vertices down (-y).
  float min_dy = 0.0f;
  for (int v = 0; v < x.mesh.num_vertices(); ++v) min_dy = std::min(min_dy, x.expressions.deltas(0, 3 * v + 1));
  EXPECT_LT(min_dy, -0.2f);
}

TEST(X3dImport, EveryJinFileImports) {
  REQUIRE_JIN();
  const auto files = jin_files(jin);
  EXPECT_EQ(files.size(), 31u);
  const int nr = static_cast<int>(regions_at_loe(1).size());
  for (const auto& f : files) {
    SCOPED_TRACE(f.filename().string());
    const X3dImport x = import_x3d(f);
    const JinStats s = stats_of(x);
    const bool tongue = f.filename() == "Tongue.x3d";
    // Tongue.x3d holds the tongue segment only; every other file the whole LOE 1 face.
    EXPECT_EQ(s.regions, tongue ? 1 : nr);
    EXPECT_EQ(s.unlabelled, 0);
    EXPECT_EQ(s.same_segment_merges, 0);
    std::set<std::string> mapped;
    for (const X3dSegment& seg : x.segments)
      if (seg.vertex_count > 0) {
        EXPECT_FALSE(seg.region.empty()) << seg.name;
        mapped.insert(seg.region);
      }
    EXPECT_EQ(static_cast<int>(mapped.size()), tongue ? 1 : nr);
    ASSERT_GE(x.expressions.num_shapes(), 1);
    EXPECT_GT(x.expressions.deltas.cwiseAbs().maxCoeff(), 0.0f);
    EXPECT_GT(s.displaced, 0);
    ASSERT_TRUE(x.curves.has_value());
    EXPECT_EQ(x.curves->names.size(), static_cast<size_t>(x.expressions.num_shapes()));
  }
}

/// Prints the table of docs/jin-import.md: run with --gtest_also_run_disabled_tests.
TEST(X3dImport, DISABLED_PrintJinTable) {
  REQUIRE_JIN();
  std::vector<std::filesystem::path> files = jin_files(jin);
  for (const char* extra : {"CleanedWink.x3d"})
    if (std::filesystem::exists(jin / extra)) files.push_back(jin / extra);
  std::cout << "| file | regions | vertices (unwelded → welded) | components | displaced vertices | "
               "displacers (non-empty) | expressions | warnings |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& f : files) {
    const X3dImport x = import_x3d(f);
    const JinStats s = stats_of(x);
    // Displacer counts straight from the file.
    std::ifstream in(f);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    int displacers = 0, non_empty = 0;
    for (size_t at = text.find("<HAnimDisplacer"); at != std::string::npos; at = text.find("<HAnimDisplacer", at + 1)) {
      ++displacers;
      const size_t end = text.find('>', at);
      if (text.substr(at, end - at).find("coordIndex=") != std::string::npos) ++non_empty;
    }
    std::string warnings;
    for (const std::string& w : x.warnings) warnings += (warnings.empty() ? "" : "<br>") + w;
    std::cout << "| " << f.filename().string() << " | " << s.regions << " | " << x.unwelded_to_welded.size() << " → "
              << x.mesh.num_vertices() << " | " << x.components << " | " << s.displaced << " | " << displacers << " ("
              << non_empty << ") | " << x.expressions.num_shapes() << " | " << warnings << " |\n";
  }
}

}  // namespace
}  // namespace hanimface
