#include "hanimface/io/ply.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <bit>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <optional>
#include <ostream>
#include <string_view>
#include <vector>

namespace hanimface {

namespace {

namespace fs = std::filesystem;

enum class PType { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

std::optional<PType> ptype_from_name(std::string_view s) {
  if (s == "char" || s == "int8") return PType::Int8;
  if (s == "uchar" || s == "uint8") return PType::UInt8;
  if (s == "short" || s == "int16") return PType::Int16;
  if (s == "ushort" || s == "uint16") return PType::UInt16;
  if (s == "int" || s == "int32") return PType::Int32;
  if (s == "uint" || s == "uint32") return PType::UInt32;
  if (s == "float" || s == "float32") return PType::Float32;
  if (s == "double" || s == "float64") return PType::Float64;
  return std::nullopt;
}

size_t ptype_size(PType t) {
  switch (t) {
    case PType::Int8:
    case PType::UInt8:
      return 1;
    case PType::Int16:
    case PType::UInt16:
      return 2;
    case PType::Int32:
    case PType::UInt32:
    case PType::Float32:
      return 4;
    case PType::Float64:
      return 8;
  }
  return 1;
}

bool ptype_is_integer(PType t) { return t != PType::Float32 && t != PType::Float64; }

double ptype_min(PType t) {
  switch (t) {
    case PType::Int8:
      return -128.0;
    case PType::Int16:
      return -32768.0;
    case PType::Int32:
      return -2147483648.0;
    default:
      return 0.0;
  }
}
double ptype_max(PType t) {
  switch (t) {
    case PType::Int8:
      return 127.0;
    case PType::UInt8:
      return 255.0;
    case PType::Int16:
      return 32767.0;
    case PType::UInt16:
      return 65535.0;
    case PType::Int32:
      return 2147483647.0;
    case PType::UInt32:
      return 4294967295.0;
    default:
      return std::numeric_limits<double>::infinity();
  }
}

const char* ptype_name(PType t) {
  switch (t) {
    case PType::Int8:
      return "char";
    case PType::UInt8:
      return "uchar";
    case PType::Int16:
      return "short";
    case PType::UInt16:
      return "ushort";
    case PType::Int32:
      return "int";
    case PType::UInt32:
      return "uint";
    case PType::Float32:
      return "float";
    case PType::Float64:
      return "double";
  }
  return "?";
}

struct Property {
  std::string name;
  bool is_list = false;
  PType count_type = PType::UInt8;
  PType type = PType::Float32;
};

struct Element {
  std::string name;
  std::int64_t count = 0;
  std::int64_t line = 0;
  std::vector<Property> props;
};

enum class Encoding { Ascii, BinaryLE, BinaryBE };

std::vector<std::string_view> split_ws(std::string_view s) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && (s[i] == ' ' || s[i] == '\t' || s[i] == '\r' || s[i] == '\f' || s[i] == '\v')) ++i;
    if (i >= s.size()) break;
    size_t j = i;
    while (j < s.size() && !(s[j] == ' ' || s[j] == '\t' || s[j] == '\r' || s[j] == '\f' || s[j] == '\v')) ++j;
    out.push_back(s.substr(i, j - i));
    i = j;
  }
  return out;
}

std::optional<std::int64_t> parse_int(std::string_view s) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  std::int64_t v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc() || p != s.data() + s.size() || s.empty()) return std::nullopt;
  return v;
}

std::optional<double> parse_double(std::string_view s) {
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty()) return std::nullopt;
  double v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (p != s.data() + s.size()) return std::nullopt;
  if (ec == std::errc::result_out_of_range) return std::strtod(std::string(s).c_str(), nullptr);  // 0 or +-inf
  if (ec != std::errc()) return std::nullopt;
  return v;
}

/// Reads the values of the data section, ASCII (one element instance per line) or binary.
class DataReader {
 public:
  DataReader(const fs::path& file, std::string_view data, std::int64_t base_offset, std::int64_t first_line, Encoding enc)
      : file_(file), data_(data), base_(base_offset), line_(first_line - 1), enc_(enc) {}

  /// Start one element instance; `what` names it for messages ("vertex 3").
  void begin_record(const std::string& what) {
    what_ = what;
    if (enc_ != Encoding::Ascii) {
      record_start_ = pos_;
      return;
    }
    // Next non-blank line.
    for (;;) {
      if (pos_ >= data_.size())
        throw ParseError(file_, at_line(line_ + 1), fmt::format("unexpected end of file, expected {}", what_));
      size_t end = data_.find('\n', pos_);
      if (end == std::string_view::npos) end = data_.size();
      ++line_;
      tokens_ = split_ws(data_.substr(pos_, end - pos_));
      pos_ = std::min(end + 1, data_.size());
      if (end == data_.size()) pos_ = data_.size();
      next_token_ = 0;
      if (!tokens_.empty()) break;
    }
  }

  void end_record() {
    if (enc_ != Encoding::Ascii) return;
    if (next_token_ < tokens_.size())
      throw ParseError(file_, at_line(line_),
                       fmt::format("{} has {} values, more than its properties declare (extra value '{}')", what_, tokens_.size(),
                                   excerpt(tokens_[next_token_])));
  }

  /// Place of the current record for messages.
  std::string where() const {
    return enc_ == Encoding::Ascii ? at_line(line_) : at_byte(base_ + static_cast<std::int64_t>(record_start_));
  }
  std::string where_value() const {
    return enc_ == Encoding::Ascii ? at_line(line_) : at_byte(base_ + static_cast<std::int64_t>(value_start_));
  }

  /// One value of type t; `prop` names the property for messages.
  double read(PType t, std::string_view prop) {
    if (enc_ == Encoding::Ascii) {
      if (next_token_ >= tokens_.size())
        throw ParseError(file_, at_line(line_),
                         fmt::format("{} ends before property '{}' (too few values on the line)", what_, excerpt(prop)));
      std::string_view tok = tokens_[next_token_++];
      double v = 0;
      if (ptype_is_integer(t)) {
        if (auto i = parse_int(tok)) {
          v = static_cast<double>(*i);
        } else if (auto d = parse_double(tok); d && std::isfinite(*d) && *d == std::floor(*d)) {
          v = *d;
        } else {
          throw ParseError(file_, at_line(line_),
                           fmt::format("{}: property '{}' expects an integer ({}), found '{}'", what_, excerpt(prop),
                                       ptype_name(t), excerpt(tok)));
        }
        if (v < ptype_min(t) || v > ptype_max(t))
          throw ParseError(file_, at_line(line_),
                           fmt::format("{}: property '{}' value {} is out of range for {}", what_, excerpt(prop), excerpt(tok),
                                       ptype_name(t)));
      } else {
        auto d = parse_double(tok);
        if (!d)
          throw ParseError(file_, at_line(line_),
                           fmt::format("{}: property '{}' expects a number, found '{}'", what_, excerpt(prop), excerpt(tok)));
        v = *d;
        if (t == PType::Float32 && std::isfinite(v)) {
          if (std::abs(v) > static_cast<double>(std::numeric_limits<float>::max()))
            throw ParseError(
                file_, at_line(line_),
                fmt::format("{}: property '{}' value {} is out of range for float", what_, excerpt(prop), excerpt(tok)));
          v = static_cast<double>(static_cast<float>(v));
        }
      }
      return v;
    }
    const size_t n = ptype_size(t);
    value_start_ = pos_;
    if (data_.size() - pos_ < n)
      throw ParseError(file_, at_byte(base_ + static_cast<std::int64_t>(pos_)),
                       fmt::format("unexpected end of file in {}, property '{}' ({} bytes needed, {} left)", what_, prop, n,
                                   data_.size() - pos_));
    unsigned char b[8];
    std::memcpy(b, data_.data() + pos_, n);
    pos_ += n;
    const bool file_le = enc_ == Encoding::BinaryLE;
    if (file_le != (std::endian::native == std::endian::little)) std::reverse(b, b + n);
    switch (t) {
      case PType::Int8: {
        std::int8_t x;
        std::memcpy(&x, b, 1);
        return x;
      }
      case PType::UInt8: {
        std::uint8_t x;
        std::memcpy(&x, b, 1);
        return x;
      }
      case PType::Int16: {
        std::int16_t x;
        std::memcpy(&x, b, 2);
        return x;
      }
      case PType::UInt16: {
        std::uint16_t x;
        std::memcpy(&x, b, 2);
        return x;
      }
      case PType::Int32: {
        std::int32_t x;
        std::memcpy(&x, b, 4);
        return x;
      }
      case PType::UInt32: {
        std::uint32_t x;
        std::memcpy(&x, b, 4);
        return x;
      }
      case PType::Float32: {
        float x;
        std::memcpy(&x, b, 4);
        return x;
      }
      case PType::Float64: {
        double x;
        std::memcpy(&x, b, 8);
        return x;
      }
    }
    return 0;
  }

  /// List length (an integer >= 0).
  std::int64_t read_count(PType t, std::string_view prop) {
    const double c = read(t, prop);
    if (!std::isfinite(c) || c < 0 || c != std::floor(c))
      throw ParseError(file_, where_value(), fmt::format("{}: list '{}' has an invalid length {}", what_, excerpt(prop), c));
    return static_cast<std::int64_t>(c);
  }

  /// Bytes (binary) or characters (ASCII) not yet read: an upper bound for any count.
  size_t remaining() const { return data_.size() - pos_; }

  /// Anything but whitespace (ASCII) or any byte (binary) after the last element is an error.
  void finish() {
    if (enc_ == Encoding::Ascii) {
      for (;;) {
        if (pos_ >= data_.size()) return;
        size_t end = data_.find('\n', pos_);
        if (end == std::string_view::npos) end = data_.size();
        ++line_;
        auto toks = split_ws(data_.substr(pos_, end - pos_));
        if (!toks.empty())
          throw ParseError(file_, at_line(line_), fmt::format("unexpected data '{}' after the last element", excerpt(toks[0])));
        pos_ = end >= data_.size() ? data_.size() : end + 1;
      }
    }
    if (pos_ != data_.size())
      throw ParseError(file_, at_byte(base_ + static_cast<std::int64_t>(pos_)),
                       fmt::format("{} unexpected bytes after the last element", data_.size() - pos_));
  }

 private:
  const fs::path& file_;
  std::string_view data_;
  std::int64_t base_;
  std::int64_t line_;
  Encoding enc_;
  size_t pos_ = 0;
  size_t record_start_ = 0;
  size_t value_start_ = 0;
  std::vector<std::string_view> tokens_;
  size_t next_token_ = 0;
  std::string what_;
};

int find_prop(const Element& e, std::initializer_list<const char*> names) {
  for (const char* n : names)
    for (size_t i = 0; i < e.props.size(); ++i)
      if (e.props[i].name == n) return static_cast<int>(i);
  return -1;
}

std::uint8_t colour_byte(double v, PType t) {
  if (!std::isfinite(v)) return 0;
  if (t == PType::Float32 || t == PType::Float64) v = std::round(std::clamp(v, 0.0, 1.0) * 255.0);
  return static_cast<std::uint8_t>(std::clamp(v, 0.0, 255.0));
}

// ---- Header -------------------------------------------------------------------------------

/// The header: the data's encoding, its elements in file order, and where the data starts.
struct Header {
  Encoding enc = Encoding::Ascii;
  std::vector<Element> elements;
  size_t data_pos = 0;    ///< byte offset of the data section
  std::int64_t line = 0;  ///< the header's last line ('end_header')
};

Encoding parse_format(const fs::path& path, std::int64_t line, const std::vector<std::string_view>& tok) {
  if (tok.size() != 3)
    throw ParseError(path, at_line(line), "expected 'format <ascii|binary_little_endian|binary_big_endian> 1.0'");
  Encoding enc;
  if (tok[1] == "ascii") enc = Encoding::Ascii;
  else if (tok[1] == "binary_little_endian") enc = Encoding::BinaryLE;
  else if (tok[1] == "binary_big_endian") enc = Encoding::BinaryBE;
  else
    throw ParseError(
        path, at_line(line),
        fmt::format("unknown format '{}', expected ascii, binary_little_endian or binary_big_endian", excerpt(tok[1])));
  auto version = parse_double(tok[2]);
  if (!version || *version != 1.0)
    throw ParseError(path, at_line(line), fmt::format("unsupported PLY version '{}', expected 1.0", excerpt(tok[2])));
  return enc;
}

Element parse_element(const fs::path& path, std::int64_t line, const std::vector<std::string_view>& tok,
                      const std::vector<Element>& elements) {
  if (tok.size() != 3) throw ParseError(path, at_line(line), "expected 'element <name> <count>'");
  auto count = parse_int(tok[2]);
  if (!count || *count < 0)
    throw ParseError(path, at_line(line),
                     fmt::format("element '{}' has an invalid count '{}'", excerpt(tok[1]), excerpt(tok[2])));
  for (const Element& e : elements)
    if (e.name == tok[1]) throw ParseError(path, at_line(line), fmt::format("a second element '{}'", excerpt(tok[1])));
  return Element{std::string(tok[1]), *count, line, {}};
}

/// A 'property' line, added to the last element.
void add_property(const fs::path& path, std::int64_t line, const std::vector<std::string_view>& tok,
                  std::vector<Element>& elements) {
  if (elements.empty()) throw ParseError(path, at_line(line), "'property' before any 'element'");
  Property p;
  if (tok.size() >= 2 && tok[1] == "list") {
    if (tok.size() != 5) throw ParseError(path, at_line(line), "expected 'property list <count type> <item type> <name>'");
    auto ct = ptype_from_name(tok[2]);
    auto it = ptype_from_name(tok[3]);
    if (!ct) throw ParseError(path, at_line(line), fmt::format("unknown property type '{}'", excerpt(tok[2])));
    if (!it) throw ParseError(path, at_line(line), fmt::format("unknown property type '{}'", excerpt(tok[3])));
    if (!ptype_is_integer(*ct))
      throw ParseError(path, at_line(line), fmt::format("list length type must be an integer type, not '{}'", excerpt(tok[2])));
    p.is_list = true;
    p.count_type = *ct;
    p.type = *it;
    p.name = std::string(tok[4]);
  } else {
    if (tok.size() != 3) throw ParseError(path, at_line(line), "expected 'property <type> <name>'");
    auto t = ptype_from_name(tok[1]);
    if (!t) throw ParseError(path, at_line(line), fmt::format("unknown property type '{}'", excerpt(tok[1])));
    p.type = *t;
    p.name = std::string(tok[2]);
  }
  for (const Property& q : elements.back().props)
    if (q.name == p.name)
      throw ParseError(path, at_line(line),
                       fmt::format("a second property '{}' in element '{}'", excerpt(p.name), excerpt(elements.back().name)));
  elements.back().props.push_back(p);
}

Header read_header(const fs::path& path, std::string_view all) {
  std::optional<Encoding> enc;
  std::vector<Element> elements;
  size_t pos = 0;
  std::int64_t line = 0;
  bool ended = false;
  const size_t header_end = all.find("end_header");
  reject_bare_cr(all.substr(0, header_end == std::string_view::npos ? all.size() : header_end), path);
  while (pos < all.size()) {
    size_t end = all.find('\n', pos);
    if (end == std::string_view::npos) end = all.size();
    std::string_view text = all.substr(pos, end - pos);
    pos = end >= all.size() ? all.size() : end + 1;
    ++line;
    auto tok = split_ws(text);
    if (line == 1) {
      if (tok.size() != 1 || tok[0] != "ply") throw ParseError(path, at_line(1), "not a PLY file: the first line must be 'ply'");
      continue;
    }
    if (tok.empty()) continue;
    const std::string_view kw = tok[0];
    if (kw == "comment" || kw == "obj_info") continue;
    if (kw == "format") {
      if (enc) throw ParseError(path, at_line(line), "a second 'format' line");
      enc = parse_format(path, line, tok);
      continue;
    }
    if (kw == "element") {
      elements.push_back(parse_element(path, line, tok, elements));
      continue;
    }
    if (kw == "property") {
      add_property(path, line, tok, elements);
      continue;
    }
    if (kw == "end_header") {
      if (tok.size() != 1) throw ParseError(path, at_line(line), "unexpected text after 'end_header'");
      ended = true;
      break;
    }
    throw ParseError(path, at_line(line), fmt::format("unknown header line '{}'", excerpt(text)));
  }
  if (line == 0) throw ParseError(path, at_line(1), "empty file, expected 'ply'");
  if (!ended) throw ParseError(path, at_line(line + 1), "unexpected end of file in the header, expected 'end_header'");
  if (!enc) throw ParseError(path, at_line(line), "the header has no 'format' line");
  if (*enc == Encoding::Ascii) reject_bare_cr(all, path);
  return Header{*enc, std::move(elements), pos, line};
}

// ---- Roles of the vertex and face properties -----------------------------------------------

/// The properties the mesh is read from, as indices into their element's properties (-1: absent).
struct Roles {
  const Element* vertex = nullptr;
  const Element* face = nullptr;
  int px = -1, py = -1, pz = -1;
  int pn[3] = {-1, -1, -1};
  int puv[2] = {-1, -1};
  int pc[4] = {-1, -1, -1, -1};
  int pf = -1;
  bool has_normals = false, has_uv = false, has_colour = false;
};

int scalar_prop(const fs::path& path, const Element& ve, std::initializer_list<const char*> names) {
  const int i = find_prop(ve, names);
  if (i >= 0 && ve.props[i].is_list)
    throw ParseError(path, at_line(ve.line), fmt::format("vertex property '{}' must not be a list", excerpt(ve.props[i].name)));
  return i;
}

Roles find_roles(const fs::path& path, const Header& header) {
  Roles r;
  for (const Element& e : header.elements) {
    if (e.name == "vertex") r.vertex = &e;
    if (e.name == "face") r.face = &e;
  }
  if (!r.vertex) throw ParseError(path, at_line(header.line), "the header declares no 'element vertex'");
  if (r.vertex->count > INT_MAX)
    throw ParseError(path, at_line(r.vertex->line), fmt::format("too many vertices ({})", r.vertex->count));
  if (r.face && r.face->count > INT_MAX)
    throw ParseError(path, at_line(r.face->line), fmt::format("too many faces ({})", r.face->count));

  const Element& ve = *r.vertex;
  r.px = scalar_prop(path, ve, {"x"});
  r.py = scalar_prop(path, ve, {"y"});
  r.pz = scalar_prop(path, ve, {"z"});
  if (r.px < 0 || r.py < 0 || r.pz < 0) throw ParseError(path, at_line(ve.line), "element 'vertex' needs properties x, y and z");
  r.pn[0] = scalar_prop(path, ve, {"nx"});
  r.pn[1] = scalar_prop(path, ve, {"ny"});
  r.pn[2] = scalar_prop(path, ve, {"nz"});
  r.has_normals = r.pn[0] >= 0 && r.pn[1] >= 0 && r.pn[2] >= 0;
  r.puv[0] = scalar_prop(path, ve, {"s", "u", "texture_u", "texture_s"});
  r.puv[1] = scalar_prop(path, ve, {"t", "v", "texture_v", "texture_t"});
  r.has_uv = r.puv[0] >= 0 && r.puv[1] >= 0;
  r.pc[0] = scalar_prop(path, ve, {"red", "diffuse_red"});
  r.pc[1] = scalar_prop(path, ve, {"green", "diffuse_green"});
  r.pc[2] = scalar_prop(path, ve, {"blue", "diffuse_blue"});
  r.pc[3] = scalar_prop(path, ve, {"alpha", "diffuse_alpha"});
  r.has_colour = r.pc[0] >= 0 && r.pc[1] >= 0 && r.pc[2] >= 0;

  if (r.face) {
    r.pf = find_prop(*r.face, {"vertex_indices", "vertex_index"});
    if (r.pf < 0) throw ParseError(path, at_line(r.face->line), "element 'face' has no list property 'vertex_indices'");
    const Property& p = r.face->props[r.pf];
    if (!p.is_list || !ptype_is_integer(p.type))
      throw ParseError(path, at_line(r.face->line),
                       fmt::format("face property '{}' must be a list of an integer type", excerpt(p.name)));
  }
  return r;
}

// ---- Data ----------------------------------------------------------------------------------

/// The vertex attributes in file order: 3 values a vertex (positions, normals), 2 (uv), 4 (colour).
struct VertexValues {
  std::vector<double> pos, norm, uv;
  std::vector<std::uint8_t> col;
};

/// The corner list of one face (its length `n` already read), checked and added to the mesh.
void read_face(const fs::path& path, DataReader& in, const Property& p, std::int64_t n, int nv, const std::string& what,
               std::vector<int>& corners, Mesh& mesh) {
  if (n < 3) throw ParseError(path, in.where(), fmt::format("{} has {} corners, a face needs at least 3", what, n));
  corners.clear();
  for (std::int64_t j = 0; j < n; ++j) {
    const double x = in.read(p.type, p.name);
    if (x < 0 || x >= nv)
      throw ParseError(path, in.where_value(), fmt::format("{} has vertex index {}, out of range for {} vertices", what, x, nv));
    corners.push_back(static_cast<int>(x));
  }
  if (mesh.poly_vertices.size() + corners.size() > static_cast<size_t>(INT_MAX))
    throw ParseError(path, in.where(), "too many face corners");
  mesh.add_polygon(corners);
}

/// The properties of one element instance: scalars into `values`, the list `keep_list` (the face
/// corners) into the mesh, other lists read and dropped.
void read_record(const fs::path& path, DataReader& in, const Element& e, int keep_list, int nv, const std::string& what,
                 std::vector<double>& values, std::vector<int>& corners, Mesh& mesh) {
  for (size_t pi = 0; pi < e.props.size(); ++pi) {
    const Property& p = e.props[pi];
    if (!p.is_list) {
      values[pi] = in.read(p.type, p.name);
      continue;
    }
    const std::int64_t n = in.read_count(p.count_type, p.name);
    if (static_cast<int>(pi) != keep_list) {
      for (std::int64_t j = 0; j < n; ++j) in.read(p.type, p.name);
      continue;
    }
    read_face(path, in, p, n, nv, what, corners, mesh);
  }
}

/// The attributes of one vertex record, from its property `values`.
void store_vertex(const fs::path& path, const DataReader& in, const Element& e, const Roles& r, const std::vector<double>& values,
                  const std::string& what, VertexValues& out) {
  for (int pidx : {r.px, r.py, r.pz}) {
    const double x = values[pidx];
    if (!std::isfinite(x))
      throw ParseError(path, in.where(),
                       fmt::format("{} has a non-finite coordinate {} = {}", what, excerpt(e.props[pidx].name), x));
    out.pos.push_back(x);
  }
  const auto finite = [&](int pidx) {
    if (!std::isfinite(values[pidx]))
      throw ParseError(path, in.where(),
                       fmt::format("{} has a non-finite {} = {}", what, excerpt(e.props[pidx].name), values[pidx]));
    return values[pidx];
  };
  if (r.has_normals)
    for (int c = 0; c < 3; ++c) out.norm.push_back(finite(r.pn[c]));
  if (r.has_uv)
    for (int c = 0; c < 2; ++c) out.uv.push_back(finite(r.puv[c]));
  if (r.has_colour) {
    for (int c = 0; c < 3; ++c) out.col.push_back(colour_byte(values[r.pc[c]], e.props[r.pc[c]].type));
    out.col.push_back(r.pc[3] >= 0 ? colour_byte(values[r.pc[3]], e.props[r.pc[3]].type) : std::uint8_t{255});
  }
}

/// Every element's records: the faces go to `mesh`, the vertex attributes are returned.
VertexValues read_data(const fs::path& path, const Header& header, const Roles& roles, DataReader& in, Mesh& mesh) {
  const int nv = static_cast<int>(roles.vertex->count);
  // Values are collected in growing vectors, so a count in the header larger than the data can
  // hold never allocates more than the data itself (every value takes at least one byte).
  VertexValues out;
  std::vector<double> values;
  std::vector<int> corners;
  std::string what;
  for (const Element& e : header.elements) {
    if (e.props.empty()) continue;  // instances without properties occupy nothing
    const bool is_vertex = &e == roles.vertex;
    const int keep_list = &e == roles.face ? roles.pf : -1;
    values.resize(e.props.size());
    for (std::int64_t k = 0; k < e.count; ++k) {
      what = fmt::format("{} {}", excerpt(e.name), k);
      in.begin_record(what);
      read_record(path, in, e, keep_list, nv, what, values, corners, mesh);
      in.end_record();
      if (is_vertex) store_vertex(path, in, e, roles, values, what, out);
    }
  }
  in.finish();
  return out;
}

/// The vertex matrices of `mesh` from the attributes read.
void assemble(const Roles& r, int nv, const VertexValues& in, Mesh& mesh) {
  mesh.V.resize(nv, 3);
  for (int v = 0; v < nv; ++v)
    for (int c = 0; c < 3; ++c) mesh.V(v, c) = in.pos[static_cast<size_t>(v) * 3 + c];
  if (r.has_normals) {
    mesh.N.resize(nv, 3);
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) mesh.N(v, c) = in.norm[static_cast<size_t>(v) * 3 + c];
  }
  if (r.has_uv) {
    mesh.UV.resize(nv, 2);
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 2; ++c) mesh.UV(v, c) = in.uv[static_cast<size_t>(v) * 2 + c];
  }
  if (r.has_colour) {
    mesh.C.resize(nv, 4);
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 4; ++c) mesh.C(v, c) = in.col[static_cast<size_t>(v) * 4 + c];
  }
  if (r.has_uv) mesh.poly_uv = mesh.poly_vertices;
  if (r.has_normals) mesh.poly_normal = mesh.poly_vertices;
}

}  // namespace

Mesh read_ply(const fs::path& path) {
  const std::string bytes = read_file_bytes(path);
  const std::string_view all(bytes);
  const Header header = read_header(path, all);
  const Roles roles = find_roles(path, header);
  Mesh mesh;
  DataReader in(path, all.substr(header.data_pos), static_cast<std::int64_t>(header.data_pos), header.line + 1, header.enc);
  const VertexValues values = read_data(path, header, roles, in, mesh);
  assemble(roles, static_cast<int>(roles.vertex->count), values, mesh);
  triangulate(mesh);
  return mesh;
}

// ---- Writing -----------------------------------------------------------------------------------

namespace {

template <class T>
void put_le(std::ostream& out, T value) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &value, sizeof(T));
  if constexpr (std::endian::native == std::endian::big) std::reverse(b, b + sizeof(T));
  out.write(reinterpret_cast<const char*>(b), sizeof(T));
}

}  // namespace

void write_ply(const fs::path& path, const Mesh& mesh, PlyFormat format) {
  const int nv = mesh.num_vertices();
  const int np = mesh.num_polygons();
  if (mesh.V.cols() != 3 && nv > 0) throw Error(fmt::format("{}: V must have 3 columns", path.string()));
  const bool colours = mesh.C.rows() > 0;
  if (colours && mesh.C.rows() != nv)
    throw Error(fmt::format("{}: {} colours for {} vertices", path.string(), mesh.C.rows(), nv));
  for (int p = 0; p < np; ++p) {
    auto poly = mesh.polygon(p);
    if (poly.size() < 3 || poly.size() > 255)
      throw Error(
          fmt::format("{}: polygon {} has {} corners, PLY faces are written with 3 to 255", path.string(), p, poly.size()));
    for (int v : poly)
      if (v < 0 || v >= nv)
        throw Error(fmt::format("{}: polygon {} has vertex index {}, out of range for {} vertices", path.string(), p, v, nv));
  }
  const bool normals = mesh.N.rows() == nv && nv > 0 && mesh.N.cols() == 3 && mesh.poly_normal == mesh.poly_vertices;
  const bool uvs = mesh.UV.rows() == nv && nv > 0 && mesh.UV.cols() == 2 && mesh.poly_uv == mesh.poly_vertices;

  write_file_atomic(path, [&](std::ostream& out) {
    std::string h = "ply\n";
    h += format == PlyFormat::Ascii ? "format ascii 1.0\n" : "format binary_little_endian 1.0\n";
    h += "comment written by hanimface\n";
    h += fmt::format("element vertex {}\n", nv);
    h += "property double x\nproperty double y\nproperty double z\n";
    if (normals) h += "property double nx\nproperty double ny\nproperty double nz\n";
    if (uvs) h += "property double s\nproperty double t\n";
    if (colours) h += "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n";
    h += fmt::format("element face {}\n", np);
    h += "property list uchar int vertex_indices\nend_header\n";
    out << h;
    if (format == PlyFormat::Ascii) {
      std::string buf;
      for (int v = 0; v < nv; ++v) {
        buf.clear();
        fmt::format_to(std::back_inserter(buf), "{} {} {}", mesh.V(v, 0), mesh.V(v, 1), mesh.V(v, 2));
        if (normals) fmt::format_to(std::back_inserter(buf), " {} {} {}", mesh.N(v, 0), mesh.N(v, 1), mesh.N(v, 2));
        if (uvs) fmt::format_to(std::back_inserter(buf), " {} {}", mesh.UV(v, 0), mesh.UV(v, 1));
        if (colours)
          fmt::format_to(std::back_inserter(buf), " {} {} {} {}", mesh.C(v, 0), mesh.C(v, 1), mesh.C(v, 2), mesh.C(v, 3));
        buf += '\n';
        out << buf;
      }
      for (int p = 0; p < np; ++p) {
        auto poly = mesh.polygon(p);
        buf = fmt::format("{}", poly.size());
        for (int v : poly) fmt::format_to(std::back_inserter(buf), " {}", v);
        buf += '\n';
        out << buf;
      }
    } else {
      for (int v = 0; v < nv; ++v) {
        for (int c = 0; c < 3; ++c) put_le<double>(out, mesh.V(v, c));
        if (normals)
          for (int c = 0; c < 3; ++c) put_le<double>(out, mesh.N(v, c));
        if (uvs)
          for (int c = 0; c < 2; ++c) put_le<double>(out, mesh.UV(v, c));
        if (colours)
          for (int c = 0; c < 4; ++c) put_le<std::uint8_t>(out, mesh.C(v, c));
      }
      for (int p = 0; p < np; ++p) {
        auto poly = mesh.polygon(p);
        put_le<std::uint8_t>(out, static_cast<std::uint8_t>(poly.size()));
        for (int v : poly) put_le<std::int32_t>(out, v);
      }
    }
  });
}

}  // namespace hanimface
