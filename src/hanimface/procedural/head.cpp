#include "hanimface/procedural/head.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/procedural/head_shapes_internal.hpp"

#include <Eigen/Geometry>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>

namespace hanimface {

int ProceduralHead::landmark(const std::string& name) const {
  for (const auto& [n, v] : landmarks)
    if (n == name) return v;
  return -1;
}

const HeadPart* ProceduralHead::part(const std::string& name) const {
  for (const auto& p : parts)
    if (p.name == name) return &p;
  return nullptr;
}

namespace {

using namespace head_detail;

// ---------------------------------------------------------------------------------------------------
// Signed distance of the head without ears, eye openings and the mouth: smooth unions of a few
// primitives. The skin is found by casting rays from the origin onto it, so it only has to be
// star-shaped from there, not exact.

double sd_ellipsoid(const Vec3& p, const Vec3& r) {
  const double k0 = p.cwiseQuotient(r).norm();
  const double k1 = p.cwiseQuotient(r.cwiseProduct(r)).norm();
  return k1 > 1e-12 ? k0 * (k0 - 1.0) / k1 : -r.minCoeff();
}
double sd_sphere(const Vec3& p, const Vec3& c, double r) { return (p - c).norm() - r; }
double sd_cone(const Vec3& p, const Vec3& a, const Vec3& b, double ra, double rb) {
  const Vec3 pa = p - a, ba = b - a;
  const double h = clamp01(pa.dot(ba) / ba.squaredNorm());
  return (pa - ba * h).norm() - (ra + (rb - ra) * h);
}
double sd_capsule(const Vec3& p, const Vec3& a, const Vec3& b, double r) { return sd_cone(p, a, b, r, r); }
double smin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}
double smax(double a, double b, double k) { return -smin(-a, -b, k); }

double head_sdf(const Vec3& p) {
  const Vec3 q(std::abs(p.x()), p.y(), p.z());
  // cranium and the mass of the face
  double d = sd_ellipsoid(p - Vec3(0, 2.4, -0.7), Vec3(7.2, 9.0, 9.3));
  d = smin(d, sd_ellipsoid(p - Vec3(0, -2.4, 3.0), Vec3(5.4, 5.6, 5.3)), 2.0);
  // forehead and brow ridge
  d = smin(d, sd_cone(q, Vec3(0, 2.6, 7.6), Vec3(3.7, 2.8, 6.6), 1.15, 0.9), 1.2);
  // mandible: chin, body and ramus
  double jaw = sd_ellipsoid(p - Vec3(0, -8.8, 6.6), Vec3(2.3, 1.7, 1.8));
  jaw = smin(jaw, sd_ellipsoid(p - Vec3(0, -7.3, 5.8), Vec3(3.3, 1.8, 2.4)), 1.0);
  jaw = smin(jaw, sd_cone(q, Vec3(1.2, -9.0, 6.0), Vec3(5.0, -7.3, 0.4), 1.3, 1.2), 1.0);
  jaw = smin(jaw, sd_capsule(q, Vec3(5.0, -7.3, 0.4), Vec3(5.5, -1.8, 0.2), 1.0), 0.8);
  d = smin(d, jaw, 1.5);
  // neck, cut flat at the bottom
  double neck = sd_capsule(p, Vec3(0, -4.0, -1.2), Vec3(0, -20.0, -1.2), 5.1);
  neck = smax(neck, kNeckBottom - p.y(), 0.8);
  d = smin(d, neck, 2.5);
  // The features below are local: skip each where its bounding sphere says it cannot reach d, which
  // halves the cost of the ray casts. smin(d, f, k) == d whenever f >= d + k.
  const double bound_cheeks = sd_sphere(q, Vec3(4.2, -1.0, 5.2), 3.9);
  if (bound_cheeks < d + 1.2) {
    d = smin(d, sd_ellipsoid(q - Vec3(3.6, -2.1, 5.6), Vec3(2.2, 2.2, 2.3)), 1.2);
    d = smin(d, sd_ellipsoid(q - Vec3(4.7, 0.2, 4.6), Vec3(1.9, 1.1, 2.4)), 1.0);
  }
  // muzzle and lips, with the mouth line pressed in where the opening is cut
  if (sd_sphere(p, Vec3(0, -5.6, 7.2), 4.3) < d + 1.2) {
    d = smin(d, sd_ellipsoid(p - Vec3(0, -5.3, 6.6), Vec3(3.2, 2.6, 2.7)), 1.2);
    double lips = sd_ellipsoid(p - Vec3(0, -5.5, 8.9), Vec3(2.35, 0.62, 0.75));
    lips = smin(lips, sd_ellipsoid(p - Vec3(0, -6.5, 8.7), Vec3(2.1, 0.66, 0.8)), 0.25);
    d = smin(d, lips, 0.35);
    d = smax(d, -sd_capsule(p, Vec3(-2.3, kMouthY, 9.5), Vec3(2.3, kMouthY, 9.5), 0.14), 0.15);
  }
  // nose: bridge, tip, wings and columella
  if (sd_sphere(p, Vec3(0, -1.0, 9.3), 3.6) < d + 0.45) {
    double nose = sd_cone(p, Vec3(0, 1.6, 8.0), Vec3(0, -2.2, 10.0), 0.5, 0.72);
    nose = smin(nose, sd_sphere(p, Vec3(0, -2.55, 10.25), 0.8), 0.5);
    nose = smin(nose, sd_ellipsoid(q - Vec3(1.3, -3.15, 9.1), Vec3(0.62, 0.55, 0.75)), 0.3);
    nose = smin(nose, sd_capsule(p, Vec3(0, -3.1, 10.3), Vec3(0, -3.5, 9.3), 0.24), 0.2);
    d = smin(d, nose, 0.45);
  }
  // orbits pressed in, then the lids wrapped round the eyeball
  if (sd_sphere(q, Vec3(3.2, 1.1, 7.9), 2.8) < std::max(0.6 - d, d + 0.35)) {
    d = smax(d, -sd_ellipsoid(q - Vec3(3.2, 1.2, 8.7), Vec3(1.9, 1.35, 1.2)), 0.6);
    d = smin(d, sd_sphere(q, kEyeCentre, kLidRadius), 0.35);
  }
  return d;
}

// Ear relief: height above the side of the head at normalised ear coordinates (u along the ear,
// up; v across it, toward the back). Outline, helix rim, scapha, antihelix, concha bowl down to the
// ear canal, tragus.
double ear_height(double u, double v) {
  const double narrow = 1.0 - 0.3 * smoothstep(0.0, -1.0, u);  // the lobe is narrower
  const double vv = v / narrow;
  const double rho = std::sqrt(u * u + vv * vv);
  const double plate = falloff(rho, 0.8, 1.0);
  if (plate <= 0.0) return 0.0;
  const double stand = 0.55 + 0.45 * smoothstep(-0.9, 0.6, v);  // stands off more at the back
  double h = 1.5 * stand * plate;
  const double ang = std::atan2(vv, u);  // 0 top, +pi/2 back, -pi/2 front
  const double rim_zone = smoothstep(-1.4, -0.8, ang) * falloff(ang, 2.4, 2.8);
  h += 0.45 * rim_zone * std::exp(-sq((rho - 0.84) / 0.07));
  h -= 0.4 * rim_zone * std::exp(-sq((rho - 0.69) / 0.06));
  const double anti_zone = smoothstep(-0.6, 0.0, ang) * falloff(ang, 1.8, 2.3);
  h += 0.3 * anti_zone * std::exp(-sq((rho - 0.53) / 0.08));
  const double cr2 = sq((u + 0.12) / 0.42) + sq((v + 0.2) / 0.36);
  if (cr2 < 1.0) h -= 1.45 * sq(1.0 - cr2);
  const double tr2 = sq((u + 0.15) / 0.17) + sq((v + 0.8) / 0.14);
  if (tr2 < 1.0) h += 0.6 * sq(1.0 - tr2);
  return h;
}

// (y, z) offsets from the ear centre -> ear coordinates (a up the ear, b toward the back); the
// rotation is its own inverse.
std::pair<double, double> ear_rotate(double dy, double dz) {
  const double c = std::cos(kEarTilt), s = std::sin(kEarTilt);
  return {dy * c - dz * s, -dy * s - dz * c};
}

// Points along [lo, hi] whose spacing is inversely proportional to `density`.
std::vector<double> distribute(const std::function<double(double)>& density, double lo, double hi, int n) {
  constexpr int m = 8192;
  std::vector<double> cum(m + 1, 0.0);
  const double dx = (hi - lo) / m;
  for (int k = 0; k < m; ++k) cum[k + 1] = cum[k] + 0.5 * (density(lo + k * dx) + density(lo + (k + 1) * dx)) * dx;
  std::vector<double> out(static_cast<size_t>(n) + 1);
  int k = 0;
  for (int i = 0; i <= n; ++i) {
    const double target = cum[m] * i / n;
    while (k < m - 1 && cum[k + 1] < target) ++k;
    const double seg = cum[k + 1] - cum[k];
    out[i] = lo + (k + (seg > 0 ? clamp01((target - cum[k]) / seg) : 0.0)) * dx;
  }
  out.front() = lo;
  out.back() = hi;
  return out;
}

struct Colors {
  static constexpr std::array<std::uint8_t, 4> skin{226, 178, 152, 255}, lip{186, 96, 96, 255}, brow{96, 68, 50, 255},
      mouth{150, 62, 68, 255}, socket{196, 112, 112, 255}, nostril{110, 58, 52, 255}, sclera{242, 240, 232, 255},
      iris{62, 104, 140, 255}, pupil{12, 12, 16, 255}, teeth{238, 232, 212, 255}, tongue{192, 88, 92, 255};
};
std::array<std::uint8_t, 4> mix(const std::array<std::uint8_t, 4>& a, const std::array<std::uint8_t, 4>& b, double t) {
  std::array<std::uint8_t, 4> out{};
  for (int c = 0; c < 4; ++c) out[c] = static_cast<std::uint8_t>(std::lround(a[c] + (b[c] - a[c]) * clamp01(t)));
  return out;
}

class Builder {
 public:
  explicit Builder(const HeadOptions& options) : o_(options) {}
  ProceduralHead build();

 private:
  int col(int i) const { return wrap_col(i, nu_); }
  double theta_col(int i) const { return theta_[col(i)]; }
  int grid(int i, int j) const {
    if (j <= 0) return 0;
    if (j >= nv_) return 1 + (nv_ - 1) * nu_;
    return 1 + (j - 1) * nu_ + col(i);
  }
  int nearest_col(double theta) const;
  int row_above(double phi) const;
  double slit_delta(const Slit& s, double theta, int j) const;
  double solve_radius(const Vec3& d) const;
  Vec3 skin_point(double theta, double phi) const;

  int add_vertex(const Vec3& p, const VInfo& info) {
    V_.push_back(p);
    info_.push_back(info);
    return static_cast<int>(V_.size()) - 1;
  }
  void add_poly(std::initializer_list<int> vs, int part) {
    mesh_.add_polygon(std::span<const int>(vs.begin(), vs.size()));
    mesh_.poly_part.push_back(part);
  }
  int part_id(const std::string& group, const std::string& material);

  void build_grid();
  std::vector<int> slit_rim(int i0, int n, int j) const;
  using RingFn = std::function<Vec3(int k, int m, double psi)>;
  void add_bag(const std::vector<int>& rim, const std::vector<double>& psi, int rings, const RingFn& ring, const Vec3& apex,
               Kind kind, int side, int part);
  void build_bags();
  int add_latlong(int n_lat, int n_lon, const std::function<Vec3(double, double)>& pos, Kind kind, int side,
                  const std::function<int(int ring)>& part_of_ring);
  void build_eyeballs();
  void build_teeth();
  void build_tongue();
  void build_colors();
  void build_landmarks(ProceduralHead& head) const;
  void apply_identity(ProceduralHead& head) const;

  HeadOptions o_;
  int nu_ = 0, nv_ = 0;
  std::vector<double> theta_, phi_;
  Slit eye_[2], mouth_;
  int nostril_i0_ = 0, nostril_j_ = 0;
  std::vector<Vec3> V_;
  std::vector<VInfo> info_;
  Mesh mesh_;
  std::vector<int> upper_rim_[2];  // per eye, rim vertex per window column (upper margin)
  std::vector<int> lower_rim_[2];
  int skin_end_ = 0;
  int eyeball_first_[2] = {0, 0}, eyeball_front_[2] = {0, 0};
  std::vector<std::pair<std::string, std::pair<int, int>>> ranges_;
};

int Builder::part_id(const std::string& group, const std::string& material) {
  const PolygonPart p{"head", group, material};
  for (size_t k = 0; k < mesh_.parts.size(); ++k)
    if (mesh_.parts[k] == p) return static_cast<int>(k);
  mesh_.parts.push_back(p);
  return static_cast<int>(mesh_.parts.size()) - 1;
}

int Builder::nearest_col(double theta) const {
  int best = 0;
  for (int i = 1; i < nu_; ++i)
    if (std::abs(theta_[i] - theta) < std::abs(theta_[best] - theta)) best = i;
  return best;
}

int Builder::row_above(double phi) const {
  int j = 1;
  while (j + 1 < nv_ - 1 && phi_[j + 1] <= phi) ++j;
  return j;
}

double Builder::slit_delta(const Slit& s, double theta, int j) const {
  const bool upper = j <= s.j;
  const int k = upper ? s.j - j : j - (s.j + 1);
  if (k >= s.rows) return 0.0;
  const double c = (theta - s.theta_mid) / s.half;
  auto margin = [&](double cc) {
    const double h = s.h_min + (s.h_max - s.h_min) * std::pow(std::max(0.0, 1.0 - cc * cc), 0.6);
    const double mid = s.phi_centre - s.tilt * cc * s.out_sign;
    return upper ? mid - h / (2 * s.radius) - phi_[s.j] : mid + h / (2 * s.radius) - phi_[s.j + 1];
  };
  const double ac = std::abs(c);
  const double dm = ac <= 1.0 ? margin(c) : margin(c > 0 ? 1.0 : -1.0) * falloff(ac - 1.0, 0.0, s.spread);
  return dm * falloff(k, 0.0, s.rows);
}

double Builder::solve_radius(const Vec3& d) const {
  double r = 16.0;
  for (int it = 0; it < 200; ++it) {
    const double s = head_sdf(r * d);
    if (std::abs(s) < 1e-7) break;
    r -= std::clamp(0.8 * s, -0.3, 0.6);
  }
  return r;
}

Vec3 Builder::skin_point(double theta, double phi) const {
  const Vec3 d = direction(theta, phi);
  double r = solve_radius(d);
  const Vec3 p = r * d;
  if (std::abs(p.x()) > 4.0) {
    const auto [a, b] = ear_rotate(p.y() - kEarY, p.z() - kEarZ);
    r += ear_height(a / kEarA, b / kEarB);
  }
  return r * d;
}

void Builder::build_grid() {
  nv_ = o_.resolution;
  nu_ = 2 * ((o_.resolution * 17 + 10) / 20);
  // Dense on the face and the ears, sparse over the back of the skull and the neck.
  auto theta_density = [](double t) { return 0.32 + 1.0 * falloff(t, 0.9, 1.3) + 0.75 * falloff(std::abs(t - 1.75), 0.2, 0.45); };
  const double phi_nose = phi_of(kNostril);
  auto phi_density = [phi_nose](double p) {
    return 0.3 + smoothstep(0.6, 0.9, p) * falloff(p, 2.6, 2.85) + 0.8 * falloff(std::abs(p - phi_nose), 0.05, 0.1);
  };
  const auto half = distribute(theta_density, 0.0, kPi, nu_ / 2);
  theta_.assign(nu_, 0.0);
  for (int i = 0; i <= nu_ / 2; ++i) theta_[i] = half[i];
  for (int i = nu_ / 2 + 1; i < nu_; ++i) theta_[i] = -half[nu_ - i];
  phi_ = distribute(phi_density, 0.0, kPi, nv_);

  // Eye slits.
  const double beta = std::asin(kEyeHalfWidth / kLidRadius);
  const Vec3 open_centre = kEyeCentre + Vec3(0, 0.05, kLidRadius);
  const Vec3 inner = kEyeCentre + kLidRadius * Vec3(-std::sin(beta), 0, std::cos(beta));
  const Vec3 outer = kEyeCentre + kLidRadius * Vec3(std::sin(beta), 0, std::cos(beta));
  const int i_in = nearest_col(theta_of(inner)), i_out = nearest_col(theta_of(outer));
  for (int e = 0; e < 2; ++e) {
    Slit& s = eye_[e];
    s.n = i_out - i_in;
    s.i0 = e == 0 ? i_in : -i_out;
    s.theta_mid = 0.5 * (theta_col(s.i0) + theta_col(s.i0 + s.n));
    s.half = 0.5 * (theta_col(s.i0 + s.n) - theta_col(s.i0));
    s.phi_centre = phi_of(open_centre);
    s.j = row_above(s.phi_centre);
    s.h_max = o_.eye_opening;
    s.h_min = 0.03;
    s.radius = open_centre.norm() / 0.93;
    s.tilt = kCanthalTilt;
    s.out_sign = e == 0 ? 1 : -1;
    s.rows = 6;
    s.spread = 0.35;
  }
  // Mouth slit, symmetric about the midline column.
  const Vec3 mouth_centre(0, kMouthY, 9.45);
  const int i_m = std::max(2, nearest_col(theta_of(Vec3(kMouthHalfWidth, kMouthY, 8.75))));
  mouth_.i0 = -i_m;
  mouth_.n = 2 * i_m;
  mouth_.theta_mid = 0.0;
  mouth_.half = theta_[i_m];
  mouth_.phi_centre = phi_of(mouth_centre);
  mouth_.j = row_above(mouth_.phi_centre);
  mouth_.h_max = o_.lip_gap;
  mouth_.h_min = 0.4 * o_.lip_gap;
  mouth_.radius = mouth_centre.norm() / 0.85;
  mouth_.rows = 4;
  mouth_.spread = 0.3;
  // Nostrils: two cells on the underside of the nose, one column off the columella.
  nostril_i0_ = std::max(1, nearest_col(theta_of(kNostril)) - 1);
  nostril_j_ = row_above(phi_of(kNostril));

  // Vertices: top pole, rows 1..nv-1, bottom pole.
  VInfo top;
  top.row = 0;
  top.phi = 0;
  add_vertex(skin_point(0, 0), top);
  for (int j = 1; j < nv_; ++j)
    for (int i = 0; i < nu_; ++i) {
      VInfo vi;
      vi.col = i;
      vi.row = j;
      vi.theta = theta_[i];
      vi.phi = phi_[j] + slit_delta(eye_[0], theta_[i], j) + slit_delta(eye_[1], theta_[i], j) + slit_delta(mouth_, theta_[i], j);
      vi.side = theta_[i] > 1e-9 ? 1 : (theta_[i] < -1e-9 ? -1 : 0);
      add_vertex(skin_point(vi.theta, vi.phi), vi);
    }
  VInfo bottom;
  bottom.row = nv_;
  bottom.phi = kPi;
  add_vertex(skin_point(0, kPi), bottom);

  // Cells, oriented outward: (i,j) (i,j+1) (i+1,j+1) (i+1,j).
  std::vector<char> removed(static_cast<size_t>(nu_) * nv_, 0);
  auto remove = [&](int i0, int n, int j) {
    for (int i = i0; i < i0 + n; ++i) removed[static_cast<size_t>(j) * nu_ + col(i)] = 1;
  };
  remove(eye_[0].i0, eye_[0].n, eye_[0].j);
  remove(eye_[1].i0, eye_[1].n, eye_[1].j);
  remove(mouth_.i0, mouth_.n, mouth_.j);
  remove(nostril_i0_, 2, nostril_j_);
  remove(-nostril_i0_ - 2, 2, nostril_j_);
  const int skin = part_id("skin", "skin");
  for (int j = 0; j < nv_; ++j)
    for (int i = 0; i < nu_; ++i) {
      if (removed[static_cast<size_t>(j) * nu_ + i]) continue;
      const int a = grid(i, j), b = grid(i, j + 1), c = grid(i + 1, j + 1), d = grid(i + 1, j);
      if (j == 0) add_poly({a, b, c}, skin);
      else if (j == nv_ - 1) add_poly({a, b, d}, skin);
      else add_poly({a, b, c, d}, skin);
    }
}

std::vector<int> Builder::slit_rim(int i0, int n, int j) const {
  // The cell orientation walked round the window: down, along the lower row, up, back along the upper.
  std::vector<int> rim;
  rim.push_back(grid(i0, j));
  for (int i = i0; i <= i0 + n; ++i) rim.push_back(grid(i, j + 1));
  for (int i = i0 + n; i > i0; --i) rim.push_back(grid(i, j));
  return rim;
}

void Builder::add_bag(const std::vector<int>& rim, const std::vector<double>& psi_in, int rings, const RingFn& ring,
                      const Vec3& apex, Kind kind, int side, int part) {
  const int m = static_cast<int>(rim.size());
  // Unwrap the rim's azimuths, then drift them toward even spacing ring by ring so that the inner
  // rings do not inherit the crowded corners of the slit.
  std::vector<double> psi(psi_in);
  for (int k = 1; k < m; ++k) {
    while (psi[k] - psi[k - 1] > kPi) psi[k] -= 2 * kPi;
    while (psi[k] - psi[k - 1] < -kPi) psi[k] += 2 * kPi;
  }
  const double turn = psi[m - 1] - psi[0] > 0 ? 2 * kPi : -2 * kPi;
  std::vector<int> prev = rim;
  for (int k = 1; k <= rings; ++k) {
    const double blend = std::min(1.0, k / 2.0);
    std::vector<int> cur(m);
    for (int q = 0; q < m; ++q) {
      const double even = psi[0] + turn * q / m;
      const double ps = psi[q] + (even - psi[q]) * blend;
      VInfo vi;
      vi.kind = kind;
      vi.side = side;
      vi.lip = info_[rim[q]].lip;
      vi.ring = k;
      vi.rim = rim[q];
      vi.psi = ps;
      cur[q] = add_vertex(ring(k, q, ps), vi);
    }
    for (int q = 0; q < m; ++q) add_poly({prev[q], prev[(q + 1) % m], cur[(q + 1) % m], cur[q]}, part);
    prev = std::move(cur);
  }
  VInfo vi;
  vi.kind = kind;
  vi.side = side;
  vi.ring = rings + 1;
  const int a = add_vertex(apex, vi);
  for (int q = 0; q < m; ++q) add_poly({prev[q], prev[(q + 1) % m], a}, part);
}

void Builder::build_bags() {
  // Eye sockets: the lid skin turns in at the slit and lines a sphere just outside the eyeball.
  const int socket = part_id("skin", "eye_socket");
  for (int e = 0; e < 2; ++e) {
    const Slit& s = eye_[e];
    const Vec3 c = e == 0 ? kEyeCentre : mirror_x(kEyeCentre);
    const std::vector<int> rim = slit_rim(s.i0, s.n, s.j);
    for (int i = s.i0; i <= s.i0 + s.n; ++i) {
      upper_rim_[e].push_back(grid(i, s.j));
      lower_rim_[e].push_back(grid(i, s.j + 1));
      info_[grid(i, s.j)].lip = 1;
      info_[grid(i, s.j + 1)].lip = -1;
    }
    std::vector<double> psi, alpha;
    for (int v : rim) {
      const Vec3 u = (V_[v] - c).normalized();
      psi.push_back(std::atan2(u.y(), u.x()));
      alpha.push_back(std::acos(std::clamp(u.z(), -1.0, 1.0)));
    }
    constexpr int rings = 6;
    constexpr double alpha_end = 2.55;
    auto ring = [&](int k, int q, double ps) {
      const double t = 0.05 + 0.95 * (k - 1) / (rings - 1.0);
      const double a = alpha[q] + (alpha_end - alpha[q]) * t;
      return Vec3(c + kSocketRadius * Vec3(std::sin(a) * std::cos(ps), std::sin(a) * std::sin(ps), std::cos(a)));
    };
    add_bag(rim, psi, rings, ring, c - Vec3(0, 0, kSocketRadius), Kind::EyeBag, e == 0 ? 1 : -1, socket);
  }
  // Mouth: the lips turn in at the slit and line an ellipsoidal cavity that holds teeth and tongue.
  {
    const int inner = part_id("skin", "mouth_inner");
    const std::vector<int> rim = slit_rim(mouth_.i0, mouth_.n, mouth_.j);
    for (int i = mouth_.i0; i <= mouth_.i0 + mouth_.n; ++i) {
      info_[grid(i, mouth_.j)].lip = 1;
      info_[grid(i, mouth_.j + 1)].lip = -1;
    }
    std::vector<double> psi;
    for (int v : rim) {
      const double c = std::clamp(info_[v].theta / mouth_.half, -1.0, 1.0);
      const double a = std::acos(0.96 * c);
      psi.push_back(info_[v].lip > 0 ? a : -a);
    }
    constexpr int rings = 9;
    auto ring = [&](int k, int, double ps) {
      const double a = 0.35 + (2.8 - 0.35) * (k - 1) / (rings - 1.0);
      return Vec3(kCavityCentre + Vec3(kCavityRadii.x() * std::sin(a) * std::cos(ps),
                                       kCavityRadii.y() * std::sin(a) * std::sin(ps), kCavityRadii.z() * std::cos(a)));
    };
    add_bag(rim, psi, rings, ring, kCavityCentre - Vec3(0, 0, kCavityRadii.z()), Kind::MouthBag, 0, inner);
  }
  // Nostrils: short tunnels up and back into the nose.
  const int nostril = part_id("skin", "nostril");
  for (int e = 0; e < 2; ++e) {
    const int i0 = e == 0 ? nostril_i0_ : -nostril_i0_ - 2;
    const std::vector<int> rim = slit_rim(i0, 2, nostril_j_);
    Vec3 centre = Vec3::Zero();
    for (int v : rim) centre += V_[v];
    centre /= static_cast<double>(rim.size());
    const Vec3 up = Vec3(e == 0 ? -0.1 : 0.1, 1.0, -0.35).normalized();
    constexpr std::array<double, 3> shrink{0.8, 0.62, 0.42}, depth{0.12, 0.3, 0.5};
    auto ring = [&](int k, int q, double) { return Vec3(centre + (V_[rim[q]] - centre) * shrink[k - 1] + up * depth[k - 1]); };
    std::vector<double> psi(rim.size(), 0.0);
    for (size_t q = 0; q < rim.size(); ++q) psi[q] = 2 * kPi * q / rim.size();
    add_bag(rim, psi, 3, ring, centre + up * 0.7, Kind::NoseBag, e == 0 ? 1 : -1, nostril);
  }
}

int Builder::add_latlong(int n_lat, int n_lon, const std::function<Vec3(double, double)>& pos, Kind kind, int side,
                         const std::function<int(int)>& part_of_ring) {
  VInfo vi;
  vi.kind = kind;
  vi.side = side;
  const int front = add_vertex(pos(0.0, 0.0), vi);
  const int first_ring = static_cast<int>(V_.size());
  for (int k = 1; k < n_lat; ++k)
    for (int l = 0; l < n_lon; ++l) add_vertex(pos(kPi * k / n_lat, 2 * kPi * l / n_lon), vi);
  const int back = add_vertex(pos(kPi, 0.0), vi);
  auto at = [&](int k, int l) { return first_ring + (k - 1) * n_lon + (l % n_lon); };
  for (int l = 0; l < n_lon; ++l) add_poly({front, at(1, l), at(1, l + 1)}, part_of_ring(0));
  for (int k = 1; k + 1 < n_lat; ++k)
    for (int l = 0; l < n_lon; ++l) add_poly({at(k, l), at(k + 1, l), at(k + 1, l + 1), at(k, l + 1)}, part_of_ring(k));
  for (int l = 0; l < n_lon; ++l) add_poly({at(n_lat - 1, l), back, at(n_lat - 1, l + 1)}, part_of_ring(n_lat - 1));
  return front;
}

void Builder::build_eyeballs() {
  for (int e = 0; e < 2; ++e) {
    const Vec3 c = e == 0 ? kEyeCentre : mirror_x(kEyeCentre);
    const std::string group = e == 0 ? "eyeball_left" : "eyeball_right";
    const int pupil = part_id(group, "pupil"), iris = part_id(group, "iris"), sclera = part_id(group, "sclera");
    constexpr int n_lat = 16, n_lon = 24;
    auto pos = [&](double a, double p) {
      const double r = kEyeRadius + kCorneaBulge * sq(falloff(a, 0.0, 0.5));
      return Vec3(c + r * Vec3(std::sin(a) * std::cos(p), std::sin(a) * std::sin(p), std::cos(a)));
    };
    auto part = [&](int ring) { return ring < 2 ? pupil : (ring < 4 ? iris : sclera); };
    eyeball_first_[e] = static_cast<int>(V_.size());
    eyeball_front_[e] = add_latlong(n_lat, n_lon, pos, Kind::Eyeball, e == 0 ? 1 : -1, part);
    ranges_.push_back({group, {eyeball_first_[e], static_cast<int>(V_.size()) - eyeball_first_[e]}});
  }
}

void Builder::build_teeth() {
  // Six teeth a side per arch on an elliptic arch, incisors in front; the lower arch sits a little
  // inside the upper one (overbite). Each tooth is a closed rounded block.
  struct Arch {
    const char* group;
    double ax, bz, z0, sign;
    std::array<double, 6> width, height, depth;
  };
  const std::array<Arch, 2> arches{{
      {"teeth_upper",
       2.2,
       3.4,
       4.2,
       1.0,
       {0.68, 0.53, 0.61, 0.57, 0.53, 0.8},
       {0.88, 0.76, 0.9, 0.74, 0.7, 0.64},
       {0.52, 0.48, 0.66, 0.72, 0.72, 0.84}},
      {"teeth_lower",
       2.0,
       3.3,
       4.1,
       -1.0,
       {0.43, 0.48, 0.55, 0.57, 0.57, 0.86},
       {0.72, 0.72, 0.78, 0.68, 0.64, 0.6},
       {0.48, 0.5, 0.62, 0.68, 0.7, 0.8}},
  }};
  for (const Arch& arch : arches) {
    const int part = part_id(arch.group, "teeth");
    const int first = static_cast<int>(V_.size());
    // Arc length table of the arch from the front.
    auto arch_point = [&](double t) { return Vec3(arch.ax * std::sin(t), 0.0, arch.z0 + arch.bz * std::cos(t)); };
    constexpr int samples = 2000;
    std::vector<double> arc(samples + 1, 0.0);
    const double t_max = 1.9;
    for (int k = 0; k < samples; ++k)
      arc[k + 1] = arc[k] + (arch_point(t_max * (k + 1) / samples) - arch_point(t_max * k / samples)).norm();
    auto t_at = [&](double s) {
      const auto it = std::lower_bound(arc.begin(), arc.end(), s);
      return t_max * static_cast<double>(it - arc.begin()) / samples;
    };
    for (int sidesign : {1, -1}) {
      double s = 0.02;
      for (int k = 0; k < 6; ++k) {
        const double w = arch.width[k], h = arch.height[k], dth = arch.depth[k];
        const double t = t_at(s + 0.5 * w);
        s += w + 0.04;
        Vec3 centre = arch_point(t);
        centre.x() *= sidesign;
        centre.y() = kMouthY + arch.sign * (0.03 + 0.5 * h);
        Vec3 tangent(arch.ax * std::cos(t), 0.0, -arch.bz * std::sin(t));
        tangent.x() *= sidesign;
        tangent.normalize();
        const Vec3 up(0, 1, 0);
        const Vec3 normal = up.cross(tangent);
        Eigen::Matrix3d A;
        A.col(0) = tangent * 0.5 * w;
        A.col(1) = normal * 0.5 * dth;
        A.col(2) = up * 0.5 * h;
        auto spow = [](double x) { return std::copysign(std::pow(std::abs(x), 0.45), x); };
        auto pos = [&](double a, double p) {
          const Vec3 sph(std::sin(a) * std::cos(p), std::sin(a) * std::sin(p), std::cos(a));
          return Vec3(centre + A * Vec3(spow(sph.x()), spow(sph.y()), spow(sph.z())));
        };
        add_latlong(5, 8, pos, arch.sign > 0 ? Kind::TeethUpper : Kind::TeethLower, sidesign, [part](int) { return part; });
      }
    }
    ranges_.push_back({arch.group, {first, static_cast<int>(V_.size()) - first}});
  }
}

void Builder::build_tongue() {
  const int part = part_id("tongue", "tongue");
  const int first = static_cast<int>(V_.size());
  const Vec3 c(0.0, -6.95, 4.6);
  auto pos = [&](double a, double p) {
    const double ry = 0.65 - 0.17 * std::sin(p);                            // flat on top, round below
    const double rx = 1.4 * (1.0 - 0.25 * sq(std::max(0.0, std::cos(a))));  // narrower toward the tip
    return Vec3(c + Vec3(rx * std::sin(a) * std::cos(p), ry * std::sin(a) * std::sin(p), 2.35 * std::cos(a)));
  };
  add_latlong(14, 20, pos, Kind::Tongue, 0, [part](int) { return part; });
  ranges_.push_back({"tongue", {first, static_cast<int>(V_.size()) - first}});
}

void Builder::build_colors() {
  const int n = static_cast<int>(V_.size());
  mesh_.C.resize(n, 4);
  for (int v = 0; v < n; ++v) {
    const Vec3& p = V_[v];
    std::array<std::uint8_t, 4> col = Colors::skin;
    switch (info_[v].kind) {
      case Kind::Grid: {
        const double hy = p.y() > kMouthY ? 0.78 : 0.82;
        const double lip = std::sqrt(sq(p.x() / 2.45) + sq((p.y() - kMouthY) / hy));
        col = mix(Colors::skin, Colors::lip, falloff(lip, 0.75, 1.0) * smoothstep(7.8, 8.4, p.z()));
        const double x = std::abs(p.x());
        const double brow_y = 2.45 + 0.35 * std::sin(kPi * clamp01((x - 1.2) / 3.6));
        const double brow =
            falloff(std::abs(p.y() - brow_y), 0.16, 0.3) * falloff(std::abs(x - 2.9), 1.5, 1.9) * smoothstep(6.0, 6.8, p.z());
        col = mix(col, Colors::brow, brow);
        break;
      }
      case Kind::EyeBag:
        col = mix(Colors::skin, Colors::socket, info_[v].ring / 2.0);
        break;
      case Kind::MouthBag:
        col = mix(Colors::lip, Colors::mouth, info_[v].ring / 2.0);
        break;
      case Kind::NoseBag:
        col = mix(Colors::skin, Colors::nostril, info_[v].ring / 2.0);
        break;
      case Kind::Eyeball: {
        const Vec3 c = info_[v].side > 0 ? kEyeCentre : mirror_x(kEyeCentre);
        const double a = std::acos(std::clamp((p - c).normalized().z(), -1.0, 1.0));
        col = a < 0.22 ? Colors::pupil : (a < 0.5 ? Colors::iris : Colors::sclera);
        break;
      }
      case Kind::TeethUpper:
      case Kind::TeethLower:
        col = Colors::teeth;
        break;
      case Kind::Tongue:
        col = Colors::tongue;
        break;
    }
    for (int c = 0; c < 4; ++c) mesh_.C(v, c) = col[c];
  }
}

ProceduralHead Builder::build() {
  if (o_.resolution < 32 || o_.resolution > 400)
    throw Error(fmt::format("procedural head: resolution {} is outside 32..400", o_.resolution));
  if (!(o_.lip_gap > 0.0 && o_.lip_gap < 1.0))
    throw Error(fmt::format("procedural head: lip_gap {} cm is outside (0, 1)", o_.lip_gap));
  if (!(o_.eye_opening > 0.1 && o_.eye_opening < 1.8))
    throw Error(fmt::format("procedural head: eye_opening {} cm is outside (0.1, 1.8)", o_.eye_opening));
  if (!(o_.jaw_open_degrees >= 0.0 && o_.jaw_open_degrees <= 40.0))
    throw Error(fmt::format("procedural head: jaw_open_degrees {} is outside 0..40", o_.jaw_open_degrees));
  for (const auto& [name, value] :
       {std::pair{"face_width", o_.face_width}, std::pair{"jaw_length", o_.jaw_length}, std::pair{"nose_size", o_.nose_size},
        std::pair{"lip_thickness", o_.lip_thickness}, std::pair{"eye_spacing", o_.eye_spacing}})
    if (!(value >= 0.7 && value <= 1.4)) throw Error(fmt::format("procedural head: {} {} is outside 0.7..1.4", name, value));

  build_grid();
  build_bags();
  skin_end_ = static_cast<int>(V_.size());
  ranges_.push_back({"skin", {0, skin_end_}});
  build_eyeballs();
  build_teeth();
  build_tongue();

  mesh_.V.resize(static_cast<Eigen::Index>(V_.size()), 3);
  for (size_t v = 0; v < V_.size(); ++v) mesh_.V.row(static_cast<Eigen::Index>(v)) = V_[v].transpose();
  if (o_.colors) build_colors();
  triangulate(mesh_);

  ProceduralHead head;
  for (const auto& [name, range] : ranges_) head.parts.push_back({name, range.first, range.second});
  std::sort(head.parts.begin(), head.parts.end(),
            [](const HeadPart& a, const HeadPart& b) { return a.first_vertex < b.first_vertex; });
  build_landmarks(head);
  build_shapes(HeadGeometry{o_, nu_, nv_, V_, info_, eye_, mouth_, upper_rim_, lower_rim_, skin_end_}, head);
  head.shapes.neutral = std::move(mesh_);
  apply_identity(head);
  return head;
}

// ---------------------------------------------------------------------------------------------------
// Identity

namespace {

double gauss(double u) { return std::exp(-0.5 * u * u); }
double smoothstep(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return u * u * (3.0 - 2.0 * u);
}
// u below -b, 0 above b, a quadratic between: continuous with its first derivative.
double soft_negative(double u, double b) {
  if (u <= -b) return u;
  if (u >= b) return 0.0;
  return -(b - u) * (b - u) / (4.0 * b);
}

}  // namespace

void Builder::apply_identity(ProceduralHead& head) const {
  const double w = o_.face_width, j = o_.jaw_length, n = o_.nose_size, l = o_.lip_thickness, e = o_.eye_spacing;
  if (w == 1.0 && j == 1.0 && n == 1.0 && l == 1.0 && e == 1.0) return;
  Mesh& mesh = head.shapes.neutral;
  const auto at = [&](const char* name) -> Vec3 { return mesh.V.row(head.landmark(name)).transpose(); };
  const Vec3 mouth = at("stomion"), tip = at("pronasale"), base = at("subnasale");
  const Vec3 eye_l = at("l_exocanthion"), eye_r = at("r_exocanthion");
  const double eye_y = 0.5 * (eye_l.y() + eye_r.y());
  // The eye's centre lies about a third of the way in from the outer corner to the midline.
  const double eye_x = 0.5 * (std::abs(eye_l.x()) + std::abs(eye_r.x())) * 0.7;
  const double front_z = tip.z();
  const Vec3 nose_centre = 0.5 * (tip + base);
  const auto warp = [&](const Vec3& p) {
    // Weight of the face (1 in front, 0 behind the ears, near z = 0), for the local changes only:
    // a weight that varies along a stretch's lever would shear the shapes (a jaw opening moves the
    // chin back, and would drop less on a longer jaw), so the width and the jaw stretch the whole head.
    const double front = smoothstep(p.z() / (0.6 * front_z));
    Vec3 d = Vec3::Zero();
    d.x() += (w - 1.0) * p.x();
    // The eye regions move apart as a whole; the bridge between them stretches.
    const double side = p.x() < 0.0 ? -1.0 : 1.0;
    d.x() += (e - 1.0) * eye_x * side * smoothstep(std::abs(p.x()) / (0.6 * eye_x)) * gauss((p.y() - eye_y) / 3.0) * front;
    d.y() += (j - 1.0) * soft_negative(p.y() - mouth.y(), 1.0);
    const double around_mouth = gauss(std::hypot(p.x() - mouth.x(), p.y() - mouth.y()) / 1.8);
    d.y() += (l - 1.0) * (p.y() - mouth.y()) * around_mouth * front;
    d += (n - 1.0) * (p - base) * gauss((p - nose_centre).norm() / 1.6);
    return Vec3(p + d);
  };
  const Eigen::MatrixXd rest = mesh.V;
  for (Eigen::Index v = 0; v < rest.rows(); ++v) mesh.V.row(v) = warp(rest.row(v).transpose()).transpose();
  for (int k = 0; k < head.shapes.num_shapes(); ++k)
    for (Eigen::Index v = 0; v < rest.rows(); ++v) {
      const Vec3 p = rest.row(v).transpose();
      Vec3 moved = p;
      for (int c = 0; c < 3; ++c) moved[c] += head.shapes.deltas(k, 3 * v + c);
      const Vec3 d = warp(moved) - mesh.V.row(v).transpose();
      for (int c = 0; c < 3; ++c) head.shapes.deltas(k, 3 * v + c) = static_cast<float>(d[c]);
    }
}

// ---------------------------------------------------------------------------------------------------
// Landmarks

void Builder::build_landmarks(ProceduralHead& head) const {
  auto& lm = head.landmarks;
  // The midline profile: grid column 0, top to bottom.
  std::vector<int> profile;
  for (int j = 1; j < nv_; ++j) profile.push_back(grid(0, j));
  auto best_on_profile = [&](double ylo, double yhi, const std::function<double(const Vec3&)>& score) {
    int best = -1;
    double best_score = -std::numeric_limits<double>::infinity();
    for (int v : profile) {
      const Vec3& p = V_[v];
      if (p.y() < ylo || p.y() > yhi || p.z() < 0) continue;
      if (score(p) > best_score) {
        best_score = score(p);
        best = v;
      }
    }
    return best;
  };
  auto front = [](const Vec3& p) { return p.z(); };
  const int pronasale = best_on_profile(-4.0, 0.0, front);
  const int glabella = best_on_profile(1.5, 5.0, front);
  const int sellion = best_on_profile(V_[pronasale].y(), V_[glabella].y(), [](const Vec3& p) { return -p.z(); });
  const int forehead = best_on_profile(-20, 20, [](const Vec3& p) { return -std::abs(p.y() - 6.0); });
  const int labiale_sup = best_on_profile(kMouthY, kMouthY + 1.5, front);
  const int labiale_inf = best_on_profile(kMouthY - 1.5, kMouthY, front);
  const int subnasale = best_on_profile(V_[labiale_sup].y(), V_[pronasale].y(), [](const Vec3& p) { return -p.z(); });
  const int pogonion = best_on_profile(-10.8, -7.8, front);
  const int menton = best_on_profile(-20, -7.8, [](const Vec3& p) { return p.z() > 4.5 ? -p.y() : -1e9; });
  const Vec3 gn_target = 0.5 * (V_[pogonion] + V_[menton]);
  const int gnathion = best_on_profile(-20, 20, [&](const Vec3& p) { return -(p - gn_target).squaredNorm(); });
  lm.push_back({"vertex", 0});
  lm.push_back({"forehead", forehead});
  lm.push_back({"glabella", glabella});
  lm.push_back({"sellion", sellion});
  lm.push_back({"pronasale", pronasale});
  lm.push_back({"subnasale", subnasale});
  lm.push_back({"labiale_superius", labiale_sup});
  lm.push_back({"stomion", grid(0, mouth_.j)});
  lm.push_back({"labiale_inferius", labiale_inf});
  lm.push_back({"pogonion", pogonion});
  lm.push_back({"gnathion", gnathion});
  lm.push_back({"menton", menton});

  auto nearest_grid = [&](const Vec3& target, int side) {
    int best = -1;
    double bd = std::numeric_limits<double>::infinity();
    for (int v = 0; v < skin_end_; ++v) {
      if (info_[v].kind != Kind::Grid || info_[v].side != side) continue;
      const double d = (V_[v] - target).squaredNorm();
      if (d < bd) {
        bd = d;
        best = v;
      }
    }
    return best;
  };
  auto on_skin = [&](const Vec3& p) { return skin_point(theta_of(p), phi_of(p)); };
  for (int e = 0; e < 2; ++e) {
    const std::string pre = e == 0 ? "l_" : "r_";
    const int sgn = e == 0 ? 1 : -1;
    const int n = static_cast<int>(upper_rim_[e].size());
    // The window runs from the smaller theta: inner corner first on the left, outer first on the right.
    const int inner = e == 0 ? 0 : n - 1, outer = e == 0 ? n - 1 : 0;
    lm.push_back({pre + "endocanthion", upper_rim_[e][inner]});
    lm.push_back({pre + "exocanthion", upper_rim_[e][outer]});
    lm.push_back({pre + "palpebrale_superius", upper_rim_[e][n / 2]});
    lm.push_back({pre + "palpebrale_inferius", lower_rim_[e][n / 2]});
    lm.push_back({pre + "cheilion", grid(sgn * (mouth_.n / 2), mouth_.j)});
    lm.push_back({pre + "alare", nearest_grid(on_skin(Vec3(sgn * 1.75, -3.0, 8.9)), sgn)});
    lm.push_back({pre + "cheek", nearest_grid(on_skin(Vec3(sgn * 4.1, -2.3, 6.8)), sgn)});
    lm.push_back({pre + "zygion", nearest_grid(on_skin(Vec3(sgn * 6.6, 0.3, 3.5)), sgn)});
    lm.push_back({pre + "gonion", nearest_grid(on_skin(Vec3(sgn * 5.6, -8.2, 0.6)), sgn)});
    // Tragion: the notch above the tragus, in the ear's own coordinates.
    const double a = 0.1 * kEarA, b = -0.88 * kEarB;
    const double c = std::cos(kEarTilt), sn = std::sin(kEarTilt);
    const double ty = kEarY + a * c - b * sn, tz = kEarZ - a * sn - b * c;
    int tragion = -1;
    double bd = std::numeric_limits<double>::infinity();
    for (int v = 0; v < skin_end_; ++v) {
      if (info_[v].kind != Kind::Grid || info_[v].side != sgn || std::abs(V_[v].x()) < 5.0) continue;
      const double d = sq(V_[v].y() - ty) + sq(V_[v].z() - tz);
      if (d < bd) {
        bd = d;
        tragion = v;
      }
    }
    lm.push_back({pre + "tragion", tragion});
    lm.push_back({pre + "eyeball_front", eyeball_front_[e]});
  }
}

}  // namespace

HeadOptions second_identity(HeadOptions base) {
  base.face_width = 1.1;
  base.jaw_length = 1.2;
  base.nose_size = 1.2;
  base.lip_thickness = 1.3;
  base.eye_spacing = 1.1;
  return base;
}

ProceduralHead make_procedural_head(const HeadOptions& options) { return Builder(options).build(); }

WeightCurves procedural_head_curves(const ProceduralHead& head, int frames, double fps) {
  if (frames < 1) throw Error(fmt::format("procedural head curves: {} frames, need at least 1", frames));
  if (!(fps > 0.0)) throw Error(fmt::format("procedural head curves: fps {} must be positive", fps));
  struct Bump {
    const char* name;
    double start, end, peak;
  };
  // Fractions of the clip. Left and right sides peak at different times; several shapes overlap.
  static constexpr std::array<Bump, 16> bumps{{
      {"jawOpen", 0.04, 0.42, 0.85},
      {"jawOpen", 0.62, 0.92, 0.5},
      {"eyeBlink_L", 0.14, 0.24, 1.0},
      {"eyeBlink_R", 0.17, 0.27, 1.0},
      {"eyeBlink_L", 0.70, 0.79, 1.0},
      {"eyeBlink_R", 0.55, 0.64, 1.0},
      {"mouthSmile_L", 0.30, 0.72, 0.9},
      {"mouthSmile_R", 0.38, 0.80, 0.75},
      {"browRaise_L", 0.08, 0.42, 0.8},
      {"browRaise_R", 0.48, 0.82, 0.8},
      {"browInnerUp", 0.36, 0.66, 0.9},
      {"mouthPucker", 0.76, 0.99, 0.9},
      {"cheekPuff_L", 0.44, 0.70, 0.8},
      {"cheekPuff_R", 0.56, 0.86, 0.8},
      {"mouthPucker", 0.0, 0.2, 0.4},
      {"browInnerUp", 0.84, 1.0, 0.5},
  }};
  WeightCurves curves;
  curves.fps = fps;
  curves.names = head.shapes.names;
  const int ns = static_cast<int>(curves.names.size());
  curves.W = MatrixXfR::Zero(frames, ns);
  curves.times.resize(static_cast<size_t>(frames));
  for (int k = 0; k < frames; ++k) {
    curves.times[k] = k / fps;
    const double t = frames > 1 ? static_cast<double>(k) / (frames - 1) : 0.0;
    for (const Bump& b : bumps) {
      const int s = head.shapes.find(b.name);
      if (s < 0 || t <= b.start || t >= b.end) continue;
      const double x = (t - b.start) / (b.end - b.start);
      curves.W(k, s) += static_cast<float>(b.peak * 0.5 * (1.0 - std::cos(2.0 * kPi * x)));
    }
  }
  curves.W = curves.W.cwiseMin(1.0f);
  return curves;
}

}  // namespace hanimface
