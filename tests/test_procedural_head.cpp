#include "hanimface/procedural/head.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/topology.hpp"

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <set>
#include <string>
#include <vector>

using namespace hanimface;

namespace {

const ProceduralHead& head() {
  static const ProceduralHead h = make_procedural_head();
  return h;
}

Eigen::Vector3d delta(const ProceduralHead& h, int shape, int v) {
  return {h.shapes.deltas(shape, 3 * v), h.shapes.deltas(shape, 3 * v + 1), h.shapes.deltas(shape, 3 * v + 2)};
}

Eigen::Vector3d pos(const ProceduralHead& h, int v) { return h.shapes.neutral.V.row(v).transpose(); }

int shape(const ProceduralHead& h, const std::string& name) {
  const int s = h.shapes.find(name);
  EXPECT_GE(s, 0) << name;
  return s;
}

// Ray parity along +Z against the skin's triangles: is p inside the flesh of the head?
bool inside_skin(const ProceduralHead& h, Eigen::Vector3d p) {
  const Mesh& m = h.shapes.neutral;
  const int skin_end = h.part("skin")->vertex_count;
  p += Eigen::Vector3d(1.234e-5, 2.345e-5, 0.0);  // off any edge
  int crossings = 0;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    if (m.F(f, 0) >= skin_end) continue;
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    if (std::max({a.x(), b.x(), c.x()}) < p.x() || std::min({a.x(), b.x(), c.x()}) > p.x()) continue;
    if (std::max({a.y(), b.y(), c.y()}) < p.y() || std::min({a.y(), b.y(), c.y()}) > p.y()) continue;
    auto edge = [&](const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
      return (v.x() - u.x()) * (p.y() - u.y()) - (v.y() - u.y()) * (p.x() - u.x());
    };
    const double d1 = edge(a, b), d2 = edge(b, c), d3 = edge(c, a);
    if (!((d1 > 0 && d2 > 0 && d3 > 0) || (d1 < 0 && d2 < 0 && d3 < 0))) continue;
    const Eigen::Vector3d n = (b - a).cross(c - a);
    const double z = a.z() - (n.x() * (p.x() - a.x()) + n.y() * (p.y() - a.y())) / n.z();
    if (z > p.z()) ++crossings;
  }
  return crossings % 2 == 1;
}

}  // namespace

TEST(ProceduralHead, SizeLikeThePaperModel) {
  const Mesh& m = head().shapes.neutral;
  EXPECT_GE(m.num_vertices(), 20000);
  EXPECT_LE(m.num_vertices(), 26000);
  EXPECT_GE(m.num_triangles(), 40000);
  EXPECT_LE(m.num_triangles(), 52000);
  EXPECT_EQ(m.poly_part.size(), static_cast<size_t>(m.num_polygons()));
  const BoundingBox b = bounding_box(m.V);
  EXPECT_NEAR(b.max.y() - b.min.y(), 23.5, 1.5);  // crown to neck stump
  EXPECT_NEAR(b.max.x() - b.min.x(), 16.0, 2.0);  // including the ears
  EXPECT_GT(b.max.z(), 10.0);                     // the nose points to +Z
  EXPECT_LT(b.min.z(), -9.0);
  EXPECT_LT(std::abs(0.5 * (b.max.y() + b.min.y())), 1.5);  // origin near the centre
}

TEST(ProceduralHead, ClosedManifoldOutward) {
  const ProceduralHead& h = head();
  const Mesh& m = h.shapes.neutral;
  EXPECT_TRUE(boundary_loops(m.F, m.num_vertices()).empty());
  // Every directed edge once and its reverse once: closed, manifold, consistently oriented.
  std::map<std::pair<int, int>, int> directed;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) ++directed[{m.F(f, k), m.F(f, (k + 1) % 3)}];
  int bad = 0;
  for (const auto& [e, count] : directed) {
    auto rev = directed.find({e.second, e.first});
    if (count != 1 || rev == directed.end() || rev->second != 1) ++bad;
  }
  EXPECT_EQ(bad, 0);
  // Outward: every part encloses a positive volume.
  for (const HeadPart& p : h.parts) {
    double volume = 0;
    for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
      if (m.F(f, 0) < p.first_vertex || m.F(f, 0) >= p.first_vertex + p.vertex_count) continue;
      const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
      volume += a.dot(b.cross(c)) / 6.0;
    }
    EXPECT_GT(volume, 0.0) << p.name;
  }
}

TEST(ProceduralHead, NoDegenerateTrianglesNoNaN) {
  const Mesh& m = head().shapes.neutral;
  EXPECT_TRUE(m.V.allFinite());
  int degenerate = 0;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    if (!(0.5 * (b - a).cross(c - a).norm() > 1e-7)) ++degenerate;
  }
  EXPECT_EQ(degenerate, 0);
  EXPECT_TRUE(head().shapes.deltas.allFinite());
}

TEST(ProceduralHead, ComponentsAndParts) {
  const ProceduralHead& h = head();
  const Mesh& m = h.shapes.neutral;
  const Components c = connected_components(vertex_adjacency(m));
  // skin, two eyeballs, one tongue, and each tooth a closed block of its own
  const HeadPart* upper = h.part("teeth_upper");
  const HeadPart* lower = h.part("teeth_lower");
  ASSERT_TRUE(upper && lower);
  std::set<int> upper_labels, lower_labels;
  for (int v = upper->first_vertex; v < upper->first_vertex + upper->vertex_count; ++v) upper_labels.insert(c.label[v]);
  for (int v = lower->first_vertex; v < lower->first_vertex + lower->vertex_count; ++v) lower_labels.insert(c.label[v]);
  EXPECT_GE(upper_labels.size(), 10u);
  EXPECT_EQ(upper_labels.size(), lower_labels.size());
  EXPECT_EQ(c.count(), 4 + static_cast<int>(upper_labels.size() + lower_labels.size()));
  for (const char* name : {"skin", "eyeball_left", "eyeball_right", "tongue"}) {
    const HeadPart* p = h.part(name);
    ASSERT_TRUE(p) << name;
    std::set<int> labels;
    for (int v = p->first_vertex; v < p->first_vertex + p->vertex_count; ++v) labels.insert(c.label[v]);
    EXPECT_EQ(labels.size(), 1u) << name << " must be one connected piece";
  }
  // Parts are contiguous, in order, and cover every vertex; polygons name their part.
  int next = 0;
  for (const HeadPart& p : h.parts) {
    EXPECT_EQ(p.first_vertex, next) << p.name;
    EXPECT_GT(p.vertex_count, 0) << p.name;
    next = p.first_vertex + p.vertex_count;
  }
  EXPECT_EQ(next, m.num_vertices());
  for (int poly = 0; poly < m.num_polygons(); ++poly) {
    const PolygonPart& pp = m.parts[m.poly_part[poly]];
    const HeadPart* p = h.part(pp.group);
    ASSERT_TRUE(p) << pp.group;
    EXPECT_EQ(pp.object, "head");
    for (int v : m.polygon(poly)) {
      ASSERT_GE(v, p->first_vertex);
      ASSERT_LT(v, p->first_vertex + p->vertex_count);
    }
  }
  EXPECT_GT(h.part("skin")->vertex_count, 18000);
}

TEST(ProceduralHead, InnerPartsSitInTheirCavities) {
  // Eyeballs, teeth and tongue lie in the socket and mouth pockets, outside the flesh, while the
  // head's centre is inside it.
  const ProceduralHead& h = head();
  EXPECT_TRUE(inside_skin(h, Eigen::Vector3d(0, 0, 0)));
  EXPECT_FALSE(inside_skin(h, Eigen::Vector3d(0, 0, 12)));
  int inside = 0, checked = 0;
  for (const char* name : {"eyeball_left", "eyeball_right", "teeth_upper", "teeth_lower", "tongue"}) {
    const HeadPart* p = h.part(name);
    for (int v = p->first_vertex; v < p->first_vertex + p->vertex_count; v += 3, ++checked)
      if (inside_skin(h, pos(h, v))) ++inside;
  }
  EXPECT_GT(checked, 500);
  EXPECT_EQ(inside, 0);
}

TEST(ProceduralHead, Landmarks) {
  const ProceduralHead& h = head();
  const HeadPart* skin = h.part("skin");
  for (const char* name : {"pronasale", "sellion", "glabella", "forehead", "subnasale", "labiale_superius", "labiale_inferius",
                           "stomion", "gnathion", "menton", "pogonion"}) {
    const int v = h.landmark(name);
    ASSERT_GE(v, 0) << name;
    ASSERT_LT(v, skin->vertex_count) << name;
    EXPECT_NEAR(pos(h, v).x(), 0.0, 1e-9) << name << " is on the midline";
  }
  for (const char* base : {"exocanthion", "endocanthion", "cheilion", "tragion", "cheek", "palpebrale_superius",
                           "palpebrale_inferius", "alare", "gonion"}) {
    const int l = h.landmark(std::string("l_") + base), r = h.landmark(std::string("r_") + base);
    ASSERT_GE(l, 0) << base;
    ASSERT_GE(r, 0) << base;
    EXPECT_LT(l, skin->vertex_count);
    EXPECT_GT(pos(h, l).x(), 0.5) << base << ": l_ is the subject's left, +X";
    EXPECT_LT(pos(h, r).x(), -0.5) << base;
    EXPECT_NEAR(pos(h, l).x(), -pos(h, r).x(), 1e-9) << base << " is mirror symmetric";
    EXPECT_NEAR(pos(h, l).y(), pos(h, r).y(), 1e-9) << base;
  }
  const HeadPart* eye_l = h.part("eyeball_left");
  const int front = h.landmark("l_eyeball_front");
  EXPECT_GE(front, eye_l->first_vertex);
  EXPECT_LT(front, eye_l->first_vertex + eye_l->vertex_count);
  // Anatomical order along the profile and across the face.
  auto P = [&](const char* n) { return pos(h, h.landmark(n)); };
  EXPECT_GT(P("pronasale").z(), P("labiale_superius").z());
  EXPECT_GT(P("glabella").y(), P("sellion").y());
  EXPECT_GT(P("sellion").y(), P("pronasale").y());
  EXPECT_GT(P("pronasale").y(), P("subnasale").y());
  EXPECT_GT(P("subnasale").y(), P("labiale_superius").y());
  EXPECT_GT(P("labiale_superius").y(), P("labiale_inferius").y());
  EXPECT_GT(P("labiale_inferius").y(), P("gnathion").y());
  EXPECT_GT(P("forehead").y(), P("glabella").y());
  EXPECT_GT(P("l_exocanthion").x(), P("l_endocanthion").x());
  EXPECT_GT(P("l_tragion").x(), 6.0);
  EXPECT_GT(P("l_palpebrale_superius").y() - P("l_palpebrale_inferius").y(), 0.6);
}

TEST(ProceduralHead, ExpressionNames) {
  const ProceduralHead& h = head();
  for (const char* name : {"jawOpen", "mouthSmile_L", "mouthSmile_R", "mouthPucker", "cheekPuff_L", "cheekPuff_R", "browInnerUp",
                           "browRaise_L", "browRaise_R", "eyeBlink_L", "eyeBlink_R"})
    EXPECT_GE(h.shapes.find(name), 0) << name;
  EXPECT_EQ(h.shapes.deltas.rows(), h.shapes.num_shapes());
  EXPECT_EQ(h.shapes.deltas.cols(), 3 * h.shapes.neutral.num_vertices());
  for (int s = 0; s < h.shapes.num_shapes(); ++s) {
    double largest = 0;
    for (int v = 0; v < h.shapes.neutral.num_vertices(); ++v) largest = std::max(largest, delta(h, s, v).norm());
    EXPECT_GT(largest, 0.3) << h.shapes.names[s];
    EXPECT_LT(largest, 4.0) << h.shapes.names[s];
  }
}

TEST(ProceduralHead, ExpressionsAreLocal) {
  const ProceduralHead& h = head();
  const int nv = h.shapes.neutral.num_vertices();
  // Shape, and the region where it must leave every vertex exactly still.
  const std::vector<std::pair<std::string, std::function<bool(const Eigen::Vector3d&)>>> rules{
      {"eyeBlink_L", [](const Eigen::Vector3d& p) { return p.x() < 0.3 || p.y() < -1.5 || p.y() > 4.0; }},
      {"eyeBlink_R", [](const Eigen::Vector3d& p) { return p.x() > -0.3 || p.y() < -1.5 || p.y() > 4.0; }},
      {"mouthSmile_L", [](const Eigen::Vector3d& p) { return p.x() < -0.5 || p.y() > 0.0; }},
      {"mouthSmile_R", [](const Eigen::Vector3d& p) { return p.x() > 0.5 || p.y() > 0.0; }},
      {"cheekPuff_L", [](const Eigen::Vector3d& p) { return p.x() < 0.5 || p.y() > 0.0; }},
      {"cheekPuff_R", [](const Eigen::Vector3d& p) { return p.x() > -0.5 || p.y() > 0.0; }},
      {"browRaise_L", [](const Eigen::Vector3d& p) { return p.x() < -0.5 || p.y() < 0.5; }},
      {"browRaise_R", [](const Eigen::Vector3d& p) { return p.x() > 0.5 || p.y() < 0.5; }},
      {"browInnerUp", [](const Eigen::Vector3d& p) { return p.y() < 0.5 || std::abs(p.x()) > 3.5; }},
      {"mouthPucker", [](const Eigen::Vector3d& p) { return p.y() > -3.0 || p.y() < -9.0; }},
      {"jawOpen", [](const Eigen::Vector3d& p) { return p.y() > 0.5 || p.z() < -4.0; }},
  };
  for (const auto& [name, still] : rules) {
    const int s = shape(h, name);
    int moved = 0;
    for (int v = 0; v < nv; ++v)
      if (still(pos(h, v)) && delta(h, s, v).squaredNorm() > 0.0) ++moved;
    EXPECT_EQ(moved, 0) << name << " moves vertices outside its region";
  }
  // Nothing moves the back of the head, the eyeballs or the upper teeth.
  for (int s = 0; s < h.shapes.num_shapes(); ++s) {
    int moved = 0;
    for (int v = 0; v < nv; ++v)
      if (pos(h, v).z() < -4.0 && delta(h, s, v).squaredNorm() > 0.0) ++moved;
    for (const char* part : {"eyeball_left", "eyeball_right", "teeth_upper"}) {
      const HeadPart* p = h.part(part);
      for (int v = p->first_vertex; v < p->first_vertex + p->vertex_count; ++v)
        if (delta(h, s, v).squaredNorm() > 0.0) ++moved;
    }
    EXPECT_EQ(moved, 0) << h.shapes.names[s];
  }
}

TEST(ProceduralHead, JawOpenOpensTheMouth) {
  const ProceduralHead& h = head();
  const int s = shape(h, "jawOpen");
  const Eigen::Vector3d chin = delta(h, s, h.landmark("gnathion"));
  EXPECT_LT(chin.y(), -1.5);
  EXPECT_EQ(delta(h, s, h.landmark("forehead")).norm(), 0.0);
  EXPECT_EQ(delta(h, s, h.landmark("glabella")).norm(), 0.0);
  EXPECT_EQ(delta(h, s, h.landmark("pronasale")).norm(), 0.0);
  EXPECT_EQ(delta(h, s, h.landmark("labiale_superius")).norm(), 0.0);
  const double rest = pos(h, h.landmark("labiale_superius")).y() - pos(h, h.landmark("labiale_inferius")).y();
  const double open = rest - delta(h, s, h.landmark("labiale_inferius")).y();
  EXPECT_GT(open, rest + 1.5);
  // The lower teeth go with the jaw as one rigid piece: distances between their vertices are kept.
  const HeadPart* lower = h.part("teeth_lower");
  const int a = lower->first_vertex, b = lower->first_vertex + lower->vertex_count - 1;
  EXPECT_LT(delta(h, s, a).y(), -0.5);
  const double before = (pos(h, a) - pos(h, b)).norm();
  const double after = (pos(h, a) + delta(h, s, a) - pos(h, b) - delta(h, s, b)).norm();
  EXPECT_NEAR(before, after, 1e-3);
}

TEST(ProceduralHead, BlinkClosesTheEye) {
  const ProceduralHead& h = head();
  for (const char* side : {"l_", "r_"}) {
    const int s = shape(h, std::string("eyeBlink_") + (side[0] == 'l' ? "L" : "R"));
    const int up = h.landmark(std::string(side) + "palpebrale_superius");
    const int lo = h.landmark(std::string(side) + "palpebrale_inferius");
    const double rest = (pos(h, up) - pos(h, lo)).norm();
    const double closed = (pos(h, up) + delta(h, s, up) - pos(h, lo) - delta(h, s, lo)).norm();
    EXPECT_GT(rest, 0.6) << side;
    EXPECT_LT(closed, 0.15) << side;
    EXPECT_LT(delta(h, s, up).y(), -0.5) << side << ": the upper lid comes down";
    // The closing lid slides over the eyeball: it stays outside the eyeball's sphere.
    const HeadPart* eye = h.part(side[0] == 'l' ? "eyeball_left" : "eyeball_right");
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (int v = eye->first_vertex; v < eye->first_vertex + eye->vertex_count; ++v) centre += pos(h, v);
    centre /= eye->vertex_count;
    const double radius = (pos(h, h.landmark(std::string(side) + "eyeball_front")) - centre).norm();
    EXPECT_GT((pos(h, up) + delta(h, s, up) - centre).norm(), radius);
  }
}

TEST(ProceduralHead, Deterministic) {
  const ProceduralHead a = make_procedural_head();
  const ProceduralHead& b = head();
  EXPECT_EQ(a.shapes.neutral.V, b.shapes.neutral.V);
  EXPECT_EQ(a.shapes.neutral.F, b.shapes.neutral.F);
  EXPECT_EQ(a.shapes.deltas, b.shapes.deltas);
  EXPECT_EQ(a.shapes.names, b.shapes.names);
  EXPECT_EQ(a.landmarks, b.landmarks);
  EXPECT_EQ(position_hash(a.shapes.neutral.V), position_hash(b.shapes.neutral.V));
}

TEST(ProceduralHead, OptionsScaleAndValidate) {
  HeadOptions small;
  small.resolution = 48;
  small.colors = false;
  const ProceduralHead h = make_procedural_head(small);
  const Mesh& m = h.shapes.neutral;
  EXPECT_LT(m.num_vertices(), 8000);
  EXPECT_TRUE(boundary_loops(m.F, m.num_vertices()).empty());
  EXPECT_EQ(m.C.rows(), 0);
  EXPECT_EQ(head().shapes.neutral.C.rows(), head().shapes.neutral.num_vertices());
  HeadOptions bad;
  bad.resolution = 10;
  EXPECT_THROW(make_procedural_head(bad), Error);
  bad = HeadOptions{};
  bad.lip_gap = 0.0;
  EXPECT_THROW(make_procedural_head(bad), Error);
}

// Another identity: the proportions change as asked, the mesh stays the same mesh (no triangle
// turns over), and each shape is the default's bent by the same map (jawOpen's chin drop grows with
// the jaw).
TEST(ProceduralHead, IdentityOptionsChangeTheProportionsAndBendTheShapesWithThem) {
  HeadOptions o;
  o.resolution = 48;
  const ProceduralHead a = make_procedural_head(o);
  HeadOptions io = o;
  io.jaw_length = 1.25;
  io.eye_spacing = 1.15;
  io.face_width = 1.1;
  const ProceduralHead b = make_procedural_head(io);
  const Mesh &ma = a.shapes.neutral, &mb = b.shapes.neutral;
  ASSERT_EQ(ma.num_vertices(), mb.num_vertices());
  ASSERT_EQ(ma.F, mb.F);
  const auto p = [](const ProceduralHead& h, const char* name) -> Eigen::Vector3d {
    return h.shapes.neutral.V.row(h.landmark(name)).transpose();
  };
  const double jaw_a = p(a, "stomion").y() - p(a, "menton").y(), jaw_b = p(b, "stomion").y() - p(b, "menton").y();
  EXPECT_NEAR(jaw_b / jaw_a, 1.25, 0.05);
  const double eyes_a = (p(a, "l_eyeball_front") - p(a, "r_eyeball_front")).norm();
  const double eyes_b = (p(b, "l_eyeball_front") - p(b, "r_eyeball_front")).norm();
  EXPECT_GT(eyes_b / eyes_a, 1.15);
  EXPECT_LT(eyes_b / eyes_a, 1.3);
  // The crown is the default's (its x is 0, and it is far above the mouth and the eyes).
  EXPECT_NEAR((p(a, "vertex") - p(b, "vertex")).norm(), 0.0, 1e-6);
  int flipped = 0;
  for (Eigen::Index f = 0; f < ma.F.rows(); ++f) {
    const auto normal = [&](const Mesh& m) {
      const Eigen::Vector3d x = m.V.row(m.F(f, 0)), y = m.V.row(m.F(f, 1)), z = m.V.row(m.F(f, 2));
      return Eigen::Vector3d((y - x).cross(z - x));
    };
    if (normal(ma).dot(normal(mb)) <= 0.0) ++flipped;
  }
  EXPECT_EQ(flipped, 0);
  const int ja = a.shapes.find("jawOpen"), jb = b.shapes.find("jawOpen");
  const int chin = a.landmark("menton");
  const double drop_a = -a.shapes.deltas(ja, 3 * chin + 1), drop_b = -b.shapes.deltas(jb, 3 * chin + 1);
  EXPECT_GT(drop_a, 0.5);
  EXPECT_NEAR(drop_b / drop_a, 1.25, 0.1);
  HeadOptions bad = o;
  bad.nose_size = 2.0;
  EXPECT_THROW(make_procedural_head(bad), Error);
}

TEST(ProceduralHead, Curves) {
  const ProceduralHead& h = head();
  const WeightCurves c = procedural_head_curves(h, 120, 30.0);
  EXPECT_EQ(c.names, h.shapes.names);
  ASSERT_EQ(c.W.rows(), 120);
  ASSERT_EQ(c.W.cols(), h.shapes.num_shapes());
  ASSERT_EQ(c.times.size(), 120u);
  EXPECT_DOUBLE_EQ(c.times[0], 0.0);
  EXPECT_DOUBLE_EQ(c.times[119], 119.0 / 30.0);
  EXPECT_DOUBLE_EQ(c.fps, 30.0);
  EXPECT_GE(c.W.minCoeff(), 0.0f);
  EXPECT_LE(c.W.maxCoeff(), 1.0f);
  for (int s = 0; s < c.W.cols(); ++s) EXPECT_GT(c.W.col(s).maxCoeff(), 0.3f) << c.names[s];
  // Smooth: no jumps between frames (a blink takes about a third of a second, the fastest change).
  EXPECT_LT((c.W.bottomRows(119) - c.W.topRows(119)).cwiseAbs().maxCoeff(), 0.35f);
  // Several shapes at once, and left and right at different times.
  int most = 0;
  for (int k = 0; k < 120; ++k) most = std::max(most, static_cast<int>((c.W.row(k).array() > 0.1f).count()));
  EXPECT_GE(most, 3);
  Eigen::Index kl, kr;
  c.W.col(h.shapes.find("eyeBlink_L")).maxCoeff(&kl);
  c.W.col(h.shapes.find("eyeBlink_R")).maxCoeff(&kr);
  EXPECT_NE(kl, kr);
  c.W.col(h.shapes.find("mouthSmile_L")).maxCoeff(&kl);
  c.W.col(h.shapes.find("mouthSmile_R")).maxCoeff(&kr);
  EXPECT_NE(kl, kr);
  const Animation anim = evaluate_blendshapes(h.shapes, c);
  EXPECT_EQ(anim.num_frames(), 120);
  EXPECT_TRUE(anim.frames.allFinite());
  EXPECT_EQ(procedural_head_curves(h, 1, 24.0).W.rows(), 1);
  EXPECT_THROW(procedural_head_curves(h, 0, 30.0), Error);
  EXPECT_THROW(procedural_head_curves(h, 10, 0.0), Error);
}
