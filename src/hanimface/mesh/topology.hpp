#pragma once
/// \file Connectivity of a triangulated mesh: vertex adjacency, components, boundary loops.

#include "hanimface/mesh/mesh.hpp"

#include <vector>

namespace hanimface {

/// Vertex adjacency in compressed rows: the neighbours of v are
/// `neighbors[offsets[v] .. offsets[v+1])`, sorted, without duplicates.
struct Adjacency {
  std::vector<int> offsets;
  std::vector<int> neighbors;
  int degree(int v) const { return offsets[v + 1] - offsets[v]; }
  std::span<const int> of(int v) const {
    return {neighbors.data() + offsets[v], static_cast<size_t>(offsets[v + 1] - offsets[v])};
  }
};

/// Adjacency from the polygon edges (not the triangulation diagonals), so a quad corner is not a
/// neighbour of the opposite corner. `num_vertices` vertices; isolated vertices get no neighbours.
Adjacency vertex_adjacency(const Mesh& mesh);

/// Adjacency from the edges of triangles F (#F by 3) over `num_vertices` vertices.
Adjacency vertex_adjacency(const Eigen::MatrixXi& F, int num_vertices);

/// Connected components: `label[v]` in 0..count-1, numbered by smallest vertex index;
/// `sizes[c]` vertices in component c. Isolated vertices are components of their own.
struct Components {
  Eigen::VectorXi label;
  std::vector<int> sizes;
  int count() const { return static_cast<int>(sizes.size()); }
};
Components connected_components(const Adjacency& adjacency);

/// One piece of a mesh cut along region labels (see split_by_labels).
struct LabelPiece {
  int label = -1;             ///< -1: the unlabelled vertices
  std::vector<int> vertices;  ///< mesh vertex per local vertex: the `owned` ones carrying `label` first, then copies
  int owned = 0;
  std::vector<int> polygons;  ///< mesh polygons drawn by this piece
};

/// The mesh cut into one piece per label (the Web3D LOE 1 layout: a segment per region): pieces
/// in label order, then the unlabelled vertices (-1), each only when it has vertices. A polygon
/// goes to the label most of its corners carry (ties: the earliest such corner's); its corners of
/// other labels are copied into that piece, in polygon order, after the piece's own vertices.
/// `labels` #V in -1..num_labels-1.
std::vector<LabelPiece> split_by_labels(const Mesh& mesh, const Eigen::VectorXi& labels, int num_labels);

/// Boundary loops of the triangulation: each loop is the ordered vertex cycle along edges used by
/// exactly one triangle. Non-manifold boundary vertices are walked deterministically.
std::vector<std::vector<int>> boundary_loops(const Eigen::MatrixXi& F, int num_vertices);

/// Per region: the regions it shares a mesh edge with, and its vertices that have a neighbour in
/// another region (its boundary), both sorted.
struct RegionGraph {
  std::vector<std::vector<int>> neighbors;
  std::vector<std::vector<int>> boundary_vertices;
  std::vector<int> sizes;
};
RegionGraph region_graph(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions);

/// True when every region's vertices form one connected piece of the mesh (by mesh edges).
bool regions_connected(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions);

}  // namespace hanimface
