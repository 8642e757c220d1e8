#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_import_internal.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/mesh/weld.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <pugixml.hpp>

#include <algorithm>
#include <cctype>
#include <limits>
#include <map>
#include <string>
#include <vector>

namespace hanimface::x3d_internal {

// ---- region mapping -------------------------------------------------------------------------

namespace {

int region_index(const std::string& name) {
  if (name.empty()) return -1;
  const Region* r = find_region(1, name);
  return r ? r->index : -1;
}

}  // namespace

struct RegionMapping {
  const std::vector<Region>& catalog;
  int nr;
  std::vector<int> covered;  // segments with geometry per region
  double mid_x, diagonal;    // of the segments' bounding box
};

void Importer::map_regions() {
  map_by_name();
  RegionMapping map = region_coverage();
  map_copy_suffixes(map);
  map_aliases(map);
  map_regions_without_geometry(map);
  map_by_nearest(map);
  report_regions(map);
}

// 1. By name (case-insensitive; also without a hanim_ prefix, and the DEF).
void Importer::map_by_name() {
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
}

RegionMapping Importer::region_coverage() const {
  const std::vector<Region>& catalog = regions_at_loe(1);
  const int nr = static_cast<int>(catalog.size());
  std::vector<int> covered(static_cast<size_t>(nr), 0);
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
  return {catalog, nr, std::move(covered), mid_x, diagonal};
}

Eigen::Vector3d Importer::region_centroid(int r) const {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  int n = 0;
  for (const Seg& s : segs_)
    if (s.region == r && s.count() > 0) {
      c += s.centroid * s.count();
      n += s.count();
    }
  return n > 0 ? Eigen::Vector3d(c / n) : c;
}

std::vector<Seg*> Importer::unmatched_segments() {
  std::vector<Seg*> out;
  for (Seg& s : segs_)
    if (s.region < 0 && s.count() > 0) out.push_back(&s);
  return out;
}

void Importer::assign_region(RegionMapping& map, Seg& s, int r, const std::string& why) {
  s.region = r;
  ++map.covered[static_cast<size_t>(r)];
  result_.warnings.push_back(
      fmt::format("line {}: segment '{}' is not an LOE 1 region name (exporter glitch): "
                  "mapped to {}, {}",
                  line_of(s.element), s.out.name, map.catalog[static_cast<size_t>(r)].name, why));
}

// 2. A copy suffix ("left_upper_vermillion_lip001"): its base region, or the base's mirror when
// the geometry lies on the other side of the midline and the mirror has no geometry.
void Importer::map_copy_suffixes(RegionMapping& map) {
  const std::vector<int>& covered = map.covered;
  for (Seg* s : unmatched_segments()) {
    std::string base = s->out.name;
    while (!base.empty() && std::isdigit(static_cast<unsigned char>(base.back()))) base.pop_back();
    while (!base.empty() && (base.back() == '.' || base.back() == '_')) base.pop_back();
    if (base.size() == s->out.name.size()) continue;
    const int b = region_index(base);
    if (b < 0) continue;
    const Region& br = map.catalog[static_cast<size_t>(b)];
    const int m = region_index(br.mirror);
    if (covered[static_cast<size_t>(b)] == 0) {
      assign_region(map, *s, b, fmt::format("its name without the copy suffix ({} has no other geometry)", br.name));
    } else if (m >= 0 && covered[static_cast<size_t>(m)] == 0 &&
               (region_centroid(b).x() - map.mid_x) * (s->centroid.x() - map.mid_x) < 0.0) {
      assign_region(map, *s, m,
                    fmt::format("the mirror of {} (its geometry lies on the other side of the midline and "
                                "{} has no geometry)",
                                br.name, map.catalog[static_cast<size_t>(m)].name));
    } else {
      assign_region(map, *s, b, "its name without the copy suffix (a second piece of that region)");
    }
  }
}

// 3. Known aliases.
void Importer::map_aliases(RegionMapping& map) {
  static const std::pair<const char*, const char*> kAliases[] = {{"hair", "Occipital_scalp"}, {"scalp", "Occipital_scalp"}};
  for (Seg* s : unmatched_segments())
    for (const auto& [alias, region] : kAliases)
      if (lower(s->out.name) == alias && region_index(region) >= 0)
        assign_region(map, *s, region_index(region), fmt::format("by the alias '{}' (the scalp)", alias));
}

// 4. Regions without geometry: by the mirrored position of their mirror partner, then the last
// one left.
void Importer::map_regions_without_geometry(RegionMapping& map) {
  const std::vector<int>& covered = map.covered;
  const int nr = map.nr;
  {
    struct Candidate {
      double distance;
      Seg* seg;
      int region;
    };
    std::vector<Candidate> candidates;
    for (Seg* s : unmatched_segments())
      for (int r = 0; r < nr; ++r) {
        if (covered[static_cast<size_t>(r)] > 0) continue;
        const int m = region_index(map.catalog[static_cast<size_t>(r)].mirror);
        if (m < 0 || covered[static_cast<size_t>(m)] == 0) continue;
        Eigen::Vector3d expected = region_centroid(m);
        expected.x() = 2.0 * map.mid_x - expected.x();
        const double d = (expected - s->centroid).norm();
        if (d <= 0.05 * map.diagonal) candidates.push_back({d, s, r});
      }
    std::sort(candidates.begin(), candidates.end(),
              [](const Candidate& a, const Candidate& b) { return a.distance < b.distance; });
    for (const Candidate& c : candidates)
      if (c.seg->region < 0 && covered[static_cast<size_t>(c.region)] == 0)
        assign_region(map, *c.seg, c.region,
                      fmt::format("the region without geometry whose mirror partner {} lies at the mirrored position",
                                  map.catalog[static_cast<size_t>(c.region)].mirror));
  }
  {
    const std::vector<Seg*> left = unmatched_segments();
    std::vector<int> missing;
    for (int r = 0; r < nr; ++r)
      if (covered[static_cast<size_t>(r)] == 0) missing.push_back(r);
    if (left.size() == 1 && missing.size() == 1)
      assign_region(map, *left[0], missing[0], "the only LOE 1 region without geometry");
  }
}

// 5. Anything else: the region of the nearest vertices of labelled segments (majority).
void Importer::map_by_nearest(RegionMapping& map) {
  for (Seg* s : unmatched_segments()) {
    std::vector<int> votes(static_cast<size_t>(map.nr), 0);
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
      assign_region(map, *s, static_cast<int>(it - votes.begin()), "the region of most of its nearest labelled vertices");
    else
      result_.warnings.push_back(fmt::format("line {}: segment '{}' is not an LOE 1 region name; its vertices stay unlabelled",
                                             line_of(s->element), s->out.name));
  }
}

// Report the rest: regions with two segments, segments without geometry and region.
void Importer::report_regions(const RegionMapping& map) {
  const std::vector<int>& covered = map.covered;
  const std::vector<Region>& catalog = map.catalog;
  for (int r = 0; r < map.nr; ++r)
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

struct ExactCounts {
  int nv, np;  // vertices and polygons
  int nr;      // region names
};

// The pieces of geometry in document order with, per local point, the vertex it is.
struct ExactPiece {
  Seg* seg;
  Block* block;
  std::vector<int> vertices;
  int owned;
  int label;
  std::vector<int> polygons;
};

void Importer::build_exact() {
  const ExactCounts counts = exact_counts();
  std::vector<int> vertex_labels;
  std::vector<ExactPiece> pieces = exact_pieces(counts, vertex_labels);
  assemble_exact(pieces, counts, vertex_labels);
  exact_sites(counts.nv);
}

ExactCounts Importer::exact_counts() {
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
  return {nv, np, nr};
}

void Importer::check_region_label(int label, int nr, pugi::xml_node where) const {
  if (label < -1 || label >= nr)
    fail(line_of(where), fmt::format("hanimface metadata: region {} out of range ({} region names)", label, nr));
}

std::vector<ExactPiece> Importer::exact_pieces(const ExactCounts& counts, std::vector<int>& vertex_labels) {
  const pugi::xml_node hm = humanoid_meta_;
  const int nv = counts.nv, np = counts.np;
  std::vector<ExactPiece> pieces;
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
  const bool has_skin = skin_.count() > 0;
  for (Seg& s : segs_) {
    if (s.blocks.empty()) continue;
    if (!s.meta) fail(line_of(s.element), fmt::format("segment '{}' has geometry but no hanimface metadata", s.out.name));
    if (s.blocks.size() != 1)
      fail(line_of(s.element),
           fmt::format("segment '{}': {} geometries with different coordinates, expected 1", s.out.name, s.blocks.size()));
    ExactPiece p{&s,
                 &s.blocks.front(),
                 meta_ints(s.meta, "vertices", true),
                 meta_int(s.meta, "owned"),
                 meta_int(s.meta, "region"),
                 meta_ints(s.meta, "polygons", true)};
    check_region_label(p.label, counts.nr, s.meta);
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
    for (int l : vertex_labels) check_region_label(l, counts.nr, hm);
    std::vector<int> ids(static_cast<size_t>(skin_.count())), polys(skin_.blocks.front().polygons.size());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = static_cast<int>(i);
    for (size_t i = 0; i < polys.size(); ++i) polys[i] = static_cast<int>(i);
    skin_.out.name = "skin";
    pieces.push_back({&skin_, &skin_.blocks.front(), ids, static_cast<int>(ids.size()), -1, polys});
  }
  return pieces;
}

void Importer::assemble_exact(std::vector<ExactPiece>& pieces, const ExactCounts& counts, const std::vector<int>& vertex_labels) {
  const pugi::xml_node hm = humanoid_meta_;
  const int nv = counts.nv, np = counts.np;
  Mesh mesh;
  mesh.V.resize(nv, 3);
  result_.labels = Eigen::VectorXi::Constant(nv, -1);
  std::vector<int> owner_old(static_cast<size_t>(nv), -1);
  std::vector<std::vector<int>> corners(static_cast<size_t>(np));
  std::vector<char> polygon_seen(static_cast<size_t>(np), 0);
  std::vector<int> old_to_new;
  int next = 0;
  for (ExactPiece& p : pieces) {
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

  exact_weld_map(old_to_new, owner_old, nv);
  weld_.mesh = mesh;
  result_.mesh = std::move(mesh);
  result_.unwelded_to_welded = weld_.old_to_new;
  result_.components = nv > 0 ? connected_components(vertex_adjacency(result_.mesh)).count() : 0;
}

// The vertex <- copies map, the owned copy first.
void Importer::exact_weld_map(const std::vector<int>& old_to_new, const std::vector<int>& owner_old, int nv) {
  const int n_old = static_cast<int>(old_to_new.size());
  weld_ = WeldResult{};
  weld_.old_to_new = Eigen::Map<const Eigen::VectorXi>(old_to_new.data(), n_old);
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
}

// The recorded vertex of every site (the nearest one when a site records none), then the points'
// order.
void Importer::exact_sites(int nv) {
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

}  // namespace hanimface::x3d_internal
