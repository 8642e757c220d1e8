#include "hanimface/mesh/topology.hpp"

#include <algorithm>
#include <unordered_map>

namespace hanimface {

namespace {

Adjacency adjacency_from_edges(std::vector<std::pair<int, int>>& edges, int num_vertices) {
  for (auto& e : edges)
    if (e.first > e.second) std::swap(e.first, e.second);
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  Adjacency adj;
  adj.offsets.assign(static_cast<size_t>(num_vertices) + 1, 0);
  for (auto [a, b] : edges) {
    ++adj.offsets[a + 1];
    ++adj.offsets[b + 1];
  }
  for (int v = 0; v < num_vertices; ++v) adj.offsets[v + 1] += adj.offsets[v];
  adj.neighbors.resize(edges.size() * 2);
  std::vector<int> fill(adj.offsets.begin(), adj.offsets.end() - 1);
  for (auto [a, b] : edges) {
    adj.neighbors[fill[a]++] = b;
    adj.neighbors[fill[b]++] = a;
  }
  for (int v = 0; v < num_vertices; ++v)
    std::sort(adj.neighbors.begin() + adj.offsets[v], adj.neighbors.begin() + adj.offsets[v + 1]);
  return adj;
}

}  // namespace

Adjacency vertex_adjacency(const Mesh& mesh) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(mesh.poly_vertices.size());
  for (int p = 0; p < mesh.num_polygons(); ++p) {
    auto poly = mesh.polygon(p);
    for (size_t k = 0; k < poly.size(); ++k) {
      const int a = poly[k], b = poly[(k + 1) % poly.size()];
      if (a != b) edges.emplace_back(a, b);
    }
  }
  return adjacency_from_edges(edges, mesh.num_vertices());
}

Adjacency vertex_adjacency(const Eigen::MatrixXi& F, int num_vertices) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(static_cast<size_t>(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a != b) edges.emplace_back(a, b);
    }
  return adjacency_from_edges(edges, num_vertices);
}

Components connected_components(const Adjacency& adjacency) {
  const int n = static_cast<int>(adjacency.offsets.size()) - 1;
  Components c;
  c.label = Eigen::VectorXi::Constant(n, -1);
  std::vector<int> stack;
  for (int seed = 0; seed < n; ++seed) {
    if (c.label[seed] >= 0) continue;
    const int id = c.count();
    c.sizes.push_back(0);
    c.label[seed] = id;
    stack.push_back(seed);
    while (!stack.empty()) {
      const int v = stack.back();
      stack.pop_back();
      ++c.sizes[id];
      for (int w : adjacency.of(v))
        if (c.label[w] < 0) {
          c.label[w] = id;
          stack.push_back(w);
        }
    }
  }
  return c;
}

std::vector<std::vector<int>> boundary_loops(const Eigen::MatrixXi& F, int num_vertices) {
  // An undirected edge used by exactly one triangle is a boundary edge; keep its triangle's
  // direction so loops come out consistently oriented.
  std::unordered_map<std::uint64_t, std::pair<int, int>> count;  // key -> (uses, directed a->b as a*n+b)
  count.reserve(static_cast<size_t>(F.rows()) * 3);
  const auto key = [num_vertices](int a, int b) {
    return static_cast<std::uint64_t>(std::min(a, b)) * static_cast<std::uint64_t>(num_vertices) +
           static_cast<std::uint64_t>(std::max(a, b));
  };
  std::vector<std::pair<int, int>> directed;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      if (a == b) continue;
      auto& entry = count[key(a, b)];
      if (entry.first++ == 0) entry.second = static_cast<int>(directed.size());
      if (entry.first == 1) directed.emplace_back(a, b);
    }
  std::vector<std::pair<int, int>> boundary;
  for (const auto& [k, entry] : count)
    if (entry.first == 1) boundary.push_back(directed[static_cast<size_t>(entry.second)]);
  std::sort(boundary.begin(), boundary.end());
  // Outgoing boundary half-edges per vertex, consumed as the loops are walked.
  std::vector<int> first(static_cast<size_t>(num_vertices) + 1, 0);
  for (auto [a, b] : boundary) ++first[a + 1];
  for (int v = 0; v < num_vertices; ++v) first[v + 1] += first[v];
  std::vector<int> next_free(first.begin(), first.end() - 1);
  std::vector<char> used(boundary.size(), 0);
  std::vector<std::vector<int>> loops;
  for (size_t e = 0; e < boundary.size(); ++e) {
    if (used[e]) continue;
    std::vector<int> loop;
    size_t cur = e;
    const int start = boundary[e].first;
    while (true) {
      used[cur] = 1;
      loop.push_back(boundary[cur].first);
      const int v = boundary[cur].second;
      if (v == start) break;
      // next unused outgoing edge of v
      size_t found = boundary.size();
      for (int i = next_free[v]; i < first[v + 1]; ++i)
        if (!used[static_cast<size_t>(i)]) {
          found = static_cast<size_t>(i);
          break;
        }
      if (found == boundary.size()) break;  // open chain at a non-manifold vertex
      cur = found;
    }
    loops.push_back(std::move(loop));
  }
  return loops;
}

std::vector<LabelPiece> split_by_labels(const Mesh& mesh, const Eigen::VectorXi& labels, int num_labels) {
  const int nr = num_labels;
  auto slot = [&](int label) { return static_cast<size_t>(label < 0 ? nr : label); };
  std::vector<int> piece_of(static_cast<size_t>(nr) + 1, -1);
  std::vector<LabelPiece> pieces;
  std::vector<char> present(static_cast<size_t>(nr) + 1, 0);
  for (Eigen::Index v = 0; v < labels.size(); ++v) present[slot(labels[v])] = 1;
  for (int l = 0; l <= nr; ++l)
    if (present[static_cast<size_t>(l)]) {
      piece_of[static_cast<size_t>(l)] = static_cast<int>(pieces.size());
      pieces.push_back({l < nr ? l : -1, {}, 0, {}});
    }
  for (int v = 0; v < static_cast<int>(labels.size()); ++v)
    pieces[static_cast<size_t>(piece_of[slot(labels[v])])].vertices.push_back(v);
  for (LabelPiece& p : pieces) p.owned = static_cast<int>(p.vertices.size());
  std::vector<int> count(static_cast<size_t>(nr) + 1, 0);
  for (int p = 0; p < mesh.num_polygons(); ++p) {
    const auto poly = mesh.polygon(p);
    int best = -2, best_count = 0;
    for (int v : poly) ++count[slot(labels[v])];
    for (int v : poly) {
      const int k = count[slot(labels[v])];
      if (k > best_count) {
        best_count = k;
        best = labels[v];
      }
    }
    for (int v : poly) count[slot(labels[v])] = 0;
    pieces[static_cast<size_t>(piece_of[slot(best)])].polygons.push_back(p);
  }
  std::vector<int> local(labels.size(), -1);
  for (LabelPiece& piece : pieces) {
    for (int v : piece.vertices) local[static_cast<size_t>(v)] = 1;
    for (int p : piece.polygons)
      for (int v : mesh.polygon(p))
        if (local[static_cast<size_t>(v)] < 0) {
          local[static_cast<size_t>(v)] = 1;
          piece.vertices.push_back(v);
        }
    for (int v : piece.vertices) local[static_cast<size_t>(v)] = -1;
  }
  return pieces;
}

RegionGraph region_graph(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions) {
  const Adjacency adj = vertex_adjacency(mesh);
  RegionGraph g;
  g.neighbors.resize(static_cast<size_t>(num_regions));
  g.boundary_vertices.resize(static_cast<size_t>(num_regions));
  g.sizes.assign(static_cast<size_t>(num_regions), 0);
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    const int r = labels[v];
    if (r < 0) continue;
    ++g.sizes[static_cast<size_t>(r)];
    bool boundary = false;
    for (int w : adj.of(v)) {
      const int s = labels[w];
      if (s != r) {
        boundary = true;
        if (s >= 0) g.neighbors[static_cast<size_t>(r)].push_back(s);
      }
    }
    if (boundary) g.boundary_vertices[static_cast<size_t>(r)].push_back(v);
  }
  for (auto& n : g.neighbors) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return g;
}

bool regions_connected(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions) {
  const Adjacency adj = vertex_adjacency(mesh);
  std::vector<int> pieces(static_cast<size_t>(num_regions), 0);
  std::vector<char> seen(static_cast<size_t>(mesh.num_vertices()), 0);
  std::vector<int> stack;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    if (seen[static_cast<size_t>(v)] || labels[v] < 0) continue;
    ++pieces[static_cast<size_t>(labels[v])];
    seen[static_cast<size_t>(v)] = 1;
    stack.push_back(v);
    while (!stack.empty()) {
      const int u = stack.back();
      stack.pop_back();
      for (int w : adj.of(u))
        if (!seen[static_cast<size_t>(w)] && labels[w] == labels[v]) {
          seen[static_cast<size_t>(w)] = 1;
          stack.push_back(w);
        }
    }
  }
  return std::all_of(pieces.begin(), pieces.end(), [](int p) { return p == 1; });
}

}  // namespace hanimface
