#include "hanimface/hanim/x3d_export.hpp"

#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/catalog.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <pugixml.hpp>

#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

namespace hanimface {
namespace {

namespace fs = std::filesystem;
using test::CliRun;
using test::run_command;
using test::TempDir;

// ---- faces to export --------------------------------------------------------------------------

FeaturePoints points_at(const Mesh& mesh, const std::vector<int>& vertices, int loe) {
  FeaturePoints P;
  P.loe = loe;
  const auto& regions = regions_at_loe(loe);
  P.positions.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t i = 0; i < vertices.size(); ++i) {
    P.names.push_back(regions[i].name);
    P.vertices.push_back(vertices[i]);
    P.positions.row(static_cast<Eigen::Index>(i)) = mesh.V.row(vertices[i]);
  }
  return P;
}

X3dFace procedural_face(int resolution = 112, int frames = 24) {
  HeadOptions ho;
  ho.resolution = resolution;
  const ProceduralHead head = make_procedural_head(ho);
  X3dFace face;
  face.mesh = head.shapes.neutral;
  face.points = points_at(face.mesh, place_procedural_head_loe3(head), 3);
  face.labels = test::expansion_labels(face.mesh, *face.points);
  face.expressions = head.shapes;
  face.curves = procedural_head_curves(head, frames, 24.0);
  return face;
}

const X3dFace& default_procedural_face() {
  static const X3dFace face = procedural_face();
  return face;
}

// ---- comparisons --------------------------------------------------------------------------------

// The file holds X3D single-precision numbers in shortest round-trip form: read back as doubles
// they round to the same floats.
Eigen::MatrixXf as_float(const Eigen::MatrixXd& m) { return m.cast<float>(); }

void expect_round_trip(const X3dFace& face, const X3dImport& x) {
  EXPECT_TRUE(x.exact);
  ASSERT_EQ(x.mesh.num_vertices(), face.mesh.num_vertices());
  EXPECT_TRUE(as_float(x.mesh.V) == as_float(face.mesh.V)) << "positions differ from float(V)";
  EXPECT_EQ(x.mesh.poly_offsets, face.mesh.poly_offsets);
  EXPECT_EQ(x.mesh.poly_vertices, face.mesh.poly_vertices);
  EXPECT_TRUE(x.labels == face.labels.labels) << "labels differ";
  EXPECT_EQ(x.region_names, face.labels.region_names);
  EXPECT_EQ(x.loe, face.labels.loe > 0 ? face.labels.loe : x.loe);
  if (face.points) {
    const FeaturePoints& P = *face.points;
    ASSERT_EQ(static_cast<int>(x.sites.size()), P.size());
    for (int i = 0; i < P.size(); ++i) {
      const X3dSite& s = x.sites[static_cast<size_t>(i)];
      EXPECT_EQ(s.region, find_region(x.loe, P.names[static_cast<size_t>(i)])->name);
      EXPECT_EQ(s.vertex, P.vertices[static_cast<size_t>(i)]);
      EXPECT_TRUE(s.position.cast<float>() == P.positions.row(i).transpose().cast<float>()) << s.name;
    }
  } else {
    EXPECT_TRUE(x.sites.empty());
  }
  if (face.expressions) {
    EXPECT_EQ(x.expressions.names, face.expressions->names);
    ASSERT_EQ(x.expressions.deltas.rows(), face.expressions->deltas.rows());
    EXPECT_TRUE(x.expressions.deltas == face.expressions->deltas) << "expression deltas differ";
  } else {
    EXPECT_EQ(x.expressions.num_shapes(), 0);
  }
  if (face.curves) {
    ASSERT_TRUE(x.curves.has_value());
    const WeightCurves& c = *face.curves;
    EXPECT_EQ(x.curves->names, c.names);
    ASSERT_EQ(x.curves->times.size(), c.times.size());
    const double span = c.times.back() - c.times.front();
    for (size_t k = 0; k < c.times.size(); ++k)
      EXPECT_NEAR(x.curves->times[k], c.times[k] - c.times.front(), 1e-6 * std::max(span, 1.0)) << "frame " << k;
    EXPECT_TRUE(x.curves->W == c.W) << "weights differ";
  } else {
    EXPECT_FALSE(x.curves.has_value());
  }
}

X3dImport export_import(const X3dFace& face, X3dLayout layout, const fs::path& path, X3dExportStats* stats = nullptr) {
  X3dExportOptions o;
  o.layout = layout;
  const X3dExportStats s = export_x3d(path, face, o);
  if (stats) *stats = s;
  return import_x3d(path);
}

// ---- real programs --------------------------------------------------------------------------------

bool have_xmllint() { return run_command("xmllint --version").code == 0; }

fs::path schema(bool revision_2024) {
  const fs::path d = test::shared_data() / "x3d-schema";
  return revision_2024 ? d / "x3d-4.0-2024-revision" / "x3d-4.0.xsd" : d / "x3d-4.0.xsd";
}

#define REQUIRE_XMLLINT()                                                                                  \
  if (!have_xmllint()) GTEST_SKIP() << "xmllint not installed (Debian libxml2-utils; scripts/install-deps.sh)"; \
  if (test::shared_data().empty() || !fs::exists(schema(false)))                                           \
  GTEST_SKIP() << "X3D schema not found (expected ../shared/data/x3d-schema)"

CliRun xmllint(const fs::path& file, bool revision_2024) {
  return run_command("xmllint --nonet --noout --schema '" + schema(revision_2024).string() + "' '" + file.string() + "'");
}

// The file without its `<Coordinate USE=... containerField="coord" />` lines (the HAnimSegment coord
// field that no X3D 4.0 schema revision admits), and how many there were.
int strip_segment_coord(const fs::path& in, const fs::path& out) {
  std::istringstream lines(read_file_bytes(in));
  std::string line, text;
  int removed = 0;
  while (std::getline(lines, line)) {
    if (line.find("<Coordinate USE=") != std::string::npos && line.find("containerField=\"coord\"") != std::string::npos) {
      ++removed;
      continue;
    }
    text += line + "\n";
  }
  test::write_text(out, text);
  return removed;
}

// Schema check of an exported file: skin files against the 2024 revision (displacers in a joint),
// segment files against the 2022 schema after removing the coord lines, whose removal must be the
// only thing the full file needs.
void expect_schema_valid(const fs::path& file, X3dLayout layout, const TempDir& dir) {
  if (layout == X3dLayout::Skin) {
    const CliRun r = xmllint(file, true);
    EXPECT_EQ(r.code, 0) << r.out.substr(0, 2000);
    return;
  }
  const fs::path stripped = dir / (file.stem().string() + "_nocoord.x3d");
  const int removed = strip_segment_coord(file, stripped);
  const CliRun r = xmllint(stripped, false);
  EXPECT_EQ(r.code, 0) << r.out.substr(0, 2000);
  const CliRun full = xmllint(file, false);
  if (removed == 0) {
    EXPECT_EQ(full.code, 0) << full.out.substr(0, 2000);
    return;
  }
  // Every complaint about the full file is the coord Coordinate.
  std::istringstream lines(full.out);
  std::string line;
  int complaints = 0;
  while (std::getline(lines, line)) {
    if (line.find("fails to validate") != std::string::npos || line.find("validates") != std::string::npos) continue;
    ++complaints;
    EXPECT_NE(line.find("Element 'Coordinate'"), std::string::npos) << line;
  }
  EXPECT_GT(complaints, 0);
}

// ---- X_ITE in chromium --------------------------------------------------------------------------------

fs::path browser_dir() { return fs::path(HANIMFACE_SOURCE_DIR) / "tests" / "x3d_browser"; }

std::string browser_missing() {
  if (run_command("node --version").code != 0) return "node not installed";
  if (!fs::exists(browser_dir() / "node_modules" / "x_ite") || !fs::exists(browser_dir() / "node_modules" / "playwright-core"))
    return "tests/x3d_browser/node_modules missing (run npm ci there; scripts/test.sh does)";
  if (!fs::exists("/usr/bin/chromium")) return "/usr/bin/chromium missing (Debian chromium; scripts/install-deps.sh)";
  return {};
}

struct BrowserResult {
  nlohmann::json report;
  bool ok = false;
  std::string out;
};

// Loads `file` in X_ITE, shows the animation at two fractions of its cycle and compares the
// screenshots. `box` (pixels: x0 y0 x1 y1) is where the face may change; the script counts changed
// pixels inside and outside it.
BrowserResult run_browser(const fs::path& file, double f0, double f1, const fs::path& out_dir, const std::array<int, 4>& box) {
  const std::string cmd = fmt::format("node '{}' --file '{}' --out '{}' --fractions {} {} --box {} {} {} {}",
                                      (browser_dir() / "check.mjs").string(), file.string(), out_dir.string(), f0, f1,
                                      box[0], box[1], box[2], box[3]);
  const CliRun r = run_command("timeout 120 " + cmd);
  BrowserResult b;
  b.out = r.out;
  const size_t at = r.out.rfind("\nREPORT ");
  if (r.code == 0 && at != std::string::npos) {
    b.report = nlohmann::json::parse(r.out.substr(at + 8), nullptr, false);
    b.ok = !b.report.is_discarded();
  }
  return b;
}

}  // namespace

// ---- round trips ---------------------------------------------------------------------------------

TEST(X3dExport, ProceduralHeadRoundTripsInBothLayouts) {
  const X3dFace& face = default_procedural_face();
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    SCOPED_TRACE(layout == X3dLayout::Skin ? "skin" : "segments");
    X3dExportStats stats;
    const X3dImport x = export_import(face, layout, dir / "head.x3d", &stats);
    expect_round_trip(face, x);
    EXPECT_TRUE(x.warnings.empty()) << x.warnings.front();
    EXPECT_EQ(stats.sites, 122);
    EXPECT_EQ(stats.interpolators, face.curves->W.cols());
    if (layout == X3dLayout::Segments) {
      EXPECT_EQ(stats.segments, face.labels.num_regions());
    }
  }
}

TEST(X3dExport, SegmentsFollowTheCatalogAndTheFaceJointsExist) {
  const X3dFace& face = default_procedural_face();
  TempDir dir;
  export_x3d(dir / "head.x3d", face);
  pugi::xml_document doc;
  ASSERT_TRUE(doc.load_file((dir / "head.x3d").c_str()));
  const pugi::xml_node h = doc.select_node("//HAnimHumanoid").node();
  EXPECT_STREQ(h.attribute("version").value(), "2.0");
  EXPECT_STREQ(h.attribute("loa").value(), "3");
  EXPECT_STREQ(h.attribute("skeletalConfiguration").value(), "BASIC");
  EXPECT_NE(std::string(h.attribute("info").value()).find("humanoidVersion=2.0"), std::string::npos);
  for (const char* j : {"humanoid_root", "skullbase", "temporomandibular", "l_eyeball_joint", "r_eyeball_joint"})
    EXPECT_TRUE(doc.select_node(fmt::format("//HAnimJoint[@name='{}' and not(@USE)]", j).c_str())) << j;
  EXPECT_TRUE(doc.select_node("//HAnimJoint[@name='humanoid_root']/HAnimJoint[@name='vl5']/HAnimJoint[@name='skullbase']"));
  // The tongue hangs from the jaw joint, the pupil from its eyeball joint.
  EXPECT_TRUE(doc.select_node("//HAnimJoint[@name='temporomandibular']/HAnimSegment[@name='tongue_tip']"));
  EXPECT_TRUE(doc.select_node("//HAnimJoint[@name='l_eyeball_joint']/HAnimSegment[@name='left_pupil']"));
  EXPECT_TRUE(doc.select_node("//HAnimSite[@name='left_pupil_pt']"));
  // Displacers list only displaced vertices: jawOpen does not touch the forehead.
  EXPECT_FALSE(doc.select_node("//HAnimSegment[@name='mid_forehead']/HAnimDisplacer[@name='mid_forehead_jawOpen']"));
  EXPECT_TRUE(doc.select_node("//HAnimSegment[@name='mental_protuberance']/HAnimDisplacer[@name='mental_protuberance_jawOpen']"));
}

// The decoder operator's columns: hundreds of sparse shapes, weights far outside [0, 1].
TEST(X3dExport, ManySparseDisplacersWithLargeSignedWeightsRoundTrip) {
  X3dFace face = procedural_face(40, 2);
  const int nv = face.mesh.num_vertices();
  const int shapes = 3 * 122;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  BlendshapeSet set;
  set.neutral = face.mesh;
  set.deltas = MatrixXfR::Zero(shapes, 3 * nv);
  for (int s = 0; s < shapes; ++s) {
    set.names.push_back(fmt::format("{}_{}", face.points->names[static_cast<size_t>(s / 3)], "xyz"[s % 3]));
    const int centre = face.points->vertices[static_cast<size_t>(s / 3)];
    for (int v = 0; v < nv; ++v)
      if ((face.mesh.V.row(v) - face.mesh.V.row(centre)).norm() < 1.0) set.deltas(s, 3 * v + s % 3) = u(rng);
  }
  WeightCurves c;
  c.names = set.names;
  c.fps = 10.0;
  c.W.resize(12, shapes);
  for (int k = 0; k < 12; ++k) {
    c.times.push_back(k / 10.0);
    for (int s = 0; s < shapes; ++s) c.W(k, s) = 3.0f * u(rng);
  }
  face.expressions = set;
  face.curves = c;
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    SCOPED_TRACE(layout == X3dLayout::Skin ? "skin" : "segments");
    X3dExportStats stats;
    const X3dImport x = export_import(face, layout, dir / "decoder.x3d", &stats);
    expect_round_trip(face, x);
    EXPECT_GE(stats.displacers, shapes);
    // Sparse: far fewer entries than shapes x vertices.
    EXPECT_LT(stats.displaced_vertices, static_cast<long long>(shapes) * nv / 10);
  }
}

TEST(X3dExport, UnlabelledVerticesAndNoOptionalPartsRoundTrip) {
  X3dFace face;
  face.mesh = default_procedural_face().mesh;
  face.labels = default_procedural_face().labels;
  for (int v = 0; v < face.mesh.num_vertices(); v += 7) face.labels.labels[v] = -1;
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    const X3dImport x = export_import(face, layout, dir / "plain.x3d");
    expect_round_trip(face, x);
  }
}

TEST(X3dExport, IctFaceKitLoe3WithItsExpressionsRoundTrips) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
  const BlendshapeSet set = read_blendshape_folder(data_path);
  X3dFace face;
  face.mesh = set.neutral;
  face.points = read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / "ict-facekit-loe3.json");
  face.labels = test::expansion_labels(face.mesh, *face.points);
  face.expressions = set;
  face.curves = test::every_shape_blended(set);
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    SCOPED_TRACE(layout == X3dLayout::Skin ? "skin" : "segments");
    X3dExportStats stats;
    const fs::path file = dir / "ict.x3d";
    const X3dImport x = export_import(face, layout, file, &stats);
    expect_round_trip(face, x);
    EXPECT_EQ(stats.sites, 122);
    if (have_xmllint() && fs::exists(schema(false))) expect_schema_valid(file, layout, dir);
  }
}

TEST(X3dExport, JinReExportedFromItsImportRoundTrips) {
  HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
  const X3dImport jin = import_x3d(data_path);
  X3dFace face;
  face.mesh = jin.mesh;
  face.labels.loe = jin.loe;
  face.labels.labels = jin.labels;
  face.labels.region_names = jin.region_names;
  face.expressions = jin.expressions;
  face.curves = jin.curves;
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    SCOPED_TRACE(layout == X3dLayout::Skin ? "skin" : "segments");
    const X3dImport x = export_import(face, layout, dir / "jin.x3d");
    expect_round_trip(face, x);
    EXPECT_EQ(x.mesh.num_vertices(), jin.mesh.num_vertices());
    if (have_xmllint() && fs::exists(schema(false))) expect_schema_valid(dir / "jin.x3d", layout, dir);
  }
}

TEST(X3dExport, CliReExportsAJinImportFolder) {
  HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
  TempDir dir;
  const auto imp = test::run_cli(fmt::format("import-x3d '{}' -o '{}'", data_path.string(), (dir / "jin").string()));
  ASSERT_EQ(imp.code, 0) << imp.out;
  ASSERT_TRUE(fs::exists(dir / "jin" / "weights.csv"));
  for (const char* layout : {"segments", "skin"}) {
    const fs::path out = dir / fmt::format("jin_{}.x3d", layout);
    const auto r = test::run_cli(fmt::format("export-x3d --from '{}' --layout {} -o '{}'", (dir / "jin").string(), layout, out.string()));
    ASSERT_EQ(r.code, 0) << r.out;
    const X3dImport first = import_x3d(data_path);
    const X3dImport again = import_x3d(out);
    EXPECT_TRUE(again.exact);
    EXPECT_TRUE(again.labels == first.labels);
    EXPECT_EQ(again.mesh.poly_vertices, first.mesh.poly_vertices);
    // mesh.obj keeps the positions with its own precision: equal to the X3D's four digits.
    EXPECT_LT((again.mesh.V - first.mesh.V).cwiseAbs().maxCoeff(), 1e-5);
    ASSERT_EQ(again.expressions.num_shapes(), first.expressions.num_shapes());
    EXPECT_LT((again.expressions.deltas - first.expressions.deltas).cwiseAbs().maxCoeff(), 1e-5);
    ASSERT_TRUE(again.curves && first.curves);
    EXPECT_TRUE(again.curves->W == first.curves->W);
    ASSERT_EQ(again.curves->times.size(), first.curves->times.size());
    for (size_t k = 0; k < first.curves->times.size(); ++k) EXPECT_NEAR(again.curves->times[k], first.curves->times[k], 1e-6);
    EXPECT_EQ(again.sites.size(), 43u);  // the centroid-rule points of the import, now as sites
  }
}

TEST(X3dExport, CliExportsAProceduralHeadWithAnExpressionFolder) {
  const X3dFace& face = default_procedural_face();
  TempDir dir;
  write_obj(dir / "head.obj", face.mesh);
  write_labels_json(dir / "labels.json", face.mesh, face.labels.labels, face.labels.region_names,
                    face.labels.feature_vertices, 3, "expand");
  write_points_json(dir / "points.json", *face.points);
  write_blendshape_folder(dir / "shapes", *face.expressions);
  write_weights_csv(dir / "weights.csv", *face.curves);
  const fs::path out = dir / "head.x3d";
  const auto r = test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' --points '{}' --anim '{}' --weights '{}' "
                                           "--layout skin -o '{}'",
                                           (dir / "head.obj").string(), (dir / "labels.json").string(),
                                           (dir / "points.json").string(), (dir / "shapes").string(),
                                           (dir / "weights.csv").string(), out.string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const X3dImport x = import_x3d(out);
  EXPECT_TRUE(x.labels == face.labels.labels);
  EXPECT_EQ(x.sites.size(), 122u);
  std::vector<std::string> got = x.expressions.names, want = face.expressions->names;
  std::sort(got.begin(), got.end());
  std::sort(want.begin(), want.end());
  EXPECT_EQ(got, want);  // the folder lists its shapes by name
  ASSERT_TRUE(x.curves.has_value());
  EXPECT_EQ(x.curves->W.rows(), face.curves->W.rows());
  // Without weights every shape plays in turn.
  const auto r2 = test::run_cli(fmt::format("export-x3d --labels '{}' --anim '{}' -o '{}'", (dir / "labels.json").string(),
                                            (dir / "shapes").string(), (dir / "turn.x3d").string()));
  ASSERT_EQ(r2.code, 0) << r2.out;
  const X3dImport t = import_x3d(dir / "turn.x3d");
  ASSERT_TRUE(t.curves.has_value());
  EXPECT_EQ(t.curves->W.cols(), face.expressions->num_shapes());
}

TEST(X3dExport, CliExportsAPointCacheAsOneDisplacerPerFrame) {
  const X3dFace face = procedural_face(40, 6);
  TempDir dir;
  write_obj(dir / "head.obj", face.mesh);
  write_labels_json(dir / "labels.json", face.mesh, face.labels.labels, face.labels.region_names,
                    face.labels.feature_vertices, 3, "expand");
  const Animation anim = evaluate_blendshapes(*face.expressions, *face.curves);
  write_pc2(dir / "anim.pc2", anim);
  const auto r = test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' --anim '{}' --layout skin -o '{}'",
                                           (dir / "head.obj").string(), (dir / "labels.json").string(),
                                           (dir / "anim.pc2").string(), (dir / "pc2.x3d").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const X3dImport x = import_x3d(dir / "pc2.x3d");
  ASSERT_TRUE(x.curves.has_value());
  ASSERT_EQ(x.curves->W.rows(), anim.num_frames());
  // Frame k of the imported animation is frame k of the cache (to float precision of rest + delta).
  const Animation back = evaluate_blendshapes(x.expressions, *x.curves);
  ASSERT_EQ(back.num_frames(), anim.num_frames());
  EXPECT_LT((back.frames - anim.frames).cwiseAbs().maxCoeff(), 1e-5f);
}

// ---- malformed input ------------------------------------------------------------------------------

TEST(X3dExport, MalformedInputsGiveClearErrors) {
  const X3dFace& good = default_procedural_face();
  TempDir dir;
  const fs::path out = dir / "bad.x3d";
  auto expect_error = [&](const X3dFace& f, const char* expected) {
    EXPECT_THROW_MSG(export_x3d(out, f), Error, expected);
    EXPECT_FALSE(fs::exists(out)) << "an output file was left after: " << expected;
  };
  {
    X3dFace f = good;
    f.labels.labels.conservativeResize(f.labels.labels.size() - 1);
    expect_error(f, "region labels for a mesh of");
  }
  {
    X3dFace f = good;
    f.labels.labels[3] = f.labels.num_regions();
    expect_error(f, "label 122 of vertex 3 out of range");
  }
  {
    X3dFace f = good;
    f.labels.region_names[5] = "Left_elbow";
    expect_error(f, "region 'Left_elbow' (label 5) is not a region of the LOE 3 catalog");
  }
  {
    X3dFace f = good;
    f.points->vertices[0] = f.mesh.num_vertices();
    expect_error(f, "out of range");
  }
  {
    X3dFace f = good;
    f.points->names[1] = "nowhere";
    expect_error(f, "feature point 'nowhere' is not named after a catalog region");
  }
  {
    X3dFace f = good;
    f.expressions->deltas.conservativeResize(Eigen::NoChange, f.expressions->deltas.cols() - 3);
    expect_error(f, "expression deltas are");
  }
  {
    X3dFace f = good;
    f.curves->names[0] = "smile_that_is_not_there";
    expect_error(f, "weight curve 'smile_that_is_not_there' names no expression");
  }
  {
    X3dFace f = good;
    f.curves->times[2] = -1.0;
    expect_error(f, "times decrease at frame 2");
  }
  {
    X3dFace f = good;
    f.curves->W(0, 0) = std::nanf("");
    expect_error(f, "weight is NaN");
  }
  {
    X3dFace f = good;
    f.mesh.V(0, 0) = std::numeric_limits<double>::infinity();
    expect_error(f, "NaN or infinite position");
  }
  EXPECT_THROW_MSG(parse_x3d_layout("layers"), Error, "unknown X3D layout 'layers'", "segments or skin");
}

TEST(X3dExport, CliRejectsAMismatchedLabelsFile) {
  const X3dFace& face = default_procedural_face();
  TempDir dir;
  write_obj(dir / "head.obj", face.mesh);
  test::write_text(dir / "labels.json", R"({"loe": 3, "labels": [0, 0, 0], "regions": [{"name": "Mid_forehead"}]})");
  const auto r = test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' -o '{}'", (dir / "head.obj").string(),
                                           (dir / "labels.json").string(), (dir / "out.x3d").string()));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("labels.json"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "out.x3d"));
  const auto r2 = test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' --layout layers -o '{}'",
                                            (dir / "head.obj").string(), (dir / "labels.json").string(),
                                            (dir / "out.x3d").string()));
  EXPECT_NE(r2.code, 0);
  EXPECT_NE(r2.out.find("segments or skin"), std::string::npos) << r2.out;
  const auto r3 = test::run_cli(fmt::format("export-x3d --from '{}' -o '{}'", (dir / "nothing").string(), (dir / "out.x3d").string()));
  EXPECT_NE(r3.code, 0);
  EXPECT_NE(r3.out.find("not a folder"), std::string::npos) << r3.out;
}

TEST(X3dExport, ImportRejectsMetadataThatDisagreesWithTheGeometry) {
  X3dFace face;
  face.mesh = mesh_from_triangles((Eigen::MatrixXd(4, 3) << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0).finished(),
                                  (Eigen::MatrixXi(2, 3) << 0, 1, 2, 1, 3, 2).finished());
  face.labels.loe = 1;
  face.labels.labels = (Eigen::VectorXi(4) << 0, 0, 1, 1).finished();
  face.labels.region_names = {"Mid_forehead", "Glabella"};
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    X3dExportOptions o;
    o.layout = layout;
    const std::string text = x3d_document(face, o);
    const fs::path ok = dir / "ok.x3d";
    test::write_text(ok, text);
    expect_round_trip(face, import_x3d(ok));
    std::string bad = text;
    const std::string from = "name=\"vertex_count\" value=\"4\"", to = "name=\"vertex_count\" value=\"5\"";
    ASSERT_NE(bad.find(from), std::string::npos);
    bad.replace(bad.find(from), from.size(), to);
    test::write_text(dir / "bad.x3d", bad);
    EXPECT_THROW_MSG(import_x3d(dir / "bad.x3d"), ParseError, "bad.x3d", "hanimface metadata");
  }
}

// ---- validation by real programs ------------------------------------------------------------------

TEST(X3dExport, ProceduralHeadPassesTheX3dSchema) {
  REQUIRE_XMLLINT();
  const X3dFace& face = default_procedural_face();
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    X3dExportOptions o;
    o.layout = layout;
    const fs::path file = dir / (layout == X3dLayout::Skin ? "skin.x3d" : "segments.x3d");
    export_x3d(file, face, o);
    expect_schema_valid(file, layout, dir);
  }
  // Without the coord field the segments file passes as it is; without displacers the skin file
  // passes the 2022 schema too.
  X3dExportOptions o;
  o.segment_coord = false;
  export_x3d(dir / "nocoord.x3d", face, o);
  const CliRun r = xmllint(dir / "nocoord.x3d", false);
  EXPECT_EQ(r.code, 0) << r.out.substr(0, 2000);
  X3dFace still = face;
  still.expressions.reset();
  still.curves.reset();
  o.layout = X3dLayout::Skin;
  export_x3d(dir / "still.x3d", still, o);
  const CliRun r2 = xmllint(dir / "still.x3d", false);
  EXPECT_EQ(r2.code, 0) << r2.out.substr(0, 2000);
}

// X_ITE plays the exported face: no console errors, and between two times of the animation the
// picture changes where the moving vertices are and nowhere else.
class X3dBrowser : public ::testing::TestWithParam<std::string> {};

TEST_P(X3dBrowser, XiteShowsTheAnimationMovingOnlyTheMovingPart) {
  const std::string missing = browser_missing();
  if (!missing.empty()) GTEST_SKIP() << "X_ITE browser test skipped: " << missing;
  const std::string which = GetParam();
  X3dFace face;
  X3dExportOptions o;
  if (which.rfind("procedural", 0) == 0) {
    face = default_procedural_face();
    o.layout = X3dLayout::Segments;
  } else if (which == "ict-skin") {
    HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
    const BlendshapeSet set = read_blendshape_folder(data_path);
    face.mesh = set.neutral;
    face.points = read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / "ict-facekit-loe3.json");
    face.labels = test::expansion_labels(face.mesh, *face.points);
    face.expressions = set;
    o.layout = X3dLayout::Skin;
  } else {
    HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
    const X3dImport jin = import_x3d(data_path);
    face.mesh = jin.mesh;
    face.labels.labels = jin.labels;
    face.labels.region_names = jin.region_names;
    face.labels.loe = 1;
    face.expressions = jin.expressions;
    o.layout = X3dLayout::Segments;
  }
  // One expression that opens the jaw (ICT, procedural) or the Jin action unit, 0 -> 1 -> 0.
  const int shape = face.expressions->find("jawOpen") >= 0 ? face.expressions->find("jawOpen") : 0;
  WeightCurves c;
  c.names = {face.expressions->names[static_cast<size_t>(shape)]};
  c.times = {0.0, 1.0, 2.0};
  c.W.resize(3, 1);
  c.W << 0.0f, 1.0f, 0.0f;
  face.curves = c;
  TempDir dir;
  const fs::path file = dir / (which + ".x3d");
  export_x3d(file, face, o);

  // Where the picture may change: the screen box of the moving vertices and their neighbours,
  // projected with the exported Viewpoint (fieldOfView on the smaller side of the window).
  pugi::xml_document doc;
  ASSERT_TRUE(doc.load_file(file.c_str()));
  const pugi::xml_node vp = doc.select_node("//Viewpoint").node();
  std::istringstream ps(vp.attribute("position").value());
  Eigen::Vector3d eye;
  ps >> eye.x() >> eye.y() >> eye.z();
  const double fov = vp.attribute("fieldOfView").as_double();
  const int W = 640, H = 480;
  const double focal = 0.5 * std::min(W, H) / std::tan(0.5 * fov);
  const Mesh& m = face.mesh;
  std::vector<char> moving(static_cast<size_t>(m.num_vertices()), 0);
  for (int v = 0; v < m.num_vertices(); ++v)
    for (int k = 0; k < 3; ++k) moving[static_cast<size_t>(v)] |= face.expressions->deltas(shape, 3 * v + k) != 0.0f;
  std::vector<char> near = moving;
  for (int p = 0; p < m.num_polygons(); ++p) {
    bool any = false;
    for (int v : m.polygon(p)) any |= moving[static_cast<size_t>(v)] != 0;
    if (any)
      for (int v : m.polygon(p)) near[static_cast<size_t>(v)] = 1;
  }
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (int v = 0; v < m.num_vertices(); ++v) {
    if (!near[static_cast<size_t>(v)]) continue;
    for (float w : {0.0f, 1.0f}) {
      Eigen::Vector3d p = m.V.row(v).transpose();
      for (int k = 0; k < 3; ++k) p[k] += w * face.expressions->deltas(shape, 3 * v + k);
      const double z = eye.z() - p.z();
      if (z <= 0) continue;
      const double sx = 0.5 * W + focal * (p.x() - eye.x()) / z, sy = 0.5 * H - focal * (p.y() - eye.y()) / z;
      x0 = std::min(x0, sx), x1 = std::max(x1, sx), y0 = std::min(y0, sy), y1 = std::max(y1, sy);
    }
  }
  const int margin = 6;
  const std::array<int, 4> box = {static_cast<int>(x0) - margin, static_cast<int>(y0) - margin, static_cast<int>(x1) + margin,
                                  static_cast<int>(y1) + margin};
  const BrowserResult b = run_browser(file, 0.0, 0.5, dir.path(), box);
  ASSERT_TRUE(b.ok) << b.out.substr(0, 4000);
  const auto& rep = b.report;
  EXPECT_EQ(rep["errors"].size(), 0u) << rep["errors"].dump();
  EXPECT_TRUE(rep["clockMoves"].is_boolean() && rep["clockMoves"].get<bool>()) << "the TimeSensor does not drive the weights";
  EXPECT_GT(rep["facePixels"].get<int>(), 2000) << "the face is not drawn";
  EXPECT_GT(rep["changedInside"].get<int>(), 200) << "the animation does not move the face";
  EXPECT_LT(rep["changedOutside"].get<int>(), 10) << "pixels changed away from the moving vertices";
  EXPECT_EQ(rep["changedRepeat"].get<int>(), 0) << "the same time drawn twice differs";
}

INSTANTIATE_TEST_SUITE_P(Faces, X3dBrowser, ::testing::Values("procedural-segments", "ict-skin", "jin-segments"),
                         [](const auto& param_info) {
                           std::string n = param_info.param;
                           for (char& ch : n)
                             if (ch == '-') ch = '_';
                           return n;
                         });

}  // namespace hanimface
