#include "hanimface/io/obj.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <cstring>
#include <ostream>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

// Plain decimals ("-2.48251", the form every OBJ exporter writes) with at most 19 significant
// digits and 22 fraction digits: mantissa / 10^k is then one correctly rounded IEEE division
// (Clinger's fast path), the same double std::from_chars gives, at a fraction of its cost.
// Anything else (exponents, long mantissas, nan, inf) falls back to std::from_chars.
std::from_chars_result parse_double(const char* p, const char* end, double& out) {
  static constexpr double kPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                      1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
  const char* q = p;
  const bool negative = q < end && *q == '-';
  if (negative) ++q;
  std::uint64_t mantissa = 0;
  int digits = 0, fraction = 0;
  while (q < end && static_cast<unsigned>(*q - '0') < 10u) {
    mantissa = mantissa * 10 + static_cast<unsigned>(*q - '0');
    ++q;
    ++digits;
  }
  if (q < end && *q == '.') {
    ++q;
    while (q < end && static_cast<unsigned>(*q - '0') < 10u) {
      mantissa = mantissa * 10 + static_cast<unsigned>(*q - '0');
      ++q;
      ++digits;
      ++fraction;
    }
  }
  const bool plain_end = q == end || *q == ' ' || *q == '\t' || *q == '\r';
  if (digits == 0 || digits > 19 || fraction > 22 || !plain_end || mantissa > (std::uint64_t{1} << 53))
    return std::from_chars(p, end, out);
  const double value = static_cast<double>(mantissa) / kPow10[fraction];
  out = negative ? -value : value;
  return {q, std::errc()};
}

// A cursor over one line; every parse failure is reported with the line it came from.
struct LineParser {
  const char* p;
  const char* end;
  const fs::path& file;
  std::int64_t line;

  [[noreturn]] void fail(const std::string& what) const { throw ParseError(file, at_line(line), what); }

  void skip_space() {
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
  }
  bool at_end() {
    skip_space();
    return p >= end;
  }
  std::string_view word() {
    skip_space();
    const char* b = p;
    while (p < end && *p != ' ' && *p != '\t' && *p != '\r') ++p;
    return {b, static_cast<size_t>(p - b)};
  }
  std::string rest() {
    skip_space();
    const char* e = end;
    while (e > p && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\r')) --e;
    return std::string(p, e);
  }
  double number(const char* what) {
    skip_space();
    if (p >= end) fail(fmt::format("expected {}, found the end of the line", what));
    double x = 0.0;
    const char* b = p;
    if (*b == '+') ++b;  // from_chars does not take a leading plus, OBJ writers sometimes emit one
    auto [q, ec] = parse_double(b, end, x);
    if (ec != std::errc() || (q < end && *q != ' ' && *q != '\t' && *q != '\r'))
      fail(fmt::format("expected {}, found '{}'", what, excerpt(std::string_view(p, static_cast<size_t>(end - p)), 24)));
    if (!std::isfinite(x))
      fail(fmt::format("{} is not finite ('{}')", what, excerpt(std::string_view(p, static_cast<size_t>(q - p)))));
    p = q;
    return x;
  }
  bool has_number() {
    skip_space();
    return p < end;
  }
};

// One face corner "i", "i/j", "i//k" or "i/j/k" with OBJ's 1-based or negative indices, resolved
// to 0-based (-1 when absent). Range checks against the final counts happen after the file.
struct Corner {
  int v, t, n;
};

long parse_index(LineParser& lp, const char*& p, const char* token_end, const char* what) {
  long value = 0;
  auto [q, ec] = std::from_chars(p, token_end, value);
  if (ec != std::errc() || q == p)
    lp.fail(fmt::format("expected a {} index in face corner '{}'", what,
                        excerpt(std::string_view(lp.p, static_cast<size_t>(token_end - lp.p)))));
  if (value == 0)
    lp.fail(fmt::format("{} index 0 in face corner '{}' (OBJ indices start at 1)", what,
                        excerpt(std::string_view(lp.p, static_cast<size_t>(token_end - lp.p)))));
  p = q;
  return value;
}

int resolve(LineParser& lp, long idx, long count, const char* what) {
  const long r = idx > 0 ? idx - 1 : count + idx;
  if (r < 0) lp.fail(fmt::format("relative {} index {} reaches before the first {} ({} defined so far)", what, idx, what, count));
  if (r > 2147483646L) lp.fail(fmt::format("{} index {} is too large", what, idx));
  return static_cast<int>(r);
}

Corner parse_corner(LineParser& lp, long nv, long nt, long nn) {
  const char* token_end = lp.p;
  while (token_end < lp.end && *token_end != ' ' && *token_end != '\t' && *token_end != '\r') ++token_end;
  const char* p = lp.p;
  Corner c{-1, -1, -1};
  c.v = resolve(lp, parse_index(lp, p, token_end, "vertex"), nv, "vertex");
  if (p < token_end && *p == '/') {
    ++p;
    if (p < token_end && *p != '/') c.t = resolve(lp, parse_index(lp, p, token_end, "texture"), nt, "texture");
    if (p < token_end && *p == '/') {
      ++p;
      c.n = resolve(lp, parse_index(lp, p, token_end, "normal"), nn, "normal");
    }
  }
  if (p != token_end)
    lp.fail(fmt::format("malformed face corner '{}'", excerpt(std::string_view(lp.p, static_cast<size_t>(token_end - lp.p)))));
  lp.p = token_end;
  return c;
}

/// What parse_obj collects line by line besides the mesh's polygons.
struct ObjState {
  std::vector<double> pos, uv, nrm;
  std::vector<std::uint8_t> colour;
  bool any_colour = false, any_uv = false, any_normal = false;
  std::vector<std::int64_t> poly_line;  // for range errors found after the whole file is read
  PolygonPart current;
  int current_part = -1;
  std::vector<int> corners_v, corners_t, corners_n;
};

// "v x y z [w | r g b]".
void read_vertex(LineParser& lp, ObjState& s) {
  for (int c = 0; c < 3; ++c) s.pos.push_back(lp.number(c == 0 ? "x" : c == 1 ? "y" : "z"));
  std::uint8_t rgb[3] = {255, 255, 255};
  bool has_rgb = false;
  if (lp.has_number()) {
    const double w_or_r = lp.number("w or red");
    if (lp.has_number()) {
      const double g = lp.number("green"), b = lp.number("blue");
      const double in[3] = {w_or_r, g, b};
      for (int c = 0; c < 3; ++c) {
        if (in[c] < 0.0 || in[c] > 1.0) lp.fail(fmt::format("vertex colour {} is outside 0..1", in[c]));
        rgb[c] = static_cast<std::uint8_t>(std::lround(in[c] * 255.0));
      }
      has_rgb = true;
    }
  }
  if (has_rgb && !s.any_colour) {
    s.any_colour = true;
    s.colour.assign(s.pos.size() / 3 * 3 - 3, 255);
  }
  if (s.any_colour) s.colour.insert(s.colour.end(), rgb, rgb + 3);
  if (!lp.at_end()) lp.fail("expected 3 coordinates (optionally w, or r g b) after 'v'");
}

// "f c1 c2 c3 ...": the polygon, its texture and normal corners, and its part.
void read_face(LineParser& lp, ObjState& s, Mesh& mesh) {
  s.corners_v.clear();
  s.corners_t.clear();
  s.corners_n.clear();
  const long nv = static_cast<long>(s.pos.size() / 3), nt = static_cast<long>(s.uv.size() / 2),
             nn = static_cast<long>(s.nrm.size() / 3);
  while (!lp.at_end()) {
    const Corner c = parse_corner(lp, nv, nt, nn);
    s.corners_v.push_back(c.v);
    s.corners_t.push_back(c.t);
    s.corners_n.push_back(c.n);
  }
  if (s.corners_v.size() < 3) lp.fail(fmt::format("a face needs at least 3 corners, found {}", s.corners_v.size()));
  bool has_t = false, has_n = false;
  for (size_t k = 0; k < s.corners_v.size(); ++k) {
    has_t |= s.corners_t[k] >= 0;
    has_n |= s.corners_n[k] >= 0;
  }
  // UV and normal columns are filled lazily so files without them stay small.
  if (has_t && !s.any_uv) {
    s.any_uv = true;
    mesh.poly_uv.assign(mesh.poly_vertices.size(), -1);
  }
  if (has_n && !s.any_normal) {
    s.any_normal = true;
    mesh.poly_normal.assign(mesh.poly_vertices.size(), -1);
  }
  mesh.poly_vertices.insert(mesh.poly_vertices.end(), s.corners_v.begin(), s.corners_v.end());
  if (s.any_uv) mesh.poly_uv.insert(mesh.poly_uv.end(), s.corners_t.begin(), s.corners_t.end());
  if (s.any_normal) mesh.poly_normal.insert(mesh.poly_normal.end(), s.corners_n.begin(), s.corners_n.end());
  mesh.poly_offsets.push_back(static_cast<int>(mesh.poly_vertices.size()));
  s.poly_line.push_back(lp.line);
  if (s.current_part < 0 || !(mesh.parts[static_cast<size_t>(s.current_part)] == s.current)) {
    s.current_part = -1;
    for (size_t i = 0; i < mesh.parts.size(); ++i)
      if (mesh.parts[i] == s.current) s.current_part = static_cast<int>(i);
    if (s.current_part < 0) {
      s.current_part = static_cast<int>(mesh.parts.size());
      mesh.parts.push_back(s.current);
    }
  }
  mesh.poly_part.push_back(s.current_part);
}

// Every corner index against the final counts, reported at its face's line.
void check_ranges(const Mesh& mesh, const ObjState& s, const fs::path& name) {
  const auto check = [&](const std::vector<int>& idx, Eigen::Index count, const char* what, const char* plural) {
    for (int poly = 0; poly < mesh.num_polygons(); ++poly)
      for (int k = mesh.poly_offsets[poly]; k < mesh.poly_offsets[poly + 1]; ++k)
        if (idx[static_cast<size_t>(k)] >= count)
          throw ParseError(name, at_line(s.poly_line[static_cast<size_t>(poly)]),
                           fmt::format("{} index {} is out of range (the file has {} {})", what, idx[static_cast<size_t>(k)] + 1,
                                       count, plural));
  };
  check(mesh.poly_vertices, static_cast<Eigen::Index>(s.pos.size() / 3), "vertex", "vertices");
  if (s.any_uv) check(mesh.poly_uv, static_cast<Eigen::Index>(s.uv.size() / 2), "texture", "texture coordinates");
  if (s.any_normal) check(mesh.poly_normal, static_cast<Eigen::Index>(s.nrm.size() / 3), "normal", "normals");
}

// The vertex matrices from the collected attributes.
void store_attributes(ObjState& s, Mesh& mesh) {
  const Eigen::Index nv = static_cast<Eigen::Index>(s.pos.size() / 3);
  mesh.V = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(s.pos.data(), nv, 3);
  mesh.UV = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>>(s.uv.data(),
                                                                                  static_cast<Eigen::Index>(s.uv.size() / 2), 2);
  mesh.N = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(s.nrm.data(),
                                                                                 static_cast<Eigen::Index>(s.nrm.size() / 3), 3);
  if (s.any_colour) {
    mesh.C.resize(nv, 4);
    for (Eigen::Index v = 0; v < nv; ++v) {
      for (int c = 0; c < 3; ++c) mesh.C(v, c) = s.colour[static_cast<size_t>(v * 3 + c)];
      mesh.C(v, 3) = 255;
    }
  }
}

}  // namespace

Mesh parse_obj(std::string_view text, const fs::path& name) {
  reject_bare_cr(text, name);
  Mesh mesh;
  ObjState s;
  s.pos.reserve(text.size() / 24);

  const char* p = text.data();
  const char* const end = p + text.size();
  std::int64_t line = 0;
  while (p < end) {
    const char* eol = static_cast<const char*>(std::memchr(p, '\n', static_cast<size_t>(end - p)));
    if (!eol) eol = end;
    ++line;
    LineParser lp{p, eol, name, line};
    p = eol + 1;
    lp.skip_space();
    if (lp.p >= lp.end || *lp.p == '#') continue;
    const std::string_view kw = lp.word();
    if (kw == "v") {
      read_vertex(lp, s);
    } else if (kw == "vt") {
      s.uv.push_back(lp.number("u"));
      s.uv.push_back(lp.has_number() ? lp.number("v") : 0.0);
      if (lp.has_number()) lp.number("w");
      if (!lp.at_end()) lp.fail("expected 'vt u [v [w]]'");
    } else if (kw == "vn") {
      for (int c = 0; c < 3; ++c) s.nrm.push_back(lp.number(c == 0 ? "normal x" : c == 1 ? "normal y" : "normal z"));
      if (!lp.at_end()) lp.fail("expected 'vn x y z'");
    } else if (kw == "f") {
      read_face(lp, s, mesh);
    } else if (kw == "o") {
      s.current.object = lp.rest();
    } else if (kw == "g") {
      s.current.group = lp.rest();
    } else if (kw == "usemtl") {
      s.current.material = lp.rest();
    } else if (kw == "mtllib") {
      mesh.material_libraries.push_back(lp.rest());
    }
    // Everything else (s, l, p, vp, curves, surfaces) carries nothing this toolkit uses.
  }

  check_ranges(mesh, s, name);
  store_attributes(s, mesh);
  // A file with no o/g/usemtl at all has one anonymous part: store none.
  if (mesh.parts.size() == 1 && mesh.parts[0] == PolygonPart{}) {
    mesh.parts.clear();
    mesh.poly_part.clear();
  }
  triangulate(mesh);
  return mesh;
}

Mesh read_obj(const fs::path& path) { return parse_obj(read_file_bytes(path), path); }

ObjPositions parse_obj_positions(std::string_view text, const fs::path& name) {
  reject_bare_cr(text, name);
  std::vector<double> pos;
  pos.reserve(text.size() / 40);
  int faces = 0;
  const char* p = text.data();
  const char* const end = p + text.size();
  std::int64_t line = 0;
  while (p < end) {
    const char* eol = static_cast<const char*>(std::memchr(p, '\n', static_cast<size_t>(end - p)));
    if (!eol) eol = end;
    ++line;
    const char* b = p;
    p = eol + 1;
    while (b < eol && (*b == ' ' || *b == '\t')) ++b;
    if (eol - b >= 2 && b[0] == 'v' && (b[1] == ' ' || b[1] == '\t')) {
      LineParser lp{b + 1, eol, name, line};
      for (int c = 0; c < 3; ++c) pos.push_back(lp.number(c == 0 ? "x" : c == 1 ? "y" : "z"));
      while (lp.has_number()) lp.number("w or colour");
    } else if (eol - b >= 2 && b[0] == 'f' && (b[1] == ' ' || b[1] == '\t')) {
      ++faces;
    }
  }
  ObjPositions out;
  out.V = Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>>(pos.data(),
                                                                                static_cast<Eigen::Index>(pos.size() / 3), 3);
  out.num_faces = faces;
  return out;
}

std::string obj_text(const Mesh& mesh, const Eigen::MatrixXd& V) {
  fmt::memory_buffer out;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "# written by hanimface\n");
  for (const auto& lib : mesh.material_libraries) fmt::format_to(it, "mtllib {}\n", lib);
  const bool colour = mesh.C.rows() == V.rows() && V.rows() > 0;
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    // {} gives the shortest decimal that reads back to the same double: exact round trips.
    if (colour)
      fmt::format_to(it, "v {} {} {} {} {} {}\n", V(v, 0), V(v, 1), V(v, 2), mesh.C(v, 0) / 255.0, mesh.C(v, 1) / 255.0,
                     mesh.C(v, 2) / 255.0);
    else fmt::format_to(it, "v {} {} {}\n", V(v, 0), V(v, 1), V(v, 2));
  }
  for (Eigen::Index t = 0; t < mesh.UV.rows(); ++t) fmt::format_to(it, "vt {} {}\n", mesh.UV(t, 0), mesh.UV(t, 1));
  for (Eigen::Index n = 0; n < mesh.N.rows(); ++n) fmt::format_to(it, "vn {} {} {}\n", mesh.N(n, 0), mesh.N(n, 1), mesh.N(n, 2));
  const bool uv = mesh.poly_uv.size() == mesh.poly_vertices.size();
  const bool nrm = mesh.poly_normal.size() == mesh.poly_vertices.size();
  PolygonPart current;
  for (int poly = 0; poly < mesh.num_polygons(); ++poly) {
    if (!mesh.poly_part.empty()) {
      const PolygonPart& part = mesh.parts[static_cast<size_t>(mesh.poly_part[static_cast<size_t>(poly)])];
      if (part.object != current.object) fmt::format_to(it, "o {}\n", part.object);
      if (part.group != current.group) fmt::format_to(it, "g {}\n", part.group);
      if (part.material != current.material) fmt::format_to(it, "usemtl {}\n", part.material);
      current = part;
    }
    fmt::format_to(it, "f");
    for (int k = mesh.poly_offsets[poly]; k < mesh.poly_offsets[poly + 1]; ++k) {
      const size_t ks = static_cast<size_t>(k);
      const int t = uv ? mesh.poly_uv[ks] : -1, n = nrm ? mesh.poly_normal[ks] : -1;
      fmt::format_to(it, " {}", mesh.poly_vertices[ks] + 1);
      if (t >= 0 && n >= 0) fmt::format_to(it, "/{}/{}", t + 1, n + 1);
      else if (t >= 0) fmt::format_to(it, "/{}", t + 1);
      else if (n >= 0) fmt::format_to(it, "//{}", n + 1);
    }
    fmt::format_to(it, "\n");
  }
  return fmt::to_string(out);
}

void write_obj(const fs::path& path, const Mesh& mesh) {
  const std::string text = obj_text(mesh, mesh.V);
  write_file_atomic(path, [&](std::ostream& out) { out.write(text.data(), static_cast<std::streamsize>(text.size())); });
}

}  // namespace hanimface
