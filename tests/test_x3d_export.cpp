#include "hanimface/hanim/x3d_export.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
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
#include <map>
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

ExportFace procedural_face(int resolution = 112, int frames = 24) {
  HeadOptions ho;
  ho.resolution = resolution;
  const ProceduralHead head = make_procedural_head(ho);
  ExportFace face;
  face.mesh = head.shapes.neutral;
  face.points = points_at(face.mesh, place_procedural_head_loe3(head), 3);
  face.labels = test::expansion_labels(face.mesh, *face.points);
  face.expressions = head.shapes;
  face.curves = procedural_head_curves(head, frames, 24.0);
  return face;
}

const ExportFace& default_procedural_face() {
  static const ExportFace face = procedural_face();
  return face;
}

// ---- comparisons --------------------------------------------------------------------------------

// The file holds X3D single-precision numbers in shortest round-trip form: read back as doubles
// they round to the same floats.
Eigen::MatrixXf as_float(const Eigen::MatrixXd& m) { return m.cast<float>(); }

void expect_round_trip(const ExportFace& face, const X3dImport& x) {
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

/// What an import holds, as a face to export again.
ExportFace face_of(const X3dImport& x) {
  ExportFace face;
  face.mesh = x.mesh;
  face.labels.loe = x.loe;
  face.labels.labels = x.labels;
  face.labels.region_names = x.region_names;
  face.expressions = x.expressions;
  face.curves = x.curves;
  return face;
}

X3dImport export_import(const ExportFace& face, X3dLayout layout, const fs::path& path, X3dExportStats* stats = nullptr) {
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

#define REQUIRE_XMLLINT()                                                                                       \
  if (!have_xmllint()) GTEST_SKIP() << "xmllint not installed (Debian libxml2-utils; scripts/install-deps.sh)"; \
  if (test::shared_data().empty() || !fs::exists(schema(false)))                                                \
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
  const std::string cmd =
      fmt::format("node '{}' --file '{}' --out '{}' --fractions {} {} --box {} {} {} {}", (browser_dir() / "check.mjs").string(),
                  file.string(), out_dir.string(), f0, f1, box[0], box[1], box[2], box[3]);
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
  const ExportFace& face = default_procedural_face();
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
  const ExportFace& face = default_procedural_face();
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
  ExportFace face = procedural_face(40, 2);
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

// ---- without hanimface metadata: the path a file from another exporter takes ------------------

/// The file without export_x3d's metadata (every MetadataSet name="hanimface").
void strip_hanimface_metadata(const fs::path& in, const fs::path& out) {
  pugi::xml_document doc;
  ASSERT_TRUE(doc.load_file(in.c_str()));
  std::vector<pugi::xml_node> sets;
  for (const pugi::xpath_node& n : doc.select_nodes("//MetadataSet[@name='hanimface']")) sets.push_back(n.node());
  ASSERT_FALSE(sets.empty());
  for (pugi::xml_node n : sets) n.parent().remove_child(n);
  ASSERT_TRUE(doc.save_file(out.c_str()));
}

/// Import of the segments export with its metadata stripped: the face is rebuilt by segment names
/// (LOE 1 catalog) and by welding the segments' copies of border vertices. The vertices come back
/// in another order, so they are matched by position (float, as the file holds them).
void expect_rebuilt_without_metadata(const ExportFace& face, const fs::path& dir, const X3dImportOptions& options = {},
                                     int unwelded_copies = 0) {
  export_x3d(dir / "with.x3d", face);
  strip_hanimface_metadata(dir / "with.x3d", dir / "without.x3d");
  const X3dImport x = import_x3d(dir / "without.x3d", options);
  EXPECT_FALSE(x.exact);
  ASSERT_GE(x.mesh.num_vertices(), face.mesh.num_vertices());
  ASSERT_LE(x.mesh.num_vertices(), face.mesh.num_vertices() + unwelded_copies);
  EXPECT_EQ(x.mesh.num_polygons(), face.mesh.num_polygons());
  const auto key = [](const Eigen::MatrixXd& V, int v) {
    return std::array<float, 3>{static_cast<float>(V(v, 0)), static_cast<float>(V(v, 1)), static_cast<float>(V(v, 2))};
  };
  std::map<std::array<float, 3>, std::vector<int>> original;
  for (int v = 0; v < face.mesh.num_vertices(); ++v) original[key(face.mesh.V, v)].push_back(v);
  // Vertices at one position (a face's separate parts may touch) are matched only as a group:
  // -1, and left out of the per-vertex checks.
  std::vector<int> match(static_cast<size_t>(x.mesh.num_vertices()), -1);
  int ambiguous = 0;
  for (int v = 0; v < x.mesh.num_vertices(); ++v) {
    const auto it = original.find(key(x.mesh.V, v));
    ASSERT_NE(it, original.end()) << "vertex " << v << " is not a vertex of the face";
    if (it->second.size() == 1) match[static_cast<size_t>(v)] = it->second.front();
    else ++ambiguous;
  }
  EXPECT_LT(ambiguous, face.mesh.num_vertices() / 100);
  // Labels: every vertex inside a region keeps it (a border vertex takes one of its regions).
  std::vector<char> border(static_cast<size_t>(face.mesh.num_vertices()), 0);
  for (int t = 0; t < face.mesh.num_triangles(); ++t)
    for (int c = 0; c < 3; ++c)
      if (face.labels.labels[face.mesh.F(t, c)] != face.labels.labels[face.mesh.F(t, (c + 1) % 3)])
        border[static_cast<size_t>(face.mesh.F(t, c))] = border[static_cast<size_t>(face.mesh.F(t, (c + 1) % 3))] = 1;
  int interior = 0;
  for (int v = 0; v < x.mesh.num_vertices(); ++v) {
    const int o = match[static_cast<size_t>(v)];
    if (o < 0 || border[static_cast<size_t>(o)] || face.labels.labels[o] < 0) continue;
    ++interior;
    ASSERT_GE(x.labels[v], 0) << v;
    EXPECT_EQ(find_region(1, x.region_names[static_cast<size_t>(x.labels[v])])->name,
              find_region(1, face.labels.region_names[static_cast<size_t>(face.labels.labels[o])])->name)
        << v;
  }
  EXPECT_GT(interior, face.mesh.num_vertices() / 2);
  // Expressions and curves: the same shapes over the matched vertices.
  ASSERT_TRUE(face.expressions.has_value());
  ASSERT_EQ(x.expressions.num_shapes(), face.expressions->num_shapes());
  for (int s = 0; s < x.expressions.num_shapes(); ++s) {
    const int fs_index = face.expressions->find(x.expressions.names[static_cast<size_t>(s)]);
    ASSERT_GE(fs_index, 0) << x.expressions.names[static_cast<size_t>(s)];
    double worst = 0.0;
    for (int v = 0; v < x.mesh.num_vertices(); ++v)
      for (int c = 0; c < 3 && match[static_cast<size_t>(v)] >= 0; ++c)
        worst = std::max<double>(worst, std::abs(x.expressions.deltas(s, 3 * v + c) -
                                                 face.expressions->deltas(fs_index, 3 * match[static_cast<size_t>(v)] + c)));
    EXPECT_EQ(worst, 0.0) << x.expressions.names[static_cast<size_t>(s)];
  }
  ASSERT_TRUE(x.curves.has_value());
  EXPECT_EQ(x.curves->W.rows(), face.curves->W.rows());
}

TEST(X3dExport, WithoutItsMetadataAFaceIsRebuiltBySegmentNamesAndWelding) {
  // A curved 12 x 12 grid in four LOE 1 regions (quadrants), one expression moving a corner.
  const int n = 12;
  Eigen::MatrixXd V(n * n, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) V.row(i * n + j) << i, j, 0.05 * (i - 5.5) * (i - 5.5) + 0.01 * j;
  Eigen::MatrixXi F(2 * (n - 1) * (n - 1), 3);
  for (int i = 0, t = 0; i + 1 < n; ++i)
    for (int j = 0; j + 1 < n; ++j, t += 2) {
      F.row(t) << i * n + j, (i + 1) * n + j, i * n + j + 1;
      F.row(t + 1) << i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1;
    }
  ExportFace face;
  face.mesh = mesh_from_triangles(V, F);
  face.labels.loe = 1;
  face.labels.region_names = {"Left_cheek", "Right_cheek", "Chin", "Nasal_tip"};
  face.labels.labels.resize(n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) face.labels.labels[i * n + j] = (i < n / 2 ? 0 : 1) + (j < n / 2 ? 0 : 2);
  BlendshapeSet set;
  set.names = {"pull"};
  set.deltas = MatrixXfR::Zero(1, 3 * n * n);
  for (int v = 0; v < n * n; ++v) set.deltas(0, 3 * v + 2) = static_cast<float>(0.125 * std::max(0.0, V(v, 0) - 6.0));
  face.expressions = set;
  WeightCurves c;
  c.names = {"pull"};
  c.W.resize(3, 1);
  c.W << 0, 1, 0.5f;
  c.times = {0, 0.5, 1};
  face.curves = c;
  TempDir dir;
  expect_rebuilt_without_metadata(face, dir.path());
}

TEST(X3dExport, JinWithoutItsMetadataIsRebuiltTheSame) {
  HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
  const ExportFace face = face_of(import_x3d(data_path));
  TempDir dir;
  // The exported copies of a vertex carry the same numbers, so a weld of exact copies rebuilds
  // the face; the default tolerance (1e-3 of the diagonal) would also join 4 pairs of the
  // imported face's own vertices that lie closer than that. Seen: 4 copies stay apart.
  X3dImportOptions exact_copies;
  exact_copies.weld_tolerance = 1e-9;
  expect_rebuilt_without_metadata(face, dir.path(), exact_copies, 4);
}

TEST(X3dExport, UnlabelledVerticesAndNoOptionalPartsRoundTrip) {
  ExportFace face;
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
  ExportFace face;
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
  const ExportFace face = face_of(import_x3d(data_path));
  TempDir dir;
  for (X3dLayout layout : {X3dLayout::Segments, X3dLayout::Skin}) {
    SCOPED_TRACE(layout == X3dLayout::Skin ? "skin" : "segments");
    const X3dImport x = export_import(face, layout, dir / "jin.x3d");
    expect_round_trip(face, x);
    EXPECT_EQ(x.mesh.num_vertices(), face.mesh.num_vertices());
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
    const auto r =
        test::run_cli(fmt::format("export-x3d --from '{}' --layout {} -o '{}'", (dir / "jin").string(), layout, out.string()));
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
  const ExportFace& face = default_procedural_face();
  TempDir dir;
  write_obj(dir / "head.obj", face.mesh);
  write_labels_json(dir / "labels.json", face.mesh, face.labels.labels, face.labels.region_names, face.labels.feature_vertices, 3,
                    "expand");
  write_points_json(dir / "points.json", *face.points);
  write_blendshape_folder(dir / "shapes", *face.expressions);
  write_weights_csv(dir / "weights.csv", *face.curves);
  const fs::path out = dir / "head.x3d";
  const auto r =
      test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' --points '{}' --anim '{}' --weights '{}' "
                                "--layout skin -o '{}'",
                                (dir / "head.obj").string(), (dir / "labels.json").string(), (dir / "points.json").string(),
                                (dir / "shapes").string(), (dir / "weights.csv").string(), out.string()));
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
  const ExportFace face = procedural_face(40, 6);
  TempDir dir;
  write_obj(dir / "head.obj", face.mesh);
  write_labels_json(dir / "labels.json", face.mesh, face.labels.labels, face.labels.region_names, face.labels.feature_vertices, 3,
                    "expand");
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
  const ExportFace& good = default_procedural_face();
  TempDir dir;
  const fs::path out = dir / "bad.x3d";
  auto expect_error = [&](const ExportFace& f, const char* expected) {
    EXPECT_THROW_MSG(export_x3d(out, f), Error, expected);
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
    f.labels.region_names[5] = "Left_elbow";
    expect_error(f, "region 'Left_elbow' (label 5) is not a region of the LOE 3 catalog");
  }
  {
    ExportFace f = good;
    f.points->vertices[0] = f.mesh.num_vertices();
    expect_error(f, "out of range");
  }
  {
    ExportFace f = good;
    f.points->names[1] = "nowhere";
    expect_error(f, "feature point 'nowhere' is not named after a catalog region");
  }
  {
    ExportFace f = good;
    f.expressions->deltas.conservativeResize(Eigen::NoChange, f.expressions->deltas.cols() - 3);
    expect_error(f, "expression deltas are");
  }
  {
    ExportFace f = good;
    f.curves->names[0] = "smile_that_is_not_there";
    expect_error(f, "weight curve 'smile_that_is_not_there' names no expression");
  }
  {
    ExportFace f = good;
    f.curves->times[2] = -1.0;
    expect_error(f, "times decrease at frame 2");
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
  EXPECT_THROW_MSG(parse_x3d_layout("layers"), Error, "unknown X3D layout 'layers'", "segments or skin");
}

TEST(X3dExport, CliRejectsAMismatchedLabelsFile) {
  const ExportFace& face = default_procedural_face();
  TempDir dir;
  write_obj(dir / "head.obj", face.mesh);
  test::write_text(dir / "labels.json", R"({"loe": 3, "labels": [0, 0, 0], "regions": [{"name": "Mid_forehead"}]})");
  const auto r = test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' -o '{}'", (dir / "head.obj").string(),
                                           (dir / "labels.json").string(), (dir / "out.x3d").string()));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("labels.json"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "out.x3d"));
  const auto r2 =
      test::run_cli(fmt::format("export-x3d --mesh '{}' --labels '{}' --layout layers -o '{}'", (dir / "head.obj").string(),
                                (dir / "labels.json").string(), (dir / "out.x3d").string()));
  EXPECT_NE(r2.code, 0);
  EXPECT_NE(r2.out.find("segments or skin"), std::string::npos) << r2.out;
  const auto r3 =
      test::run_cli(fmt::format("export-x3d --from '{}' -o '{}'", (dir / "nothing").string(), (dir / "out.x3d").string()));
  EXPECT_NE(r3.code, 0);
  EXPECT_NE(r3.out.find("not a folder"), std::string::npos) << r3.out;
}

TEST(X3dExport, ImportRejectsMetadataThatDisagreesWithTheGeometry) {
  ExportFace face;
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
  const ExportFace& face = default_procedural_face();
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
  ExportFace still = face;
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
  ExportFace face;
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

// Third-party H-Anim files as published (glitches included): imported with warnings, re-exported
// from the import folder to a file the schema accepts and X_ITE plays.
class ThirdPartyX3d : public ::testing::TestWithParam<std::string> {};

TEST_P(ThirdPartyX3d, ImportsWithWarningsAndReExportsToAValidPlayableFile) {
  HANIMFACE_REQUIRE_DATA("web3d-hanim-examples/" + GetParam());
  TempDir dir;
  const auto imp = test::run_cli(fmt::format("import-x3d '{}' -o '{}'", data_path.string(), (dir / "in").string()));
  ASSERT_EQ(imp.code, 0) << imp.out;
  EXPECT_NE(imp.out.find("warning: "), std::string::npos) << imp.out;
  const X3dImport x = import_x3d(data_path);
  if (GetParam() == "JoeKick.x3d") {
    // A skin with the displacer of its sacrum segment (which moves the skin coordinates); the
    // tooth's displacer keeps the indices its 6 points have.
    EXPECT_GT(x.mesh.num_vertices(), 300);
    ASSERT_GE(x.expressions.num_shapes(), 1);
    EXPECT_GT(x.expressions.deltas.cwiseAbs().maxCoeff(), 0.0f);
    EXPECT_TRUE(std::any_of(x.warnings.begin(), x.warnings.end(),
                            [](const std::string& w) { return w.find("texCoordIndex") != std::string::npos; }));
    EXPECT_TRUE(std::any_of(x.warnings.begin(), x.warnings.end(),
                            [](const std::string& w) { return w.find("displacements dropped") != std::string::npos; }));
  } else if (GetParam() == "MultiFacialAnimationMenu.x3d") {
    // All 30 action units, each named after its driver (AnimationAdapter_JinBlink -> JinBlink).
    ASSERT_EQ(x.expressions.num_shapes(), 30);
    EXPECT_NE(std::find(x.expressions.names.begin(), x.expressions.names.end(), "JinJawDrop"), x.expressions.names.end());
    EXPECT_TRUE(std::any_of(x.warnings.begin(), x.warnings.end(), [](const std::string& w) {
      return w.find("6 displacers in segments without geometry dropped") != std::string::npos;
    }));
  } else {
    EXPECT_EQ((x.labels.array() >= 0).count(), x.mesh.num_vertices());  // the Jin face inside a LayerSet
  }
  const fs::path out = dir / "re.x3d";
  const auto r = test::run_cli(fmt::format("export-x3d --from '{}' --layout skin -o '{}'", (dir / "in").string(), out.string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const X3dImport again = import_x3d(out);
  EXPECT_EQ(again.mesh.num_vertices(), x.mesh.num_vertices());
  EXPECT_EQ(again.expressions.num_shapes(), x.expressions.num_shapes());
  if (have_xmllint() && fs::exists(schema(true))) {
    const CliRun v = xmllint(out, true);
    EXPECT_EQ(v.code, 0) << v.out.substr(0, 2000);
  }
  const std::string missing = browser_missing();
  if (!missing.empty()) GTEST_SKIP() << "X_ITE browser check skipped: " << missing;
  const BrowserResult b = run_browser(out, 0.0, 0.5, dir.path(), {0, 0, 640, 480});
  ASSERT_TRUE(b.ok) << b.out.substr(0, 4000);
  EXPECT_EQ(b.report["errors"].size(), 0u) << b.report["errors"].dump();
  EXPECT_GT(b.report["facePixels"].get<int>(), 500) << "nothing is drawn";
  if (x.curves) {
    EXPECT_TRUE(b.report["clockMoves"].get<bool>()) << "the TimeSensor does not drive the weights";
  }
}

INSTANTIATE_TEST_SUITE_P(Web3dExamples, ThirdPartyX3d,
                         ::testing::Values("JoeKick.x3d", "MultiFacialAnimationMenu.x3d", "BackToCoordinate.x3d"),
                         [](const auto& param_info) {
                           std::string n = param_info.param;
                           return n.substr(0, n.find('.'));
                         });

INSTANTIATE_TEST_SUITE_P(Faces, X3dBrowser, ::testing::Values("procedural-segments", "ict-skin", "jin-segments"),
                         [](const auto& param_info) {
                           std::string n = param_info.param;
                           for (char& ch : n)
                             if (ch == '-') ch = '_';
                           return n;
                         });

}  // namespace hanimface
