#pragma once
/// \file Internal to the X3D importer, not public API (include x3d_import.hpp): the Importer class
/// and what its stages share. x3d_import.cpp holds the scene walk and the geometry it reads,
/// x3d_import_mesh.cpp the region mapping and the mesh (welded, or rebuilt exactly from
/// export_x3d's metadata), x3d_import_expressions.cpp the displacers and their animation.

#include "hanimface/hanim/x3d_import.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/weld.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <pugixml.hpp>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

namespace hanimface::x3d_internal {

namespace fs = std::filesystem;

inline std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

inline bool starts_with_ci(std::string_view s, std::string_view prefix) {
  return s.size() >= prefix.size() && lower(s.substr(0, prefix.size())) == lower(prefix);
}

inline bool is_separator(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == ','; }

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

// What one stage hands the next, defined in the file of the stage that makes it.
struct GeometryUv;
struct RegionMapping;
struct ExactCounts;
struct ExactPiece;
struct PendingDisplacer;
struct DisplacerGroup;
struct DisplacerGroups;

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
  Block& coordinate_block(pugi::xml_node geometry, pugi::xml_node coord, const Eigen::Affine3d& xf, Seg& target);
  GeometryUv texture_coordinates(pugi::xml_node geometry, bool triangles, const std::vector<int>& index, const char* index_field);
  void add_polygons(pugi::xml_node geometry, bool triangles, const std::vector<int>& index, const char* index_field,
                    const std::vector<int>& uv_index, int uv_base, Block& block);

  // ---- after traversal --------------------------------------------------------------------
  void map_regions();
  void map_by_name();
  RegionMapping region_coverage() const;
  Eigen::Vector3d region_centroid(int region) const;
  std::vector<Seg*> unmatched_segments();
  void assign_region(RegionMapping& map, Seg& s, int region, const std::string& why);
  void map_copy_suffixes(RegionMapping& map);
  void map_aliases(RegionMapping& map);
  void map_regions_without_geometry(RegionMapping& map);
  void map_by_nearest(RegionMapping& map);
  void report_regions(const RegionMapping& map);
  void build_mesh();
  void build_exact();
  ExactCounts exact_counts();
  void check_region_label(int label, int region_count, pugi::xml_node where) const;
  std::vector<ExactPiece> exact_pieces(const ExactCounts& counts, std::vector<int>& vertex_labels);
  void assemble_exact(std::vector<ExactPiece>& pieces, const ExactCounts& counts, const std::vector<int>& vertex_labels);
  void exact_weld_map(const std::vector<int>& old_to_new, const std::vector<int>& owner_old, int nv);
  void exact_sites(int nv);
  void reorder_exact();
  void build_expressions();
  std::map<std::string, std::string> weight_drivers();
  std::vector<PendingDisplacer> pending_displacers(const std::map<std::string, std::string>& driver);
  void join_unrouted(std::vector<PendingDisplacer>& pending);
  std::vector<DisplacerGroup> group_displacers(const std::vector<PendingDisplacer>& pending);
  void add_displacer(const PendingDisplacer& p, DisplacerGroups& out);
  void name_generic_groups(std::vector<DisplacerGroup>& groups) const;
  void fill_deltas(const std::vector<DisplacerGroup>& groups);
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

}  // namespace hanimface::x3d_internal
