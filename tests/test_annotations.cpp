#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "test_support.hpp"

#include <fstream>

using namespace hanimface;
using hanimface::test::TempDir;

namespace {

std::filesystem::path write(const TempDir& tmp, const std::string& name, const std::string& text) {
  const auto path = tmp / name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

Mesh mesh_with(int n) {
  Eigen::MatrixXd V = Eigen::MatrixXd::Random(n, 3);
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  return mesh_from_triangles(V, F);
}

}  // namespace

TEST(Annotations, LabelsAreRead) {
  TempDir tmp;
  const auto path = write(tmp, "labels.json", R"({"loe": 2, "method": "geodesic growing",
    "labels": [0, 1, -1, 1, 0],
    "regions": [{"name": "mouth", "feature_vertex": 0, "area": 3.5}, {"name": "jaw"}]})");
  const RegionLabels l = read_labels_json(path);
  EXPECT_EQ(l.loe, 2);
  EXPECT_EQ(l.method, "geodesic growing");
  ASSERT_EQ(l.labels.size(), 5);
  EXPECT_EQ(l.labels[2], -1);
  EXPECT_EQ(l.labels[3], 1);
  EXPECT_EQ(l.region_names, (std::vector<std::string>{"mouth", "jaw"}));
  EXPECT_EQ(l.feature_vertices, (std::vector<int>{0, -1}));
  EXPECT_NO_THROW(check_labels(l, mesh_with(5), path));
  EXPECT_THROW_MSG(check_labels(l, mesh_with(6), path), ParseError, "labels.json", "5 labels", "6 vertices");
}

TEST(Annotations, MalformedJsonNamesFileAndByte) {
  TempDir tmp;
  const auto path = write(tmp, "bad.json", "{\"labels\": [0, 1,, 2], \"regions\": []}");
  EXPECT_THROW_MSG(read_labels_json(path), ParseError, "bad.json", "byte 18", "invalid JSON");
  const auto points = write(tmp, "bad_points.json", "{\"points\": [");
  EXPECT_THROW_MSG(read_points_json(points), ParseError, "bad_points.json", "byte", "invalid JSON");
  EXPECT_THROW_MSG(read_labels_json(tmp / "missing.json"), IoError, "missing.json");
}

TEST(Annotations, LabelErrorsNameTheMember) {
  TempDir tmp;
  auto p = write(tmp, "a.json", R"({"labels": [0, 2], "regions": [{"name": "a"}, {"name": "b"}]})");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "a.json", "labels[1]", "outside [-1, 1]");
  p = write(tmp, "b.json", R"({"labels": [0, 0.5], "regions": [{"name": "a"}]})");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "labels[1]", "expected an integer", "number");
  p = write(tmp, "c.json", R"({"labels": [0, -2], "regions": [{"name": "a"}]})");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "labels[1]", "-2");
  p = write(tmp, "d.json", R"({"labels": [0]})");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "d.json", "missing member \"regions\"");
  p = write(tmp, "e.json", R"({"labels": [0], "regions": [{"nam": "a"}]})");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "regions[0]", "\"name\"");
  p = write(tmp, "f.json", R"([1, 2])");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "f.json", "expected an object", "array");
  p = write(tmp, "g.json", R"({"labels": "0 1", "regions": []})");
  EXPECT_THROW_MSG(read_labels_json(p), ParseError, "labels", "expected an array", "string");
}

TEST(Annotations, PointsRoundTripAndCheck) {
  TempDir tmp;
  const Mesh mesh = mesh_with(10);
  FeaturePoints pts;
  pts.loe = 3;
  pts.mesh_vertices = mesh.num_vertices();
  pts.mesh_hash = position_hash_hex(mesh.V);
  pts.names = {"mouth", "left eye"};
  pts.vertices = {4, 9};
  pts.positions.resize(2, 3);
  pts.positions.row(0) = mesh.V.row(4);
  pts.positions.row(1) = mesh.V.row(9);
  const auto path = tmp / "out" / "points.json";
  write_points_json(path, pts);
  const FeaturePoints back = read_points_json(path);
  EXPECT_EQ(back.loe, 3);
  EXPECT_EQ(back.mesh_vertices, 10);
  EXPECT_EQ(back.mesh_hash, pts.mesh_hash);
  EXPECT_EQ(back.mesh_hash.size(), 16u);
  EXPECT_EQ(back.names, pts.names);
  EXPECT_EQ(back.vertices, pts.vertices);
  EXPECT_EQ(back.positions, pts.positions);  // full precision
  EXPECT_NO_THROW(check_points(back, mesh, path));
  EXPECT_TRUE(points_hash_matches(back, mesh));

  Mesh moved = mesh;
  moved.V.array() += 1.0;
  EXPECT_FALSE(points_hash_matches(back, moved));
  FeaturePoints upper = back;
  upper.mesh_hash = "0x" + back.mesh_hash;
  for (char& c : upper.mesh_hash) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  EXPECT_TRUE(points_hash_matches(upper, mesh));

  EXPECT_THROW_MSG(check_points(back, mesh_with(12), path), ParseError, "points.json", "mesh.vertices", "10", "12");
  FeaturePoints far = back;
  far.mesh_vertices = -1;
  far.vertices[1] = 10;
  EXPECT_THROW_MSG(check_points(far, mesh, path), ParseError, "points[1].vertex", "vertex 10", "10 vertices");

  FeaturePoints broken = pts;
  broken.vertices.pop_back();
  EXPECT_THROW(write_points_json(tmp / "broken.json", broken), Error);
  EXPECT_FALSE(std::filesystem::exists(tmp / "broken.json"));
}

TEST(Annotations, PointErrorsNameTheMember) {
  TempDir tmp;
  auto p = write(tmp, "a.json", R"({"points": [{"region": "m", "vertex": 1, "position": [0, 1]}]})");
  EXPECT_THROW_MSG(read_points_json(p), ParseError, "a.json", "points[0].position", "3 numbers", "2 elements");
  p = write(tmp, "b.json", R"({"points": [{"region": "m", "vertex": -1, "position": [0, 1, 2]}]})");
  EXPECT_THROW_MSG(read_points_json(p), ParseError, "points[0].vertex", "negative");
  p = write(tmp, "c.json", R"({"points": [{"region": "m", "vertex": 1, "position": [0, "1", 2]}]})");
  EXPECT_THROW_MSG(read_points_json(p), ParseError, "points[0].position[1]", "expected a number", "string");
  p = write(tmp, "d.json", R"({"mesh": {"vertices": 3, "hash": 12}, "points": []})");
  EXPECT_THROW_MSG(read_points_json(p), ParseError, "mesh.hash", "expected a string");
  p = write(tmp, "e.json", R"({"points": [{"vertex": 1, "position": [0, 1, 2]}]})");
  EXPECT_THROW_MSG(read_points_json(p), ParseError, "points[0]", "missing member \"region\"");
  // Optional members may be left out.
  p = write(tmp, "f.json", R"({"points": [{"region": "m", "vertex": 1, "position": [0, 1, 2e-3]}]})");
  const FeaturePoints f = read_points_json(p);
  EXPECT_EQ(f.mesh_vertices, -1);
  EXPECT_TRUE(f.mesh_hash.empty());
  EXPECT_DOUBLE_EQ(f.positions(0, 2), 2e-3);
}

TEST(Annotations, ValuesSkipBlankLinesAndComments) {
  TempDir tmp;
  const auto path = write(tmp, "v.txt", "# curvature\n1.5\n\n  -2e-3  \r\n+4\n# end\n7");
  const Eigen::VectorXd v = read_values_text(path);
  ASSERT_EQ(v.size(), 4);
  EXPECT_DOUBLE_EQ(v[0], 1.5);
  EXPECT_DOUBLE_EQ(v[1], -2e-3);
  EXPECT_DOUBLE_EQ(v[2], 4.0);
  EXPECT_DOUBLE_EQ(v[3], 7.0);
  EXPECT_NO_THROW(check_values(v, mesh_with(4), path));
  EXPECT_THROW_MSG(check_values(v, mesh_with(5), path), ParseError, "v.txt", "4 values", "5 vertices");
}

TEST(Annotations, BadValuesGiveTheLine) {
  TempDir tmp;
  auto p = write(tmp, "nan.txt", "1\nnan\n3\n");
  EXPECT_THROW_MSG(read_values_text(p), ParseError, "nan.txt", "line 2", "not a finite number");
  p = write(tmp, "inf.txt", "# x\n\n-inf\n");
  EXPECT_THROW_MSG(read_values_text(p), ParseError, "inf.txt", "line 3", "not a finite");
  p = write(tmp, "word.txt", "1\n2\nthree\n");
  EXPECT_THROW_MSG(read_values_text(p), ParseError, "word.txt", "line 3", "'three'");
  p = write(tmp, "two.txt", "1 2\n");
  EXPECT_THROW_MSG(read_values_text(p), ParseError, "line 1", "one number per line");
  p = write(tmp, "big.txt", "1e999\n");
  EXPECT_THROW_MSG(read_values_text(p), ParseError, "line 1", "out of the double range");
}
