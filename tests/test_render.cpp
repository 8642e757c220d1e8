#include "hanimface/formats/formats.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/render/render.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <stb/stb_image.h>
#include <Eigen/Geometry>

#include <sys/wait.h>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <set>

using namespace hanimface;
using hanimface::test::CliRun;
using hanimface::test::run_cli;
using hanimface::test::TempDir;
using hanimface::test::write_text;

namespace {

Mesh big_triangle() {
  Eigen::MatrixXd V(3, 3);
  V << -1, -1, 0, 1, -1, 0, 0, 1, 0;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  return mesh_from_triangles(V, F);
}

// n x n grid on [-1, 1]^2 in the z = 0 plane, facing +Z.
Mesh plane(int n) {
  Eigen::MatrixXd V(n * n, 3);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) V.row(j * n + i) << -1.0 + 2.0 * i / (n - 1), -1.0 + 2.0 * j / (n - 1), 0.0;
  Eigen::MatrixXi F(2 * (n - 1) * (n - 1), 3);
  int f = 0;
  for (int j = 0; j + 1 < n; ++j)
    for (int i = 0; i + 1 < n; ++i) {
      const int a = j * n + i, b = a + 1, c = a + n, d = c + 1;
      F.row(f++) << a, b, d;
      F.row(f++) << a, d, c;
    }
  return mesh_from_triangles(V, F);
}

// Closed UV sphere of radius 1 with poles on +-Y, outward-facing triangles.
Mesh sphere(int rings, int segments) {
  std::vector<Eigen::Vector3d> pts;
  pts.emplace_back(0, 1, 0);
  for (int r = 1; r < rings; ++r) {
    const double theta = std::numbers::pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double phi = 2 * std::numbers::pi * s / segments;
      pts.emplace_back(std::sin(theta) * std::sin(phi), std::cos(theta), std::sin(theta) * std::cos(phi));
    }
  }
  pts.emplace_back(0, -1, 0);
  const int south = static_cast<int>(pts.size()) - 1;
  std::vector<Eigen::Vector3i> tris;
  auto ring = [&](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) tris.emplace_back(0, ring(1, s), ring(1, s + 1));
  for (int r = 1; r + 1 < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      tris.emplace_back(ring(r, s), ring(r + 1, s), ring(r + 1, s + 1));
      tris.emplace_back(ring(r, s), ring(r + 1, s + 1), ring(r, s + 1));
    }
  for (int s = 0; s < segments; ++s) tris.emplace_back(south, ring(rings - 1, s + 1), ring(rings - 1, s));
  Eigen::MatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(static_cast<Eigen::Index>(i)) = pts[i].transpose();
  Eigen::MatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(static_cast<Eigen::Index>(i)) = tris[i].transpose();
  return mesh_from_triangles(V, F);
}

Mesh cube() {
  Eigen::MatrixXd V(8, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1;
  Mesh m;
  m.V = V;
  const int quads[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4}, {2, 3, 7, 6}, {1, 2, 6, 5}, {0, 4, 7, 3}};
  for (const auto& q : quads) m.add_polygon(q);
  triangulate(m);
  return m;
}

RenderOptions small(int size = 200) {
  RenderOptions o;
  o.width = o.height = size;
  return o;
}

int diff(Rgb a, Rgb b) { return std::max({std::abs(a[0] - b[0]), std::abs(a[1] - b[1]), std::abs(a[2] - b[2])}); }
int brightness(Rgb c) { return c[0] + c[1] + c[2]; }

}  // namespace

TEST(Render, ParseViewAcceptsTheFourNamesAndListsThemOnError) {
  EXPECT_EQ(parse_view("front"), View::Front);
  EXPECT_EQ(parse_view("Left"), View::Left);
  EXPECT_EQ(parse_view("right"), View::Right);
  EXPECT_EQ(parse_view("TOP"), View::Top);
  for (View v : {View::Front, View::Left, View::Right, View::Top}) EXPECT_EQ(parse_view(view_name(v)), v);
  EXPECT_THROW_MSG(parse_view("back"), Error, "back", "front, left, right, top");
}

TEST(Render, ViewAxesAreRightHandedAndUnmirrored) {
  for (View v : {View::Front, View::Left, View::Right, View::Top}) {
    const ViewAxes ax = view_axes(v);
    EXPECT_TRUE(ax.right.cross(ax.up).isApprox(ax.toward)) << view_name(v);
  }
  EXPECT_TRUE(view_axes(View::Left).toward.isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_TRUE(view_axes(View::Top).up.isApprox(-Eigen::Vector3d::UnitZ()));  // face toward the image bottom
}

TEST(Render, TriangleCoversTheCentreNotTheCorners) {
  const Mesh m = big_triangle();
  RenderOptions o = small(128);
  RenderInfo info;
  const Image img = render_mesh(m, m.V, {}, o, &info);
  ASSERT_EQ(img.width, 128);
  ASSERT_EQ(img.height, 128);
  EXPECT_NE(img.at(64, 64), o.background);
  // Facing the camera: full headlight, the exact base colour.
  EXPECT_EQ(img.at(64, 64), o.base_color);
  for (auto [x, y] : {std::pair{0, 0}, {127, 0}, {0, 127}, {127, 127}}) EXPECT_EQ(img.at(x, y), o.background);
  // The apex is at the top: the top corners of the box beside it stay empty, the bottom edge is covered.
  EXPECT_EQ(img.at(20, 15), o.background);
  EXPECT_NE(img.at(20, 110), o.background);
  EXPECT_GT(info.pixels_covered, 128 * 128 / 4);
}

TEST(Render, BackFacesAreShadedToo) {
  Mesh m = big_triangle();
  m.F << 0, 2, 1;  // now it faces away from the camera
  const Image img = render_mesh(m, m.V, {}, small(128), nullptr);
  EXPECT_EQ(img.at(64, 64), small().base_color);
}

TEST(Render, CubeIsCentredInEveryView) {
  const Mesh m = cube();
  for (View v : {View::Front, View::Left, View::Right, View::Top}) {
    RenderOptions o = small(160);
    o.view = v;
    o.title = "cube " + view_name(v);
    const Image img = render_mesh(m, m.V, {}, o, nullptr);
    EXPECT_NE(img.at(80, 90), o.background) << view_name(v);
    EXPECT_EQ(img.at(1, 159), o.background) << view_name(v);
    EXPECT_EQ(img.at(158, 159), o.background) << view_name(v);
    EXPECT_EQ(img.at(158, 1), o.background) << view_name(v);
  }
}

// Regions on the sphere's +X (subject's left), +Z (face) and +Y (top) caps must land where the
// view conventions say: this catches mirrored or upside-down views.
TEST(Render, ViewsPutLeftFaceAndTopWhereDocumented) {
  const Mesh m = sphere(24, 48);
  RenderLayers layers;
  layers.labels = Eigen::VectorXi::Constant(m.num_vertices(), -1);
  for (int v = 0; v < m.num_vertices(); ++v) {
    if (m.V(v, 0) > 0.75) layers.labels[v] = 0;
    else if (m.V(v, 2) > 0.75) layers.labels[v] = 1;
    else if (m.V(v, 1) > 0.75) layers.labels[v] = 2;
  }
  const std::vector<Rgb> colours = region_colors(m.F, layers.labels, 3);
  ASSERT_NE(colours[0], colours[1]);
  ASSERT_NE(colours[1], colours[2]);
  ASSERT_NE(colours[0], colours[2]);
  auto centroid = [&](View v, int label) {
    RenderOptions o = small(200);
    o.view = v;
    o.ambient = 1.0;  // unshaded: pixels are exactly the region colours
    o.draw_borders = false;
    o.draw_legend = false;
    const Image img = render_mesh(m, m.V, layers, o, nullptr);
    double sx = 0, sy = 0;
    int n = 0;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x)
        if (img.at(x, y) == colours[label]) sx += x, sy += y, ++n;
    return std::array<double, 3>{n ? sx / n - 100 : 0, n ? sy / n - 100 : 0, static_cast<double>(n)};
  };
  // front: subject's left on the image right, top up, face cap in the middle
  EXPECT_GT(centroid(View::Front, 0)[0], 30);
  EXPECT_LT(centroid(View::Front, 2)[1], -30);
  EXPECT_LT(std::abs(centroid(View::Front, 1)[0]), 5);
  // left: camera on +X, the face points to the image left
  EXPECT_LT(centroid(View::Left, 1)[0], -30);
  EXPECT_LT(centroid(View::Left, 2)[1], -30);
  EXPECT_LT(std::abs(centroid(View::Left, 0)[0]), 5);
  EXPECT_EQ(centroid(View::Right, 0)[2], 0);  // the +X cap is behind the sphere from -X
  // right: the face points to the image right
  EXPECT_GT(centroid(View::Right, 1)[0], 30);
  // top: face toward the image bottom, subject's left on the image right
  EXPECT_GT(centroid(View::Top, 1)[1], 30);
  EXPECT_GT(centroid(View::Top, 0)[0], 30);
}

TEST(Render, TwoRegionsGetTwoColoursAndADarkBorder) {
  const Mesh m = plane(20);  // no vertex on x = 0, so the border runs between columns of vertices
  RenderLayers layers;
  layers.labels.resize(m.num_vertices());
  for (int v = 0; v < m.num_vertices(); ++v) layers.labels[v] = m.V(v, 0) < 0 ? 0 : 1;
  layers.region_names = {"left half", "right half"};
  RenderOptions o = small(200);
  o.draw_legend = false;
  const Image img = render_mesh(m, m.V, layers, o, nullptr);
  const std::vector<Rgb> colours = region_colors(m.F, layers.labels, 2);
  ASSERT_NE(colours[0], colours[1]);
  EXPECT_EQ(img.at(40, 100), colours[0]);
  EXPECT_EQ(img.at(160, 100), colours[1]);
  EXPECT_GT(diff(colours[0], colours[1]), 60);
  // A dark column near the middle, on every row of the plane.
  for (int y : {20, 60, 100, 140, 180}) {
    int darkest = 1000;
    for (int x = 90; x <= 110; ++x) darkest = std::min(darkest, brightness(img.at(x, y)));
    EXPECT_LT(darkest, std::min(brightness(colours[0]), brightness(colours[1])) / 2) << "row " << y;
  }
  // Without borders the middle is just the two colours.
  o.draw_borders = false;
  const Image plain = render_mesh(m, m.V, layers, o, nullptr);
  for (int x = 90; x <= 110; ++x) {
    const Rgb c = plain.at(x, 100);
    EXPECT_TRUE(c == colours[0] || c == colours[1]) << "x " << x;
  }
}

TEST(Render, NeighbouringRegionsGetDifferentColours) {
  const Mesh m = plane(40);
  Eigen::VectorXi labels(m.num_vertices());
  // 8 x 8 blocks: each region touches up to 8 others; label = 16 * row + col would collide under
  // "label mod palette" colouring, neighbours must still differ.
  for (int v = 0; v < m.num_vertices(); ++v) {
    const int i = std::min(7, static_cast<int>((m.V(v, 0) + 1) * 4)), j = std::min(7, static_cast<int>((m.V(v, 1) + 1) * 4));
    labels[v] = j * 8 + i;
  }
  const auto colours = region_colors(m.F, labels, 64);
  for (int j = 0; j < 8; ++j)
    for (int i = 0; i < 8; ++i) {
      if (i + 1 < 8) {
        EXPECT_NE(colours[j * 8 + i], colours[j * 8 + i + 1]);
      }
      if (j + 1 < 8) {
        EXPECT_NE(colours[j * 8 + i], colours[(j + 1) * 8 + i]);
      }
      if (i + 1 < 8 && j + 1 < 8) {
        EXPECT_NE(colours[j * 8 + i], colours[(j + 1) * 8 + i + 1]);
      }
    }
}

TEST(Render, RegionsTouchingOnlyInThePictureGetDifferentColours) {
  // Two planes, one in front of the other and not connected: each plane one region. They share no
  // mesh edge, but the picture shows them side by side (lips in front of teeth).
  Mesh a = plane(10), b = plane(10);
  Mesh m;
  m.V.resize(a.V.rows() * 2, 3);
  m.V << a.V, b.V;
  m.V.bottomRows(b.V.rows()).col(0).array() += 2.0;  // the second plane continues the first to the right
  m.V.bottomRows(b.V.rows()).col(2).array() -= 0.5;
  m.F.resize(a.F.rows() * 2, 3);
  m.F << a.F, (b.F.array() + static_cast<int>(a.V.rows())).matrix();
  Eigen::VectorXi labels(m.num_vertices());
  labels.head(a.V.rows()).setConstant(0);
  labels.tail(b.V.rows()).setConstant(1);
  // Without the picture both could take any colour; in it they touch, so they differ.
  RenderLayers layers;
  layers.labels = labels;
  layers.region_names = {"front", "back"};
  RenderOptions o = small(200);
  o.ambient = 1.0;
  o.draw_borders = false;
  o.draw_legend = false;
  const Image img = render_mesh(m, m.V, layers, o, nullptr);
  EXPECT_NE(img.at(50, 100), img.at(150, 100));
}

TEST(Render, PaletteColoursAreAllUsedAndNeighboursFarApart) {
  // A strip of 40 regions in a row: each touches two others. The colouring uses the whole palette
  // (every colour about equally) and neighbours are clearly different.
  const Mesh m = plane(80);
  Eigen::VectorXi labels(m.num_vertices());
  for (int v = 0; v < m.num_vertices(); ++v) labels[v] = std::min(39, static_cast<int>((m.V(v, 0) + 1) * 20));
  const auto colours = region_colors(m.F, labels, 40);
  std::set<Rgb> distinct(colours.begin(), colours.end());
  EXPECT_GE(distinct.size(), 16u);
  for (int r = 0; r + 1 < 40; ++r) EXPECT_GT(diff(colours[static_cast<size_t>(r)], colours[static_cast<size_t>(r) + 1]), 60) << r;
}

TEST(Render, TheLegendListsEveryRegionAndGrowsThePictureWhenNeeded) {
  const Mesh m = plane(60);
  Eigen::VectorXi labels(m.num_vertices());
  std::vector<std::string> names;
  for (int r = 0; r < 120; ++r) names.push_back(fmt::format("Region_number_{}_with_a_long_name", r));
  for (int v = 0; v < m.num_vertices(); ++v) {
    const int i = std::min(11, static_cast<int>((m.V(v, 0) + 1) * 6)), j = std::min(9, static_cast<int>((m.V(v, 1) + 1) * 5));
    labels[v] = j * 12 + i;
  }
  RenderLayers layers;
  layers.labels = labels;
  layers.region_names = names;
  RenderOptions o;
  o.width = o.height = 1024;
  RenderInfo info;
  const Image img = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.legend_entries, 120);
  EXPECT_EQ(img.width, 1024);
  EXPECT_GT(img.height, 1024);  // the legend went below the picture
  EXPECT_EQ(info.labels_unplaced, 0);
  EXPECT_EQ(info.labels_placed, 120);  // every region's number is in the picture
  // A few regions fit beside the picture: the image keeps its size.
  layers.region_names.resize(12);
  for (auto& n : layers.region_names) n = n.substr(0, 9);
  for (int v = 0; v < m.num_vertices(); ++v) layers.labels[v] = labels[v] % 12;
  const Image small_legend = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(small_legend.height, 1024);
  EXPECT_EQ(info.legend_entries, 12);
}

TEST(Render, CrowdedPointNamesDoNotOverlap) {
  // 30 points within a few pixels of each other: each name still gets its own place (leader lines).
  const Mesh m = plane(41);
  RenderLayers layers;
  for (int k = 0; k < 30; ++k)
    layers.points.push_back({20 * 41 + 20 + (k % 5) - 2 + 41 * (k / 5 - 3), fmt::format("point_{}", k)});
  RenderOptions o = small(800);
  RenderInfo info;
  render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 30);
  EXPECT_EQ(info.labels_placed, 30);
  EXPECT_EQ(info.labels_unplaced, 0);
}

TEST(Render, EveryGlyphOfALabelIsDrawn) {
  // "88888888" takes more font quads per character than any other text: its last glyph must light
  // as many pixels as its first.
  Image img(400, 40);
  draw_text(img, 0, 0, "88888888", 2, {255, 255, 255}, false);
  const auto lit = [&](int x0, int x1) {
    int n = 0;
    for (int y = 0; y < 40; ++y)
      for (int x = x0; x < x1; ++x) n += img.at(x, y)[0] == 255;
    return n;
  };
  const int first = lit(0, text_size("8", 2)[0]);
  EXPECT_GT(first, 10);
  EXPECT_EQ(lit(text_size("8888888", 2)[0], text_size("88888888", 2)[0]), first);
}

TEST(Render, HeatmapEndsAreTheColourMapEnds) {
  EXPECT_EQ(colormap(0.0), (Rgb{0x44, 0x01, 0x54}));
  EXPECT_EQ(colormap(1.0), (Rgb{0xfd, 0xe7, 0x25}));
  EXPECT_EQ(colormap(-3.0), colormap(0.0));
  EXPECT_EQ(colormap(7.0), colormap(1.0));
  EXPECT_LT(brightness(colormap(0.0)), brightness(colormap(0.5)));
  EXPECT_LT(brightness(colormap(0.5)), brightness(colormap(1.0)));

  const Mesh m = plane(11);
  RenderLayers layers;
  layers.values = m.V.col(0) * 5.0 + Eigen::VectorXd::Constant(m.num_vertices(), 2.0);  // -3 .. 7 left to right
  RenderOptions o = small(300);
  RenderInfo info;
  const Image img = render_mesh(m, m.V, layers, o, &info);
  ASSERT_TRUE(info.value_range.has_value());
  EXPECT_DOUBLE_EQ(info.value_range->min, -3.0);
  EXPECT_DOUBLE_EQ(info.value_range->max, 7.0);
  EXPECT_DOUBLE_EQ(heatmap_range(layers.values, o).max, 7.0);
  // The plane's leftmost and rightmost pixels on the middle row.
  int left = 0;
  while (left < img.width && img.at(left, 150) == o.background) ++left;
  ASSERT_LT(left, img.width / 2);
  int plane_right = left;
  while (plane_right + 1 < img.width && img.at(plane_right + 1, 150) != o.background) ++plane_right;
  ASSERT_GT(plane_right, img.width / 2);
  EXPECT_LE(diff(img.at(left, 150), colormap(0.0)), 6);
  EXPECT_LE(diff(img.at(plane_right, 150), colormap(1.0)), 6);
  EXPECT_LE(diff(img.at((left + plane_right) / 2, 150), colormap(0.5)), 6);
  // The colour bar on the right holds both ends exactly.
  bool bar_top = false, bar_bottom = false;
  int text_pixels = 0;  // the "7" and "-3" printed beside it
  for (int y = 0; y < img.height; ++y)
    for (int x = plane_right + 1; x < img.width; ++x) {
      bar_top |= img.at(x, y) == colormap(1.0);
      bar_bottom |= img.at(x, y) == colormap(0.0);
      text_pixels += img.at(x, y) == Rgb{255, 255, 255};
    }
  EXPECT_TRUE(bar_top);
  EXPECT_TRUE(bar_bottom);
  EXPECT_GT(text_pixels, 10);
  // A fixed range clamps: everything at or above the max is yellow.
  o.value_min = -10.0;
  o.value_max = -5.0;
  const Image clamped = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(clamped.at(left + 3, 150), colormap(1.0));
  EXPECT_DOUBLE_EQ(info.value_range->max, -5.0);
}

TEST(Render, PointNameIsWrittenBesideTheDot) {
  const Mesh m = plane(11);
  const int centre = 5 * 11 + 5;  // vertex at the origin
  RenderLayers layers;
  layers.points = {{centre, "mouth"}};
  RenderOptions o = small(400);
  RenderInfo info;
  const Image img = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 1);
  EXPECT_EQ(info.points_hidden, 0);
  EXPECT_EQ(img.at(200, 200), (Rgb{255, 64, 64}));  // the dot
  auto white_right_of_point = [](const Image& im) {
    int n = 0;
    for (int y = 185; y < 215; ++y)
      for (int x = 205; x < 300; ++x) n += im.at(x, y) == Rgb{255, 255, 255};
    return n;
  };
  EXPECT_GT(white_right_of_point(img), 30);
  o.draw_point_names = false;
  EXPECT_EQ(white_right_of_point(render_mesh(m, m.V, layers, o, nullptr)), 0);
}

TEST(Render, PointOnTheBackOfASphereIsHidden) {
  const Mesh m = sphere(24, 48);
  int front = 0, back = 0;
  for (int v = 0; v < m.num_vertices(); ++v) {
    if (m.V(v, 2) > m.V(front, 2)) front = v;
    if (m.V(v, 2) < m.V(back, 2)) back = v;
  }
  RenderOptions o = small(200);
  RenderInfo info;
  RenderLayers layers;
  layers.points = {{back, "back"}};
  Image img = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 0);
  EXPECT_EQ(info.points_hidden, 1);
  const Eigen::Vector2d at(100 + (m.V(back, 0)) * 90, 100 - m.V(back, 1) * 90);  // projected spot (5% margin)
  int red = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) red += img.at(x, y) == Rgb{255, 64, 64};
  EXPECT_EQ(red, 0);
  layers.points = {{front, "front"}};
  img = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 1);
  EXPECT_EQ(img.at(static_cast<int>(at.x()), static_cast<int>(at.y())), (Rgb{255, 64, 64}));
  // From behind the roles swap.
  Eigen::MatrixXd turned = m.V;
  turned.col(2) *= -1;
  turned.col(0) *= -1;
  layers.points = {{back, "back"}};
  render_mesh(m, turned, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 1);
}

TEST(Render, SilhouettePointsAreSeenButNotAFarRimBehindANearOne) {
  const Mesh ball = sphere(24, 48);
  int equator = 0;  // the +X point on the equator: seen edge-on from the front
  for (int v = 0; v < ball.num_vertices(); ++v)
    if (ball.V(v, 0) > ball.V(equator, 0)) equator = v;
  RenderInfo info;
  RenderLayers layers;
  layers.points = {{equator, "rim"}};
  render_mesh(ball, ball.V, layers, small(200), &info);
  EXPECT_EQ(info.points_drawn, 1);

  // Two equal squares, one behind the other: the far square's corner projects onto the near
  // square's corner, next to empty background, and must still count as hidden.
  const Mesh sq = plane(2);
  Eigen::MatrixXd V(8, 3);
  V.topRows(4) = sq.V;
  V.bottomRows(4) = sq.V;
  V.col(2).head(4).setConstant(1.0);
  V.col(2).tail(4).setConstant(-1.0);
  Eigen::MatrixXi F(4, 3);
  F.topRows(2) = sq.F;
  F.bottomRows(2) = sq.F.array() + 4;
  const Mesh two = mesh_from_triangles(V, F);
  layers.points = {{3, "near corner"}, {7, "far corner"}};
  render_mesh(two, two.V, layers, small(200), &info);
  EXPECT_EQ(info.points_drawn, 1);
  EXPECT_EQ(info.points_hidden, 1);
}

TEST(Render, RejectsMismatchedLayers) {
  const Mesh m = plane(4);
  RenderLayers layers;
  layers.labels = Eigen::VectorXi::Zero(3);
  EXPECT_THROW_MSG(render_mesh(m, m.V, layers, small(), nullptr), Error, "3 region labels", "16 vertices");
  layers = {};
  layers.values = Eigen::VectorXd::Zero(16);
  layers.values[2] = std::nan("");
  EXPECT_THROW_MSG(render_mesh(m, m.V, layers, small(), nullptr), Error, "NaN");
  layers = {};
  layers.points = {{16, "x"}};
  EXPECT_THROW_MSG(render_mesh(m, m.V, layers, small(), nullptr), Error, "vertex 16");
  EXPECT_THROW_MSG(render_mesh(m, Eigen::MatrixXd::Zero(5, 3), {}, small(), nullptr), Error, "5x3", "16x3");
  RenderOptions o = small();
  o.width = 0;
  EXPECT_THROW_MSG(render_mesh(m, m.V, {}, o, nullptr), Error, "0x200");
}

TEST(Render, PngIsWrittenAndReadsBack) {
  TempDir tmp;
  const Mesh m = sphere(16, 32);
  RenderLayers layers;
  layers.values = m.V.col(1);
  RenderOptions o = small(96);
  o.width = 120;
  o.title = "sphere";
  const Image img = render_mesh(m, m.V, layers, o, nullptr);
  const auto path = tmp / "sub" / "sphere.png";
  write_png(path, img);
  int w = 0, h = 0, comp = 0;
  unsigned char* data = stbi_load(path.string().c_str(), &w, &h, &comp, 3);
  ASSERT_NE(data, nullptr) << stbi_failure_reason();
  EXPECT_EQ(w, 120);
  EXPECT_EQ(h, 96);
  EXPECT_TRUE(std::equal(img.pixels.begin(), img.pixels.end(), data));
  stbi_image_free(data);
  // Only the PNG is left behind (the temporary file was renamed).
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(tmp / "sub")) ++files;
  EXPECT_EQ(files, 1);
  EXPECT_THROW(write_png(tmp / "empty.png", Image{}), Error);
}

TEST(Render, TextIsDrawnWithinItsMeasuredBox) {
  Image img(200, 60, {0, 0, 0});
  const auto [w, h] = text_size("Hello, face!", 2);
  EXPECT_GT(w, 100);
  EXPECT_GE(h, 14);
  draw_text(img, 10, 10, "Hello, face!\x01\xff", 2, {255, 255, 255}, false);  // odd bytes become '?'
  int minx = 1000, maxx = -1, miny = 1000, maxy = -1;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x)
      if (img.at(x, y) == Rgb{255, 255, 255})
        minx = std::min(minx, x), maxx = std::max(maxx, x), miny = std::min(miny, y), maxy = std::max(maxy, y);
  EXPECT_GE(minx, 10);
  EXPECT_GE(miny, 10);
  EXPECT_GT(maxx, 10 + w - 10);  // the two '?' go past the measured "Hello, face!"
  EXPECT_LE(maxy, 10 + h);
}

TEST(Render, JoinSideBySidePutsEachPictureAfterTheLastOnTheBackground) {
  const Rgb red{255, 0, 0}, green{0, 255, 0}, background{1, 2, 3}, white{255, 255, 255};
  JoinOptions o;
  o.background = background;
  o.caption_height = 7;
  const Image joined = join_side_by_side({Image(3, 2, red), Image(4, 5, green)}, {}, o);
  ASSERT_EQ(joined.width, 3 + 4);
  ASSERT_EQ(joined.height, 7 + 5);
  for (int y = 0; y < joined.height; ++y)
    for (int x = 0; x < joined.width; ++x) {
      // The strip on top, then the red picture at x 0..2 (2 rows, the background below it) and the
      // green one at x 3..6.
      const Rgb want = y < 7 ? background : x >= 3 ? green : y < 7 + 2 ? red : background;
      EXPECT_EQ(joined.at(x, y), want) << x << "," << y;
    }
  const Image plain = join_side_by_side({Image(2, 2, red)});
  EXPECT_EQ(plain.pixels, Image(2, 2, red).pixels);

  // Captions in white in the strip, each from the inset beside its own picture's left edge.
  JoinOptions c;
  c.caption_height = 28;
  const Image captioned = join_side_by_side({Image(60, 10), Image(60, 10)}, {"A", "B"}, c);
  ASSERT_EQ(captioned.height, 38);
  const int th = text_size("A", c.caption_scale)[1];
  int inside[2] = {0, 0};
  for (int y = 0; y < captioned.height; ++y)
    for (int x = 0; x < captioned.width; ++x) {
      if (captioned.at(x, y) != white) continue;
      const int k = x / 60, cx = x - 60 * k - c.caption_inset, cy = y - c.caption_inset;
      EXPECT_TRUE(cx >= 0 && cx < text_size(k ? "B" : "A", c.caption_scale)[0] && cy >= 0 && cy < th) << x << "," << y;
      ++inside[k];
    }
  EXPECT_GT(inside[0], 0);
  EXPECT_GT(inside[1], 0);
  EXPECT_THROW(join_side_by_side({}), Error);
  EXPECT_THROW(join_side_by_side({Image(2, 2)}, {"a", "b"}), Error);
}

// A mesh of about the face mesh's size at the CLI's default image size, with every layer.
TEST(Render, LargeMeshWithValuesAndLabels) {
  const Mesh m = sphere(120, 240);  // ~57k triangles, about the face mesh's count
  RenderLayers layers;
  layers.values = m.V.col(0);
  layers.labels = (m.V.col(1).array() * 4 + 4).cast<int>().cwiseMin(7).matrix();
  RenderInfo info;
  const Image img = render_mesh(m, m.V, layers, RenderOptions{}, &info);
  EXPECT_EQ(img.width, 1024);
  EXPECT_GT(info.pixels_covered, 1024 * 1024 / 10);
}

TEST(Render, IctFaceFrontAndLeftLookRight) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const Mesh m = read_mesh(data_path);
  ASSERT_EQ(m.num_vertices(), 26719);
  int nose = 0, back = 0;
  for (int v = 0; v < m.num_vertices(); ++v) {
    if (m.V(v, 2) > m.V(nose, 2)) nose = v;
    if (m.V(v, 2) < m.V(back, 2)) back = v;
  }
  RenderLayers layers;
  layers.points = {{nose, ""}, {back, ""}};
  RenderOptions o;  // 1024 x 1024
  RenderInfo info;
  const Image front = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 1);  // the nose tip, not the back of the head
  EXPECT_GT(info.pixels_covered, 1024 * 1024 / 5);
  auto red_centroid_x = [](const Image& img) {
    double sx = 0;
    int n = 0;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x)
        if (img.at(x, y) == Rgb{255, 64, 64}) sx += x, ++n;
    return n ? sx / n : -1.0;
  };
  EXPECT_NEAR(red_centroid_x(front), 512, 40);  // the nose is in the middle of the front view
  o.view = View::Left;
  const Image left = render_mesh(m, m.V, layers, o, &info);
  EXPECT_EQ(info.points_drawn, 2);  // nose tip and back of the head are both on the profile
  // Both dots: the nose far left, the back of the head far right, so the centroid stays central;
  // the nose alone must be on the left.
  layers.points = {{nose, ""}};
  const Image nose_left = render_mesh(m, m.V, layers, o, &info);
  EXPECT_LT(red_centroid_x(nose_left), 350);
  EXPECT_NE(left.at(512, 512), o.background);
}

TEST(Render, CommandLine) {
  if (!std::filesystem::exists(HANIMFACE_CLI)) GTEST_SKIP() << "CLI not built: " << HANIMFACE_CLI;
  TempDir tmp;
  const Mesh m = plane(5);
  write_obj(tmp / "plane.obj", m);
  const std::string mesh = (tmp / "plane.obj").string(), png = (tmp / "out.png").string();
  std::string values = "# x\n";
  for (int v = 0; v < m.num_vertices(); ++v) values += fmt::format("{}\n", m.V(v, 0) * 2);
  write_text(tmp / "values.txt", values);

  CliRun r = run_cli("render " + mesh + " -o " + png + " --values " + (tmp / "values.txt").string() +
                     " --width 300 --height 200 --view front --title hello");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("value range: -2 .. 2"), std::string::npos) << r.out;
  int w = 0, h = 0, comp = 0;
  unsigned char* data = stbi_load(png.c_str(), &w, &h, &comp, 3);
  ASSERT_NE(data, nullptr);
  EXPECT_EQ(w, 300);
  EXPECT_EQ(h, 200);
  stbi_image_free(data);

  write_text(tmp / "labels.json", R"({"labels": [0, 1], "regions": [{"name": "a"}, {"name": "b"}]})");
  r = run_cli("render " + mesh + " -o " + png + " --labels " + (tmp / "labels.json").string());
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("labels.json"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("2 labels for a mesh with 25 vertices"), std::string::npos) << r.out;

  r = run_cli("render " + mesh + " -o " + png + " --frame 0");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("--frame needs --anim"), std::string::npos) << r.out;
  r = run_cli("render " + mesh + " -o " + png + " --view sideways");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("front, left, right, top"), std::string::npos) << r.out;

  Animation anim;
  anim.rest = m.V;
  anim.frames.resize(2, 3 * m.num_vertices());
  for (int k = 0; k < 2; ++k) {
    Eigen::MatrixXd moved = m.V;
    moved.col(2).array() += 0.5 * k;
    anim.frame(k) = moved.cast<float>();
  }
  write_animation(tmp / "anim.pc2", anim);
  const std::string pc2 = (tmp / "anim.pc2").string();
  r = run_cli("render " + mesh + " -o " + png + " --anim " + pc2 + " --frame 2");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("--frame 2 is out of range"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0..1"), std::string::npos) << r.out;
  r = run_cli("render " + mesh + " -o " + png + " --anim " + pc2 + " --frame 1 --view left");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("frame 1"), std::string::npos) << r.out;
}
