#include "hanimface/catalog/catalog.hpp"

#include "hanimface/core/embedded.hpp"
#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cctype>
#include <unordered_map>

namespace hanimface {

namespace {

using nlohmann::json;

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

bool is_identifier(std::string_view s, bool lower_only) {
  if (s.empty()) return false;
  for (char c : s) {
    const auto u = static_cast<unsigned char>(c);
    const bool ok = c == '_' || std::isdigit(u) || (lower_only ? std::islower(u) != 0 : std::isalpha(u) != 0);
    if (!ok) return false;
  }
  return true;
}

bool starts_with(std::string_view s, std::string_view prefix) { return s.substr(0, prefix.size()) == prefix; }

void check_loe(int loe, const char* what) {
  if (loe < 1 || loe > kMaxLoe) throw Error(fmt::format("{}: level of expression {} does not exist (1, 2 or 3)", what, loe));
}

/// One parsed field of a region object, with the place named in every error.
struct RegionReader {
  const json& object;
  const std::string& file;
  std::string where;

  [[noreturn]] void fail(const std::string& what) const { throw ParseError(file, where, what); }

  std::string text(const char* key, bool required = true) const {
    const auto it = object.find(key);
    if (it == object.end()) {
      if (required) fail(fmt::format("field \"{}\" is missing", key));
      return {};
    }
    if (!it->is_string()) fail(fmt::format("field \"{}\" must be a string", key));
    return it->get<std::string>();
  }

  int integer(const char* key) const {
    const auto it = object.find(key);
    if (it == object.end()) fail(fmt::format("field \"{}\" is missing", key));
    if (!it->is_number_integer()) fail(fmt::format("field \"{}\" must be an integer", key));
    return it->get<int>();
  }
};

Side parse_side(const RegionReader& r, const std::string& s) {
  if (s == "left") return Side::Left;
  if (s == "right") return Side::Right;
  if (s == "mid") return Side::Mid;
  r.fail(fmt::format("side \"{}\" must be left, right or mid", s));
}

/// The catalog with its lookups: built once from the embedded regions.json.
struct Catalog {
  std::array<std::vector<Region>, kMaxLoe> levels;
  std::array<std::unordered_map<std::string, int>, kMaxLoe> by_name;  ///< lower-case name -> index
  std::array<std::vector<int>, kMaxLoe> parent;                       ///< index one level down, -1 at LOE 1
  std::array<std::vector<std::vector<int>>, kMaxLoe> children;        ///< indices one level up

  explicit Catalog(std::vector<Region> all) {
    for (Region& r : all) levels[static_cast<size_t>(r.loe - 1)].push_back(std::move(r));
    for (size_t l = 0; l < levels.size(); ++l) {
      for (const Region& r : levels[l]) by_name[l][lower(r.name)] = r.index;
      parent[l].assign(levels[l].size(), -1);
      children[l].resize(levels[l].size());
    }
    for (size_t l = 1; l < levels.size(); ++l)
      for (const Region& r : levels[l]) {
        const int p = by_name[l - 1].at(lower(r.parent));
        parent[l][static_cast<size_t>(r.index)] = p;
        children[l - 1][static_cast<size_t>(p)].push_back(r.index);
      }
  }

  const Region* find(int loe, std::string_view name) const {
    const auto& map = by_name[static_cast<size_t>(loe - 1)];
    const auto it = map.find(lower(name));
    return it == map.end() ? nullptr : &levels[static_cast<size_t>(loe - 1)][static_cast<size_t>(it->second)];
  }

  /// The catalog's own copy of `region` (which may be a copy made by the caller).
  const Region& own(const Region& region, const char* what) const {
    check_loe(region.loe, what);
    const Region* r = find(region.loe, region.name);
    if (!r) throw Error(fmt::format("{}: \"{}\" is not a region of LOE {} in the catalog", what, region.name, region.loe));
    return *r;
  }
};

const Catalog& catalog() {
  static const Catalog instance = [] {
    const auto bytes = embedded_file("regions.json");
    if (!bytes) throw Error("regions.json: the region catalog is not embedded in the library (data/embedded/regions.json)");
    return Catalog(parse_region_catalog(*bytes, "regions.json (embedded)"));
  }();
  return instance;
}

}  // namespace

std::string_view to_string(Side side) {
  switch (side) {
    case Side::Left:
      return "left";
    case Side::Right:
      return "right";
    case Side::Mid:
      return "mid";
  }
  return "mid";
}

namespace {

/// The document, parsed, with its top-level fields checked.
json parse_document(std::string_view json_text, const std::string& source_name) {
  json doc;
  try {
    doc = json::parse(json_text.begin(), json_text.end());
  } catch (const json::parse_error& e) {
    throw ParseError(source_name, at_byte(static_cast<std::int64_t>(e.byte)),
                     fmt::format("not valid JSON ({})", json_error_message(e.what())));
  }
  if (!doc.is_object()) throw ParseError(source_name, "", "expected a JSON object at the top level");
  if (doc.value("format", std::string()) != "hanimface-region-catalog")
    throw ParseError(source_name, "", "\"format\" must be \"hanimface-region-catalog\"");
  if (!doc.contains("version") || !doc["version"].is_number_integer() || doc["version"].get<int>() != kCatalogVersion)
    throw ParseError(source_name, "",
                     fmt::format("\"version\" must be {} (the only catalog version this library reads)", kCatalogVersion));
  if (!doc.contains("regions") || !doc["regions"].is_array())
    throw ParseError(source_name, "", "\"regions\" must be an array of region objects");
  return doc;
}

/// One region of the file with its own fields checked, and its place for later messages.
struct PlacedRegion {
  Region region;
  std::string place;  // "region N (\"name\")", N 1-based
};

/// Region `i` (0-based) of the file.
PlacedRegion read_region(const json& object, size_t i, const std::string& source_name) {
  const std::string where = fmt::format("region {}", i + 1);
  if (!object.is_object()) throw ParseError(source_name, where, "expected a region object");
  const RegionReader r{object, source_name, where};
  Region region;
  region.name = r.text("name");
  region.hanim_name = r.text("hanim_name");
  region.loe = r.integer("loe");
  region.parent = r.text("parent");
  region.side = parse_side(r, r.text("side"));
  region.mirror = r.text("mirror");
  region.area = r.text("area");
  region.hanim_feature = r.text("hanim_feature");
  region.source = r.text("source");
  region.description = r.text("description", false);
  const RegionReader named{object, source_name, fmt::format("region {} (\"{}\")", i + 1, region.name)};
  if (!is_identifier(region.name, false)) named.fail("\"name\" must be letters, digits and '_'");
  if (region.loe < 1 || region.loe > kMaxLoe) named.fail(fmt::format("\"loe\" is {}, expected 1, 2 or 3", region.loe));
  if (region.hanim_name != lower(region.name))
    named.fail(
        fmt::format("\"hanim_name\" is \"{}\", expected the lower-case name \"{}\"", region.hanim_name, lower(region.name)));
  if (region.area.empty() || !is_identifier(region.area, true)) named.fail("\"area\" must be a non-empty lower-case word");
  if (!region.hanim_feature.empty() && !is_identifier(region.hanim_feature, true))
    named.fail(fmt::format("\"hanim_feature\" \"{}\" is not an H-Anim name (lower case, digits, '_')", region.hanim_feature));
  const char* expected_source = region.loe == 1 ? "web3d-loe1" : "hanimface";
  if (region.source != expected_source)
    named.fail(fmt::format("\"source\" is \"{}\", expected \"{}\" at LOE {}", region.source, expected_source, region.loe));
  const bool left = starts_with(region.name, "Left_"), right = starts_with(region.name, "Right_");
  const Side named_side = left ? Side::Left : right ? Side::Right : Side::Mid;
  if (region.side != named_side)
    named.fail(fmt::format("side is {}, but the name says {} (Left_..., Right_..., or neither for mid)", to_string(region.side),
                           to_string(named_side)));
  return {std::move(region), named.where};
}

/// The regions of the file grouped by level in file order, each with its place in the file.
struct FileRegions {
  std::array<std::vector<Region>, kMaxLoe> levels;
  std::array<std::vector<std::string>, kMaxLoe> places;  // "region N" (1-based place in the file)
};

FileRegions read_regions(const json& list, const std::string& source_name) {
  FileRegions f;
  for (size_t i = 0; i < list.size(); ++i) {
    auto [region, place] = read_region(list[i], i, source_name);
    auto& level = f.levels[static_cast<size_t>(region.loe - 1)];
    region.index = static_cast<int>(level.size());
    f.places[static_cast<size_t>(region.loe - 1)].push_back(std::move(place));
    level.push_back(std::move(region));
  }
  return f;
}

// Counts: the method's three levels.
void check_counts(const json& doc, const FileRegions& f, const std::string& source_name) {
  const auto& levels = f.levels;
  for (int l = 0; l < kMaxLoe; ++l)
    if (static_cast<int>(levels[static_cast<size_t>(l)].size()) != kRegionsPerLoe[l])
      throw ParseError(
          source_name, "",
          fmt::format("LOE {} has {} regions, expected {}", l + 1, levels[static_cast<size_t>(l)].size(), kRegionsPerLoe[l]));
  if (doc.contains("levels")) {
    const json& declared = doc["levels"];
    if (!declared.is_array()) throw ParseError(source_name, "", "\"levels\" must be an array of {loe, count}");
    for (const json& d : declared) {
      if (!d.is_object() || !d.contains("loe") || !d.contains("count") || !d["loe"].is_number_integer() ||
          !d["count"].is_number_integer())
        throw ParseError(source_name, "", "\"levels\" entries must be {\"loe\": N, \"count\": N}");
      const int l = d["loe"].get<int>(), n = d["count"].get<int>();
      if (l < 1 || l > kMaxLoe || n != kRegionsPerLoe[l - 1])
        throw ParseError(
            source_name, "",
            fmt::format("\"levels\" declares LOE {} with {} regions; the catalog has LOE 1-3 with 43, 70, 122", l, n));
    }
  }
}

/// The file's regions by name, per level.
struct NameIndex {
  const FileRegions& file;
  std::array<std::unordered_map<std::string, int>, kMaxLoe> by_name;

  const Region* lookup(size_t l, const std::string& name) const {
    const auto it = by_name[l].find(lower(name));
    if (it == by_name[l].end() || file.levels[l][static_cast<size_t>(it->second)].name != name)
      return nullptr;  // exact spelling in the file
    return &file.levels[l][static_cast<size_t>(it->second)];
  }
};

// Names unique per level in both spellings (hanim_name is the lower-case name, so one map serves).
NameIndex index_names(const FileRegions& f, const std::string& source_name) {
  NameIndex index{f, {}};
  for (size_t l = 0; l < f.levels.size(); ++l)
    for (const Region& r : f.levels[l]) {
      const auto [it, inserted] = index.by_name[l].emplace(lower(r.name), r.index);
      if (!inserted)
        throw ParseError(source_name, f.places[l][static_cast<size_t>(r.index)],
                         fmt::format("name \"{}\" is used twice at LOE {} (also {}, names compare case-insensitively)", r.name,
                                     l + 1, f.places[l][static_cast<size_t>(it->second)]));
    }
  return index;
}

// Parents one level down with the same area; children for every region below LOE 3.
void check_parents(const NameIndex& index, const std::string& source_name) {
  const auto& levels = index.file.levels;
  const auto& places = index.file.places;
  for (size_t l = 0; l < levels.size(); ++l) {
    std::vector<int> child_count(l + 1 < levels.size() ? levels[l].size() : 0, 0);
    for (const Region& r : levels[l]) {
      const std::string& where = places[l][static_cast<size_t>(r.index)];
      if (l == 0) {
        if (!r.parent.empty())
          throw ParseError(source_name, where, fmt::format("LOE 1 regions have no parent, found \"{}\"", r.parent));
        continue;
      }
      const Region* p = index.lookup(l - 1, r.parent);
      if (!p) throw ParseError(source_name, where, fmt::format("parent \"{}\" is not a region of LOE {}", r.parent, l));
      if (p->area != r.area)
        throw ParseError(source_name, where,
                         fmt::format("area \"{}\" differs from the parent's \"{}\" (areas are fixed at LOE 1)", r.area, p->area));
    }
    if (l + 1 < levels.size()) {
      for (const Region& c : levels[l + 1])
        if (const Region* p = index.lookup(l, c.parent)) ++child_count[static_cast<size_t>(p->index)];
      for (const Region& r : levels[l])
        if (child_count[static_cast<size_t>(r.index)] == 0)
          throw ParseError(
              source_name, places[l][static_cast<size_t>(r.index)],
              fmt::format("no region of LOE {} refines it (a region that is not split keeps itself as its only child)", l + 2));
    }
  }
}

// Mirrors: symmetric, same level and area, opposite sides, mirrored parents.
void check_mirrors(const NameIndex& index, const std::string& source_name) {
  const auto& levels = index.file.levels;
  const auto& places = index.file.places;
  for (size_t l = 0; l < levels.size(); ++l)
    for (const Region& r : levels[l]) {
      const std::string& where = places[l][static_cast<size_t>(r.index)];
      if (r.side == Side::Mid) {
        if (!r.mirror.empty())
          throw ParseError(source_name, where, fmt::format("mid regions have no mirror, found \"{}\"", r.mirror));
        continue;
      }
      const Region* m = index.lookup(l, r.mirror);
      if (!m) throw ParseError(source_name, where, fmt::format("mirror \"{}\" is not a region of LOE {}", r.mirror, l + 1));
      if (m->mirror != r.name)
        throw ParseError(source_name, where,
                         fmt::format("mirror \"{}\" names \"{}\" as its mirror, not this region", m->name, m->mirror));
      if (m->side == r.side || m->side == Side::Mid)
        throw ParseError(source_name, where,
                         fmt::format("mirror \"{}\" is on side {}, expected the opposite side", m->name, to_string(m->side)));
      if (m->area != r.area)
        throw ParseError(source_name, where,
                         fmt::format("mirror \"{}\" has area \"{}\", expected \"{}\"", m->name, m->area, r.area));
      if (l > 0) {
        const Region* p = index.lookup(l - 1, r.parent);
        const std::string mirrored_parent = p->side == Side::Mid ? p->name : p->mirror;
        if (m->parent != mirrored_parent)
          throw ParseError(source_name, where,
                           fmt::format("mirror \"{}\" has parent \"{}\", expected \"{}\" (the mirror of this region's parent)",
                                       m->name, m->parent, mirrored_parent));
      }
    }
}

}  // namespace

std::vector<Region> parse_region_catalog(std::string_view json_text, const std::string& source_name) {
  const json doc = parse_document(json_text, source_name);
  // Fields of every region, grouped by level in file order.
  FileRegions file = read_regions(doc["regions"], source_name);
  check_counts(doc, file, source_name);
  const NameIndex index = index_names(file, source_name);
  check_parents(index, source_name);
  check_mirrors(index, source_name);

  std::vector<Region> all;
  all.reserve(static_cast<size_t>(kRegionsPerLoe[0] + kRegionsPerLoe[1] + kRegionsPerLoe[2]));
  for (auto& level : file.levels)
    for (Region& r : level) all.push_back(std::move(r));
  return all;
}

const std::vector<Region>& regions_at_loe(int loe) {
  check_loe(loe, "regions_at_loe");
  return catalog().levels[static_cast<size_t>(loe - 1)];
}

const Region* find_region(int loe, std::string_view name) {
  check_loe(loe, "find_region");
  return catalog().find(loe, name);
}

const Region* parent_of(const Region& region) {
  const Catalog& c = catalog();
  const Region& r = c.own(region, "parent_of");
  if (r.loe == 1) return nullptr;
  return &c.levels[static_cast<size_t>(r.loe - 2)]
                  [static_cast<size_t>(c.parent[static_cast<size_t>(r.loe - 1)][static_cast<size_t>(r.index)])];
}

const Region& ancestor_at(const Region& region, int loe) {
  const Catalog& c = catalog();
  const Region* r = &c.own(region, "ancestor_at");
  if (loe < 1 || loe > r->loe)
    throw Error(fmt::format("ancestor_at: \"{}\" is a region of LOE {}; its ancestors are at LOE 1..{}, not {}", r->name, r->loe,
                            r->loe, loe));
  while (r->loe > loe) r = parent_of(*r);
  return *r;
}

std::vector<const Region*> children_of(const Region& region) {
  const Catalog& c = catalog();
  const Region& r = c.own(region, "children_of");
  std::vector<const Region*> out;
  if (r.loe == kMaxLoe) return out;
  for (int child : c.children[static_cast<size_t>(r.loe - 1)][static_cast<size_t>(r.index)])
    out.push_back(&c.levels[static_cast<size_t>(r.loe)][static_cast<size_t>(child)]);
  return out;
}

std::vector<const Region*> descendants_at(const Region& region, int loe) {
  const Catalog& c = catalog();
  const Region& r = c.own(region, "descendants_at");
  if (loe < r.loe || loe > kMaxLoe)
    throw Error(fmt::format("descendants_at: \"{}\" is a region of LOE {}; its descendants are at LOE {}..3, not {}", r.name,
                            r.loe, r.loe, loe));
  std::vector<const Region*> out{&r};
  for (int l = r.loe; l < loe; ++l) {
    std::vector<const Region*> next;
    for (const Region* x : out)
      for (const Region* child : children_of(*x)) next.push_back(child);
    out = std::move(next);
  }
  std::sort(out.begin(), out.end(), [](const Region* a, const Region* b) { return a->index < b->index; });
  return out;
}

const Region* mirror_of(const Region& region) {
  const Catalog& c = catalog();
  const Region& r = c.own(region, "mirror_of");
  return r.side == Side::Mid ? nullptr : c.find(r.loe, r.mirror);
}

std::vector<int> coarsening_map(int fine_loe, int coarse_loe) {
  check_loe(fine_loe, "coarsening_map");
  check_loe(coarse_loe, "coarsening_map");
  if (coarse_loe > fine_loe)
    throw Error(fmt::format("coarsening_map: LOE {} is finer than LOE {}; a coarsening goes from a fine level to a coarser one",
                            coarse_loe, fine_loe));
  std::vector<int> map;
  for (const Region& r : regions_at_loe(fine_loe)) map.push_back(ancestor_at(r, coarse_loe).index);
  return map;
}

}  // namespace hanimface
