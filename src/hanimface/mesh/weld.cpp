#include "hanimface/mesh/weld.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

namespace hanimface {

namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(static_cast<size_t>(n)) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[static_cast<size_t>(x)] != x)
      x = parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
    return x;
  }
};

// The vertices that may be merged: all of them, or those on a mesh border.
std::vector<char> weld_candidates(const Mesh& mesh, bool borders_only) {
  const int n = mesh.num_vertices();
  std::vector<char> candidate(static_cast<size_t>(n), 1);
  if (borders_only) {
    std::fill(candidate.begin(), candidate.end(), 0);
    for (const auto& loop : boundary_loops(mesh.F, n))
      for (int v : loop) candidate[static_cast<size_t>(v)] = 1;
  }
  return candidate;
}

/// The clusters being merged, with the groups each cluster's root holds (when grouped).
struct Clusters {
  UnionFind uf;
  std::vector<std::vector<int>> groups;
  bool grouped = false;

  // Merges the clusters of v and w unless they hold a group in common.
  void merge(int v, int w) {
    int a = uf.find(v), b = uf.find(w);
    if (a == b) return;
    if (grouped) {
      auto& ga = groups[static_cast<size_t>(a)];
      auto& gb = groups[static_cast<size_t>(b)];
      bool clash = false;
      for (int g : ga) clash |= std::find(gb.begin(), gb.end(), g) != gb.end();
      if (clash) return;
    }
    if (a > b) std::swap(a, b);  // the root is the smallest index: deterministic numbering
    uf.parent[static_cast<size_t>(b)] = a;
    if (grouped) {
      auto& ga = groups[static_cast<size_t>(a)];
      auto& gb = groups[static_cast<size_t>(b)];
      ga.insert(ga.end(), gb.begin(), gb.end());
      gb.clear();
    }
  }
};

// Spatial hash with cells of the tolerance: a vertex's partners lie in the 27 cells around it.
void merge_close(const Mesh& mesh, const std::vector<char>& candidate, double tol, Clusters& clusters) {
  const int n = mesh.num_vertices();
  // Cells count from the box's low corner, so they stay near diagonal / tol (1 / relative
  // tolerance) whatever the coordinates; the clamp keeps the conversion defined even for
  // coordinates near 1e308, whose differences overflow. The hash mixes in unsigned arithmetic,
  // where wrapping is defined.
  const Eigen::RowVector3d lo = mesh.V.size() > 0 ? Eigen::RowVector3d(mesh.V.colwise().minCoeff()) : Eigen::RowVector3d::Zero();
  const auto cell_of = [tol](double x, double low) {
    const double c = std::floor((x - low) / tol);
    constexpr double kMax = 4.0e18;  // below 2^62: c + 1 cannot overflow either
    return std::isnan(c) ? std::int64_t{0} : static_cast<std::int64_t>(std::clamp(c, -kMax, kMax));
  };
  const auto key = [](std::int64_t x, std::int64_t y, std::int64_t z) {
    return static_cast<std::uint64_t>(x) * 73856093u ^ static_cast<std::uint64_t>(y) * 19349663u ^
           static_cast<std::uint64_t>(z) * 83492791u;
  };
  std::unordered_map<std::uint64_t, std::vector<int>> grid;
  for (int v = 0; v < n; ++v) {
    if (!candidate[static_cast<size_t>(v)]) continue;
    const std::int64_t cx = cell_of(mesh.V(v, 0), lo.x()), cy = cell_of(mesh.V(v, 1), lo.y()), cz = cell_of(mesh.V(v, 2), lo.z());
    for (std::int64_t dx = -1; dx <= 1; ++dx)
      for (std::int64_t dy = -1; dy <= 1; ++dy)
        for (std::int64_t dz = -1; dz <= 1; ++dz) {
          auto it = grid.find(key(cx + dx, cy + dy, cz + dz));
          if (it == grid.end()) continue;
          for (int w : it->second) {
            if ((mesh.V.row(v) - mesh.V.row(w)).norm() > tol) continue;
            clusters.merge(v, w);
          }
        }
    grid[key(cx, cy, cz)].push_back(v);
  }
}

// New vertices numbered in order of their first old vertex, and the maps both ways.
int number_clusters(UnionFind& uf, int n, WeldResult& result) {
  result.old_to_new.resize(n);
  std::vector<int> root_to_new(static_cast<size_t>(n), -1);
  int count = 0;
  for (int v = 0; v < n; ++v) {
    const int r = uf.find(v);
    if (root_to_new[static_cast<size_t>(r)] < 0) root_to_new[static_cast<size_t>(r)] = count++;
    result.old_to_new[v] = root_to_new[static_cast<size_t>(r)];
  }
  result.new_to_old_offsets.assign(static_cast<size_t>(count) + 1, 0);
  for (int v = 0; v < n; ++v) ++result.new_to_old_offsets[static_cast<size_t>(result.old_to_new[v]) + 1];
  for (int i = 0; i < count; ++i)
    result.new_to_old_offsets[static_cast<size_t>(i) + 1] += result.new_to_old_offsets[static_cast<size_t>(i)];
  result.new_to_old.resize(static_cast<size_t>(n));
  {
    std::vector<int> fill(result.new_to_old_offsets.begin(), result.new_to_old_offsets.end() - 1);
    for (int v = 0; v < n; ++v) result.new_to_old[static_cast<size_t>(fill[static_cast<size_t>(result.old_to_new[v])]++)] = v;
  }
  return count;
}

// The polygons on the new vertices, without collapsed edges; those left with fewer than 3
// distinct corners are dropped.
void weld_polygons(const Mesh& mesh, WeldResult& result) {
  Mesh& out = result.mesh;
  const bool uv = mesh.poly_uv.size() == mesh.poly_vertices.size();
  const bool nrm = mesh.poly_normal.size() == mesh.poly_vertices.size();
  std::vector<int> pv, pt, pn;
  for (int p = 0; p < mesh.num_polygons(); ++p) {
    pv.clear();
    pt.clear();
    pn.clear();
    for (int k = mesh.poly_offsets[p]; k < mesh.poly_offsets[p + 1]; ++k) {
      const int v = result.old_to_new[mesh.poly_vertices[static_cast<size_t>(k)]];
      if (!pv.empty() && pv.back() == v) continue;  // an edge collapsed by the weld
      pv.push_back(v);
      if (uv) pt.push_back(mesh.poly_uv[static_cast<size_t>(k)]);
      if (nrm) pn.push_back(mesh.poly_normal[static_cast<size_t>(k)]);
    }
    while (pv.size() > 1 && pv.back() == pv.front()) {
      pv.pop_back();
      if (uv) pt.pop_back();
      if (nrm) pn.pop_back();
    }
    std::vector<int> distinct = pv;
    std::sort(distinct.begin(), distinct.end());
    if (std::unique(distinct.begin(), distinct.end()) - distinct.begin() < 3) {
      ++result.dropped_polygons;
      continue;
    }
    out.add_polygon(pv, pt, pn);
    if (!mesh.poly_part.empty()) out.poly_part.push_back(mesh.poly_part[static_cast<size_t>(p)]);
  }
}

}  // namespace

WeldResult weld(const Mesh& mesh, const WeldOptions& options) {
  const int n = mesh.num_vertices();
  if (options.groups.size() != 0 && options.groups.size() != n)
    throw Error(fmt::format("weld: {} group labels for {} vertices", options.groups.size(), n));
  WeldResult result;
  result.tolerance = options.relative_tolerance * bounding_box(mesh.V).diagonal();
  const double tol = result.tolerance;

  const std::vector<char> candidate = weld_candidates(mesh, options.borders_only);
  Clusters clusters{UnionFind(n), std::vector<std::vector<int>>(static_cast<size_t>(n)), options.groups.size() == n};
  if (clusters.grouped)
    for (int v = 0; v < n; ++v) clusters.groups[static_cast<size_t>(v)] = {options.groups[v]};
  if (tol > 0.0) merge_close(mesh, candidate, tol, clusters);
  const int count = number_clusters(clusters.uf, n, result);

  Mesh& out = result.mesh;
  out.V.resize(count, 3);
  for (int i = 0; i < count; ++i)
    out.V.row(i) = mesh.V.row(result.new_to_old[static_cast<size_t>(result.new_to_old_offsets[static_cast<size_t>(i)])]);
  if (mesh.C.rows() == n) {
    out.C.resize(count, 4);
    for (int i = 0; i < count; ++i)
      out.C.row(i) = mesh.C.row(result.new_to_old[static_cast<size_t>(result.new_to_old_offsets[static_cast<size_t>(i)])]);
  }
  out.UV = mesh.UV;
  out.N = mesh.N;
  out.parts = mesh.parts;
  out.material_libraries = mesh.material_libraries;
  weld_polygons(mesh, result);
  triangulate(out);
  return result;
}

}  // namespace hanimface
