#include "hanimface/render/render.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <Eigen/Geometry>
#include <fmt/format.h>

#include <stb_easy_font.h>
#include <stb_image_write.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <limits>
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
    case 0: r = v, g = t, b = p; break;
    case 1: r = q, g = v, b = p; break;
    case 2: r = p, g = v, b = t; break;
    case 3: r = p, g = q, b = v; break;
    case 4: r = t, g = p, b = v; break;
    default: r = v, g = p, b = q; break;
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
    throw Error(fmt::format("render: image size {}x{} is outside 16..{} pixels per side", options.width,
                            options.height, kMaxImageSide));
  const Eigen::Index n = mesh.num_vertices();
  if (V.cols() != 3 || V.rows() != n)
    throw Error(fmt::format("render: positions are {}x{}, expected {}x3 (the mesh's vertex count)", V.rows(),
                            V.cols(), n));
  if (!V.allFinite()) throw Error("render: positions contain NaN or infinite coordinates");
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < 0 || F(f, k) >= n)
        throw Error(fmt::format("render: triangle {} uses vertex {}, the mesh has {} vertices", f, F(f, k), n));
  if (layers.labels.size() != 0) {
    if (layers.labels.size() != n)
      throw Error(fmt::format("render: {} region labels for {} vertices", layers.labels.size(), n));
    if (layers.labels.minCoeff() < -1)
      throw Error(fmt::format("render: region label {} is below -1 (the no-region label)", layers.labels.minCoeff()));
  }
  if (layers.values.size() != 0) {
    if (layers.values.size() != n)
      throw Error(fmt::format("render: {} heatmap values for {} vertices", layers.values.size(), n));
    if (!layers.values.allFinite()) throw Error("render: heatmap values contain NaN or infinity");
  }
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
    case View::Front: return "front";
    case View::Left: return "left";
    case View::Right: return "right";
    case View::Top: return "top";
  }
  return "front";
}

ViewAxes view_axes(View view) {
  using V3 = Eigen::Vector3d;
  switch (view) {
    case View::Left: return {V3(0, 0, -1), V3(0, 1, 0), V3(1, 0, 0)};
    case View::Right: return {V3(0, 0, 1), V3(0, 1, 0), V3(-1, 0, 0)};
    case View::Top: return {V3(1, 0, 0), V3(0, 0, -1), V3(0, 1, 0)};
    case View::Front: break;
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

std::vector<Rgb> region_colors(const Eigen::MatrixXi& F, const Eigen::VectorXi& labels, int num_regions) {
  std::vector<std::set<int>> neighbours(static_cast<size_t>(std::max(num_regions, 0)));
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a < 0 || b < 0 || a >= labels.size() || b >= labels.size()) continue;
      const int la = labels[a], lb = labels[b];
      if (la == lb || la < 0 || lb < 0 || la >= num_regions || lb >= num_regions) continue;
      neighbours[la].insert(lb);
      neighbours[lb].insert(la);
    }
  // Greedy colouring that starts each region at its own palette slot, so colours stay varied,
  // and moves on while an already coloured neighbour has that slot.
  const int P = static_cast<int>(kPalette.size());
  std::vector<int> slot(neighbours.size(), -1);
  for (int r = 0; r < num_regions; ++r) {
    std::set<int> used;
    for (int nb : neighbours[r])
      if (slot[nb] >= 0) used.insert(slot[nb]);
    int chosen = -1;
    for (int k = 0; k < P && chosen < 0; ++k)
      if (!used.count((r + k) % P)) chosen = (r + k) % P;
    if (chosen < 0) chosen = P + r;  // every palette colour is taken around r: use a generated one
    slot[r] = chosen;
  }
  std::vector<Rgb> colours;
  colours.reserve(slot.size());
  for (int s : slot) colours.push_back(palette_color(s));
  return colours;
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
  std::vector<char> vbuf(buf.size() * 300 + 64);
  const int quads = stb_easy_font_print(0.f, 0.f, buf.data(), nullptr, vbuf.data(), static_cast<int>(vbuf.size()));
  for (int q = 0; q < quads; ++q) {
    // A quad is 4 vertices of 16 bytes (x, y, z floats, RGBA); corners 0 and 2 are opposite.
    float v0[2], v2[2];
    std::memcpy(v0, vbuf.data() + q * 64, sizeof v0);
    std::memcpy(v2, vbuf.data() + q * 64 + 32, sizeof v2);
    const int qx0 = static_cast<int>(std::lround(std::min(v0[0], v2[0]))), qx1 = static_cast<int>(std::lround(std::max(v0[0], v2[0])));
    const int qy0 = static_cast<int>(std::lround(std::min(v0[1], v2[1]))), qy1 = static_cast<int>(std::lround(std::max(v0[1], v2[1])));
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
  const Eigen::MatrixXi& F = *Fp;
  validate(mesh, F, V, layers, options);

  const int W = options.width, H = options.height;
  const int S = std::max(1, static_cast<int>(std::lround(std::min(W, H) / 512.0)));  // text scale: 2 at 1024
  const int pad = 4 * S;
  Image img(W, H, options.background);
  RenderInfo local;
  RenderInfo& out = info ? *info : local;
  out = RenderInfo{};

  const bool heatmap = layers.values.size() != 0;
  const bool labelled = layers.labels.size() != 0;
  ValueRange range;
  if (heatmap) {
    range = heatmap_range(layers.values, options);
    out.value_range = range;
  }
  const int num_regions = labelled ? std::max(static_cast<int>(layers.region_names.size()), layers.labels.maxCoeff() + 1) : 0;
  const std::vector<Rgb> colours = labelled ? region_colors(F, layers.labels, num_regions) : std::vector<Rgb>{};

  // Layout: title strip on top, colour bar or legend on the right, the mesh in the rest.
  Rect area{0, 0, W, H};
  // The title shrinks, then loses its end, rather than running off the picture.
  int title_scale = S + 1;
  std::string title = printable(options.title);
  while (title_scale > 1 && text_size(title, title_scale)[0] > W - 2 * pad) --title_scale;
  if (text_size(title, title_scale)[0] > W - 2 * pad) {
    while (!title.empty() && text_size(title + "...", title_scale)[0] > W - 2 * pad) title.pop_back();
    title += "...";
  }
  if (!title.empty()) area.y0 = text_size(title, title_scale)[1] + 2 * pad;
  const std::string max_text = heatmap ? format_value(range.max) : "", min_text = heatmap ? format_value(range.min) : "";
  const int bar_w = 14 * S;
  int legend_rows = 0, legend_w = 0;
  const int row_h = (kGlyphHeight + 4) * S;
  if (heatmap) {
    const int text_w = std::max(text_size(max_text, S)[0], text_size(min_text, S)[0]);
    area.x1 = W - (pad + bar_w + pad + text_w + 2 * pad);
  } else if (labelled && options.draw_legend && !layers.region_names.empty()) {
    legend_rows = std::min(static_cast<int>(layers.region_names.size()), std::max(0, (H - area.y0 - 2 * pad) / row_h));
    for (int r = 0; r < legend_rows; ++r) legend_w = std::max(legend_w, text_size(layers.region_names[r], S)[0]);
    legend_w = std::min(legend_w + row_h + 3 * pad, W / 3);
    area.x1 = W - legend_w;
  }
  if (area.width() < 8 || area.height() < 8) area = Rect{0, 0, W, H};  // too small for panels: draw over them

  const BoundingBox box = options.fit_box ? *options.fit_box : bounding_box(V);
  const Projection proj = fit_projection(box, options.view, area, options.margin);
  const Eigen::Index n = V.rows();
  Eigen::MatrixXd P(n, 3);  // x, y in pixels, depth (larger = nearer)
  for (Eigen::Index v = 0; v < n; ++v) P.row(v) = proj.screen(V.row(v).transpose()).transpose();

  // Z-buffer pass: keep the nearest triangle per pixel, shade afterwards so each pixel is shaded
  // once. Barycentrics are recomputed then rather than stored: the buffers' page faults cost more
  // than the arithmetic.
  const size_t npix = static_cast<size_t>(W) * H;
  std::vector<float> depth(npix, -std::numeric_limits<float>::infinity());
  std::vector<int> tri(npix, -1);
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

  // Shading pass.
  const Eigen::MatrixXd N = options.smooth_shading ? vertex_normals(V, F) : Eigen::MatrixXd();
  const Eigen::Vector3d light = proj.axes.toward;  // headlight
  std::vector<int> pixel_label(labelled ? npix : 0, -2);  // -2 = no surface
  const double span = range.max - range.min;
  for (int py = area.y0; py < area.y1; ++py)
    for (int px = area.x0; px < area.x1; ++px) {
      const size_t i = static_cast<size_t>(py) * W + px;
      const int f = tri[i];
      if (f < 0) continue;
      ++out.pixels_covered;
      const int corner[3] = {F(f, 0), F(f, 1), F(f, 2)};
      double w[3];
      {
        const double x0 = P(corner[0], 0), y0 = P(corner[0], 1), x1 = P(corner[1], 0), y1 = P(corner[1], 1);
        const double x2 = P(corner[2], 0), y2 = P(corner[2], 1);
        const double cx = px + 0.5, cy = py + 0.5;
        const double inv = 1.0 / ((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0));
        // Clamped: the inside test allowed a hair of negative weight.
        w[0] = std::max(0.0, ((x1 - cx) * (y2 - cy) - (x2 - cx) * (y1 - cy)) * inv);
        w[1] = std::max(0.0, ((x2 - cx) * (y0 - cy) - (x0 - cx) * (y2 - cy)) * inv);
        w[2] = std::max(0.0, 1.0 - w[0] - w[1]);
      }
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
      const int nearest = w[0] >= w[1] ? (w[0] >= w[2] ? 0 : 2) : (w[1] >= w[2] ? 1 : 2);
      Rgb colour = options.base_color;
      if (labelled) {
        const int label = layers.labels[corner[nearest]];
        pixel_label[i] = label;
        if (label >= 0 && !heatmap) colour = colours[label];
      }
      if (heatmap) {
        double value = 0;
        for (int k = 0; k < 3; ++k) value += w[k] * layers.values[corner[k]];
        colour = colormap(span > 0 ? (value - range.min) / span : 0.5);
      }
      img.set(px, py, scale_rgb(colour, shade));
    }

  // Region borders: darken both sides where the nearest vertex's label changes between pixels.
  if (labelled && options.draw_borders) {
    std::vector<char> border(npix, 0);
    for (int py = area.y0; py < area.y1; ++py)
      for (int px = area.x0; px < area.x1; ++px) {
        const size_t i = static_cast<size_t>(py) * W + px;
        if (pixel_label[i] == -2) continue;
        if (px + 1 < area.x1 && pixel_label[i + 1] != -2 && pixel_label[i + 1] != pixel_label[i])
          border[i] = border[i + 1] = 1;
        if (py + 1 < area.y1 && pixel_label[i + W] != -2 && pixel_label[i + W] != pixel_label[i])
          border[i] = border[i + W] = 1;
      }
    for (int py = area.y0; py < area.y1; ++py)
      for (int px = area.x0; px < area.x1; ++px)
        if (border[static_cast<size_t>(py) * W + px]) img.set(px, py, scale_rgb(img.at(px, py), 0.3));
  }

  // Feature points: visible when, somewhere in the 3x3 pixels around the projected vertex, the
  // nearest surface is not in front of it by more than the tolerance. Beside empty pixels (a
  // silhouette, where the surface is seen at a grazing angle and its depth changes fast between
  // pixels) a looser bound applies, still strict enough that a point on a far rim seen past a
  // near one stays hidden.
  const double diagonal = box.diagonal() > 0 ? box.diagonal() : 1.0;
  const double tolerance = options.point_depth_tolerance * diagonal;
  const double silhouette_tolerance = std::max(tolerance, 0.1 * diagonal);
  struct Placed {
    double x, y;
    const FeaturePoint* point;
  };
  std::vector<Placed> visible;
  for (const FeaturePoint& p : layers.points) {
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
          if (tri[i] < 0) {
            empty_beside = true;
            continue;
          }
          if (depth[i] <= sd + tolerance) seen = true;
          nearest = std::max(nearest, depth[i]);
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
  const double dot_r = 2.5 * S + 0.5, ring_r = dot_r + 1.5 * S;
  if (options.draw_point_names) {
    // Greedy placement: beside the dot on the right, else on the left, else a row or two up or
    // down, so that names of nearby points do not print over each other.
    std::vector<Rect> taken;
    const int box_pad = 2 * S;
    auto overlaps = [&](const Rect& r) {
      return std::any_of(taken.begin(), taken.end(),
                         [&](const Rect& t) { return r.x0 < t.x1 && t.x0 < r.x1 && r.y0 < t.y1 && t.y0 < r.y1; });
    };
    for (const Placed& p : visible) {
      if (p.point->name.empty()) continue;
      const auto [tw, th] = text_size(p.point->name, S);
      const int right_x = static_cast<int>(std::lround(p.x + ring_r + 3 * S));
      const int left_x = static_cast<int>(std::lround(p.x - ring_r - 3 * S)) - tw;
      const int mid_y = static_cast<int>(std::lround(p.y)) - th / 2;
      const int step = th + 2 * box_pad + 1;
      Rect chosen{};
      bool found = false;
      for (int dy : {0, -step, step, -2 * step, 2 * step}) {
        for (int x : {right_x, left_x}) {
          if (x < box_pad || x + tw + box_pad > W) continue;  // clamping would slide the name over its dot
          const int tx = x;
          const int ty = std::clamp(mid_y + dy, box_pad, std::max(box_pad, H - th - box_pad));
          const Rect r{tx - box_pad, ty - box_pad, tx + tw + box_pad, ty + th + box_pad};
          if (!found && !overlaps(r)) chosen = r, found = true;
        }
        if (found) break;
      }
      if (!found) {  // crowded: fall back to the right of the dot
        const int tx = std::clamp(right_x, box_pad, std::max(box_pad, W - tw - box_pad));
        const int ty = std::clamp(mid_y, box_pad, std::max(box_pad, H - th - box_pad));
        chosen = {tx - box_pad, ty - box_pad, tx + tw + box_pad, ty + th + box_pad};
      }
      taken.push_back(chosen);
      draw_text(img, chosen.x0 + box_pad, chosen.y0 + box_pad, p.point->name, S, {255, 255, 255}, true);
    }
  }
  // Dots last so no name box covers a neighbouring point.
  for (const Placed& p : visible) {
    fill_disc(img, p.x, p.y, ring_r, {10, 10, 10});
    fill_disc(img, p.x, p.y, dot_r, {255, 64, 64});
  }

  // Panels.
  if (heatmap) {
    const int bx0 = area.x1 + pad, bx1 = bx0 + bar_w;
    const int top = area.y0 + 4 * pad, bottom = H - 4 * pad;
    if (bottom - top > 2) {
      fill_rect(img, bx0 - 1, top - 1, bx1 + 1, bottom + 1, {230, 230, 230});
      for (int y = top; y < bottom; ++y) {
        const Rgb c = colormap(1.0 - static_cast<double>(y - top) / (bottom - top - 1));
        fill_rect(img, bx0, y, bx1, y + 1, c);
      }
      const int th = text_size(max_text, S)[1];
      draw_text(img, bx1 + 2 * pad, top, max_text, S, {255, 255, 255}, false);
      draw_text(img, bx1 + 2 * pad, bottom - th, min_text, S, {255, 255, 255}, false);
    }
  } else if (legend_rows > 0) {
    const int x0 = area.x1 + pad;
    int y = area.y0 + pad;
    const int shown = static_cast<int>(layers.region_names.size()) > legend_rows ? legend_rows - 1 : legend_rows;
    for (int r = 0; r < shown; ++r, y += row_h) {
      const int sw = kGlyphHeight * S;
      fill_rect(img, x0, y, x0 + sw, y + sw, {10, 10, 10});
      fill_rect(img, x0 + 1, y + 1, x0 + sw - 1, y + sw - 1, colours[r]);
      draw_text(img, x0 + sw + pad, y, layers.region_names[r], S, {255, 255, 255}, false);
    }
    if (shown < static_cast<int>(layers.region_names.size()))
      draw_text(img, x0, y, fmt::format("+{} more", layers.region_names.size() - shown), S, {255, 255, 255}, false);
  }
  if (!title.empty()) draw_text(img, pad, pad, title, title_scale, {255, 255, 255}, false);
  return img;
}

void write_png(const std::filesystem::path& path, const Image& image) {
  if (image.width <= 0 || image.height <= 0 ||
      image.pixels.size() != static_cast<size_t>(image.width) * image.height * 3)
    throw Error(fmt::format("{}: cannot write an empty or inconsistent {}x{} image", path.string(), image.width,
                            image.height));
  write_file_atomic(path, [&](std::ostream& os) {
    auto sink = [](void* context, void* data, int size) {
      static_cast<std::ostream*>(context)->write(static_cast<const char*>(data), size);
    };
    if (!stbi_write_png_to_func(sink, &os, image.width, image.height, 3, image.pixels.data(), image.width * 3))
      throw IoError(fmt::format("{}: PNG encoding failed", path.string()));
  });
}

}  // namespace hanimface
