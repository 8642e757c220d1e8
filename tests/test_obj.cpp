#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/mesh/topology.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <tiny_obj_loader.h>

#include <charconv>
#include <random>

using namespace hanimface;
using hanimface::test::TempDir;

namespace {
const char* kCube = R"(# a unit cube of quads with UVs and groups
mtllib cube.mtl
o cube
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 -1
g bottom
usemtl red
f 1/1/1 4/4/1 3/3/1 2/2/1
g sides
usemtl blue
f 1/1 2/2 6/3 5/4
f 2//1 3//1 7//1 6//1
f -5 -1 -2 -6
f 4 1 5 8
g top
f 5 6 7 8
)";
}

TEST(Obj, ParsesPolygonsUvsNormalsAndParts) {
  const Mesh m = parse_obj(kCube, "cube.obj");
  EXPECT_EQ(m.num_vertices(), 8);
  EXPECT_EQ(m.num_polygons(), 6);
  EXPECT_EQ(m.num_triangles(), 12);
  EXPECT_EQ(m.UV.rows(), 4);
  EXPECT_EQ(m.N.rows(), 1);
  // "f -5 -1 -2 -6" with 8 vertices defined means 4 8 7 3 (1-based).
  auto p3 = m.polygon(3);
  ASSERT_EQ(p3.size(), 4u);
  EXPECT_EQ(p3[0], 3);
  EXPECT_EQ(p3[1], 7);
  EXPECT_EQ(p3[2], 6);
  EXPECT_EQ(p3[3], 2);
  ASSERT_EQ(m.parts.size(), 3u);
  EXPECT_EQ(m.parts[0], (PolygonPart{"cube", "bottom", "red"}));
  EXPECT_EQ(m.parts[2], (PolygonPart{"cube", "top", "blue"}));
  EXPECT_EQ(m.poly_part[5], 2);
  EXPECT_EQ(m.poly_uv[m.poly_offsets[1] + 2], 2);
  EXPECT_EQ(m.poly_uv[m.poly_offsets[2]], -1);
  EXPECT_EQ(m.poly_normal[m.poly_offsets[2]], 0);
  ASSERT_EQ(m.material_libraries.size(), 1u);
  // The cube is closed: one component, no boundary.
  EXPECT_EQ(connected_components(vertex_adjacency(m)).count(), 1);
  EXPECT_TRUE(boundary_loops(m.F, m.num_vertices()).empty());
}

TEST(Obj, SplitsNgonsAsFans) {
  const Mesh m = parse_obj("v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf 1 2 3 4 5\n", "penta.obj");
  ASSERT_EQ(m.num_triangles(), 3);
  EXPECT_EQ(m.F.row(2), Eigen::RowVector3i(0, 3, 4));
  EXPECT_EQ(m.F_polygon[2], 0);
  EXPECT_EQ(boundary_loops(m.F, 5).size(), 1u);
  EXPECT_EQ(boundary_loops(m.F, 5)[0].size(), 5u);
}

TEST(Obj, WriteReadIsExact) {
  TempDir dir;
  Mesh m = parse_obj(kCube, "cube.obj");
  // Values whose shortest decimal form is long: the writer must still round-trip them exactly.
  m.V(0, 0) = 0.1 + 0.2;
  m.V(1, 1) = -1.0 / 3.0;
  m.V(2, 2) = 1e-17;
  write_obj(dir / "cube.obj", m);
  const Mesh r = read_obj(dir / "cube.obj");
  EXPECT_EQ(r.V, m.V);
  EXPECT_EQ(r.UV, m.UV);
  EXPECT_EQ(r.N, m.N);
  EXPECT_EQ(r.poly_offsets, m.poly_offsets);
  EXPECT_EQ(r.poly_vertices, m.poly_vertices);
  EXPECT_EQ(r.poly_uv, m.poly_uv);
  EXPECT_EQ(r.poly_normal, m.poly_normal);
  EXPECT_EQ(r.parts, m.parts);
  EXPECT_EQ(r.poly_part, m.poly_part);
  EXPECT_EQ(r.material_libraries, m.material_libraries);
}

TEST(Obj, VertexColoursRoundTrip) {
  TempDir dir;
  const Mesh m = parse_obj("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0.2 0.4 0.6\nf 1 2 3\n", "c.obj");
  ASSERT_EQ(m.C.rows(), 3);
  EXPECT_EQ(m.C(2, 0), 51);
  EXPECT_EQ(m.C(2, 2), 153);
  write_obj(dir / "c.obj", m);
  EXPECT_EQ(read_obj(dir / "c.obj").C, m.C);
}

TEST(Obj, AgreesWithTinyObjLoader) {
  // An independent reader of the same text must see the same positions and corners.
  TempDir dir;
  const auto path = dir / "cube.obj";
  write_file_atomic(path, [](std::ostream& o) { o << kCube; });
  tinyobj::ObjReader reader;
  tinyobj::ObjReaderConfig config;
  config.triangulate = false;
  ASSERT_TRUE(reader.ParseFromFile(path.string(), config)) << reader.Error();
  const Mesh m = read_obj(path);
  const auto& attrib = reader.GetAttrib();
  ASSERT_EQ(attrib.vertices.size(), static_cast<size_t>(m.num_vertices() * 3));
  for (int v = 0; v < m.num_vertices(); ++v)
    for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(attrib.vertices[static_cast<size_t>(v * 3 + c)], m.V(v, c));
  std::vector<int> corners;
  for (const auto& shape : reader.GetShapes())
    for (const auto& idx : shape.mesh.indices) corners.push_back(idx.vertex_index);
  std::vector<int> ours = m.poly_vertices;
  std::sort(corners.begin(), corners.end());
  std::sort(ours.begin(), ours.end());
  EXPECT_EQ(corners, ours);
}

TEST(Obj, MalformedInputsNameTheLine) {
  struct Case {
    const char* text;
    const char* expect;
  };
  const Case cases[] = {
      {"v 0 0 0\nv 1 0\nf 1 2 3\n", "line 2"},
      {"v 0 0 0\nv 1 0 x\n", "expected z"},
      {"v 0 0 nan\n", "not finite"},
      {"v 0 0 inf\n", "not finite"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "out of range"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index 0"},
      {"v 0 0 0\nv 1 0 0\nf 1 2\n", "at least 3 corners"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "before the first vertex"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/x 2 3\n", "texture index"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/2 2/1 3/1\n", "texture index 2 is out of range"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3a\n", "malformed face corner"},
      {"v 0 0 0 1 2 3\n", "outside 0..1"},
      {"v 0 0 0 0.5 0.5\n", "blue"},
  };
  for (const auto& c : cases) {
    EXPECT_THROW_MSG(parse_obj(c.text, "bad.obj"), ParseError, "bad.obj", c.expect);
  }
}

TEST(Obj, MissingFileIsAnIoError) {
  EXPECT_THROW_MSG(read_obj("/nonexistent/face.obj"), IoError, "/nonexistent/face.obj", "cannot open");
}

TEST(Obj, PositionsOnlyPathMatchesFullParser) {
  const Mesh m = parse_obj(kCube, "cube.obj");
  const ObjPositions p = parse_obj_positions(kCube, "cube.obj");
  EXPECT_EQ(p.V, m.V);
  EXPECT_EQ(p.num_faces, m.num_polygons());
  EXPECT_THROW_MSG(parse_obj_positions("v 1 2\n", "s.obj"), ParseError, "s.obj:line 1");
}

TEST(Obj, IctNeutralMesh) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const Mesh m = read_obj(data_path);
  EXPECT_EQ(m.num_vertices(), 26719);
  EXPECT_EQ(m.num_polygons(), 26384);
  int quads = 0, tris = 0;
  for (int p = 0; p < m.num_polygons(); ++p) (m.polygon(p).size() == 4 ? quads : tris)++;
  EXPECT_EQ(quads, 25836);
  EXPECT_EQ(tris, 548);
  const Components c = connected_components(vertex_adjacency(m));
  EXPECT_EQ(c.count(), 56);
  EXPECT_EQ(*std::max_element(c.sizes.begin(), c.sizes.end()), 14062);
}

TEST(Obj, NumbersReadExactlyAsFromChars) {
  // The reader's fast decimal path must give the same doubles as std::from_chars on every form.
  std::mt19937_64 rng(3);
  std::string text;
  std::vector<std::string> tokens;
  for (int i = 0; i < 30000; ++i) {
    const int kind = i % 6;
    const double x = std::uniform_real_distribution<double>(-50, 50)(rng);
    std::string t = kind == 0   ? fmt::format("{}", x)
                    : kind == 1 ? fmt::format("{:.6f}", x)
                    : kind == 2 ? fmt::format("{:.3e}", x)
                    : kind == 3 ? fmt::format("{:.17g}", x * 1e-9)
                    : kind == 4 ? fmt::format("{}", static_cast<long long>(x * 1e6))
                                : fmt::format("{:.22f}", x / 7.0);
    tokens.push_back(t);
  }
  for (size_t i = 0; i + 2 < tokens.size(); i += 3) text += "v " + tokens[i] + " " + tokens[i + 1] + " " + tokens[i + 2] + "\n";
  const Mesh m = parse_obj(text, "numbers.obj");
  for (size_t i = 0; i + 2 < tokens.size(); i += 3)
    for (int c = 0; c < 3; ++c) {
      double expect = 0;
      const std::string& t = tokens[i + static_cast<size_t>(c)];
      std::from_chars(t.data(), t.data() + t.size(), expect);
      ASSERT_EQ(m.V(static_cast<Eigen::Index>(i / 3), c), expect) << t;
    }
}
