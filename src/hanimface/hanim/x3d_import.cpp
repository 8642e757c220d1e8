#include "hanimface/hanim/x3d_import.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/mesh/weld.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <pugixml.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <string_view>
#include <unordered_map>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool starts_with_ci(std::string_view s, std::string_view prefix) {
  return s.size() >= prefix.size() && lower(s.substr(0, prefix.size())) == lower(prefix);
}

bool is_separator(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == ','; }

/// Calls f(token, position in s) for each whitespace- and/or comma-separated token.
template <class F>
void for_each_token(std::string_view s, F&& f) {
  size_t i = 0;
  while (i < s.size()) {
    while (i < s.size() && is_separator(s[i])) ++i;
    const size_t b = i;
    while (i < s.size() && !is_separator(s[i])) ++i;
    if (i > b) f(s.substr(b, i - b), b);
  }
}

// The strings of an MFString field ('"a.x3d" "b.x3d"'); a value without quotes is one string.
std::vector<std::string> mf_strings(std::string_view v) {
  std::vector<std::string> out;
  size_t i = 0;
  if (v.find('"') == std::string_view::npos) {
    for_each_token(v, [&](std::string_view t, size_t) { out.emplace_back(t); });
    return out;
  }
  while ((i = v.find('"', i)) != std::string_view::npos) {
    const size_t e = v.find('"', i + 1);
    if (e == std::string_view::npos) break;
    out.emplace_back(v.substr(i + 1, e - i - 1));
    i = e + 1;
  }
  return out;
}

// One geometry's vertices (already in scene coordinates) and polygons (local indices).
struct Block {
  pugi::xml_node coord;                                  // the resolved Coordinate node (identity for displacers)
  Eigen::Matrix3d linear = Eigen::Matrix3d::Identity();  // applied to displacements
  Eigen::Affine3d xf = Eigen::Affine3d::Identity();
  std::vector<Eigen::Vector3d> points;
  std::vector<std::vector<int>> polygons;
  std::vector<std::vector<int>> polygon_uv;  // per polygon, empty when the polygon has no UVs
  std::vector<Eigen::Vector2d> uv;
  int first = 0;  // offset in the unwelded concatenation, set at layout
};

struct DisplacerRef {
  pugi::xml_node node;    // resolved
  pugi::xml_node where;   // the element as written (for the line)
  std::string owner;      // segment or joint name (a prefix to strip)
  std::string owner_alt;  // another spelling of the owner (DEF without hanim_, region name)
};

struct Seg {
  X3dSegment out;
  std::string def;
  pugi::xml_node element;
  std::vector<Block> blocks;
  pugi::xml_node coord_field;  // resolved `coord` Coordinate, may be empty
  pugi::xml_node meta;         // MetadataSet name="hanimface", may be empty
  std::vector<DisplacerRef> displacers;
  int region = -1;
  bool by_name = false;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  int count() const {
    int n = 0;
    for (const auto& b : blocks) n += static_cast<int>(b.points.size());
    return n;
  }
};

class Importer {
 public:
  Importer(const fs::path& path, const X3dImportOptions& options, int inline_depth = 0)
      : path_(path), options_(options), inline_depth_(inline_depth) {}

  X3dImport run();

 private:
  // ---- document access -------------------------------------------------------------------
  long line_of_offset(std::ptrdiff_t offset) const {
    if (offset < 0) return 0;
    const auto it = std::upper_bound(newlines_.begin(), newlines_.end(), static_cast<size_t>(offset));
    return static_cast<long>(it - newlines_.begin()) + 1;
  }
  long line_of(pugi::xml_node n) const { return n ? line_of_offset(n.offset_debug()) : 0; }
  [[noreturn]] void fail(long line, const std::string& what) const {
    throw ParseError(path_, line > 0 ? at_line(line) : std::string(), what);
  }
  // Byte offset of the k-th token of attribute `a` of element `n` (falls back to the element).
  std::ptrdiff_t token_offset(pugi::xml_node n, pugi::xml_attribute a, size_t k) const {
    const char* v = a.value();
    if (v < buffer_.data() || v >= buffer_.data() + buffer_.size()) return n.offset_debug();
    const size_t start = static_cast<size_t>(v - buffer_.data());
    // Walk the original bytes (the in-place parse rewrote line ends inside values).
    size_t i = start, seen = 0;
    const char quote = start > 0 ? original_[start - 1] : '"';
    while (i < original_.size() && original_[i] != quote) {
      while (i < original_.size() && original_[i] != quote && is_separator(original_[i])) ++i;
      if (i >= original_.size() || original_[i] == quote) break;
      if (seen == k) return static_cast<std::ptrdiff_t>(i);
      while (i < original_.size() && original_[i] != quote && !is_separator(original_[i])) ++i;
      ++seen;
    }
    return static_cast<std::ptrdiff_t>(start);
  }
  [[noreturn]] void fail_at(pugi::xml_node n, const char* field, size_t token, const std::string& what) const {
    const pugi::xml_attribute a = n.attribute(field);
    fail(line_of_offset(a ? token_offset(n, a, token) : n.offset_debug()), what);
  }
  std::string label(pugi::xml_node n) const {
    std::string s = excerpt(n.name());
    if (const char* def = n.attribute("DEF").value(); *def) s += fmt::format(" '{}'", excerpt(def));
    else if (const char* name = n.attribute("name").value(); *name) s += fmt::format(" '{}'", excerpt(name));
    return s;
  }

  std::vector<double> doubles(pugi::xml_node n, const char* field) const {
    std::vector<double> out;
    const pugi::xml_attribute a = n.attribute(field);
    if (!a) return out;
    size_t k = 0;
    for_each_token(a.value(), [&](std::string_view tok, size_t) {
      std::string_view t = tok;
      if (!t.empty() && t.front() == '+') t.remove_prefix(1);
      double x = 0.0;
      const auto r = std::from_chars(t.data(), t.data() + t.size(), x);
      if (r.ec != std::errc() || r.ptr != t.data() + t.size() || t.empty())
        fail_at(n, field, k, fmt::format("{} {}: '{}' is not a number", label(n), field, excerpt(tok)));
      if (!std::isfinite(x)) fail_at(n, field, k, fmt::format("{} {}: '{}' is NaN or infinite", label(n), field, excerpt(tok)));
      out.push_back(x);
      ++k;
    });
    return out;
  }
  std::vector<int> ints(pugi::xml_node n, const char* field) const {
    std::vector<int> out;
    const pugi::xml_attribute a = n.attribute(field);
    if (!a) return out;
    size_t k = 0;
    for_each_token(a.value(), [&](std::string_view tok, size_t) {
      std::string_view t = tok;
      if (!t.empty() && t.front() == '+') t.remove_prefix(1);
      bool negative = !t.empty() && t.front() == '-';
      std::string_view digits = negative ? t.substr(1) : t;
      int base = 10;
      if (digits.size() > 2 && digits[0] == '0' && (digits[1] == 'x' || digits[1] == 'X')) {
        digits.remove_prefix(2);
        base = 16;
      }
      long long x = 0;
      const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), x, base);
      if (digits.empty() || r.ec != std::errc() || r.ptr != digits.data() + digits.size() || x > std::numeric_limits<int>::max())
        fail_at(n, field, k, fmt::format("{} {}: '{}' is not an integer", label(n), field, excerpt(tok)));
      out.push_back(static_cast<int>(negative ? -x : x));
      ++k;
    });
    return out;
  }
  std::vector<Eigen::Vector3d> vec3s(pugi::xml_node n, const char* field) const {
    const std::vector<double> v = doubles(n, field);
    if (v.size() % 3 != 0)
      fail_at(n, field, v.size() - v.size() % 3,
              fmt::format("{} {}: {} numbers, not a multiple of 3", label(n), field, v.size()));
    std::vector<Eigen::Vector3d> out(v.size() / 3);
    for (size_t i = 0; i < out.size(); ++i) out[i] = {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
    return out;
  }
  Eigen::Vector3d vec3(pugi::xml_node n, const char* field, const Eigen::Vector3d& fallback) const {
    if (!n.attribute(field)) return fallback;
    const std::vector<double> v = doubles(n, field);
    if (v.size() != 3) fail(line_of(n), fmt::format("{} {}: {} numbers, expected 3", label(n), field, v.size()));
    return {v[0], v[1], v[2]};
  }
  Eigen::AngleAxisd rotation(pugi::xml_node n, const char* field) const {
    if (!n.attribute(field)) return Eigen::AngleAxisd(0.0, Eigen::Vector3d::UnitZ());
    const std::vector<double> v = doubles(n, field);
    if (v.size() != 4) fail(line_of(n), fmt::format("{} {}: {} numbers, expected 4 (axis, angle)", label(n), field, v.size()));
    Eigen::Vector3d axis(v[0], v[1], v[2]);
    if (axis.norm() < 1e-12) return Eigen::AngleAxisd(0.0, Eigen::Vector3d::UnitZ());
    return Eigen::AngleAxisd(v[3], axis.normalized());
  }
  // X3D: P' = T * C * R * SR * S * -SR * -C * P.
  Eigen::Affine3d local_transform(pugi::xml_node n) const {
    const Eigen::Vector3d t = vec3(n, "translation", Eigen::Vector3d::Zero());
    const Eigen::Vector3d c = vec3(n, "center", Eigen::Vector3d::Zero());
    const Eigen::Vector3d s = vec3(n, "scale", Eigen::Vector3d::Ones());
    const Eigen::AngleAxisd r = rotation(n, "rotation");
    const Eigen::AngleAxisd sr = rotation(n, "scaleOrientation");
    Eigen::Affine3d m = Eigen::Affine3d::Identity();
    m.translate(t).translate(c).rotate(r).rotate(sr).scale(s).rotate(sr.inverse()).translate(-c);
    return m;
  }
  pugi::xml_node resolve(pugi::xml_node n) const {
    const pugi::xml_attribute use = n.attribute("USE");
    if (!use) return n;
    const auto it = defs_.find(use.value());
    if (it == defs_.end())
      fail(line_of(n), fmt::format("{} USE='{}' names no DEF'd node", excerpt(n.name()), excerpt(use.value())));
    if (std::strcmp(it->second.name(), n.name()) != 0)
      fail(line_of(n),
           fmt::format("{} USE='{}' refers to a {} node", excerpt(n.name()), excerpt(use.value()), excerpt(it->second.name())));
    return it->second;
  }
  pugi::xml_node child_of_type(pugi::xml_node n, std::initializer_list<const char*> types) const {
    for (pugi::xml_node c : n.children()) {
      if (c.type() != pugi::node_element) continue;
      for (const char* t : types)
        if (std::strcmp(c.name(), t) == 0) return resolve(c);
    }
    return {};
  }
  void warn_once(const std::string& key, const std::string& text) {
    if (warned_.insert(key).second) result_.warnings.push_back(text);
  }
  // The node's `MetadataSet name="hanimface"` (export_x3d's), or an empty node.
  pugi::xml_node hanimface_meta(pugi::xml_node n) const {
    for (pugi::xml_node c : n.children("MetadataSet")) {
      const pugi::xml_node m = resolve(c);
      if (std::string_view(m.attribute("name").value()) == "hanimface") return m;
    }
    return {};
  }
  pugi::xml_node meta_value(pugi::xml_node set, const char* type, const char* name) const {
    for (pugi::xml_node c : set.children(type))
      if (std::string_view(c.attribute("name").value()) == name) return resolve(c);
    return {};
  }
  std::vector<int> meta_ints(pugi::xml_node set, const char* name, bool required) const {
    const pugi::xml_node m = meta_value(set, "MetadataInteger", name);
    if (!m) {
      if (required) fail(line_of(set), fmt::format("hanimface metadata without MetadataInteger '{}'", name));
      return {};
    }
    return ints(m, "value");
  }
  int meta_int(pugi::xml_node set, const char* name) const {
    const std::vector<int> v = meta_ints(set, name, true);
    if (v.size() != 1) fail(line_of(set), fmt::format("hanimface metadata '{}': {} values, expected 1", name, v.size()));
    return v[0];
  }
  // An MFString value: double-quoted strings with \" and \\ escapes.
  std::optional<std::vector<std::string>> meta_strings(pugi::xml_node set, const char* name) const {
    const pugi::xml_node m = meta_value(set, "MetadataString", name);
    if (!m) return std::nullopt;
    std::vector<std::string> out;
    const std::string_view v = m.attribute("value").value();
    size_t i = 0;
    while (true) {
      while (i < v.size() && is_separator(v[i])) ++i;
      if (i >= v.size()) break;
      if (v[i] != '"') fail(line_of(m), fmt::format("MetadataString '{}': expected a quoted string at character {}", name, i));
      std::string item;
      ++i;
      while (i < v.size() && v[i] != '"') {
        if (v[i] == '\\' && i + 1 < v.size()) ++i;
        item += v[i++];
      }
      if (i >= v.size()) fail(line_of(m), fmt::format("MetadataString '{}': unterminated string", name));
      ++i;
      out.push_back(std::move(item));
    }
    return out;
  }

  // ---- traversal ------------------------------------------------------------------------------
  // Iterative, in document order: a file nested thousands of levels deep must not overflow the
  // stack here (the walk below has a depth limit with a message instead).
  void collect_defs(pugi::xml_node root) {
    std::vector<pugi::xml_node> stack;
    for (pugi::xml_node c = root.last_child(); c; c = c.previous_sibling()) stack.push_back(c);
    while (!stack.empty()) {
      const pugi::xml_node c = stack.back();
      stack.pop_back();
      if (c.type() != pugi::node_element) continue;
      ++elements_;
      if (const char* def = c.attribute("DEF").value(); *def) {
        if (!defs_.emplace(def, c).second)
          warn_once(std::string("def:") + def,
                    fmt::format("line {}: DEF '{}' defined twice; the first is used", line_of(c), excerpt(def)));
      }
      for (pugi::xml_node k = c.last_child(); k; k = k.previous_sibling()) stack.push_back(k);
    }
  }
  // One level of the scene walk. A USE that names its own ancestor would recurse forever, a file
  // nested thousands of levels deep would overflow the stack, and USEs of USEs can multiply the
  // visits exponentially: each is refused with a message.
  static constexpr int kMaxDepth = 256;
  class Level {
   public:
    Level(Importer& im, pugi::xml_node raw, pugi::xml_node node) : im_(im) {
      if (std::find(im.walk_.begin(), im.walk_.end(), node) != im.walk_.end())
        im.fail(im.line_of(raw), fmt::format("a USE of {} inside {} itself (a cycle)", im.label(node), im.label(node)));
      if (im.walk_.size() >= kMaxDepth) im.fail(im.line_of(raw), fmt::format("nodes nested deeper than {} levels", kMaxDepth));
      if (++im.visits_ > 64 * im.elements_ + 4096)
        im.fail(im.line_of(raw), fmt::format("USE references expand the {} elements of the file into more than {} "
                                             "node visits",
                                             im.elements_, 64 * im.elements_ + 4096));
      im.walk_.push_back(node);
    }
    ~Level() { im_.walk_.pop_back(); }
    Level(const Level&) = delete;
    Level& operator=(const Level&) = delete;

   private:
    Importer& im_;
  };
  // Geometry values (points and indices) read so far, USE'd copies included, against a limit from
  // the file's size: every value written costs at least two bytes, so only USEs can reach it.
  void charge(size_t values, pugi::xml_node where) {
    const size_t limit = original_.size() + (size_t{1} << 20);
    values_ += values;
    if (values_ > limit)
      fail(line_of(where),
           fmt::format("USE references expand the geometry of this {}-byte file beyond {} values", original_.size(), limit));
  }
  // A dense table (expressions x vertices, curve keys x curves) from counts the file sets: refused
  // beyond 2^26 entries or 16 per byte of the file, whichever is more.
  void check_table(size_t rows, size_t cols, const char* what) const {
    const double limit = std::max(67108864.0, 16.0 * static_cast<double>(original_.size()));
    if (static_cast<double>(rows) * static_cast<double>(cols) > limit)
      fail(0, fmt::format("{} would need {} x {} values, more than the {} allowed for a file of {} bytes", what, rows, cols,
                          limit, original_.size()));
  }
  void visit_scene(pugi::xml_node n, const Eigen::Affine3d& xf);
  bool read_inlined();
  void visit_humanoid(pugi::xml_node humanoid, const Eigen::Affine3d& xf);
  void visit(pugi::xml_node raw, const Eigen::Affine3d& xf, int seg, bool skin, const std::string& joint);
  void add_shape(pugi::xml_node shape, const Eigen::Affine3d& xf, int seg, bool skin);
  void add_geometry(pugi::xml_node geometry, const Eigen::Affine3d& xf, Seg& target);

  // ---- after traversal --------------------------------------------------------------------
  void map_regions();
  void build_mesh();
  void build_exact();
  void reorder_exact();
  void build_expressions();
  void build_curves();

  static constexpr int kMaxInlineDepth = 8;
  fs::path path_;
  X3dImportOptions options_;
  int inline_depth_ = 0;
  std::vector<std::pair<pugi::xml_node, Eigen::Affine3d>> inlines_;
  std::string original_, buffer_;
  std::vector<size_t> newlines_;
  pugi::xml_document doc_;
  std::unordered_map<std::string, pugi::xml_node> defs_;
  std::set<std::string> warned_;
  std::vector<pugi::xml_node> walk_;  // the resolved nodes of the scene walk, outermost first
  size_t elements_ = 0, visits_ = 0, values_ = 0;

  bool found_humanoid_ = false;
  pugi::xml_node humanoid_meta_;
  std::vector<pugi::xml_node> site_meta_;  // per site
  std::vector<Seg> segs_;
  Seg skin_;
  pugi::xml_node skin_coord_;
  std::vector<DisplacerRef> skin_displacers_;
  std::vector<Eigen::Vector3d> unwelded_;
  Eigen::VectorXi unwelded_label_;
  Eigen::VectorXi unwelded_segment_;
  WeldResult weld_;
  std::vector<std::string> shape_interpolator_;  // per shape, DEF of the driving interpolator or ""
  X3dImport result_;
};

void Importer::visit_scene(pugi::xml_node n, const Eigen::Affine3d& xf) {
  const Level level(*this, n, n);
  for (pugi::xml_node raw : n.children()) {
    if (raw.type() != pugi::node_element) continue;
    const std::string type = raw.name();
    if (type == "HAnimHumanoid") {
      if (raw.attribute("USE")) continue;
      if (found_humanoid_) {
        warn_once("humanoids", fmt::format("line {}: more than one HAnimHumanoid; only the first is read", line_of(raw)));
        continue;
      }
      found_humanoid_ = true;
      visit_humanoid(raw, xf * local_transform(raw));
    } else if (type == "Transform") {
      const pugi::xml_node node = resolve(raw);
      visit_scene(node, xf * local_transform(node));
    } else if (type == "Group" || type == "StaticGroup" || type == "Collision" || type == "Anchor" || type == "Switch" ||
               type == "LOD" || type == "Billboard" || type == "LayerSet" || type == "Layer") {
      visit_scene(resolve(raw), xf);
    } else if (type == "Inline") {
      inlines_.push_back({resolve(raw), xf});
    }
  }
}

// The humanoid of an Inline'd file in the same folder, its positions in this scene's coordinates.
bool Importer::read_inlined() {
  for (const auto& [node, xf] : inlines_) {
    for (const std::string& url : mf_strings(node.attribute("url").value())) {
      const fs::path name = fs::path(url).filename();
      // Only a file beside this one: a url with a folder or a scheme is not followed.
      if (name.empty() || fs::path(url) != name || lower(name.extension().string()) != ".x3d") continue;
      const fs::path file = path_.parent_path() / name;
      if (!fs::is_regular_file(file)) {
        result_.warnings.push_back(
            fmt::format("line {}: Inline url '{}': no such file beside {}", line_of(node), url, path_.filename().string()));
        continue;
      }
      if (inline_depth_ >= kMaxInlineDepth)
        fail(line_of(node), fmt::format("Inline '{}': more than {} files inline each other", url, kMaxInlineDepth));
      Importer inner(file, options_, inline_depth_ + 1);
      X3dImport x;
      try {
        x = inner.run();
      } catch (const ParseError& e) {
        if (std::string(e.what()).find("no HAnimHumanoid") != std::string::npos) continue;
        throw;
      }
      const Eigen::Matrix3d L = xf.linear();
      for (Eigen::Index v = 0; v < x.mesh.V.rows(); ++v) x.mesh.V.row(v) = (xf * Eigen::Vector3d(x.mesh.V.row(v))).transpose();
      x.expressions.neutral.V = x.mesh.V;
      for (Eigen::Index r = 0; r < x.expressions.deltas.rows(); ++r)
        for (Eigen::Index v = 0; v < x.mesh.V.rows(); ++v) {
          const Eigen::Vector3f d = x.expressions.deltas.row(r).segment<3>(3 * v).transpose();
          x.expressions.deltas.row(r).segment<3>(3 * v) = (L.cast<float>() * d).transpose();
        }
      for (X3dSite& site : x.sites) site.position = xf * site.position;
      x.warnings.insert(x.warnings.begin(),
                        fmt::format("line {}: the humanoid is read from the Inline'd file {}", line_of(node), name.string()));
      for (std::string& w : x.warnings)
        if (&w != &x.warnings.front()) w = name.string() + ": " + w;
      result_ = std::move(x);
      return true;
    }
  }
  return false;
}

void Importer::visit_humanoid(pugi::xml_node humanoid, const Eigen::Affine3d& xf) {
  const std::string name = humanoid.attribute("name").value();
  humanoid_meta_ = hanimface_meta(humanoid);
  for (pugi::xml_node raw : humanoid.children()) {
    if (raw.type() != pugi::node_element) continue;
    const std::string cf = raw.attribute("containerField").value();
    const std::string type = raw.name();
    if ((type == "Coordinate" || type == "CoordinateDouble") && cf == "skinCoord") {
      skin_coord_ = resolve(raw);
      continue;
    }
    if (type == "Coordinate" || type == "CoordinateDouble" || type == "Normal") continue;  // binding pose, normals
    visit(raw, xf, -1, cf == "skin", name);
  }
}

void Importer::visit(pugi::xml_node raw, const Eigen::Affine3d& xf, int seg, bool skin, const std::string& joint) {
  const std::string type = raw.name();
  // USE'd HAnim nodes are the reference lists (joints, segments, sites, viewpoints): not instances.
  if (raw.attribute("USE") && type.rfind("HAnim", 0) == 0 && type != "HAnimDisplacer") return;
  const pugi::xml_node n = resolve(raw);
  const Level level(*this, raw, n);
  const std::string cf = raw.attribute("containerField").value();
  auto walk = [&](const Eigen::Affine3d& x, int s, bool sk, const std::string& j) {
    for (pugi::xml_node c : n.children())
      if (c.type() == pugi::node_element) visit(c, x, s, sk, j);
  };
  if (type == "HAnimJoint") {
    walk(xf * local_transform(n), -1, false, n.attribute("name").value());
  } else if (type == "HAnimSite") {
    const Eigen::Affine3d x = xf * local_transform(n);
    X3dSite site;
    site.name = n.attribute("name").value();
    if (site.name.empty()) site.name = n.attribute("DEF").value();
    site.position = x * Eigen::Vector3d::Zero();
    result_.sites.push_back(site);
    site_meta_.push_back(hanimface_meta(n));
    walk(x, seg, skin, joint);
  } else if (type == "Transform") {
    walk(xf * local_transform(n), seg, skin, joint);
  } else if (type == "Group" || type == "StaticGroup" || type == "Collision" || type == "Anchor" || type == "Switch" ||
             type == "LOD" || type == "Billboard") {
    walk(xf, seg, skin, joint);
  } else if (type == "HAnimSegment") {
    if (seg >= 0) fail(line_of(raw), "HAnimSegment inside another HAnimSegment");
    Seg s;
    s.element = raw;
    s.def = n.attribute("DEF").value();
    s.out.name = n.attribute("name").value();
    if (s.out.name.empty()) s.out.name = s.def;
    s.meta = hanimface_meta(n);
    segs_.push_back(std::move(s));
    const int index = static_cast<int>(segs_.size()) - 1;
    walk(xf, index, false, joint);
  } else if (type == "Shape") {
    add_shape(n, xf, seg, skin);
  } else if (type == "IndexedFaceSet" || type == "IndexedTriangleSet") {
    if (skin) add_geometry(n, xf, skin_);  // a skin geometry given without a Shape
  } else if (type == "HAnimDisplacer") {
    DisplacerRef d{n, raw, {}, {}};
    if (seg >= 0) {
      d.owner = segs_[static_cast<size_t>(seg)].out.name;
      d.owner_alt = segs_[static_cast<size_t>(seg)].def;
      if (starts_with_ci(d.owner_alt, "hanim_")) d.owner_alt = d.owner_alt.substr(6);
      segs_[static_cast<size_t>(seg)].displacers.push_back(d);
    } else {
      d.owner = joint;
      skin_displacers_.push_back(d);
    }
  } else if ((type == "Coordinate" || type == "CoordinateDouble") && seg >= 0 && cf == "coord") {
    segs_[static_cast<size_t>(seg)].coord_field = n;
  }
  // Anything else (Viewpoint, Background, WorldInfo, ...) carries no geometry we read.
}

void Importer::add_shape(pugi::xml_node shape, const Eigen::Affine3d& xf, int seg, bool skin) {
  const pugi::xml_node geometry = child_of_type(shape, {"IndexedFaceSet", "IndexedTriangleSet"});
  if (!geometry) {
    for (pugi::xml_node c : shape.children())
      if (c.type() == pugi::node_element && std::strcmp(c.name(), "Appearance") != 0 &&
          std::strstr(c.name(), "Metadata") != c.name())
        warn_once(
            std::string("geom:") + c.name(),
            fmt::format("line {}: {} geometry is not read (only IndexedFaceSet and IndexedTriangleSet)", line_of(c), c.name()));
    return;
  }
  if (seg >= 0) add_geometry(geometry, xf, segs_[static_cast<size_t>(seg)]);
  else if (skin) add_geometry(geometry, xf, skin_);
  else
    warn_once("loose-shape",
              fmt::format("line {}: Shape outside any HAnimSegment and the humanoid skin is ignored", line_of(shape)));
}

void Importer::add_geometry(pugi::xml_node g, const Eigen::Affine3d& xf, Seg& target) {
  const bool triangles = std::strcmp(g.name(), "IndexedTriangleSet") == 0;
  const pugi::xml_node coord = child_of_type(g, {"Coordinate", "CoordinateDouble"});
  if (!coord) {
    warn_once(fmt::format("nocoord:{}", line_of(g)), fmt::format("line {}: {} without Coordinate ignored", line_of(g), label(g)));
    return;
  }
  // Geometries of one segment sharing a Coordinate (and transform) share their vertices.
  Block* block = nullptr;
  for (Block& b : target.blocks)
    if (b.coord == coord && b.xf.matrix().isApprox(xf.matrix())) block = &b;
  if (!block) {
    Block b;
    b.coord = coord;
    b.xf = xf;
    b.linear = xf.linear();
    const std::vector<Eigen::Vector3d> points = vec3s(coord, "point");
    charge(points.size(), g);
    for (const Eigen::Vector3d& p : points) {
      b.points.push_back(xf * p);
      // The same bound every mesh reader keeps (io/formats.cpp check_mesh): coordinates this large
      // are a unit or transform error, and the mesh written would be refused by every other command.
      const Eigen::Vector3d& q = b.points.back();
      if (!q.allFinite())
        fail(line_of(coord), fmt::format("{} point {} is not finite in scene coordinates (the transforms above it "
                                         "overflow)",
                                         label(coord), b.points.size() - 1));
      if (q.cwiseAbs().maxCoeff() > 1e9)
        fail(line_of(coord), fmt::format("{} point {} is {} {} {} in scene coordinates (expected finite values within ±1e9)",
                                         label(coord), b.points.size() - 1, q.x(), q.y(), q.z()));
    }
    target.blocks.push_back(std::move(b));
    block = &target.blocks.back();
  }
  const int n = static_cast<int>(block->points.size());
  const char* index_field = triangles ? "index" : "coordIndex";
  const std::vector<int> index = ints(g, index_field);
  charge(index.size(), g);

  // Texture coordinates: their own index (IndexedFaceSet texCoordIndex) or the coordinate index.
  std::vector<Eigen::Vector2d> uv;
  std::vector<int> uv_index;
  if (const pugi::xml_node tc = child_of_type(g, {"TextureCoordinate"})) {
    const std::vector<double> t = doubles(tc, "point");
    if (t.size() % 2 != 0)
      fail_at(tc, "point", t.size() - 1, fmt::format("{} point: {} numbers, not a multiple of 2", label(tc), t.size()));
    for (size_t i = 0; i + 1 < t.size(); i += 2) uv.emplace_back(t[i], t[i + 1]);
    uv_index = triangles ? index : ints(g, "texCoordIndex");
    if (uv_index.empty()) uv_index = index;
    if (uv_index.size() != index.size()) {
      warn_once(fmt::format("uvcount:{}", line_of(g)),
                fmt::format("line {}: {} has {} texCoordIndex values for {} coordIndex values; UVs dropped", line_of(g), label(g),
                            uv_index.size(), index.size()));
      uv.clear();
      uv_index.clear();
    }
    for (size_t i = 0; i < uv_index.size(); ++i)
      if (uv_index[i] >= static_cast<int>(uv.size()) || uv_index[i] < -1 ||
          (uv_index[i] == -1) != (index[i] == -1 && !triangles)) {
        const std::string what = fmt::format(
            "{} texCoordIndex: value {} at position {} out of range or not matching "
            "coordIndex (the TextureCoordinate has {} points)",
            label(g), uv_index[i], i, uv.size());
        if (options_.strict) fail_at(g, triangles ? index_field : "texCoordIndex", i, what);
        // The texture coordinates of this geometry are unusable; its polygons stay.
        result_.warnings.push_back(
            fmt::format("line {}: {}: this geometry's texture coordinates dropped",
                        line_of_offset(token_offset(g, g.attribute(triangles ? index_field : "texCoordIndex"), i)), what));
        uv.clear();
        uv_index.clear();
        break;
      }
  }
  const int uv_base = static_cast<int>(block->uv.size());
  block->uv.insert(block->uv.end(), uv.begin(), uv.end());

  const bool ccw = std::string_view(g.attribute("ccw").as_string("true")) != "false";
  int dropped = 0, bad_polygons = 0;
  bool bad = false;  // the polygon being read has an index out of range
  std::string first_bad;
  std::vector<int> poly, poly_uv;
  auto flush = [&] {
    if (bad) {
      ++bad_polygons;
    } else if (poly.size() >= 3) {
      if (!ccw) {
        std::reverse(poly.begin(), poly.end());
        std::reverse(poly_uv.begin(), poly_uv.end());
      }
      block->polygons.push_back(poly);
      block->polygon_uv.push_back(poly_uv);
    } else if (!poly.empty()) {
      ++dropped;
    }
    poly.clear();
    poly_uv.clear();
    bad = false;
  };
  for (size_t i = 0; i < index.size(); ++i) {
    const int v = index[i];
    if (!triangles && v == -1) {
      flush();
      continue;
    }
    if (v < 0 || v >= n) {
      const std::string what =
          fmt::format("{} {}: index {} out of range (the Coordinate has {} points)", label(g), index_field, v, n);
      if (options_.strict) fail_at(g, index_field, i, what);
      if (first_bad.empty())
        first_bad = fmt::format("line {}: {}", line_of_offset(token_offset(g, g.attribute(index_field), i)), what);
      bad = true;
    }
    poly.push_back(v);
    if (!uv_index.empty()) poly_uv.push_back(uv_base + uv_index[i]);
    if (triangles && poly.size() == 3) flush();
  }
  if (triangles && !poly.empty()) {
    const std::string what = fmt::format("{} index: {} values, not a multiple of 3", label(g), index.size());
    if (options_.strict) fail(line_of(g), what);
    result_.warnings.push_back(fmt::format("line {}: {}: the last {} values dropped", line_of(g), what, poly.size()));
    poly.clear();
  }
  flush();
  if (bad_polygons > 0)
    result_.warnings.push_back(fmt::format("{}: {} polygon{} with an index out of range dropped", first_bad, bad_polygons,
                                           bad_polygons == 1 ? "" : "s"));
  if (dropped > 0)
    result_.warnings.push_back(
        fmt::format("line {}: {}: {} polygons with fewer than 3 corners dropped", line_of(g), label(g), dropped));
}

// ---- region mapping -------------------------------------------------------------------------

void Importer::map_regions() {
  const std::vector<Region>& catalog = regions_at_loe(1);
  const int nr = static_cast<int>(catalog.size());
  auto region_index = [&](const std::string& name) -> int {
    if (name.empty()) return -1;
    const Region* r = find_region(1, name);
    return r ? r->index : -1;
  };
  // 1. By name (case-insensitive; also without a hanim_ prefix, and the DEF).
  for (Seg& s : segs_) {
    for (std::string candidate : {s.out.name, s.def}) {
      if (starts_with_ci(candidate, "hanim_")) candidate = candidate.substr(6);
      if ((s.region = region_index(candidate)) >= 0) break;
    }
    s.by_name = s.region >= 0;
    const int n = s.count();
    if (n > 0) {
      for (const Block& b : s.blocks)
        for (const auto& p : b.points) s.centroid += p;
      s.centroid /= n;
    }
  }
  std::vector<int> covered(static_cast<size_t>(nr), 0);  // segments with geometry per region
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::max()), hi = -lo;
  for (const Seg& s : segs_) {
    if (s.count() > 0 && s.region >= 0) ++covered[static_cast<size_t>(s.region)];
    for (const Block& b : s.blocks)
      for (const auto& p : b.points) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
  }
  if (lo.x() > hi.x()) lo = hi = Eigen::Vector3d::Zero();
  const double mid_x = 0.5 * (lo.x() + hi.x());
  const double diagonal = (hi - lo).norm();
  auto region_centroid = [&](int r) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    int n = 0;
    for (const Seg& s : segs_)
      if (s.region == r && s.count() > 0) {
        c += s.centroid * s.count();
        n += s.count();
      }
    return n > 0 ? Eigen::Vector3d(c / n) : c;
  };
  auto assign = [&](Seg& s, int r, const std::string& why) {
    s.region = r;
    ++covered[static_cast<size_t>(r)];
    result_.warnings.push_back(
        fmt::format("line {}: segment '{}' is not an LOE 1 region name (exporter glitch): "
                    "mapped to {}, {}",
                    line_of(s.element), s.out.name, catalog[static_cast<size_t>(r)].name, why));
  };
  auto unmatched = [&] {
    std::vector<Seg*> out;
    for (Seg& s : segs_)
      if (s.region < 0 && s.count() > 0) out.push_back(&s);
    return out;
  };

  // 2. A copy suffix ("left_upper_vermillion_lip001"): its base region, or the base's mirror when
  // the geometry lies on the other side of the midline and the mirror has no geometry.
  for (Seg* s : unmatched()) {
    std::string base = s->out.name;
    while (!base.empty() && std::isdigit(static_cast<unsigned char>(base.back()))) base.pop_back();
    while (!base.empty() && (base.back() == '.' || base.back() == '_')) base.pop_back();
    if (base.size() == s->out.name.size()) continue;
    const int b = region_index(base);
    if (b < 0) continue;
    const Region& br = catalog[static_cast<size_t>(b)];
    const int m = region_index(br.mirror);
    if (covered[static_cast<size_t>(b)] == 0) {
      assign(*s, b, fmt::format("its name without the copy suffix ({} has no other geometry)", br.name));
    } else if (m >= 0 && covered[static_cast<size_t>(m)] == 0 &&
               (region_centroid(b).x() - mid_x) * (s->centroid.x() - mid_x) < 0.0) {
      assign(*s, m,
             fmt::format("the mirror of {} (its geometry lies on the other side of the midline and "
                         "{} has no geometry)",
                         br.name, catalog[static_cast<size_t>(m)].name));
    } else {
      assign(*s, b, "its name without the copy suffix (a second piece of that region)");
    }
  }
  // 3. Known aliases.
  static const std::pair<const char*, const char*> kAliases[] = {{"hair", "Occipital_scalp"}, {"scalp", "Occipital_scalp"}};
  for (Seg* s : unmatched())
    for (const auto& [alias, region] : kAliases)
      if (lower(s->out.name) == alias && region_index(region) >= 0)
        assign(*s, region_index(region), fmt::format("by the alias '{}' (the scalp)", alias));
  // 4. Regions without geometry: by the mirrored position of their mirror partner, then the last
  // one left.
  {
    struct Candidate {
      double distance;
      Seg* seg;
      int region;
    };
    std::vector<Candidate> candidates;
    for (Seg* s : unmatched())
      for (int r = 0; r < nr; ++r) {
        if (covered[static_cast<size_t>(r)] > 0) continue;
        const int m = region_index(catalog[static_cast<size_t>(r)].mirror);
        if (m < 0 || covered[static_cast<size_t>(m)] == 0) continue;
        Eigen::Vector3d expected = region_centroid(m);
        expected.x() = 2.0 * mid_x - expected.x();
        const double d = (expected - s->centroid).norm();
        if (d <= 0.05 * diagonal) candidates.push_back({d, s, r});
      }
    std::sort(candidates.begin(), candidates.end(),
              [](const Candidate& a, const Candidate& b) { return a.distance < b.distance; });
    for (const Candidate& c : candidates)
      if (c.seg->region < 0 && covered[static_cast<size_t>(c.region)] == 0)
        assign(*c.seg, c.region,
               fmt::format("the region without geometry whose mirror partner {} lies at the mirrored position",
                           catalog[static_cast<size_t>(c.region)].mirror));
  }
  {
    const std::vector<Seg*> left = unmatched();
    std::vector<int> missing;
    for (int r = 0; r < nr; ++r)
      if (covered[static_cast<size_t>(r)] == 0) missing.push_back(r);
    if (left.size() == 1 && missing.size() == 1) assign(*left[0], missing[0], "the only LOE 1 region without geometry");
  }
  // 5. Anything else: the region of the nearest vertices of labelled segments (majority).
  for (Seg* s : unmatched()) {
    std::vector<int> votes(static_cast<size_t>(nr), 0);
    for (const Block& b : s->blocks)
      for (const auto& p : b.points) {
        double best = std::numeric_limits<double>::max();
        int best_region = -1;
        for (const Seg& o : segs_) {
          if (o.region < 0 || &o == s) continue;
          for (const Block& ob : o.blocks)
            for (const auto& q : ob.points)
              if (const double d = (p - q).squaredNorm(); d < best) {
                best = d;
                best_region = o.region;
              }
        }
        if (best_region >= 0) ++votes[static_cast<size_t>(best_region)];
      }
    const auto it = std::max_element(votes.begin(), votes.end());
    if (it != votes.end() && *it > 0)
      assign(*s, static_cast<int>(it - votes.begin()), "the region of most of its nearest labelled vertices");
    else
      result_.warnings.push_back(fmt::format("line {}: segment '{}' is not an LOE 1 region name; its vertices stay unlabelled",
                                             line_of(s->element), s->out.name));
  }
  // Report the rest: regions with two segments, segments without geometry and region.
  for (int r = 0; r < nr; ++r)
    if (covered[static_cast<size_t>(r)] > 1)
      result_.warnings.push_back(
          fmt::format("region {} is made of {} segments", catalog[static_cast<size_t>(r)].name, covered[static_cast<size_t>(r)]));
  std::string empty;
  int empty_count = 0;
  for (const Seg& s : segs_)
    if (s.count() == 0 && !s.by_name) {
      empty += (empty_count++ ? ", " : "") + s.out.name;
    }
  if (empty_count > 0)
    result_.warnings.push_back(fmt::format("{} empty segments without an LOE 1 region ignored: {}", empty_count, empty));
  for (Seg& s : segs_) s.out.region = s.region >= 0 ? catalog[static_cast<size_t>(s.region)].name : std::string();
}

// ---- mesh -----------------------------------------------------------------------------------

void Importer::build_mesh() {
  Mesh raw;
  std::vector<Seg*> all;
  for (Seg& s : segs_) all.push_back(&s);
  if (skin_.count() > 0) {
    skin_.out.name = "skin";
    all.push_back(&skin_);
  }
  int next = 0;
  std::vector<Eigen::Vector2d> uv;
  bool any_uv = false, all_uv = true;
  std::vector<int> labels, groups;
  for (size_t k = 0; k < all.size(); ++k) {
    Seg& s = *all[k];
    s.out.first_vertex = next;
    const std::string region = s.out.region;
    const int part = static_cast<int>(raw.parts.size());
    if (s.count() > 0) raw.parts.push_back({s.out.name, region, ""});
    for (Block& b : s.blocks) {
      b.first = next;
      next += static_cast<int>(b.points.size());
      for (const auto& p : b.points) {
        unwelded_.push_back(p);
        labels.push_back(s.region);
        groups.push_back(static_cast<int>(k));
      }
      const int uv_base = static_cast<int>(uv.size());
      uv.insert(uv.end(), b.uv.begin(), b.uv.end());
      for (size_t p = 0; p < b.polygons.size(); ++p) {
        std::vector<int> corners = b.polygons[p];
        for (int& c : corners) c += b.first;
        std::vector<int> tc = b.polygon_uv[p];
        for (int& c : tc) c += uv_base;
        if (tc.empty()) all_uv = false;
        else any_uv = true;
        raw.add_polygon(corners, tc);
        raw.poly_part.push_back(part);
      }
    }
    s.out.vertex_count = next - s.out.first_vertex;
  }
  if (!all_uv) {
    raw.poly_uv.clear();
    if (any_uv) result_.warnings.push_back("some geometries have no texture coordinates: UVs dropped for all");
  } else if (any_uv) {
    raw.UV.resize(static_cast<Eigen::Index>(uv.size()), 2);
    for (size_t i = 0; i < uv.size(); ++i) raw.UV.row(static_cast<Eigen::Index>(i)) = uv[i].transpose();
  }
  const int n = static_cast<int>(unwelded_.size());
  raw.V.resize(n, 3);
  for (int i = 0; i < n; ++i) raw.V.row(i) = unwelded_[static_cast<size_t>(i)].transpose();
  triangulate(raw);
  unwelded_label_ = Eigen::Map<Eigen::VectorXi>(labels.data(), n);
  unwelded_segment_ = Eigen::Map<Eigen::VectorXi>(groups.data(), n);

  if (options_.weld) {
    WeldOptions wo;
    wo.relative_tolerance = options_.weld_tolerance;
    wo.borders_only = true;
    wo.groups = unwelded_segment_;
    weld_ = weld(raw, wo);
    if (weld_.dropped_polygons > 0)
      result_.warnings.push_back(fmt::format("welding collapsed {} polygons (dropped)", weld_.dropped_polygons));
  } else {
    weld_ = WeldResult{};
    weld_.mesh = raw;
    weld_.old_to_new = Eigen::VectorXi::LinSpaced(n, 0, n - 1);
    weld_.new_to_old_offsets.resize(static_cast<size_t>(n) + 1);
    weld_.new_to_old.resize(static_cast<size_t>(n));
    for (int i = 0; i <= n; ++i) weld_.new_to_old_offsets[static_cast<size_t>(i)] = i;
    for (int i = 0; i < n; ++i) weld_.new_to_old[static_cast<size_t>(i)] = i;
  }
  result_.mesh = weld_.mesh;
  result_.unwelded_to_welded = weld_.old_to_new;
  const int nw = result_.mesh.num_vertices();

  // Label of a welded vertex: the region of its smallest segment.
  result_.labels = Eigen::VectorXi::Constant(nw, -1);
  for (int v = 0; v < nw; ++v) {
    int best = -1, best_size = std::numeric_limits<int>::max();
    for (int k = weld_.new_to_old_offsets[static_cast<size_t>(v)]; k < weld_.new_to_old_offsets[static_cast<size_t>(v) + 1];
         ++k) {
      const int old = weld_.new_to_old[static_cast<size_t>(k)];
      if (unwelded_label_[old] < 0) continue;
      const int size = all[static_cast<size_t>(unwelded_segment_[old])]->out.vertex_count;
      if (size < best_size) {
        best_size = size;
        best = unwelded_label_[old];
      }
    }
    result_.labels[v] = best;
  }
  result_.components = nw > 0 ? connected_components(vertex_adjacency(result_.mesh)).count() : 0;

  for (X3dSite& site : result_.sites) {
    double best = std::numeric_limits<double>::max();
    for (int v = 0; v < nw; ++v)
      if (const double d = (result_.mesh.V.row(v).transpose() - site.position).squaredNorm(); d < best) {
        best = d;
        site.vertex = v;
      }
  }
}

// ---- files written by export_x3d ----------------------------------------------------------

void Importer::build_exact() {
  const pugi::xml_node hm = humanoid_meta_;
  const int version = meta_int(hm, "version");
  if (version != 1) fail(line_of(hm), fmt::format("hanimface metadata version {} (this reader knows version 1)", version));
  const int nv = meta_int(hm, "vertex_count"), np = meta_int(hm, "polygon_count");
  result_.loe = meta_int(hm, "loe");
  if (nv < 0 || np < 0 || result_.loe < 1 || result_.loe > kMaxLoe)
    fail(line_of(hm),
         fmt::format("hanimface metadata: vertex_count {}, polygon_count {}, loe {} out of range", nv, np, result_.loe));
  result_.region_names = meta_strings(hm, "region_names").value_or(std::vector<std::string>{});
  const int nr = static_cast<int>(result_.region_names.size());
  auto check_label = [&](int label, pugi::xml_node where) {
    if (label < -1 || label >= nr)
      fail(line_of(where), fmt::format("hanimface metadata: region {} out of range ({} region names)", label, nr));
  };

  // The pieces of geometry in document order with, per local point, the vertex it is.
  struct Piece {
    Seg* seg;
    Block* block;
    std::vector<int> vertices;
    int owned;
    int label;
    std::vector<int> polygons;
  };
  std::vector<Piece> pieces;
  // The counts size the tables below: they must not exceed what the geometry holds.
  size_t geometry_points = skin_.count() > 0 && !skin_.blocks.empty() ? skin_.blocks.front().points.size() : 0;
  size_t geometry_polygons = skin_.count() > 0 && !skin_.blocks.empty() ? skin_.blocks.front().polygons.size() : 0;
  for (const Seg& s : segs_)
    if (!s.blocks.empty()) {
      geometry_points += s.blocks.front().points.size();
      geometry_polygons += s.blocks.front().polygons.size();
    }
  if (static_cast<size_t>(std::max(nv, 0)) > geometry_points || static_cast<size_t>(std::max(np, 0)) > geometry_polygons)
    fail(line_of(hm), fmt::format("hanimface metadata: vertex_count {} and polygon_count {}, but the geometry has {} "
                                  "points and {} polygons",
                                  nv, np, geometry_points, geometry_polygons));
  std::vector<int> vertex_labels;
  const bool has_skin = skin_.count() > 0;
  for (Seg& s : segs_) {
    if (s.blocks.empty()) continue;
    if (!s.meta) fail(line_of(s.element), fmt::format("segment '{}' has geometry but no hanimface metadata", s.out.name));
    if (s.blocks.size() != 1)
      fail(line_of(s.element),
           fmt::format("segment '{}': {} geometries with different coordinates, expected 1", s.out.name, s.blocks.size()));
    Piece p{&s,
            &s.blocks.front(),
            meta_ints(s.meta, "vertices", true),
            meta_int(s.meta, "owned"),
            meta_int(s.meta, "region"),
            meta_ints(s.meta, "polygons", true)};
    check_label(p.label, s.meta);
    s.region = p.label;
    s.out.region = p.label >= 0 ? result_.region_names[static_cast<size_t>(p.label)] : std::string();
    pieces.push_back(std::move(p));
  }
  if (has_skin) {
    if (skin_.blocks.size() != 1)
      fail(line_of(hm), fmt::format("the skin has {} coordinate sets, expected 1", skin_.blocks.size()));
    vertex_labels = meta_ints(hm, "labels", true);
    if (static_cast<int>(vertex_labels.size()) != nv)
      fail(line_of(hm), fmt::format("hanimface metadata: {} labels for {} vertices", vertex_labels.size(), nv));
    for (int l : vertex_labels) check_label(l, hm);
    std::vector<int> ids(static_cast<size_t>(skin_.count())), polys(skin_.blocks.front().polygons.size());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<int>(i);
    for (size_t i = 0; i < polys.size(); ++i) polys[i] = static_cast<int>(i);
    skin_.out.name = "skin";
    pieces.push_back({&skin_, &skin_.blocks.front(), ids, static_cast<int>(ids.size()), -1, polys});
  }

  Mesh mesh;
  mesh.V.resize(nv, 3);
  result_.labels = Eigen::VectorXi::Constant(nv, -1);
  std::vector<int> owner_old(static_cast<size_t>(nv), -1);
  std::vector<std::vector<int>> corners(static_cast<size_t>(np));
  std::vector<char> polygon_seen(static_cast<size_t>(np), 0);
  std::vector<int> old_to_new;
  int next = 0;
  for (Piece& p : pieces) {
    const pugi::xml_node where = p.seg == &skin_ ? hm : p.seg->meta;
    Block& b = *p.block;
    if (p.vertices.size() != b.points.size())
      fail(line_of(where), fmt::format("'{}': hanimface metadata lists {} vertices for {} coordinates", p.seg->out.name,
                                       p.vertices.size(), b.points.size()));
    if (p.polygons.size() != b.polygons.size())
      fail(line_of(where), fmt::format("'{}': hanimface metadata lists {} polygons for {} in the geometry", p.seg->out.name,
                                       p.polygons.size(), b.polygons.size()));
    if (p.owned < 0 || p.owned > static_cast<int>(p.vertices.size()))
      fail(line_of(where), fmt::format("'{}': hanimface metadata owned {} out of range", p.seg->out.name, p.owned));
    b.first = next;
    p.seg->out.first_vertex = next;
    p.seg->out.vertex_count = static_cast<int>(b.points.size());
    for (size_t k = 0; k < p.vertices.size(); ++k) {
      const int v = p.vertices[k];
      if (v < 0 || v >= nv)
        fail(line_of(where), fmt::format("'{}': hanimface vertex {} out of range ({} vertices)", p.seg->out.name, v, nv));
      old_to_new.push_back(v);
      unwelded_.push_back(b.points[k]);
      if (static_cast<int>(k) < p.owned) {
        if (owner_old[static_cast<size_t>(v)] >= 0)
          fail(line_of(where), fmt::format("'{}': vertex {} is owned by two pieces of geometry", p.seg->out.name, v));
        owner_old[static_cast<size_t>(v)] = next + static_cast<int>(k);
        mesh.V.row(v) = b.points[k].transpose();
        result_.labels[v] = p.seg == &skin_ ? vertex_labels[static_cast<size_t>(v)] : p.label;
      }
    }
    for (size_t q = 0; q < p.polygons.size(); ++q) {
      const int pi = p.polygons[q];
      if (pi < 0 || pi >= np || polygon_seen[static_cast<size_t>(pi)])
        fail(line_of(where), fmt::format("'{}': hanimface polygon {} out of range or given twice", p.seg->out.name, pi));
      polygon_seen[static_cast<size_t>(pi)] = 1;
      for (int c : b.polygons[q]) corners[static_cast<size_t>(pi)].push_back(p.vertices[static_cast<size_t>(c)]);
    }
    next += static_cast<int>(b.points.size());
  }
  for (int v = 0; v < nv; ++v)
    if (owner_old[static_cast<size_t>(v)] < 0)
      fail(line_of(hm), fmt::format("hanimface metadata: vertex {} is in no piece of geometry", v));
  for (int pi = 0; pi < np; ++pi) {
    if (!polygon_seen[static_cast<size_t>(pi)])
      fail(line_of(hm), fmt::format("hanimface metadata: polygon {} is in no geometry", pi));
    mesh.add_polygon(corners[static_cast<size_t>(pi)]);
  }
  triangulate(mesh);

  // The vertex <- copies map, the owned copy first.
  const int n_old = next;
  weld_ = WeldResult{};
  weld_.old_to_new = Eigen::Map<Eigen::VectorXi>(old_to_new.data(), n_old);
  weld_.new_to_old_offsets.assign(static_cast<size_t>(nv) + 1, 0);
  for (int old = 0; old < n_old; ++old) ++weld_.new_to_old_offsets[static_cast<size_t>(old_to_new[static_cast<size_t>(old)]) + 1];
  for (int v = 0; v < nv; ++v)
    weld_.new_to_old_offsets[static_cast<size_t>(v) + 1] += weld_.new_to_old_offsets[static_cast<size_t>(v)];
  weld_.new_to_old.assign(static_cast<size_t>(n_old), -1);
  std::vector<int> fill(weld_.new_to_old_offsets.begin(), weld_.new_to_old_offsets.end() - 1);
  for (int v = 0; v < nv; ++v)
    weld_.new_to_old[static_cast<size_t>(fill[static_cast<size_t>(v)]++)] = owner_old[static_cast<size_t>(v)];
  for (int old = 0; old < n_old; ++old) {
    const int v = old_to_new[static_cast<size_t>(old)];
    if (old != owner_old[static_cast<size_t>(v)]) weld_.new_to_old[static_cast<size_t>(fill[static_cast<size_t>(v)]++)] = old;
  }
  weld_.mesh = mesh;
  result_.mesh = std::move(mesh);
  result_.unwelded_to_welded = weld_.old_to_new;
  result_.components = nv > 0 ? connected_components(vertex_adjacency(result_.mesh)).count() : 0;

  for (size_t i = 0; i < result_.sites.size(); ++i) {
    X3dSite& site = result_.sites[i];
    if (site_meta_[i]) {
      site.vertex = meta_int(site_meta_[i], "vertex");
      if (site.vertex < 0 || site.vertex >= nv)
        fail(line_of(site_meta_[i]),
             fmt::format("site '{}': hanimface vertex {} out of range ({} vertices)", site.name, site.vertex, nv));
      continue;
    }
    double best = std::numeric_limits<double>::max();
    for (int v = 0; v < nv; ++v)
      if (const double d = (result_.mesh.V.row(v).transpose() - site.position).squaredNorm(); d < best) {
        best = d;
        site.vertex = v;
      }
  }
  // The points' order, when every site records it.
  std::vector<std::pair<int, size_t>> order;
  for (size_t i = 0; i < result_.sites.size(); ++i) {
    const std::vector<int> p = site_meta_[i] ? meta_ints(site_meta_[i], "point", false) : std::vector<int>{};
    if (p.size() != 1) return;
    order.emplace_back(p[0], i);
  }
  std::sort(order.begin(), order.end());
  std::vector<X3dSite> sorted;
  for (const auto& [point, i] : order) sorted.push_back(result_.sites[i]);
  result_.sites = std::move(sorted);
}

// Shapes and curves in the recorded order (shapes the file gives no displacer to move nothing).
void Importer::reorder_exact() {
  BlendshapeSet& set = result_.expressions;
  if (const auto names = meta_strings(humanoid_meta_, "expressions")) {
    if (set.names != *names) {
      // Rows are written once each (no zero fill first): the set may be hundreds of shapes wide.
      std::map<std::string, int> row_of;
      for (int r = 0; r < set.num_shapes(); ++r) row_of.emplace(set.names[static_cast<size_t>(r)], r);
      MatrixXfR deltas(static_cast<Eigen::Index>(names->size()), set.deltas.cols());
      for (size_t s = 0; s < names->size(); ++s) {
        const auto it = row_of.find((*names)[s]);
        if (it != row_of.end()) deltas.row(static_cast<Eigen::Index>(s)) = set.deltas.row(it->second);
        else deltas.row(static_cast<Eigen::Index>(s)).setZero();
      }
      for (const std::string& n : set.names)
        if (std::find(names->begin(), names->end(), n) == names->end())
          result_.warnings.push_back(fmt::format("expression '{}' is not in the recorded expression list: dropped", n));
      set.names = *names;
      set.deltas = std::move(deltas);
    }
  }
  if (result_.curves) {
    if (const auto names = meta_strings(humanoid_meta_, "curves")) {
      WeightCurves& c = *result_.curves;
      std::vector<std::string> order;
      std::vector<Eigen::Index> cols;
      for (const std::string& n : *names) {
        const auto it = std::find(c.names.begin(), c.names.end(), n);
        if (it == c.names.end()) continue;  // a curve of a shape that moves nothing
        order.push_back(n);
        cols.push_back(it - c.names.begin());
      }
      MatrixXfR W(c.W.rows(), static_cast<Eigen::Index>(cols.size()));
      for (size_t k = 0; k < cols.size(); ++k) W.col(static_cast<Eigen::Index>(k)) = c.W.col(cols[k]);
      c.names = std::move(order);
      c.W = std::move(W);
    }
  }
}

// ---- expressions ----------------------------------------------------------------------------

void Importer::build_expressions() {
  // ROUTE targets: displacer DEF -> interpolator DEF.
  std::map<std::string, std::string> driver;
  for (pugi::xpath_node xn : doc_.select_nodes("//ROUTE")) {
    const pugi::xml_node r = xn.node();
    const std::string to_field = r.attribute("toField").value();
    if (to_field != "weight" && to_field != "set_weight") continue;
    const std::string from = r.attribute("fromNode").value();
    const auto it = defs_.find(from);
    if (it == defs_.end() || std::strcmp(it->second.name(), "ScalarInterpolator") != 0) {
      warn_once("route:" + from, fmt::format("line {}: ROUTE to a displacer weight from '{}', which is not a DEF'd "
                                             "ScalarInterpolator: ignored",
                                             line_of(r), from));
      continue;
    }
    driver[r.attribute("toNode").value()] = from;
  }

  struct Group {
    std::string name, interpolator;
    std::vector<std::pair<int, Eigen::Vector3d>> moves;  // unwelded vertex, displacement
  };
  std::vector<Group> groups;
  std::map<std::pair<std::string, std::string>, size_t> group_of;

  auto strip = [](const std::string& name, std::initializer_list<std::string> owners) {
    for (const std::string& o : owners)
      if (!o.empty() && name.size() > o.size() + 1 && starts_with_ci(name, o + "_")) return name.substr(o.size() + 1);
    return name;
  };
  struct Pending {
    const DisplacerRef* ref;
    const Block* block;
    std::string name, interpolator;
  };
  std::vector<Pending> pending;
  std::vector<std::string> no_coordinates;  // displacers dropped for want of coordinates
  auto collect = [&](const DisplacerRef& d, const Block* block, const std::string& region) {
    const pugi::xml_node n = d.node;
    const std::string def = n.attribute("DEF").value();
    std::string name = n.attribute("name").value();
    name = name.empty() ? strip(def, {d.owner, d.owner_alt, region}) : strip(name, {d.owner, d.owner_alt, region});
    if (name.empty()) name = "displacer";
    const auto dr = driver.find(def);
    pending.push_back({&d, block, name, dr == driver.end() ? std::string() : dr->second});
  };
  auto add = [&](const Pending& p) {
    const DisplacerRef& d = *p.ref;
    const Block* block = p.block;
    const pugi::xml_node n = d.node;
    const std::vector<int> index = ints(n, "coordIndex");
    const std::vector<Eigen::Vector3d> disp = vec3s(n, "displacements");
    if (index.size() != disp.size()) {
      const std::string what = fmt::format("{}: {} displacements for {} coordIndex values", label(n), disp.size(), index.size());
      if (options_.strict) fail(line_of(d.where), what);
      result_.warnings.push_back(fmt::format("line {}: {}: displacer dropped", line_of(d.where), what));
      return;
    }
    if (!block) {
      const std::string what =
          fmt::format("{}: no coordinates to displace (its segment has no geometry using its coord)", label(n));
      if (options_.strict && !index.empty()) fail(line_of(d.where), what);
      no_coordinates.push_back(fmt::format("{} (line {})", label(n), line_of(d.where)));
      return;
    }
    auto key = std::make_pair(p.name, p.interpolator);
    auto [it, fresh] = group_of.emplace(key, groups.size());
    if (fresh) groups.push_back({p.name, p.interpolator, {}});
    Group& g = groups[it->second];
    int out_of_range = 0;
    std::string first;
    for (size_t i = 0; i < index.size(); ++i) {
      if (index[i] < 0 || index[i] >= static_cast<int>(block->points.size())) {
        const std::string what = fmt::format("{} coordIndex: index {} out of range (the coordinates have {} points)", label(n),
                                             index[i], block->points.size());
        if (options_.strict) fail_at(n, "coordIndex", i, what);
        if (out_of_range++ == 0)
          first = fmt::format("line {}: {}", line_of_offset(token_offset(n, n.attribute("coordIndex"), i)), what);
        continue;
      }
      g.moves.emplace_back(block->first + index[i], block->linear * disp[i]);
      // Checked after the joints' transforms, which may scale a modest value out of range (the
      // deltas are stored as float: a joint scale of 1e61 made infinities of them). A face may sit
      // far from the origin, but no expression moves it by more than the bound mesh coordinates
      // are held to (io/formats.cpp).
      const Eigen::Vector3d& moved = g.moves.back().second;
      if (!moved.allFinite() || moved.cwiseAbs().maxCoeff() > 1e9)
        fail_at(n, "displacements", 3 * i,
                fmt::format("{} displacement {} is {} {} {} in scene coordinates (expected finite values within ±1e9)", label(n),
                            i, moved.x(), moved.y(), moved.z()));
    }
    if (out_of_range > 0)
      result_.warnings.push_back(fmt::format("{}: {} of its {} displacements dropped (indices past its coordinates)", first,
                                             out_of_range, index.size()));
  };
  for (Seg& s : segs_) {
    const Block* block = nullptr;
    if (s.coord_field) {
      for (const Block& b : s.blocks)
        if (b.coord == s.coord_field) block = &b;
      // A segment without geometry whose coord is the humanoid's skin coordinates: its displacers
      // move the skin (H-Anim's skinned humanoids, JoeKick).
      if (!block && s.blocks.empty())
        for (const Block& b : skin_.blocks)
          if (b.coord == s.coord_field) block = &b;
      if (!block && !s.displacers.empty() && !s.blocks.empty())
        warn_once("coordfield:" + s.out.name,
                  fmt::format("line {}: segment '{}': its coord is not the Coordinate of its geometry; displacers index "
                              "the first geometry",
                              line_of(s.element), s.out.name));
    }
    if (!block && !s.blocks.empty()) block = &s.blocks.front();
    for (const DisplacerRef& d : s.displacers) collect(d, block, s.out.region);
  }
  if (!skin_displacers_.empty()) {
    const Block* block = nullptr;
    for (const Block& b : skin_.blocks)
      if (b.coord == skin_coord_) block = &b;
    if (!block && !skin_.blocks.empty()) block = &skin_.blocks.front();
    for (const DisplacerRef& d : skin_displacers_) collect(d, block, {});
  }
  // A displacer left out of the ROUTEs while every routed displacer of its name has one driver
  // (JinLipCornerPuller's left_upper_vermillion_lip001): it belongs to that driver's set.
  std::map<std::string, std::set<std::string>> drivers_of_name;
  for (const Pending& p : pending)
    if (!p.interpolator.empty()) drivers_of_name[p.name].insert(p.interpolator);
  for (Pending& p : pending) {
    if (!p.interpolator.empty()) continue;
    const auto it = drivers_of_name.find(p.name);
    if (it == drivers_of_name.end() || it->second.size() != 1) continue;
    p.interpolator = *it->second.begin();
    result_.warnings.push_back(fmt::format(
        "line {}: {} has no ROUTE to its weight while every other '{}' displacer is driven by '{}': joined to that set",
        line_of(p.ref->where), label(p.ref->node), p.name, p.interpolator));
  }
  for (const Pending& p : pending) add(p);
  if (!no_coordinates.empty()) {
    std::string list;
    for (size_t i = 0; i < no_coordinates.size() && i < 8; ++i) list += (i ? ", " : "") + no_coordinates[i];
    if (no_coordinates.size() > 8) list += fmt::format(", ... ({} more)", no_coordinates.size() - 8);
    result_.warnings.push_back(fmt::format("{} displacer{} in segments without geometry dropped (nothing to displace): {}",
                                           no_coordinates.size(), no_coordinates.size() == 1 ? "" : "s", list));
  }

  // An exporter's generic displacer name says nothing: name the expression after its driver, or
  // after the file when it holds one expression (the Jin files: JinJawDrop.x3d).
  if (!result_.exact) {
    const auto generic = [](const std::string& n) {
      const std::string l = lower(n);
      return l.empty() || l.find("interpolator") != std::string::npos || l == "displacer" || l == "morph";
    };
    std::vector<std::string> drivers;
    for (const Group& g : groups)
      if (generic(g.name) && !g.interpolator.empty()) drivers.push_back(g.interpolator);
    std::sort(drivers.begin(), drivers.end());
    drivers.erase(std::unique(drivers.begin(), drivers.end()), drivers.end());
    size_t shared = 0;  // length of the '_'-ended prefix every driver has
    if (drivers.size() >= 2) {
      size_t common = 0;
      while (common < drivers.front().size() && common < drivers.back().size() &&
             drivers.front()[common] == drivers.back()[common])
        ++common;
      const size_t underscore = drivers.front().rfind('_', common == 0 ? 0 : common - 1);
      if (underscore != std::string::npos && underscore < common) shared = underscore + 1;
    }
    size_t generic_groups = 0;
    for (const Group& g : groups) generic_groups += generic(g.name);
    for (Group& g : groups) {
      if (!generic(g.name)) continue;
      if (drivers.size() >= 2 && !g.interpolator.empty()) g.name = g.interpolator.substr(shared);
      else if (generic_groups == 1 && groups.size() == 1) g.name = path_.stem().string();
      else if (!g.interpolator.empty()) g.name = g.interpolator;
    }
  }
  // Names must be unique: a name driven by two interpolators gets the interpolator appended.
  std::map<std::string, int> name_count;
  for (const Group& g : groups) ++name_count[g.name];
  const int nw = result_.mesh.num_vertices();
  const double diagonal = bounding_box(result_.mesh.V).diagonal();
  BlendshapeSet& set = result_.expressions;
  set.neutral = result_.mesh;
  check_table(groups.size(), 3 * static_cast<size_t>(nw), "the displacers' expressions");
  set.deltas = MatrixXfR::Zero(static_cast<Eigen::Index>(groups.size()), 3 * static_cast<Eigen::Index>(nw));
  std::vector<Eigen::Vector3d> sum(static_cast<size_t>(nw));
  std::vector<Eigen::Vector3d> per_old(unwelded_.size(), Eigen::Vector3d::Zero());
  std::vector<char> listed(unwelded_.size(), 0), seen_new(static_cast<size_t>(nw), 0);
  std::vector<int> touched_old, touched_new;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    const Group& g = groups[gi];
    set.names.push_back(name_count[g.name] > 1 && !g.interpolator.empty() ? g.name + "@" + g.interpolator : g.name);
    shape_interpolator_.push_back(g.interpolator);
    // Only the vertices a displacer lists are visited (hundreds of sparse shapes stay cheap);
    // per_old and listed are all zero between groups.
    touched_old.clear();
    touched_new.clear();
    for (const auto& [old, d] : g.moves) {
      if (!listed[static_cast<size_t>(old)]) {
        listed[static_cast<size_t>(old)] = 1;
        touched_old.push_back(old);
        const int v = weld_.old_to_new[old];
        if (!seen_new[static_cast<size_t>(v)]) {
          seen_new[static_cast<size_t>(v)] = 1;
          touched_new.push_back(v);
        }
      }
      per_old[static_cast<size_t>(old)] += d;  // a vertex listed twice: the displacements add up
    }
    std::sort(touched_new.begin(), touched_new.end());
    // A welded vertex moves by the mean of its copies (unlisted copies do not move).
    int disagree = 0;
    double worst = 0.0;
    for (const int v : touched_new) {
      const int b = weld_.new_to_old_offsets[static_cast<size_t>(v)], e = weld_.new_to_old_offsets[static_cast<size_t>(v) + 1];
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      if (result_.exact) {
        // Copies joined by recorded index carry the same written numbers: take one as it is, so
        // that no averaging rounds them.
        for (int k = b; k < e; ++k)
          if (listed[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])]) {
            mean = per_old[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])];
            break;
          }
      } else {
        for (int k = b; k < e; ++k) mean += per_old[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])];
        mean /= (e - b);
      }
      double spread = 0.0;
      for (int k = b; k < e; ++k)
        spread = std::max(spread, (per_old[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])] - mean).norm());
      if (spread > 1e-3 * diagonal) {
        ++disagree;
        worst = std::max(worst, spread);
      }
      for (int c = 0; c < 3; ++c) set.deltas(static_cast<Eigen::Index>(gi), 3 * v + c) = static_cast<float>(mean[c]);
    }
    for (const int old : touched_old) {
      per_old[static_cast<size_t>(old)].setZero();
      listed[static_cast<size_t>(old)] = 0;
    }
    for (const int v : touched_new) seen_new[static_cast<size_t>(v)] = 0;
    if (disagree > 0)
      result_.warnings.push_back(
          fmt::format("expression '{}': {} welded vertices whose copies have disagreeing displacements (up to {:.4g}, "
                      "{:.2g}% of the diagonal; a copy not listed by its displacer counts as 0): averaged",
                      set.names.back(), disagree, worst, 100.0 * worst / diagonal));
  }
}

void Importer::build_curves() {
  // interpolator DEF -> time sensor DEF
  std::map<std::string, std::string> clock;
  for (pugi::xpath_node xn : doc_.select_nodes("//ROUTE")) {
    const pugi::xml_node r = xn.node();
    const std::string to_field = r.attribute("toField").value();
    if (to_field != "set_fraction" && to_field != "fraction") continue;
    const auto it = defs_.find(r.attribute("fromNode").value());
    if (it == defs_.end() || std::strcmp(it->second.name(), "TimeSensor") != 0) continue;
    clock[r.attribute("toNode").value()] = it->first;
  }
  struct Curve {
    int shape;
    std::vector<double> key, value;
    double cycle;
  };
  std::vector<Curve> curves;
  std::vector<std::string> unclocked;
  for (size_t s = 0; s < shape_interpolator_.size(); ++s) {
    const std::string& interp = shape_interpolator_[s];
    if (interp.empty()) continue;
    const auto c = clock.find(interp);
    if (c == clock.end()) {
      if (std::find(unclocked.begin(), unclocked.end(), interp) == unclocked.end()) unclocked.push_back(interp);
      continue;
    }
    const pugi::xml_node in = defs_.at(interp), ts = defs_.at(c->second);
    Curve cv{static_cast<int>(s), doubles(in, "key"), doubles(in, "keyValue"), 1.0};
    if (cv.key.size() != cv.value.size())
      fail(line_of(in), fmt::format("{}: {} key values for {} keyValue values", label(in), cv.key.size(), cv.value.size()));
    if (cv.key.empty()) continue;
    for (size_t i = 1; i < cv.key.size(); ++i)
      if (cv.key[i] < cv.key[i - 1]) fail(line_of(in), fmt::format("{}: key is not non-decreasing", label(in)));
    if (ts.attribute("cycleInterval")) {
      const std::vector<double> ci = doubles(ts, "cycleInterval");
      if (ci.size() != 1 || ci[0] <= 0.0)
        fail(line_of(ts), fmt::format("{}: cycleInterval must be one positive number", label(ts)));
      cv.cycle = ci[0];
    }
    curves.push_back(std::move(cv));
  }
  if (!unclocked.empty()) {
    // A menu or a script starts these (MultiFacialAnimationMenu.x3d): nothing to sample.
    std::string list;
    for (size_t i = 0; i < unclocked.size() && i < 4; ++i) list += (i ? ", " : "") + unclocked[i];
    if (unclocked.size() > 4) list += fmt::format(", ... ({} more)", unclocked.size() - 4);
    result_.warnings.push_back(
        fmt::format("{} ScalarInterpolator{} drive{} displacers but no TimeSensor drives {}: no curve "
                    "for {}",
                    unclocked.size(), unclocked.size() == 1 ? "" : "s", unclocked.size() == 1 ? "s" : "",
                    unclocked.size() == 1 ? "it" : "them", list));
  }
  if (curves.empty()) return;
  std::vector<double> times;
  for (const Curve& c : curves)
    for (double k : c.key) {
      times.push_back(k * c.cycle);
      if (!std::isfinite(times.back())) fail(0, fmt::format("key {} times cycleInterval {} is not a finite time", k, c.cycle));
    }
  for (const Curve& c : curves)
    for (double v : c.value)
      if (std::abs(v) > std::numeric_limits<float>::max())
        fail(0, fmt::format("ScalarInterpolator keyValue {} is outside the float range of weights", v));
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end(), [](double a, double b) { return std::abs(a - b) < 1e-9; }), times.end());
  WeightCurves wc;
  wc.times = times;
  check_table(times.size(), curves.size(), "the weight curves");
  wc.W.resize(static_cast<Eigen::Index>(times.size()), static_cast<Eigen::Index>(curves.size()));
  for (size_t ci = 0; ci < curves.size(); ++ci) {
    const Curve& c = curves[ci];
    wc.names.push_back(result_.expressions.names[static_cast<size_t>(c.shape)]);
    for (size_t k = 0; k < times.size(); ++k) {
      const double f = times[k] / c.cycle;
      double w;
      const size_t near = static_cast<size_t>(std::lower_bound(c.key.begin(), c.key.end(), f - 1e-9) - c.key.begin());
      if (near < c.key.size() && std::abs(c.key[near] - f) <= 1e-9) w = c.value[near];  // a key time: its value as written
      else if (f <= c.key.front()) w = c.value.front();
      else if (f >= c.key.back()) w = c.value.back();
      else {
        const size_t j = static_cast<size_t>(std::upper_bound(c.key.begin(), c.key.end(), f) - c.key.begin());
        const double t = (f - c.key[j - 1]) / (c.key[j] - c.key[j - 1]);
        w = c.value[j - 1] + t * (c.value[j] - c.value[j - 1]);
      }
      wc.W(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(ci)) = static_cast<float>(w);
    }
  }
  // Uniform sampling gives the frame rate; otherwise keep the default.
  if (times.size() >= 2) {
    const double dt = (times.back() - times.front()) / static_cast<double>(times.size() - 1);
    bool uniform = dt > 0.0;
    for (size_t k = 1; k < times.size() && uniform; ++k) uniform = std::abs(times[k] - times[k - 1] - dt) < 1e-6 * dt + 1e-12;
    if (uniform && std::isnormal(1.0 / dt)) wc.fps = 1.0 / dt;
  }
  result_.curves = std::move(wc);
}

X3dImport Importer::run() {
  original_ = read_file_bytes(path_);
  buffer_ = original_;
  for (size_t i = 0; i < original_.size(); ++i)
    if (original_[i] == '\n') newlines_.push_back(i);
  const pugi::xml_parse_result parsed =
      doc_.load_buffer_inplace(buffer_.data(), buffer_.size(), pugi::parse_default, pugi::encoding_auto);
  if (!parsed) fail(line_of_offset(parsed.offset), fmt::format("malformed XML: {}", parsed.description()));
  const pugi::xml_node x3d = doc_.child("X3D");
  if (!x3d) fail(1, "not an X3D document (no <X3D> root element)");
  const pugi::xml_node scene = x3d.child("Scene");
  if (!scene) fail(line_of(x3d), "X3D document without a <Scene>");
  collect_defs(scene);
  visit_scene(scene, Eigen::Affine3d::Identity());
  if (!found_humanoid_ && read_inlined()) return std::move(result_);
  if (!found_humanoid_) fail(line_of(scene), "no HAnimHumanoid in the Scene (expected an H-Anim humanoid)");
  if (const size_t n = doc_.select_nodes("//CoordinateInterpolator").size(); n > 0)
    result_.warnings.push_back(
        fmt::format("{} CoordinateInterpolator node{} not read: only HAnimDisplacer expressions are "
                    "imported",
                    n, n == 1 ? " is" : "s are"));
  if (segs_.empty() && skin_.count() == 0) result_.warnings.push_back("the humanoid has no segment or skin geometry");
  if (humanoid_meta_) {
    result_.exact = true;
    build_exact();
  } else {
    map_regions();
    build_mesh();
    for (const auto& r : regions_at_loe(1)) result_.region_names.push_back(r.name);
  }
  for (const Seg& s : segs_) result_.segments.push_back(s.out);
  for (X3dSite& site : result_.sites) {
    std::string base = site.name;
    if (base.size() > 3 && base.compare(base.size() - 3, 3, "_pt") == 0) base.resize(base.size() - 3);
    if (const Region* r = find_region(result_.loe, base)) site.region = r->name;
  }
  build_expressions();
  build_curves();
  if (result_.exact) reorder_exact();
  return std::move(result_);
}

}  // namespace

X3dImport import_x3d(const fs::path& path, const X3dImportOptions& options) { return Importer(path, options).run(); }

}  // namespace hanimface
