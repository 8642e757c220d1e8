#include "hanimface/landmarks/feature_points.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"

#include <fmt/format.h>

#include <map>

namespace hanimface {

namespace fs = std::filesystem;

FeaturePointReport check_feature_points(const FeaturePoints& points, const Mesh& mesh, int loe, bool force,
                                        const fs::path& file) {
  FeaturePointReport report;
  const std::string name = file.string();
  const int level = loe > 0 ? loe : points.loe;
  if (level < 1 || level > 3) {
    report.errors.push_back(fmt::format("{}: level of expression {} (expected 1, 2 or 3)", name, level));
    return report;
  }
  if (loe > 0 && points.loe > 0 && points.loe != loe)
    report.errors.push_back(fmt::format("{}: the file is for LOE {}, checked as LOE {}", name, points.loe, loe));
  const auto& regions = regions_at_loe(level);
  std::vector<int> seen(regions.size(), -1);
  std::map<int, int> vertex_use;
  const double tol = 1e-6 * std::max(bounding_box(mesh.V).diagonal(), 1e-12);
  for (int i = 0; i < points.size(); ++i) {
    const std::string& region = points.names[static_cast<size_t>(i)];
    const Region* r = find_region(level, region);
    if (!r) {
      report.errors.push_back(fmt::format("{}: points[{}]: '{}' is not a region of LOE {}", name, i, region, level));
    } else if (seen[static_cast<size_t>(r->index)] >= 0) {
      report.errors.push_back(fmt::format("{}: points[{}]: region '{}' appears again (first at points[{}])", name, i, r->name,
                                          seen[static_cast<size_t>(r->index)]));
    } else {
      seen[static_cast<size_t>(r->index)] = i;
    }
    const int v = points.vertices[static_cast<size_t>(i)];
    if (v < 0 || v >= mesh.num_vertices()) {
      report.errors.push_back(
          fmt::format("{}: points[{}] ('{}'): vertex {} is outside 0..{}", name, i, region, v, mesh.num_vertices() - 1));
      continue;
    }
    if (auto [it, fresh] = vertex_use.emplace(v, i); !fresh)
      report.errors.push_back(fmt::format("{}: points[{}] ('{}') and points[{}] ('{}') are both on vertex {}", name, it->second,
                                          points.names[static_cast<size_t>(it->second)], i, region, v));
    if (points.positions.rows() == points.size() && (points.positions.row(i) - mesh.V.row(v)).norm() > tol)
      report.errors.push_back(fmt::format("{}: points[{}] ('{}'): position differs from vertex {} by {:.3g}", name, i, region, v,
                                          (points.positions.row(i) - mesh.V.row(v)).norm()));
  }
  for (size_t r = 0; r < regions.size(); ++r)
    // A region the mesh lacks (teeth, the mouth's lining, ears on a face mask) may be left out:
    // partition, encode, decode and export work with the points given.
    if (seen[r] < 0)
      report.warnings.push_back(fmt::format("{}: region '{}' of LOE {} has no point (left out)", name, regions[r].name, level));
  if (points.mesh_vertices >= 0 && points.mesh_vertices != mesh.num_vertices())
    report.errors.push_back(
        fmt::format("{}: made for a mesh of {} vertices, this mesh has {}", name, points.mesh_vertices, mesh.num_vertices()));
  else if (!points_hash_matches(points, mesh)) {
    const std::string msg = fmt::format("{}: mesh hash {} differs from this mesh's {} (other positions)", name, points.mesh_hash,
                                        position_hash_hex(mesh.V));
    (force ? report.warnings : report.errors).push_back(force ? msg : msg + "; --force accepts it");
  }
  return report;
}

FeaturePoints to_catalog_order(const FeaturePoints& points, int loe, const fs::path& file) {
  const auto& regions = regions_at_loe(loe);
  std::vector<int> slot(regions.size(), -1);
  for (int i = 0; i < points.size(); ++i) {
    const Region* r = find_region(loe, points.names[static_cast<size_t>(i)]);
    if (!r)
      throw Error(fmt::format("{}: '{}' is not a region of LOE {}", file.string(), points.names[static_cast<size_t>(i)], loe));
    slot[static_cast<size_t>(r->index)] = i;
  }
  FeaturePoints out = points;
  out.loe = loe;
  out.positions.resize(static_cast<Eigen::Index>(regions.size()), 3);
  for (size_t r = 0; r < regions.size(); ++r) {
    if (slot[r] < 0) throw Error(fmt::format("{}: region '{}' of LOE {} has no point", file.string(), regions[r].name, loe));
    out.names[r] = regions[r].name;
    out.vertices[r] = points.vertices[static_cast<size_t>(slot[r])];
    out.positions.row(static_cast<Eigen::Index>(r)) = points.positions.row(slot[r]);
  }
  out.names.resize(regions.size());
  out.vertices.resize(regions.size());
  return out;
}

FeaturePoints make_feature_points(const Mesh& mesh, int loe, const std::vector<int>& vertices) {
  const auto& regions = regions_at_loe(loe);
  if (vertices.size() != regions.size())
    throw Error(fmt::format("{} vertices for the {} regions of LOE {}", vertices.size(), regions.size(), loe));
  FeaturePoints p;
  p.loe = loe;
  p.mesh_vertices = mesh.num_vertices();
  p.mesh_hash = position_hash_hex(mesh.V);
  p.positions.resize(static_cast<Eigen::Index>(vertices.size()), 3);
  for (size_t r = 0; r < vertices.size(); ++r) {
    const int v = vertices[r];
    if (v < 0 || v >= mesh.num_vertices())
      throw Error(fmt::format("region '{}': vertex {} is outside 0..{}", regions[r].name, v, mesh.num_vertices() - 1));
    p.names.push_back(regions[r].name);
    p.vertices.push_back(v);
    p.positions.row(static_cast<Eigen::Index>(r)) = mesh.V.row(v);
  }
  return p;
}

}  // namespace hanimface
