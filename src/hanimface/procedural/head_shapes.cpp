// The procedural head's expressions: analytic deltas on the vertices head.cpp builds.
#include "hanimface/procedural/head_shapes_internal.hpp"

#include <string>

namespace hanimface::head_detail {

namespace {

void put(MatrixXfR& deltas, int s, int v, const Vec3& d) {
  for (int c = 0; c < 3; ++c) deltas(s, 3 * v + c) = static_cast<float>(d[c]);
}

double jaw_weight(const HeadGeometry& g, int v) {
  const VInfo& vi = g.info[v];
  switch (vi.kind) {
    case Kind::TeethLower:
      return 1.0;
    case Kind::Tongue:
      return smoothstep(1.8, 4.5, g.V[v].z());
    case Kind::MouthBag: {
      if (vi.rim < 0) return 0.0;  // the apex at the throat stays
      const double lower = vi.ring <= 0 ? (vi.lip < 0 ? 1.0 : 0.0) : smoothstep(0.15, -0.35, std::sin(vi.psi));
      return lower * smoothstep(1.8, 4.5, g.V[v].z());
    }
    case Kind::Grid:
      break;
    default:
      return 0.0;
  }
  if (vi.row <= 0 || vi.row >= g.nv) return 0.0;
  const double at = std::abs(vi.theta);
  const double theta_c = g.mouth.half, theta_h = 1.52;
  const double phi_h = phi_of(Vec3(6.0, kJawHinge.y() - 1.0, kJawHinge.z()));  // stay below the joint
  double w;
  const int i = vi.col > g.nu / 2 ? vi.col - g.nu : vi.col;
  if (std::abs(i) <= g.mouth.n / 2 && std::abs(vi.phi - g.mouth.phi_centre) < 0.5) {
    w = vi.row > g.mouth.j ? 1.0 : 0.0;  // the lips split exactly at the mouth opening
  } else {
    const double s = smoothstep(theta_c, theta_h, at);
    const double line = g.mouth.phi_centre + (phi_h - g.mouth.phi_centre) * s;
    const double band = 0.001 + 0.18 * s;
    w = smoothstep(-band, band, vi.phi - line);
  }
  // Under the chin the skin goes with the jaw down to the throat; the neck and the back stay.
  const double neck0 = 2.62 - 0.44 * smoothstep(0.3, 1.4, at);
  w *= falloff(vi.phi, neck0, neck0 + 0.21);
  w *= falloff(at, theta_h - 0.1, theta_h + 0.35);
  return w;
}

// jawOpen: rotation about the hinge axis through both jaw joints, with the forward glide.
void jaw_open(const HeadGeometry& g, MatrixXfR& deltas) {
  const int n = static_cast<int>(g.V.size());
  const double angle = g.options.jaw_open_degrees * kPi / 180.0;
  for (int v = 0; v < n; ++v) {
    const double w = jaw_weight(g, v);
    if (w <= 0.0) continue;
    const double a = w * angle;
    const Vec3 r = g.V[v] - kJawHinge;
    const Vec3 rotated(r.x(), r.y() * std::cos(a) - r.z() * std::sin(a), r.y() * std::sin(a) + r.z() * std::cos(a));
    put(deltas, 0, v, kJawHinge + rotated + w * kJawGlide - g.V[v]);
  }
}

// Mouth corners pulled up and back, the cheek lifted with them.
void smiles(const HeadGeometry& g, const Vec3& cheilion, MatrixXfR& deltas) {
  for (int e = 0; e < 2; ++e) {
    const int sgn = e == 0 ? 1 : -1;
    const Vec3 corner = e == 0 ? cheilion : mirror_x(cheilion);
    const Vec3 cheek(sgn * 3.6, -3.4, 7.4);
    for (int v = 0; v < g.skin_end; ++v) {
      if (g.info[v].kind != Kind::Grid && g.info[v].kind != Kind::MouthBag) continue;
      const Vec3& p = g.V[v];
      const double w1 = sq(falloff((p - corner).norm(), 0.0, 2.6));
      const double w2 = falloff((p - cheek).norm(), 0.4, 2.2);
      if (w1 <= 0 && w2 <= 0) continue;
      put(deltas, 1 + e, v, w1 * Vec3(sgn * 0.45, 0.55, -0.35) + w2 * Vec3(sgn * 0.08, 0.3, 0.18));
    }
  }
}

// Pucker: lips pushed forward and gathered toward the middle.
void pucker(const HeadGeometry& g, MatrixXfR& deltas) {
  for (int v = 0; v < g.skin_end; ++v) {
    if (g.info[v].kind != Kind::Grid && g.info[v].kind != Kind::MouthBag) continue;
    const Vec3& p = g.V[v];
    const double t = std::sqrt(sq(p.x() / 3.2) + sq((p.y() - kMouthY) / 1.9) + sq((p.z() - 9.3) / 2.5));
    const double w = falloff(t, 0.55, 1.0);
    if (w <= 0) continue;
    put(deltas, 3, v, w * Vec3(-0.55 * std::clamp(p.x() / kMouthHalfWidth, -1.0, 1.0), 0.0, 0.6));
  }
}

// Cheek puff: the cheek blown out from inside the mouth.
void cheek_puffs(const HeadGeometry& g, MatrixXfR& deltas) {
  for (int e = 0; e < 2; ++e) {
    const int sgn = e == 0 ? 1 : -1;
    const Vec3 centre(sgn * 4.0, -4.8, 6.0), source(sgn * 1.0, -5.0, 4.2);
    for (int v = 0; v < g.skin_end; ++v) {
      if (g.info[v].kind != Kind::Grid && g.info[v].kind != Kind::MouthBag) continue;
      const Vec3& p = g.V[v];
      const double w = falloff((p - centre).norm(), 0.8, 2.8);
      if (w <= 0) continue;
      put(deltas, 4 + e, v, w * 0.8 * (p - source).normalized());
    }
  }
}

// Brows: the skin above the eyes slides up the forehead. The support stops above the lid margins.
void brows(const HeadGeometry& g, MatrixXfR& deltas) {
  auto brow_weight = [](const Vec3& p, const Vec3& c, double rx, double up, double down, double rz) {
    const double ry = p.y() > c.y() ? up : down;
    const double t = std::sqrt(sq((p.x() - c.x()) / rx) + sq((p.y() - c.y()) / ry) + sq((p.z() - c.z()) / rz));
    return falloff(t, 0.35, 1.0);
  };
  for (int v = 0; v < g.skin_end; ++v) {
    if (g.info[v].kind != Kind::Grid) continue;
    const Vec3& p = g.V[v];
    const double wl = brow_weight(p, Vec3(1.3, 2.9, 8.6), 1.6, 2.5, 1.1, 2.5);
    const double wr = brow_weight(p, Vec3(-1.3, 2.9, 8.6), 1.6, 2.5, 1.1, 2.5);
    const double inner = 1.0 - (1.0 - wl) * (1.0 - wr);
    if (inner > 0) put(deltas, 6, v, inner * Vec3(0, 0.5, -0.05));
    for (int e = 0; e < 2; ++e) {
      const double w = brow_weight(p, Vec3((e == 0 ? 1 : -1) * 3.1, 3.0, 8.0), 2.6, 3.0, 1.3, 3.0);
      if (w > 0) put(deltas, 7 + e, v, w * Vec3(0, 0.55, -0.08));
    }
  }
}

// Blinks: the upper lid rotates about the eyeball centre down onto the lower lid, which rises a
// little; the eyeballs stay. Per column, the angle closes that column's opening.
void blinks(const HeadGeometry& g, MatrixXfR& deltas) {
  for (int e = 0; e < 2; ++e) {
    const Slit& s = g.eye[e];
    const Vec3 c = e == 0 ? kEyeCentre : mirror_x(kEyeCentre);
    auto elevation = [&](int v) { return std::atan2(g.V[v].y() - c.y(), g.V[v].z() - c.z()); };
    const int ncols = static_cast<int>(g.upper_rim[e].size());
    std::vector<double> gap(ncols);
    for (int k = 0; k < ncols; ++k) gap[k] = elevation(g.upper_rim[e][k]) - elevation(g.lower_rim[e][k]);
    auto column_of = [&](int grid_col) {
      const int k = ((grid_col - g.col(s.i0)) % g.nu + g.nu) % g.nu;
      return k < ncols ? k : -1;
    };
    auto rotate = [&](int v, double a) {
      const Vec3 r = g.V[v] - c;
      const Vec3 q(r.x(), r.y() * std::cos(a) - r.z() * std::sin(a), r.y() * std::sin(a) + r.z() * std::cos(a));
      return Vec3(c + q - g.V[v]);
    };
    for (int v = 0; v < g.skin_end; ++v) {
      const VInfo& vi = g.info[v];
      int k = -1;
      double w = 0;
      bool upper = true;
      if (vi.kind == Kind::Grid && vi.row > 0 && vi.row < g.nv) {
        k = column_of(vi.col);
        if (k < 0) continue;
        upper = vi.row <= s.j;
        const int margin = upper ? g.upper_rim[e][k] : g.lower_rim[e][k];
        const double dist = std::abs(vi.phi - g.info[margin].phi);
        w = upper ? falloff(dist, 0.0, 0.13) : falloff(dist, 0.0, 0.06);
      } else if (vi.kind == Kind::EyeBag && vi.side == (e == 0 ? 1 : -1) && vi.rim >= 0) {
        k = column_of(g.info[vi.rim].col);
        if (k < 0) continue;
        upper = vi.lip > 0;
        w = falloff(vi.ring - 1.0, 0.0, 3.0);
      } else {
        continue;
      }
      if (w <= 0) continue;
      const double a = upper ? 0.86 * gap[k] * w : -0.12 * gap[k] * w;  // positive turns down
      put(deltas, 9 + e, v, rotate(v, a));
    }
  }
}

}  // namespace

void build_shapes(const HeadGeometry& g, ProceduralHead& head) {
  const int n = static_cast<int>(g.V.size());
  const std::vector<std::string> names{"jawOpen",     "mouthSmile_L", "mouthSmile_R", "mouthPucker", "cheekPuff_L", "cheekPuff_R",
                                       "browInnerUp", "browRaise_L",  "browRaise_R",  "eyeBlink_L",  "eyeBlink_R"};
  BlendshapeSet& set = head.shapes;
  set.names = names;
  set.deltas = MatrixXfR::Zero(static_cast<Eigen::Index>(names.size()), 3 * static_cast<Eigen::Index>(n));
  jaw_open(g, set.deltas);
  smiles(g, g.V[head.landmark("l_cheilion")], set.deltas);
  pucker(g, set.deltas);
  cheek_puffs(g, set.deltas);
  brows(g, set.deltas);
  blinks(g, set.deltas);
}

}  // namespace hanimface::head_detail
