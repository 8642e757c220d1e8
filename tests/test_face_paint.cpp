// The tracker's face paint (tracking/face_paint.hpp) and the render's surface colours it feeds.

#include "test_support.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/render/render.hpp"
#include "hanimface/tracking/face_paint.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Adds a fan disc facing +Z: a centre vertex at depth `z_centre`, then one ring per radius at
// depth `z_ring`, 16 vertices each, all its polygons in part `part`. Returns the centre vertex.
int add_disc(std::vector<Eigen::Vector3d>& V, Mesh& m, const Eigen::Vector2d& centre, double z_centre, double z_ring,
             const std::vector<double>& radii, int part) {
  const int c = static_cast<int>(V.size());
  V.emplace_back(centre.x(), centre.y(), z_centre);
  const int n = 16;
  for (const double r : radii)
    for (int k = 0; k < n; ++k)
      V.emplace_back(centre.x() + r * std::cos(2 * kPi * k / n), centre.y() + r * std::sin(2 * kPi * k / n), z_ring);
  auto ring = [&](size_t i, int k) { return c + 1 + static_cast<int>(i) * n + (k % n); };
  for (int k = 0; k < n; ++k) {
    m.add_polygon(std::vector<int>{c, ring(0, k), ring(0, k + 1)});
    m.poly_part.push_back(part);
  }
  for (size_t i = 1; i < radii.size(); ++i)
    for (int k = 0; k < n; ++k) {
      m.add_polygon(std::vector<int>{ring(i - 1, k), ring(i, k), ring(i, k + 1), ring(i - 1, k + 1)});
      m.poly_part.push_back(part);
    }
  return c;
}

struct PaintCase {
  Mesh mesh;
  int iris_centre = -1, cornea_centre = -1, occlusion = -1, lip = -1, forehead = -1;
  int cornea_ring = -1;  // first vertex of the cornea's ring at radius 0.7 (inside the iris)
  int sclera_ring = -1;  // first vertex of its ring at radius 1.6 (outside the iris)
};

// A skin plane with two feature points, an eye (an iris behind a sclera that covers it, as
// ICT-FaceKit's does) and an occlusion shell in front of the eye.
PaintCase paint_case() {
  PaintCase c;
  Mesh& m = c.mesh;
  m.parts = {{"head", "skin", "M_Face"},
             {"eye", "iris", "M_IrisLeft"},
             {"eye", "sclera", "M_ScleraLeft"},
             {"eye", "occl", "M_EyeOcclusion"}};
  std::vector<Eigen::Vector3d> V;
  const int N = 21;
  for (int j = 0; j < N; ++j)
    for (int i = 0; i < N; ++i) V.emplace_back(-10.0 + i, -10.0 + j, 0.0);
  for (int j = 0; j + 1 < N; ++j)
    for (int i = 0; i + 1 < N; ++i) {
      m.add_polygon(std::vector<int>{j * N + i, j * N + i + 1, (j + 1) * N + i + 1, (j + 1) * N + i});
      m.poly_part.push_back(0);
    }
  c.lip = 4 * N + 10;        // (0, -6)
  c.forehead = 16 * N + 10;  // (0, 6)
  const Eigen::Vector2d eye(4.0, 2.0);
  c.iris_centre = add_disc(V, m, eye, 1.05, 1.0, {0.5, 1.0}, 1);
  c.cornea_centre = add_disc(V, m, eye, 1.4, 1.3, {0.7, 1.6}, 2);
  c.cornea_ring = c.cornea_centre + 1;
  c.sclera_ring = c.cornea_centre + 17;
  c.occlusion = add_disc(V, m, eye, 1.6, 1.6, {1.8}, 3);
  m.V.resize(static_cast<Eigen::Index>(V.size()), 3);
  for (size_t v = 0; v < V.size(); ++v) m.V.row(static_cast<Eigen::Index>(v)) = V[v].transpose();
  triangulate(m);
  return c;
}

int redness(const VertexColors& c, int v) { return int(c(v, 0)) - int(c(v, 1)); }
int brightness(const VertexColors& c, int v) { return int(c(v, 0)) + int(c(v, 1)) + int(c(v, 2)); }

}  // namespace

// Irises drawn through the sclera that hides them, a pupil at their centre, the occlusion shell
// left out, lips by the catalog's regions: what MediaPipe needs to see an eye and a mouth.
TEST(FacePaint, PaintsIrisesThroughTheScleraHidesTheOcclusionShellAndColoursTheLips) {
  const PaintCase c = paint_case();
  const VertexColors p = face_paint(c.mesh, {"Mid_upper_vermillion_lip", "Mid_forehead"}, {c.lip, c.forehead});
  ASSERT_EQ(p.rows(), c.mesh.V.rows());
  // The pupil: darkest, on the iris and on the sclera in front of it.
  EXPECT_LT(brightness(p, c.iris_centre), 100);
  EXPECT_LT(brightness(p, c.cornea_centre), 100);
  // Inside the iris's disc: iris colour, lighter than the pupil, darker than the sclera.
  EXPECT_GT(brightness(p, c.cornea_ring), brightness(p, c.cornea_centre) + 100);
  EXPECT_LT(brightness(p, c.cornea_ring), brightness(p, c.sclera_ring) - 200);
  // Outside it: white.
  EXPECT_GT(brightness(p, c.sclera_ring), 650);
  for (int v = c.occlusion; v < c.occlusion + 17; ++v) EXPECT_EQ(p(v, 3), 0) << v;
  EXPECT_EQ(p(c.lip, 3), 255);
  // The lip region is redder than the forehead's skin.
  EXPECT_GT(redness(p, c.lip), redness(p, c.forehead) + 20);

  // A mesh with colours of its own keeps them.
  Mesh coloured = c.mesh;
  coloured.C = VertexColors::Constant(coloured.V.rows(), 4, 77);
  EXPECT_EQ(face_paint(coloured, {}, {}), coloured.C);

  EXPECT_THROW_MSG(face_paint(c.mesh, {"Mid_forehead"}, {}), Error, "1 feature point names for 0 vertices");
  EXPECT_THROW_MSG(face_paint(c.mesh, {"Mid_forehead"}, {100000}), Error, "'Mid_forehead' is vertex 100000");
}

// The render draws the surface colours, interpolated, and leaves out triangles with alpha 0.
TEST(FacePaint, TheRenderDrawsSurfaceColoursAndSkipsTransparentTriangles) {
  Eigen::MatrixXd V(6, 3);
  V << -1, -1, 0, 1, -1, 0, 0, 1, 0,  // a triangle in front
      -1, -1, 1, 1, -1, 1, 0, 1, 1;   // the same, nearer the camera
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 3, 4, 5;
  const Mesh mesh = mesh_from_triangles(V, F);
  RenderOptions o;
  o.width = o.height = 64;
  o.draw_borders = o.draw_point_names = o.draw_legend = o.draw_region_numbers = false;
  o.ambient = 1.0;  // colour as given, no shading
  RenderLayers layers;
  layers.colors = VertexColors(6, 4);
  layers.colors << 200, 0, 0, 255, 200, 0, 0, 255, 200, 0, 0, 255,  //
      0, 0, 200, 0, 0, 0, 200, 0, 0, 0, 200, 0;                     // hidden
  RenderInfo info;
  const Image img = render_mesh(mesh, V, layers, o, &info);
  const Eigen::Vector2d centre = info.camera.pixel(Eigen::Vector3d(0, -0.3, 0));
  const int x = static_cast<int>(centre.x()), y = static_cast<int>(centre.y());
  const Rgb seen = img.at(x, y);
  EXPECT_EQ(seen[0], 200);  // the red triangle behind, the transparent one not drawn
  EXPECT_EQ(seen[2], 0);

  layers.colors.col(3).setConstant(255);
  const Image both = render_mesh(mesh, V, layers, o, &info);
  EXPECT_EQ(both.at(x, y)[2], 200);  // drawn again once opaque, in front

  layers.colors = VertexColors(5, 4);
  EXPECT_THROW_MSG(render_mesh(mesh, V, layers, o), Error, "5 surface colours for 6 vertices");
}

// `render --face-colors` draws the paint (the eye's pupil dark where the gray render is light);
// `--color-points` alone is an error.
TEST(FacePaint, TheRenderCommandDrawsTheFaceColours) {
  const test::TempDir dir;
  const PaintCase c = paint_case();
  write_obj(dir / "eye.obj", c.mesh);
  const std::string d = dir.path().string();
  test::CliRun r = test::run_cli(fmt::format("render '{0}/eye.obj' --face-colors --no-title -o '{0}/painted.png'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  r = test::run_cli(fmt::format("render '{0}/eye.obj' --no-title -o '{0}/gray.png'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  const auto painted = read_file_bytes(dir / "painted.png"), gray = read_file_bytes(dir / "gray.png");
  EXPECT_NE(painted, gray);
  r = test::run_cli(fmt::format("render '{0}/eye.obj' --color-points '{0}/none.json' -o '{0}/x.png'", d));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("--color-points needs --face-colors"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "x.png"));
}
