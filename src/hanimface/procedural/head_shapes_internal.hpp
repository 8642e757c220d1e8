#pragma once
/// \file Internal to the procedural head (not part of the library's interface): the anatomy and the
/// vertex bookkeeping shared by the builder (head.cpp) and the expression shapes (head_shapes.cpp).

#include "hanimface/procedural/head.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace hanimface::head_detail {

using Vec3 = Eigen::Vector3d;
inline constexpr double kPi = std::numbers::pi;

inline double sq(double x) { return x * x; }
inline double clamp01(double x) { return std::clamp(x, 0.0, 1.0); }
inline double smoothstep(double e0, double e1, double x) {
  const double t = clamp01((x - e0) / (e1 - e0));
  return t * t * (3.0 - 2.0 * t);
}
// 1 up to `inner`, exactly 0 from `outer` on, C1 between: every expression is built from it, so the
// deltas are exactly zero outside the region an expression acts on.
inline double falloff(double t, double inner, double outer) { return 1.0 - smoothstep(inner, outer, t); }

// ---------------------------------------------------------------------------------------------------
// Anatomy, in cm. Paired features are given for the left side (+X) and mirrored.

inline const Vec3 kEyeCentre{3.2, 1.0, 6.9};
inline constexpr double kEyeRadius = 1.2;
inline constexpr double kCorneaBulge = 0.04;
inline constexpr double kLidRadius = 1.42;     // lids wrap the eyeball on this sphere
inline constexpr double kSocketRadius = 1.29;  // the conjunctival sac behind the lids
inline constexpr double kEyeHalfWidth = 1.3;
inline constexpr double kCanthalTilt = 0.012;  // rad: outer eye corners sit a little higher

inline constexpr double kMouthY = -6.0;
inline constexpr double kMouthHalfWidth = 2.4;
inline const Vec3 kCavityCentre{0.0, -6.1, 4.9};
inline const Vec3 kCavityRadii{3.0, 2.1, 3.5};
inline const Vec3 kJawHinge{0.0, -0.5, 0.3};
inline const Vec3 kJawGlide{0.0, -0.15, 0.45};  // the condyles slide forward as the jaw opens

inline const Vec3 kNostril{0.5, -3.4, 9.8};
inline constexpr double kNeckBottom = -12.5;

// Ear: centre in (y, z), half length along its tilted axis, half width, tilt back from vertical.
inline constexpr double kEarY = 0.2, kEarZ = -1.4, kEarA = 3.2, kEarB = 1.9, kEarTilt = 0.26;

inline Vec3 mirror_x(Vec3 p) {
  p.x() = -p.x();
  return p;
}

inline Vec3 direction(double theta, double phi) {
  return {std::sin(phi) * std::sin(theta), std::cos(phi), std::sin(phi) * std::cos(theta)};
}
inline double theta_of(const Vec3& p) { return std::atan2(p.x(), p.z()); }
inline double phi_of(const Vec3& p) { return std::acos(std::clamp(p.y() / p.norm(), -1.0, 1.0)); }

enum class Kind : std::uint8_t { Grid, EyeBag, MouthBag, NoseBag, Eyeball, TeethUpper, TeethLower, Tongue };

struct VInfo {
  Kind kind = Kind::Grid;
  int side = 0;            // +1 subject's left, -1 right, 0 middle
  int lip = 0;             // rim vertices and bag rings: +1 made from the upper margin, -1 the lower one
  int ring = 0;            // bags: 0 on the rim, growing inward
  int col = -1, row = -1;  // grid position
  int rim = -1;            // bags: the rim (grid) vertex the ring vertex was made from
  double theta = 0, phi = 0, psi = 0;
};

// A slit opening cut as one row of grid cells between rows j and j+1, opened by moving the
// neighbouring rows apart in phi.
struct Slit {
  int i0 = 0, n = 0, j = 0;  // first column, cells, upper margin row
  double theta_mid = 0, half = 0, phi_centre = 0;
  double h_max = 0, h_min = 0, radius = 1, tilt = 0;
  int out_sign = 1;  // which way of theta is outward (for the canthal tilt)
  int rows = 4;      // rows on each side that absorb the opening
  double spread = 0.5;
};

/// Grid column i wrapped into 0..nu-1.
inline int wrap_col(int i, int nu) { return ((i % nu) + nu) % nu; }

/// The built head as the expression shapes read it: the builder's vertices and their bookkeeping.
struct HeadGeometry {
  const HeadOptions& options;
  int nu, nv;  // grid columns; grid rows (row 0 and row nv are the poles)
  const std::vector<Vec3>& V;
  const std::vector<VInfo>& info;
  const Slit (&eye)[2];
  const Slit& mouth;
  const std::vector<int> (&upper_rim)[2];  // per eye, rim vertex per window column (upper margin)
  const std::vector<int> (&lower_rim)[2];
  int skin_end;  // vertices 0..skin_end-1 are the skin: the grid and the bags

  int col(int i) const { return wrap_col(i, nu); }
};

/// head.shapes.names and head.shapes.deltas, the expressions, on the landmarks already in `head`.
void build_shapes(const HeadGeometry& g, ProceduralHead& head);

}  // namespace hanimface::head_detail
