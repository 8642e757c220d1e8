// One file of about 1,050 lines on purpose: the rasterizer, its shading, the region colouring and
// the label placement all draw into the one layout render_mesh plans (RenderSetup, Layout,
// PixelBuffers), and splitting them would put those types in an internal header for one caller.
#include "hanimface/render/render.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>

#include <stb_easy_font.h>
#include <stb_image_write.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>
#include <optional>
#include <ostream>
#include <set>

namespace hanimface {

namespace {

constexpr int kMaxImageSide = 16384;

std::uint8_t to_byte(double v) { return static_cast<std::uint8_t>(v <= 0 ? 0 : v >= 255 ? 255 : static_cast<int>(v + 0.5)); }

Rgb scale_rgb(Rgb c, double k) { return {to_byte(c[0] * k), to_byte(c[1] * k), to_byte(c[2] * k)}; }

Rgb blend(Rgb under, Rgb over, double alpha) {
  return {to_byte(under[0] + (over[0] - under[0]) * alpha), to_byte(under[1] + (over[1] - under[1]) * alpha),
          to_byte(under[2] + (over[2] - under[2]) * alpha)};
}

void fill_rect(Image& img, int x0, int y0, int x1, int y1, Rgb c, double alpha = 1.0) {
  x0 = std::max(x0, 0);
  y0 = std::max(y0, 0);
  x1 = std::min(x1, img.width);
  y1 = std::min(y1, img.height);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) img.set(x, y, alpha >= 1.0 ? c : blend(img.at(x, y), c, alpha));
}

void fill_disc(Image& img, double cx, double cy, double r, Rgb c) {
  const int x0 = static_cast<int>(std::floor(cx - r)), x1 = static_cast<int>(std::ceil(cx + r));
  const int y0 = static_cast<int>(std::floor(cy - r)), y1 = static_cast<int>(std::ceil(cy + r));
  for (int y = std::max(y0, 0); y <= std::min(y1, img.height - 1); ++y)
    for (int x = std::max(x0, 0); x <= std::min(x1, img.width - 1); ++x) {
      const double dx = x + 0.5 - cx, dy = y + 0.5 - cy;
      if (dx * dx + dy * dy <= r * r) img.set(x, y, c);
    }
}

// stb_easy_font indexes its glyph table with (char - 32), so anything outside printable ASCII
// would read out of bounds.
std::string printable(const std::string& text) {
  std::string out = text;
  for (char& ch : out) {
    const auto u = static_cast<unsigned char>(ch);
    if (ch != '\n' && (u < 32 || u > 126)) ch = '?';
  }
  return out;
}

int line_count(const std::string& text) { return 1 + static_cast<int>(std::count(text.begin(), text.end(), '\n')); }

// Glyphs of stb_easy_font reach 9 font pixels below the line top (descenders included); lines are 12 apart.
constexpr int kGlyphHeight = 9;
constexpr int kLineAdvance = 12;

std::string format_value(double v) { return fmt::format("{:.4g}", v); }

Rgb hsv(double h, double s, double v) {
  h = (h - std::floor(h)) * 6.0;
  const int i = static_cast<int>(h) % 6;
  const double f = h - std::floor(h);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = 0, g = 0, b = 0;
  switch (i) {
    case 0:
      r = v, g = t, b = p;
      break;
    case 1:
      r = q, g = v, b = p;
      break;
    case 2:
      r = p, g = v, b = t;
      break;
    case 3:
      r = p, g = q, b = v;
      break;
    case 4:
      r = t, g = p, b = v;
      break;
    default:
      r = v, g = p, b = q;
      break;
  }
  return {to_byte(r * 255), to_byte(g * 255), to_byte(b * 255)};
}

// Well separated colours (after Trubetskoy's list), without the very dark ones and the greys that
// would hide borders or look like unlabelled surface.
constexpr std::array<Rgb, 16> kPalette{{{230, 25, 75},
                                        {60, 180, 75},
                                        {255, 225, 25},
                                        {0, 130, 200},
                                        {245, 130, 48},
                                        {145, 30, 180},
                                        {70, 240, 240},
                                        {240, 50, 230},
                                        {210, 245, 60},
                                        {250, 190, 212},
                                        {0, 128, 128},
                                        {220, 190, 255},
                                        {170, 110, 40},
                                        {170, 255, 195},
                                        {128, 128, 0},
                                        {255, 215, 180}}};

Rgb palette_color(int index) {
  if (index < static_cast<int>(kPalette.size())) return kPalette[index];
  // Past the palette a golden-ratio hue walk keeps successive colours far apart.
  return hsv(0.13 + 0.6180339887 * index, 0.6, 0.92);
}

// Screen placement of the mesh: pixel = centre + scale * (projected - projected centre).
struct Projection {
  ViewAxes axes;
  double scale = 1.0;
  double u_centre = 0.0, v_centre = 0.0;
  double x_centre = 0.0, y_centre = 0.0;
  Eigen::Vector3d screen(const Eigen::Vector3d& p) const {
    return {x_centre + scale * (p.dot(axes.right) - u_centre), y_centre - scale * (p.dot(axes.up) - v_centre),
            p.dot(axes.toward)};
  }
};

struct Rect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
};

Projection fit_projection(const BoundingBox& box, View view, const Rect& area, double margin) {
  Projection proj;
  proj.axes = view_axes(view);
  double umin = std::numeric_limits<double>::infinity(), umax = -umin, vmin = umin, vmax = -umin;
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d p((corner & 1) ? box.max.x() : box.min.x(), (corner & 2) ? box.max.y() : box.min.y(),
                            (corner & 4) ? box.max.z() : box.min.z());
    const double u = p.dot(proj.axes.right), v = p.dot(proj.axes.up);
    umin = std::min(umin, u), umax = std::max(umax, u), vmin = std::min(vmin, v), vmax = std::max(vmax, v);
  }
  const double usable = std::max(0.0, 1.0 - 2.0 * margin);
  const double du = umax - umin, dv = vmax - vmin;
  double s = std::numeric_limits<double>::infinity();
  if (du > 0) s = std::min(s, area.width() * usable / du);
  if (dv > 0) s = std::min(s, area.height() * usable / dv);
  if (!std::isfinite(s)) s = 1.0;  // a single point: any scale will do
  proj.scale = s;
  proj.u_centre = 0.5 * (umin + umax);
  proj.v_centre = 0.5 * (vmin + vmax);
  proj.x_centre = area.x0 + 0.5 * area.width();
  proj.y_centre = area.y0 + 0.5 * area.height();
  return proj;
}

void validate(const Mesh& mesh, const Eigen::MatrixXi& F, const Eigen::MatrixXd& V, const RenderLayers& layers,
              const RenderOptions& options) {
  if (options.width < 16 || options.height < 16 || options.width > kMaxImageSide || options.height > kMaxImageSide)
    throw Error(
        fmt::format("render: image size {}x{} is outside 16..{} pixels per side", options.width, options.height, kMaxImageSide));
  const Eigen::Index n = mesh.num_vertices();
  if (V.cols() != 3 || V.rows() != n)
    throw Error(fmt::format("render: positions are {}x{}, expected {}x3 (the mesh's vertex count)", V.rows(), V.cols(), n));
  if (!V.allFinite()) throw Error("render: positions contain NaN or infinite coordinates");
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < 0 || F(f, k) >= n)
        throw Error(fmt::format("render: triangle {} uses vertex {}, the mesh has {} vertices", f, F(f, k), n));
  if (layers.labels.size() != 0) {
    if (layers.labels.size() != n) throw Error(fmt::format("render: {} region labels for {} vertices", layers.labels.size(), n));
    if (layers.labels.minCoeff() < -1)
      throw Error(fmt::format("render: region label {} is below -1 (the no-region label)", layers.labels.minCoeff()));
  }
  if (layers.values.size() != 0) {
    if (layers.values.size() != n) throw Error(fmt::format("render: {} heatmap values for {} vertices", layers.values.size(), n));
    if (!layers.values.allFinite()) throw Error("render: heatmap values contain NaN or infinity");
  }
  if (layers.colors.rows() != 0 && layers.colors.rows() != n)
    throw Error(fmt::format("render: {} surface colours for {} vertices", layers.colors.rows(), n));
  for (const FeaturePoint& p : layers.points)
    if (p.vertex < 0 || p.vertex >= n)
      throw Error(fmt::format("render: feature point '{}' is vertex {}, the mesh has {} vertices", p.name, p.vertex, n));
}

}  // namespace

Image::Image(int w, int h, Rgb fill) : width(w), height(h), pixels(static_cast<size_t>(w) * h * 3) {
  for (size_t i = 0; i < pixels.size(); i += 3) {
    pixels[i] = fill[0];
    pixels[i + 1] = fill[1];
    pixels[i + 2] = fill[2];
  }
}

View parse_view(const std::string& name) {
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "front") return View::Front;
  if (lower == "left") return View::Left;
  if (lower == "right") return View::Right;
  if (lower == "top") return View::Top;
  throw Error(fmt::format("unknown view '{}', expected one of: front, left, right, top", name));
}

std::string view_name(View view) {
  switch (view) {
    case View::Front:
      return "front";
    case View::Left:
      return "left";
    case View::Right:
      return "right";
    case View::Top:
      return "top";
  }
  return "front";
}

ViewAxes view_axes(View view) {
  using V3 = Eigen::Vector3d;
  switch (view) {
    case View::Left:
      return {V3(0, 0, -1), V3(0, 1, 0), V3(1, 0, 0)};
    case View::Right:
      return {V3(0, 0, 1), V3(0, 1, 0), V3(-1, 0, 0)};
    case View::Top:
      return {V3(1, 0, 0), V3(0, 0, -1), V3(0, 1, 0)};
    case View::Front:
      break;
  }
  return {V3(1, 0, 0), V3(0, 1, 0), V3(0, 0, 1)};
}

Rgb colormap(double t) {
  // viridis at 10 evenly spaced stops, linearly interpolated.
  static constexpr std::array<Rgb, 10> stops{{{0x44, 0x01, 0x54},
                                              {0x48, 0x28, 0x78},
                                              {0x3e, 0x4a, 0x89},
                                              {0x31, 0x68, 0x8e},
                                              {0x26, 0x82, 0x8e},
                                              {0x1f, 0x9e, 0x89},
                                              {0x35, 0xb7, 0x79},
                                              {0x6d, 0xcd, 0x59},
                                              {0xb4, 0xde, 0x2c},
                                              {0xfd, 0xe7, 0x25}}};
  if (!(t > 0)) t = 0;  // NaN too
  if (t > 1) t = 1;
  const double x = t * (stops.size() - 1);
  const size_t i = std::min(static_cast<size_t>(x), stops.size() - 2);
  return blend(stops[i], stops[i + 1], x - static_cast<double>(i));
}

Rgb region_color(int label) { return label < 0 ? Rgb{200, 200, 200} : palette_color(label % static_cast<int>(kPalette.size())); }

namespace {

// Squared distance of two colours, weighted for the eye (red 2, green 4, blue 3: a cheap
// stand-in for a perceptual space that keeps the pink/apricot-like pairs apart).
double colour_distance(Rgb a, Rgb b) {
  const double dr = a[0] - b[0], dg = a[1] - b[1], db = a[2] - b[2];
  return 2 * dr * dr + 4 * dg * dg + 3 * db * db;
}

// Colour the region graph: no two neighbours share a palette colour (while the palette lasts),
// each region takes, among the colours its neighbours leave free, the one furthest from the
// colours around it (neighbours, then their neighbours at half weight), with the least used one
// winning near-ties, so that every colour is used and similar colours stay apart. Regions are
// taken most constrained first (DSATUR: most differently coloured neighbours, then most
// neighbours).
std::vector<Rgb> colour_region_graph(const std::vector<std::set<int>>& neighbours) {
  const int n = static_cast<int>(neighbours.size());
  const int P = static_cast<int>(kPalette.size());
  std::vector<int> slot(static_cast<size_t>(n), -1), uses(static_cast<size_t>(P), 0);
  std::vector<std::set<int>> seen(static_cast<size_t>(n));  // slots around each region
  int generated = P;
  for (int step = 0; step < n; ++step) {
    int r = -1;
    for (int c = 0; c < n; ++c) {
      if (slot[static_cast<size_t>(c)] >= 0) continue;
      if (r < 0 || seen[static_cast<size_t>(c)].size() > seen[static_cast<size_t>(r)].size() ||
          (seen[static_cast<size_t>(c)].size() == seen[static_cast<size_t>(r)].size() &&
           neighbours[static_cast<size_t>(c)].size() > neighbours[static_cast<size_t>(r)].size()))
        r = c;
    }
    std::vector<std::pair<Rgb, double>> around;  // colour, weight
    for (int nb : neighbours[static_cast<size_t>(r)]) {
      if (slot[static_cast<size_t>(nb)] >= 0) around.emplace_back(palette_color(slot[static_cast<size_t>(nb)]), 1.0);
      for (int nn : neighbours[static_cast<size_t>(nb)])
        if (nn != r && slot[static_cast<size_t>(nn)] >= 0) around.emplace_back(palette_color(slot[static_cast<size_t>(nn)]), 0.5);
    }
    int chosen = -1;
    double best = -1;
    for (int k = 0; k < P; ++k) {
      if (seen[static_cast<size_t>(r)].count(k)) continue;
      double nearest = 1e18;
      for (const auto& [c, w] : around) nearest = std::min(nearest, colour_distance(palette_color(k), c) / w);
      // Least used first among colours about as far from their surroundings.
      const double score = std::min(nearest, 6e4) - 2e3 * uses[static_cast<size_t>(k)];
      if (score > best) best = score, chosen = k;
    }
    if (chosen < 0) chosen = generated++;  // every palette colour is taken around r
    else ++uses[static_cast<size_t>(chosen)];
    slot[static_cast<size_t>(r)] = chosen;
    for (int nb : neighbours[static_cast<size_t>(r)]) seen[static_cast<size_t>(nb)].insert(chosen);
  }
  std::vector<Rgb> colours;
  colours.reserve(slot.size());
  for (int sl : slot) colours.push_back(palette_color(sl));
  return colours;
}

void add_mesh_adjacency(const Eigen::MatrixXi& F, const Eigen::VectorXi& labels, std::vector<std::set<int>>& neighbours) {
  const int num_regions = static_cast<int>(neighbours.size());
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a < 0 || b < 0 || a >= labels.size() || b >= labels.size()) continue;
      const int la = labels[a], lb = labels[b];
      if (la == lb || la < 0 || lb < 0 || la >= num_regions || lb >= num_regions) continue;
      neighbours[static_cast<size_t>(la)].insert(lb);
      neighbours[static_cast<size_t>(lb)].insert(la);
    }
}

}  // namespace

std::vector<Rgb> region_colors(const Eigen::MatrixXi& F, const Eigen::VectorXi& labels, int num_regions) {
  std::vector<std::set<int>> neighbours(static_cast<size_t>(std::max(num_regions, 0)));
  add_mesh_adjacency(F, labels, neighbours);
  return colour_region_graph(neighbours);
}

std::array<int, 2> text_size(const std::string& text, int scale) {
  std::string buf = printable(text);
  const int w = stb_easy_font_width(buf.data());
  return {w * scale, ((line_count(buf) - 1) * kLineAdvance + kGlyphHeight) * scale};
}

void draw_text(Image& image, int x, int y, const std::string& text, int scale, Rgb color, bool box) {
  std::string buf = printable(text);
  if (buf.empty()) return;
  scale = std::max(scale, 1);
  if (box) {
    const auto [w, h] = text_size(buf, scale);
    const int pad = 2 * scale;
    fill_rect(image, x - pad, y - pad, x + w + pad, y + h + pad, {0, 0, 0}, 0.62);
  }
  // Room for 16 quads (64 bytes each) per character: a digit such as 8 takes more than 4, and a
  // short buffer silently drops the last glyphs.
  std::vector<char> vbuf((buf.size() + 1) * 16 * 64);
  const int quads = stb_easy_font_print(0.f, 0.f, buf.data(), nullptr, vbuf.data(), static_cast<int>(vbuf.size()));
  for (int q = 0; q < quads; ++q) {
    // A quad is 4 vertices of 16 bytes (x, y, z floats, RGBA); corners 0 and 2 are opposite.
    float v0[2], v2[2];
    std::memcpy(v0, vbuf.data() + q * 64, sizeof v0);
    std::memcpy(v2, vbuf.data() + q * 64 + 32, sizeof v2);
    const int qx0 = static_cast<int>(std::lround(std::min(v0[0], v2[0]))),
              qx1 = static_cast<int>(std::lround(std::max(v0[0], v2[0])));
    const int qy0 = static_cast<int>(std::lround(std::min(v0[1], v2[1]))),
              qy1 = static_cast<int>(std::lround(std::max(v0[1], v2[1])));
    fill_rect(image, x + qx0 * scale, y + qy0 * scale, x + qx1 * scale, y + qy1 * scale, color);
  }
}

ValueRange heatmap_range(const Eigen::VectorXd& values, const RenderOptions& options) {
  if (values.size() == 0) throw Error("render: no heatmap values to take a range of");
  ValueRange r{options.value_min.value_or(values.minCoeff()), options.value_max.value_or(values.maxCoeff())};
  if (!std::isfinite(r.min) || !std::isfinite(r.max) || r.min > r.max)
    throw Error(fmt::format("render: heatmap range [{}, {}] is not a finite, increasing range", r.min, r.max));
  return r;
}

namespace {

// Labels (point names, region numbers) placed so that none covers another: the rects already
// taken, and a search from the preferred spots outward in rings around the anchor.
class LabelPlacer {
 public:
  explicit LabelPlacer(Rect bounds) : bounds_(bounds) {}
  void take(const Rect& r) { taken_.push_back(r); }
  bool fits(const Rect& r) const {
    if (r.x0 < bounds_.x0 || r.y0 < bounds_.y0 || r.x1 > bounds_.x1 || r.y1 > bounds_.y1) return false;
    return std::none_of(taken_.begin(), taken_.end(),
                        [&](const Rect& t) { return r.x0 < t.x1 && t.x0 < r.x1 && r.y0 < t.y1 && t.y0 < r.y1; });
  }
  /// The first free rect of size w x h among `preferred` (top-left corners), then on rings of
  /// growing radius around (ax, ay) up to `reach` pixels; nullopt when none is free.
  std::optional<Rect> find(double ax, double ay, int w, int h, const std::vector<std::array<int, 2>>& preferred,
                           int reach) const {
    for (const auto& [x, y] : preferred)
      if (const Rect r{x, y, x + w, y + h}; fits(r)) return r;
    const int step = std::max(4, h / 2);
    for (int radius = step; radius <= reach; radius += step) {
      const int around = std::max(8, static_cast<int>(2 * M_PI * radius / step));
      for (int k = 0; k < around; ++k) {
        const double a = 2 * M_PI * k / around;
        const int x = static_cast<int>(std::lround(ax + radius * std::cos(a) - w / 2.0));
        const int y = static_cast<int>(std::lround(ay + radius * std::sin(a) - h / 2.0));
        if (const Rect r{x, y, x + w, y + h}; fits(r)) return r;
      }
    }
    return std::nullopt;
  }

 private:
  Rect bounds_;
  std::vector<Rect> taken_;
};

// A line of the given width in pixels (a leader from a label to what it names), dark-edged so it
// reads on any colour.
void draw_line(Image& img, double x0, double y0, double x1, double y1, int width, Rgb colour) {
  const double len = std::hypot(x1 - x0, y1 - y0);
  const int steps = std::max(1, static_cast<int>(std::ceil(len)));
  for (const auto& [r, c] : {std::pair{0.5 * width + 1.0, Rgb{10, 10, 10}}, std::pair{0.5 * width, colour}})
    for (int i = 0; i <= steps; ++i) {
      const double t = static_cast<double>(i) / steps;
      fill_disc(img, x0 + t * (x1 - x0), y0 + t * (y1 - y0), r, c);
    }
}

// Where a leader line from (ax, ay) meets the rect.
std::array<double, 2> nearest_on_rect(const Rect& r, double ax, double ay) {
  return {std::clamp(ax, static_cast<double>(r.x0), static_cast<double>(r.x1)),
          std::clamp(ay, static_cast<double>(r.y0), static_cast<double>(r.y1))};
}

// What the stages of render_mesh share: the picture's size, the text scale and what is drawn.
struct RenderSetup {
  int W = 0, H = 0;
  int S = 1;    // text scale: 2 at 1024
  int pad = 4;  // 4 S
  bool heatmap = false, labelled = false;
  ValueRange range;  // the heatmap's
  int num_regions = 0;
};

// Where render_mesh puts the mesh and the panels around it.
struct Layout {
  Rect area;  // the mesh's part of the picture
  int title_scale = 1;
  std::string title;               // shortened to fit
  std::string max_text, min_text;  // the colour bar's ends
  int bar_w = 0, row_h = 0, swatch = 0;
  bool numbers = false;              // region numbers on the surface and in the legend
  std::vector<std::string> entries;  // the legend's lines
  int legend_columns = 0, legend_rows = 0, column_w = 0;
  int total_h = 0;  // the image's height: taller than H with the legend below
  bool legend_below = false;
};

// Layout: title strip on top, colour bar or legend on the right, the mesh in the rest. A legend
// that does not fit in one column on the right goes below the picture, in as many columns as
// the width takes, and the image grows to hold it: every region is listed.
Layout plan_layout(const RenderSetup& s, const RenderLayers& layers, const RenderOptions& options) {
  const int W = s.W, H = s.H, S = s.S, pad = s.pad;
  Layout l;
  l.area = Rect{0, 0, W, H};
  // The title shrinks, then loses its end, rather than running off the picture.
  l.title_scale = S + 1;
  l.title = printable(options.title);
  while (l.title_scale > 1 && text_size(l.title, l.title_scale)[0] > W - 2 * pad) --l.title_scale;
  if (text_size(l.title, l.title_scale)[0] > W - 2 * pad) {
    while (!l.title.empty() && text_size(l.title + "...", l.title_scale)[0] > W - 2 * pad) l.title.pop_back();
    l.title += "...";
  }
  if (!l.title.empty()) l.area.y0 = text_size(l.title, l.title_scale)[1] + 2 * pad;
  l.max_text = s.heatmap ? format_value(s.range.max) : "";
  l.min_text = s.heatmap ? format_value(s.range.min) : "";
  l.bar_w = 14 * S;
  l.row_h = (kGlyphHeight + 4) * S;
  l.swatch = kGlyphHeight * S;
  const bool legend = !s.heatmap && s.labelled && options.draw_legend && !layers.region_names.empty();
  l.numbers = legend && options.draw_region_numbers;
  l.total_h = H;
  if (s.heatmap) {
    const int text_w = std::max(text_size(l.max_text, S)[0], text_size(l.min_text, S)[0]);
    l.area.x1 = W - (pad + l.bar_w + pad + text_w + 2 * pad);
  } else if (legend) {
    const int n = static_cast<int>(layers.region_names.size());
    for (int r = 0; r < n; ++r)
      l.entries.push_back(l.numbers ? fmt::format("{:>3} {}", r + 1, layers.region_names[static_cast<size_t>(r)])
                                    : layers.region_names[static_cast<size_t>(r)]);
    int text_w = 0;
    for (const auto& e : l.entries) text_w = std::max(text_w, text_size(e, S)[0]);
    l.column_w = l.swatch + pad + text_w + 3 * pad;
    if (n * l.row_h <= H - l.area.y0 - 2 * pad && l.column_w <= W / 3) {
      l.legend_columns = 1;
      l.legend_rows = n;
      l.area.x1 = W - l.column_w;
    } else {
      l.legend_below = true;
      l.column_w = std::min(l.column_w, W - 2 * pad);
      l.legend_columns = std::max(1, (W - 2 * pad) / l.column_w);
      l.legend_rows = (n + l.legend_columns - 1) / l.legend_columns;
      l.total_h = H + l.legend_rows * l.row_h + 2 * pad;
      if (l.total_h > kMaxImageSide)
        throw Error(
            fmt::format("render: a legend of {} regions needs a {}-pixel tall image (at most {})", n, l.total_h, kMaxImageSide));
    }
  }
  if (l.area.width() < 8 || l.area.height() < 8) l.area = Rect{0, 0, W, H};  // too small for panels: draw over them
  return l;
}

// The mesh as drawn: its triangles, positions and their projection P (x, y in pixels, depth,
// larger = nearer).
struct ScreenMesh {
  const Eigen::MatrixXi& F;
  const Eigen::MatrixXd& V;
  const Eigen::MatrixXd& P;
};

// Per pixel of the picture: the nearest triangle (-1 = none), its depth, and its region (-2 = no
// surface; empty without labels).
struct PixelBuffers {
  std::vector<float> depth;
  std::vector<int> tri;
  std::vector<int> label;
};

// Z-buffer pass: keep the nearest triangle per pixel, shade afterwards so each pixel is shaded
// once. Barycentrics are recomputed then rather than stored: the buffers' page faults cost more
// than the arithmetic.
PixelBuffers rasterize(const ScreenMesh& m, const Rect& area, int W, int H) {
  const Eigen::MatrixXi& F = m.F;
  const Eigen::MatrixXd& P = m.P;
  const size_t npix = static_cast<size_t>(W) * H;
  PixelBuffers buffers{std::vector<float>(npix, -std::numeric_limits<float>::infinity()), std::vector<int>(npix, -1), {}};
  std::vector<float>& depth = buffers.depth;
  std::vector<int>& tri = buffers.tri;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    const double x0 = P(a, 0), y0 = P(a, 1), x1 = P(b, 0), y1 = P(b, 1), x2 = P(c, 0), y2 = P(c, 1);
    const double area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
    if (std::abs(area2) < 1e-12) continue;  // seen edge-on
    // Clamped as doubles first: a frame far outside the fitted box must not overflow int.
    auto pixel = [](double v, int lo, int hi) { return static_cast<int>(std::clamp(v, lo - 1.0, hi + 1.0)); };
    const int px0 = std::max(area.x0, pixel(std::floor(std::min({x0, x1, x2})), area.x0, area.x1));
    const int px1 = std::min(area.x1 - 1, pixel(std::ceil(std::max({x0, x1, x2})), area.x0, area.x1));
    const int py0 = std::max(area.y0, pixel(std::floor(std::min({y0, y1, y2})), area.y0, area.y1));
    const int py1 = std::min(area.y1 - 1, pixel(std::ceil(std::max({y0, y1, y2})), area.y0, area.y1));
    const double inv = 1.0 / area2;
    for (int py = py0; py <= py1; ++py) {
      const double cy = py + 0.5;
      for (int px = px0; px <= px1; ++px) {
        const double cx = px + 0.5;
        // Dividing by the signed area makes back faces pass the same inside test.
        const double w0 = ((x1 - cx) * (y2 - cy) - (x2 - cx) * (y1 - cy)) * inv;
        const double w1 = ((x2 - cx) * (y0 - cy) - (x0 - cx) * (y2 - cy)) * inv;
        const double w2 = 1.0 - w0 - w1;
        constexpr double eps = -1e-9;
        if (w0 < eps || w1 < eps || w2 < eps) continue;
        const float d = static_cast<float>(w0 * P(a, 2) + w1 * P(b, 2) + w2 * P(c, 2));
        const size_t i = static_cast<size_t>(py) * W + px;
        if (d > depth[i]) {
          depth[i] = d;
          tri[i] = static_cast<int>(f);
        }
      }
    }
  }
  return buffers;
}

// Barycentric weights of a covered pixel in its triangle.
void pixel_weights(const ScreenMesh& m, int px, int py, int f, double w[3]) {
  const Eigen::MatrixXd& P = m.P;
  const int c0 = m.F(f, 0), c1 = m.F(f, 1), c2 = m.F(f, 2);
  const double x0 = P(c0, 0), y0 = P(c0, 1), x1 = P(c1, 0), y1 = P(c1, 1), x2 = P(c2, 0), y2 = P(c2, 1);
  const double cx = px + 0.5, cy = py + 0.5;
  const double inv = 1.0 / ((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0));
  // Clamped: the inside test allowed a hair of negative weight.
  w[0] = std::max(0.0, ((x1 - cx) * (y2 - cy) - (x2 - cx) * (y1 - cy)) * inv);
  w[1] = std::max(0.0, ((x2 - cx) * (y0 - cy) - (x0 - cx) * (y2 - cy)) * inv);
  w[2] = std::max(0.0, 1.0 - w[0] - w[1]);
}

// Region of every pixel: its triangle's corner nearest the pixel.
std::vector<int> label_pixels(const ScreenMesh& m, const std::vector<int>& tri, const Eigen::VectorXi& labels, const Rect& area,
                              int W) {
  std::vector<int> pixel_label(tri.size(), -2);  // -2 = no surface
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const size_t i = static_cast<size_t>(py) * W + px;
      const int f = tri[i];
      if (f < 0) continue;
      double w[3];
      pixel_weights(m, px, py, f, w);
      const int nearest = w[0] >= w[1] ? (w[0] >= w[2] ? 0 : 2) : (w[1] >= w[2] ? 1 : 2);
      pixel_label[i] = labels[m.F(f, nearest)];
    }
  return pixel_label;
}

// Colours: regions that share a mesh edge or touch in the picture (the lips and the teeth of a
// face are separate meshes) are neighbours.
std::vector<Rgb> picture_region_colours(const Eigen::MatrixXi& F, const Eigen::VectorXi& labels, int num_regions,
                                        const std::vector<int>& pixel_label, const Rect& area, int W) {
  std::vector<std::set<int>> neighbours(static_cast<size_t>(num_regions));
  add_mesh_adjacency(F, labels, neighbours);
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const size_t i = static_cast<size_t>(py) * W + px;
      const int a = pixel_label[i];
      if (a < 0) continue;
      for (const size_t j : {i + 1, i + static_cast<size_t>(W)}) {
        if ((j == i + 1 && px + 1 >= area.x1) || (j != i + 1 && py + 1 >= area.y1)) continue;
        const int b = pixel_label[j];
        if (b < 0 || b == a) continue;
        neighbours[static_cast<size_t>(a)].insert(b);
        neighbours[static_cast<size_t>(b)].insert(a);
      }
    }
  return colour_region_graph(neighbours);
}

// Shading pass: headlight Lambert over the region, heatmap or base colour of every covered pixel.
void shade_pixels(Image& img, const ScreenMesh& m, const PixelBuffers& buffers, const std::vector<Rgb>& colours,
                  const RenderSetup& s, const RenderLayers& layers, const RenderOptions& options, const Eigen::Vector3d& light,
                  const Rect& area, RenderInfo& out) {
  const Eigen::MatrixXi& F = m.F;
  const Eigen::MatrixXd& V = m.V;
  const Eigen::MatrixXd N = options.smooth_shading ? vertex_normals(V, F) : Eigen::MatrixXd();
  const double span = s.range.max - s.range.min;
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const size_t i = static_cast<size_t>(py) * s.W + px;
      const int f = buffers.tri[i];
      if (f < 0) continue;
      ++out.pixels_covered;
      const int corner[3] = {F(f, 0), F(f, 1), F(f, 2)};
      double w[3];
      pixel_weights(m, px, py, f, w);
      Eigen::Vector3d normal = Eigen::Vector3d::Zero();
      if (options.smooth_shading)
        for (int k = 0; k < 3; ++k) normal += w[k] * N.row(corner[k]).transpose();
      if (normal.squaredNorm() < 1e-12) {
        const Eigen::Vector3d A = V.row(corner[0]), B = V.row(corner[1]), C = V.row(corner[2]);
        normal = (B - A).cross(C - A);
      }
      const double len = normal.norm();
      const double lambert = len > 0 ? std::abs(normal.dot(light)) / len : 1.0;
      const double shade = options.ambient + (1.0 - options.ambient) * lambert;
      Rgb colour = options.base_color;
      if (layers.colors.rows() != 0)
        for (int c = 0; c < 3; ++c) {
          double value = 0;
          for (int k = 0; k < 3; ++k) value += w[k] * layers.colors(corner[k], c);
          colour[c] = static_cast<std::uint8_t>(std::clamp(std::lround(value), 0L, 255L));
        }
      if (s.labelled && !s.heatmap && buffers.label[i] >= 0) colour = colours[static_cast<size_t>(buffers.label[i])];
      if (s.heatmap) {
        double value = 0;
        for (int k = 0; k < 3; ++k) value += w[k] * layers.values[corner[k]];
        colour = colormap(span > 0 ? (value - s.range.min) / span : 0.5);
      }
      img.set(px, py, scale_rgb(colour, shade));
    }
}

// Region borders: darken both sides where the nearest vertex's label changes between pixels.
void draw_borders(Image& img, const std::vector<int>& pixel_label, const Rect& area, int W) {
  std::vector<char> border(pixel_label.size(), 0);
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const size_t i = static_cast<size_t>(py) * W + px;
      if (pixel_label[i] == -2) continue;
      if (px + 1 < area.x1 && pixel_label[i + 1] != -2 && pixel_label[i + 1] != pixel_label[i]) border[i] = border[i + 1] = 1;
      if (py + 1 < area.y1 && pixel_label[i + W] != -2 && pixel_label[i + W] != pixel_label[i]) border[i] = border[i + W] = 1;
    }
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px)
      if (border[static_cast<size_t>(py) * W + px]) img.set(px, py, scale_rgb(img.at(px, py), 0.3));
}

// A feature point seen from the camera, at its pixel position.
struct Placed {
  double x, y;
  const FeaturePoint* point;
};

// Feature points: visible when, somewhere in the 3x3 pixels around the projected vertex, the
// nearest surface is not in front of it by more than the tolerance. Beside empty pixels (a
// silhouette, where the surface is seen at a grazing angle and its depth changes fast between
// pixels) a looser bound applies, still strict enough that a point on a far rim seen past a
// near one stays hidden.
std::vector<Placed> visible_points(const Eigen::MatrixXd& P, const PixelBuffers& buffers, const std::vector<FeaturePoint>& points,
                                   const BoundingBox& box, double point_depth_tolerance, const Rect& area, int W, int H,
                                   RenderInfo& out) {
  const double diagonal = box.diagonal() > 0 ? box.diagonal() : 1.0;
  const double tolerance = point_depth_tolerance * diagonal;
  const double silhouette_tolerance = std::max(tolerance, 0.1 * diagonal);
  std::vector<Placed> visible;
  for (const FeaturePoint& p : points) {
    const double sx = P(p.vertex, 0), sy = P(p.vertex, 1), sd = P(p.vertex, 2);
    const int ix = static_cast<int>(std::floor(std::clamp(sx, -2.0, W + 2.0)));
    const int iy = static_cast<int>(std::floor(std::clamp(sy, -2.0, H + 2.0)));
    bool seen = false;
    if (ix >= area.x0 && ix < area.x1 && iy >= area.y0 && iy < area.y1) {
      bool empty_beside = false;
      float nearest = -std::numeric_limits<float>::infinity();
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int qx = ix + dx, qy = iy + dy;
          if (qx < area.x0 || qx >= area.x1 || qy < area.y0 || qy >= area.y1) continue;
          const size_t i = static_cast<size_t>(qy) * W + qx;
          if (buffers.tri[i] < 0) {
            empty_beside = true;
            continue;
          }
          if (buffers.depth[i] <= sd + tolerance) seen = true;
          nearest = std::max(nearest, buffers.depth[i]);
        }
      if (!seen && empty_beside) seen = !std::isfinite(nearest) || nearest - sd <= silhouette_tolerance;
    }
    if (seen) {
      visible.push_back({sx, sy, &p});
      ++out.points_drawn;
    } else {
      ++out.points_hidden;
    }
  }
  return visible;
}

// Sizes of the point marks and label boxes.
struct LabelStyle {
  int S = 1;            // text scale
  double dot_r = 0.0;   // the red dot
  double ring_r = 0.0;  // its dark ring
  int box_pad = 0;      // around a label's text
};

LabelStyle label_style(int S) {
  LabelStyle st;
  st.S = S;
  st.dot_r = 2.5 * S + 0.5;
  st.ring_r = st.dot_r + 1.5 * S;
  st.box_pad = 2 * S;
  return st;
}

struct Label {
  Rect rect;
  std::string text;
  double ax, ay;  // what it names; a leader line joins them when the label is not beside it
  bool leader;
};

// Region numbers, each on its region's visible part (the pixel nearest the part's centroid),
// smallest regions first: they have the least room.
void place_region_numbers(LabelPlacer& placer, std::vector<Label>& labels_drawn, const std::vector<int>& pixel_label,
                          int num_regions, int num_names, const Rect& area, int W, int H, const LabelStyle& st, RenderInfo& out) {
  const int S = st.S, box_pad = st.box_pad;
  const auto add_label = [&](const std::string& text, double ax, double ay, const std::vector<std::array<int, 2>>& preferred,
                             bool beside_first) {
    const auto [tw, th] = text_size(text, S);
    const int w = tw + 2 * box_pad, h = th + 2 * box_pad;
    std::optional<Rect> r = placer.find(ax, ay, w, h, preferred, std::max(W, H) / 3);
    if (!r) {
      ++out.labels_unplaced;
      return;
    }
    placer.take(*r);
    const auto [lx, ly] = nearest_on_rect(*r, ax, ay);
    const double gap = std::hypot(lx - ax, ly - ay);
    const bool leader = !(beside_first && gap <= st.ring_r + 4 * S) && gap > 1.0;
    labels_drawn.push_back({*r, text, ax, ay, leader});
    ++out.labels_placed;
  };
  std::vector<double> sx(static_cast<size_t>(num_regions), 0), sy(static_cast<size_t>(num_regions), 0);
  std::vector<long long> count(static_cast<size_t>(num_regions), 0);
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const int l = pixel_label[static_cast<size_t>(py) * W + px];
      if (l < 0) continue;
      sx[static_cast<size_t>(l)] += px + 0.5, sy[static_cast<size_t>(l)] += py + 0.5, ++count[static_cast<size_t>(l)];
    }
  std::vector<double> best(static_cast<size_t>(num_regions), std::numeric_limits<double>::infinity());
  std::vector<std::array<double, 2>> anchor(static_cast<size_t>(num_regions));
  for (int l = 0; l < num_regions; ++l)
    if (count[static_cast<size_t>(l)] > 0)
      sx[static_cast<size_t>(l)] /= count[static_cast<size_t>(l)], sy[static_cast<size_t>(l)] /= count[static_cast<size_t>(l)];
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const int l = pixel_label[static_cast<size_t>(py) * W + px];
      if (l < 0) continue;
      const double d = std::hypot(px + 0.5 - sx[static_cast<size_t>(l)], py + 0.5 - sy[static_cast<size_t>(l)]);
      if (d < best[static_cast<size_t>(l)])
        best[static_cast<size_t>(l)] = d, anchor[static_cast<size_t>(l)] = {px + 0.5, py + 0.5};
    }
  std::vector<int> order;
  for (int l = 0; l < num_names; ++l)
    if (count[static_cast<size_t>(l)] > 0) order.push_back(l);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return count[static_cast<size_t>(a)] < count[static_cast<size_t>(b)]; });
  for (int l : order) {
    const std::string text = std::to_string(l + 1);
    const auto [tw, th] = text_size(text, S);
    const auto [ax, ay] = anchor[static_cast<size_t>(l)];
    const int x = static_cast<int>(std::lround(ax)) - tw / 2 - box_pad, y = static_cast<int>(std::lround(ay)) - th / 2 - box_pad;
    add_label(text, ax, ay, {{x, y}}, false);
  }
}

// Places every visible point's name (or, `numbered`, its number) in `trial`, where place_point_names
// says; `placed` gets the labels. Returns how many found no place.
int place_point_labels(bool numbered, const std::vector<Placed>& visible, const std::vector<FeaturePoint>& points,
                       const LabelStyle& st, LabelPlacer& trial, std::vector<Label>& placed) {
  const int S = st.S, box_pad = st.box_pad;
  const double ring_r = st.ring_r;
  int missed = 0;
  for (size_t k = 0; k < visible.size(); ++k) {
    const Placed& p = visible[k];
    if (p.point->name.empty()) continue;
    const std::string text = numbered ? std::to_string(static_cast<int>(p.point - points.data()) + 1) : p.point->name;
    const auto [tw, th] = text_size(text, S);
    const int right_x = static_cast<int>(std::lround(p.x + ring_r + 3 * S)) - box_pad;
    const int left_x = static_cast<int>(std::lround(p.x - ring_r - 3 * S)) - tw - box_pad;
    const int mid_y = static_cast<int>(std::lround(p.y)) - th / 2 - box_pad;
    const int step = th + 2 * box_pad + 1;
    std::vector<std::array<int, 2>> preferred;
    for (int dy : {0, -step, step, -2 * step, 2 * step})
      for (int x : {right_x, left_x}) preferred.push_back({x, mid_y + dy});
    const int w = tw + 2 * box_pad, h = th + 2 * box_pad;
    const std::optional<Rect> r = trial.find(p.x, p.y, w, h, preferred, 6 * step);
    if (!r) {
      ++missed;
      continue;
    }
    trial.take(*r);
    const auto [lx, ly] = nearest_on_rect(*r, p.x, p.y);
    placed.push_back({*r, text, p.x, p.y, std::hypot(lx - p.x, ly - p.y) > ring_r + 4 * S});
  }
  return missed;
}

// Point names: beside the dot on the right, else on the left, else a row or two up or down, else
// a little further out with a leader line. When that leaves a name without a place (a crowded
// face), every point gets its number instead, and the names go to a list below the picture:
// returns the list's entries (empty when every name found a place).
std::vector<std::string> place_point_names(LabelPlacer& placer, std::vector<Label>& labels_drawn,
                                           const std::vector<Placed>& visible, const std::vector<FeaturePoint>& points,
                                           const LabelStyle& st, RenderInfo& out) {
  std::vector<std::string> point_entries;
  LabelPlacer trial = placer;
  std::vector<Label> named;
  if (place_point_labels(false, visible, points, st, trial, named) == 0) {
    placer = trial;
    labels_drawn.insert(labels_drawn.end(), named.begin(), named.end());
    out.labels_placed += static_cast<int>(named.size());
  } else {
    std::vector<Label> numbered;
    out.labels_unplaced += place_point_labels(true, visible, points, st, placer, numbered);
    labels_drawn.insert(labels_drawn.end(), numbered.begin(), numbered.end());
    out.labels_placed += static_cast<int>(numbered.size());
    out.point_names_numbered = true;
    for (const Placed& p : visible)
      if (!p.point->name.empty())
        point_entries.push_back(fmt::format("{:>3} {}", static_cast<int>(p.point - points.data()) + 1, p.point->name));
  }
  return point_entries;
}

// Leader lines, then the labels, then the dots.
void draw_labels(Image& img, const std::vector<Label>& labels_drawn, const std::vector<Placed>& visible, const LabelStyle& st) {
  for (const Label& l : labels_drawn)
    if (l.leader) {
      const auto [lx, ly] = nearest_on_rect(l.rect, l.ax, l.ay);
      draw_line(img, l.ax, l.ay, lx, ly, std::max(1, st.S / 2), {255, 255, 255});
    }
  for (const Label& l : labels_drawn)
    draw_text(img, l.rect.x0 + st.box_pad, l.rect.y0 + st.box_pad, l.text, st.S, {255, 255, 255}, true);
  // Dots last so no name box covers a neighbouring point.
  for (const Placed& p : visible) {
    fill_disc(img, p.x, p.y, st.ring_r, {10, 10, 10});
    fill_disc(img, p.x, p.y, st.dot_r, {255, 64, 64});
  }
}

// Panels: the colour bar or the legend, the title, and the names of numbered points (which make
// the image taller).
Image draw_panels(Image img, const RenderSetup& s, const Layout& l, const std::vector<Rgb>& colours,
                  const std::vector<std::string>& point_entries, Rgb background, RenderInfo& out) {
  const int W = s.W, H = s.H, S = s.S, pad = s.pad;
  const Rect& area = l.area;
  if (s.heatmap) {
    const int bx0 = area.x1 + pad, bx1 = bx0 + l.bar_w;
    const int top = area.y0 + 4 * pad, bottom = H - 4 * pad;
    if (bottom - top > 2) {
      fill_rect(img, bx0 - 1, top - 1, bx1 + 1, bottom + 1, {230, 230, 230});
      for (int y = top; y < bottom; ++y) {
        const Rgb c = colormap(1.0 - static_cast<double>(y - top) / (bottom - top - 1));
        fill_rect(img, bx0, y, bx1, y + 1, c);
      }
      const int th = text_size(l.max_text, S)[1];
      draw_text(img, bx1 + 2 * pad, top, l.max_text, S, {255, 255, 255}, false);
      draw_text(img, bx1 + 2 * pad, bottom - th, l.min_text, S, {255, 255, 255}, false);
    }
  } else if (l.legend_columns > 0) {
    const int x_start = l.legend_below ? pad : area.x1 + pad;
    const int y_start = l.legend_below ? H + pad : area.y0 + pad;
    for (int r = 0; r < static_cast<int>(l.entries.size()); ++r) {
      const int x0 = x_start + (r / l.legend_rows) * l.column_w, y = y_start + (r % l.legend_rows) * l.row_h;
      fill_rect(img, x0, y, x0 + l.swatch, y + l.swatch, {10, 10, 10});
      fill_rect(img, x0 + 1, y + 1, x0 + l.swatch - 1, y + l.swatch - 1, colours[static_cast<size_t>(r)]);
      draw_text(img, x0 + l.swatch + pad, y, l.entries[static_cast<size_t>(r)], S, {255, 255, 255}, false);
    }
    out.legend_entries = static_cast<int>(l.entries.size());
  }
  if (!l.title.empty()) draw_text(img, pad, pad, l.title, l.title_scale, {255, 255, 255}, false);
  if (!point_entries.empty()) {
    // The names of the numbered points, in columns below everything else.
    int text_w = 0;
    for (const auto& e : point_entries) text_w = std::max(text_w, text_size(e, S)[0]);
    const int col_w = std::min(text_w + 3 * pad, W - 2 * pad);
    const int cols = std::max(1, (W - 2 * pad) / col_w);
    const int rows = (static_cast<int>(point_entries.size()) + cols - 1) / cols;
    const int extra = rows * l.row_h + 2 * pad;
    if (img.height + extra > kMaxImageSide)
      throw Error(fmt::format("render: the names of {} points need a {}-pixel tall image (at most {})", point_entries.size(),
                              img.height + extra, kMaxImageSide));
    Image full(W, img.height + extra, background);
    std::copy(img.pixels.begin(), img.pixels.end(), full.pixels.begin());
    for (int k = 0; k < static_cast<int>(point_entries.size()); ++k)
      draw_text(full, pad + (k / rows) * col_w, img.height + pad + (k % rows) * l.row_h, point_entries[static_cast<size_t>(k)], S,
                {255, 255, 255}, false);
    return full;
  }
  return img;
}

}  // namespace

Image render_mesh(const Mesh& mesh, const Eigen::MatrixXd& V, const RenderLayers& layers, const RenderOptions& options,
                  RenderInfo* info) {
  // Meshes built by hand may carry polygons only; the rasterizer needs triangles.
  Mesh triangulated;
  const Eigen::MatrixXi* Fp = &mesh.F;
  if (mesh.F.rows() == 0 && mesh.num_polygons() > 0) {
    triangulated = mesh;
    triangulate(triangulated);
    Fp = &triangulated.F;
  }
  validate(mesh, *Fp, V, layers, options);
  Eigen::MatrixXi visible_triangles;
  if (layers.colors.rows() != 0) {
    std::vector<int> keep;
    for (Eigen::Index f = 0; f < Fp->rows(); ++f)
      if (layers.colors((*Fp)(f, 0), 3) != 0 || layers.colors((*Fp)(f, 1), 3) != 0 || layers.colors((*Fp)(f, 2), 3) != 0)
        keep.push_back(static_cast<int>(f));
    visible_triangles = (*Fp)(keep, Eigen::all);
    Fp = &visible_triangles;
  }
  const Eigen::MatrixXi& F = *Fp;

  RenderSetup s;
  s.W = options.width, s.H = options.height;
  s.S = std::max(1, static_cast<int>(std::lround(std::min(s.W, s.H) / 512.0)));  // text scale: 2 at 1024
  s.pad = 4 * s.S;
  RenderInfo local;
  RenderInfo& out = info ? *info : local;
  out = RenderInfo{};

  s.heatmap = layers.values.size() != 0;
  s.labelled = layers.labels.size() != 0;
  if (s.heatmap) {
    s.range = heatmap_range(layers.values, options);
    out.value_range = s.range;
  }
  s.num_regions = s.labelled ? std::max(static_cast<int>(layers.region_names.size()), layers.labels.maxCoeff() + 1) : 0;

  const Layout layout = plan_layout(s, layers, options);
  const Rect& area = layout.area;
  Image img(s.W, layout.total_h, options.background);

  const BoundingBox box = options.fit_box ? *options.fit_box : bounding_box(V);
  const Projection proj = fit_projection(box, options.view, area, options.margin);
  out.camera.axes = proj.axes;
  out.camera.scale = proj.scale;
  out.camera.u_centre = proj.u_centre;
  out.camera.v_centre = proj.v_centre;
  out.camera.x_centre = proj.x_centre;
  out.camera.y_centre = proj.y_centre;
  const Eigen::Index n = V.rows();
  Eigen::MatrixXd P(n, 3);  // x, y in pixels, depth (larger = nearer)
  for (Eigen::Index v = 0; v < n; ++v) P.row(v) = proj.screen(V.row(v).transpose()).transpose();
  const ScreenMesh m{F, V, P};

  PixelBuffers buffers = rasterize(m, area, s.W, s.H);
  std::vector<Rgb> colours;
  if (s.labelled) {
    buffers.label = label_pixels(m, buffers.tri, layers.labels, area, s.W);
    colours = picture_region_colours(F, layers.labels, s.num_regions, buffers.label, area, s.W);
  }
  shade_pixels(img, m, buffers, colours, s, layers, options, proj.axes.toward, area, out);  // headlight
  if (s.labelled && options.draw_borders) draw_borders(img, buffers.label, area, s.W);

  const std::vector<Placed> visible =
      visible_points(P, buffers, layers.points, box, options.point_depth_tolerance, area, s.W, s.H, out);
  const LabelStyle st = label_style(s.S);
  LabelPlacer placer(Rect{0, area.y0, s.W, s.H});
  for (const Placed& p : visible) {
    const int r = static_cast<int>(std::ceil(st.ring_r));
    placer.take(
        {static_cast<int>(p.x) - r, static_cast<int>(p.y) - r, static_cast<int>(p.x) + r + 1, static_cast<int>(p.y) + r + 1});
  }
  std::vector<Label> labels_drawn;
  if (layout.numbers)
    place_region_numbers(placer, labels_drawn, buffers.label, s.num_regions, static_cast<int>(layers.region_names.size()), area,
                         s.W, s.H, st, out);
  std::vector<std::string> point_entries;
  if (options.draw_point_names) point_entries = place_point_names(placer, labels_drawn, visible, layers.points, st, out);
  draw_labels(img, labels_drawn, visible, st);

  return draw_panels(std::move(img), s, layout, colours, point_entries, options.background, out);
}

Image join_side_by_side(const std::vector<Image>& pictures, const std::vector<std::string>& captions,
                        const JoinOptions& options) {
  if (pictures.empty()) throw Error("join_side_by_side: no pictures to join");
  if (!captions.empty() && captions.size() != pictures.size())
    throw Error(fmt::format("join_side_by_side: {} captions for {} pictures", captions.size(), pictures.size()));
  if (options.caption_height < 0)
    throw Error(fmt::format("join_side_by_side: caption strip height {} is negative", options.caption_height));
  int w = 0, h = 0;
  for (const Image& img : pictures) w += img.width, h = std::max(h, img.height);
  const int strip = options.caption_height;
  Image out(w, h + strip, options.background);
  int x0 = 0;
  for (size_t k = 0; k < pictures.size(); ++k) {
    const Image& img = pictures[k];
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x) out.set(x0 + x, strip + y, img.at(x, y));
    if (!captions.empty())
      draw_text(out, x0 + options.caption_inset, options.caption_inset, captions[k], options.caption_scale, {255, 255, 255},
                false);
    x0 += img.width;
  }
  return out;
}

void write_png(const std::filesystem::path& path, const Image& image) {
  if (image.width <= 0 || image.height <= 0 || image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3)
    throw Error(fmt::format("{}: cannot write an empty or inconsistent {}x{} image", path.string(), image.width, image.height));
  write_file_atomic(path, [&](std::ostream& os) {
    auto sink = [](void* context, void* data, int size) {
      static_cast<std::ostream*>(context)->write(static_cast<const char*>(data), size);
    };
    if (!stbi_write_png_to_func(sink, &os, image.width, image.height, 3, image.pixels.data(), image.width * 3))
      throw IoError(fmt::format("{}: PNG encoding failed", path.string()));
  });
}

}  // namespace hanimface
