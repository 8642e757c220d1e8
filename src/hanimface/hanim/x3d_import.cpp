#include "hanimface/hanim/x3d_import.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_import_internal.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <pugixml.hpp>

#include <algorithm>
#include <cstring>
#include <string_view>

namespace hanimface {

namespace x3d_internal {

namespace {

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

}  // namespace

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

struct GeometryUv {
  std::vector<Eigen::Vector2d> uv;
  std::vector<int> index;  // per index value, empty when the geometry's UVs are absent or dropped
};

void Importer::add_geometry(pugi::xml_node g, const Eigen::Affine3d& xf, Seg& target) {
  const bool triangles = std::strcmp(g.name(), "IndexedTriangleSet") == 0;
  const pugi::xml_node coord = child_of_type(g, {"Coordinate", "CoordinateDouble"});
  if (!coord) {
    warn_once(fmt::format("nocoord:{}", line_of(g)), fmt::format("line {}: {} without Coordinate ignored", line_of(g), label(g)));
    return;
  }
  Block& block = coordinate_block(g, coord, xf, target);
  const char* index_field = triangles ? "index" : "coordIndex";
  const std::vector<int> index = ints(g, index_field);
  charge(index.size(), g);
  const GeometryUv uv = texture_coordinates(g, triangles, index, index_field);
  const int uv_base = static_cast<int>(block.uv.size());
  block.uv.insert(block.uv.end(), uv.uv.begin(), uv.uv.end());
  add_polygons(g, triangles, index, index_field, uv.index, uv_base, block);
}

// Geometries of one segment sharing a Coordinate (and transform) share their vertices: the block
// of `coord`, made (its points read into scene coordinates) when it is the first.
Block& Importer::coordinate_block(pugi::xml_node g, pugi::xml_node coord, const Eigen::Affine3d& xf, Seg& target) {
  Block* block = nullptr;
  for (Block& b : target.blocks)
    if (b.coord == coord && b.xf.matrix().isApprox(xf.matrix())) block = &b;
  if (block) return *block;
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
  return target.blocks.back();
}

// Texture coordinates: their own index (IndexedFaceSet texCoordIndex) or the coordinate index.
GeometryUv Importer::texture_coordinates(pugi::xml_node g, bool triangles, const std::vector<int>& index,
                                         const char* index_field) {
  GeometryUv out;
  std::vector<Eigen::Vector2d>& uv = out.uv;
  std::vector<int>& uv_index = out.index;
  const pugi::xml_node tc = child_of_type(g, {"TextureCoordinate"});
  if (!tc) return out;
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
    if (uv_index[i] >= static_cast<int>(uv.size()) || uv_index[i] < -1 || (uv_index[i] == -1) != (index[i] == -1 && !triangles)) {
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
  return out;
}

// The polygons of `index` (-1-ended in an IndexedFaceSet, triples in an IndexedTriangleSet) into
// the block, with their UV indices; polygons with an index out of range or fewer than 3 corners
// are dropped with a warning.
void Importer::add_polygons(pugi::xml_node g, bool triangles, const std::vector<int>& index, const char* index_field,
                            const std::vector<int>& uv_index, int uv_base, Block& block) {
  const int n = static_cast<int>(block.points.size());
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
      block.polygons.push_back(poly);
      block.polygon_uv.push_back(poly_uv);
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

}  // namespace x3d_internal

X3dImport import_x3d(const std::filesystem::path& path, const X3dImportOptions& options) {
  return x3d_internal::Importer(path, options).run();
}

}  // namespace hanimface
