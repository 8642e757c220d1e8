#include "hanimface/tracking/face_paint.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <unordered_set>

namespace hanimface {

namespace {

using Rgba = std::array<std::uint8_t, 4>;

enum class Paint { Skin, Lip, Brow, Mouth, Tongue, Gum, Teeth, Sclera, Iris, Pupil, Lash, Hidden };

// Plain photographic tones, in Paint's order; what matters to the tracker is the contrast between
// them. Hidden has alpha 0.
constexpr std::array<Rgba, 12> kColours = {{{224, 172, 138, 255},
                                            {178, 86, 86, 255},
                                            {78, 56, 42, 255},
                                            {110, 40, 45, 255},
                                            {170, 80, 85, 255},
                                            {180, 90, 95, 255},
                                            {232, 226, 204, 255},
                                            {236, 232, 226, 255},
                                            {92, 66, 48, 255},
                                            {18, 14, 14, 255},
                                            {40, 30, 26, 255},
                                            {0, 0, 0, 0}}};

Rgba rgba(Paint p) { return kColours[static_cast<size_t>(p)]; }

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

bool has(const std::string& s, const char* word) { return s.find(word) != std::string::npos; }

// A part's paint from its object, group and material names (ICT-FaceKit: M_IrisLeft,
// M_EyeOcclusion, M_GumsTongue, ...). Skin when nothing matches.
Paint part_paint(const PolygonPart& part) {
  const std::string n = lower(part.object + " " + part.group + " " + part.material);
  if (has(n, "occlusion") || has(n, "eyeblend") || has(n, "eye_blend") || has(n, "lacrimal") || has(n, "tear"))
    return Paint::Hidden;
  if (has(n, "iris") || has(n, "cornea")) return Paint::Iris;
  if (has(n, "pupil")) return Paint::Pupil;
  if (has(n, "sclera") || has(n, "eyeball") || has(n, "eye_white")) return Paint::Sclera;
  if (has(n, "lash")) return Paint::Lash;
  if (has(n, "teeth") || has(n, "tooth")) return Paint::Teeth;
  if (has(n, "tongue")) return Paint::Tongue;
  if (has(n, "gum")) return Paint::Gum;
  return Paint::Skin;
}

Paint region_paint(const std::string& region) {
  const std::string n = lower(region);
  if (has(n, "vermillion") || has(n, "vermilion")) return Paint::Lip;
  if (has(n, "eyebrow")) return Paint::Brow;
  if (has(n, "mucosa")) return Paint::Mouth;
  if (has(n, "tongue")) return Paint::Tongue;
  if (has(n, "teeth")) return Paint::Teeth;
  // Not the pupil and conjunctiva regions: on a face without eyeballs (the ARKit face) they reach
  // onto the lids, where an iris colour would read as an open eye.
  return Paint::Skin;
}

// The connected pieces of the triangles whose three corners are all `kind`: per vertex its
// piece's number, -1 for vertices of another kind.
std::vector<int> pieces(const Mesh& mesh, const std::vector<Paint>& paint, Paint kind) {
  std::vector<int> kept;
  for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
    if (paint[static_cast<size_t>(mesh.F(f, 0))] == kind && paint[static_cast<size_t>(mesh.F(f, 1))] == kind &&
        paint[static_cast<size_t>(mesh.F(f, 2))] == kind)
      kept.push_back(static_cast<int>(f));
  const Eigen::MatrixXi F = mesh.F(kept, Eigen::all);
  const Components c = connected_components(vertex_adjacency(F, static_cast<int>(paint.size())));
  std::vector<int> piece(paint.size(), -1);
  for (size_t v = 0; v < paint.size(); ++v)
    if (paint[v] == kind) piece[v] = c.label[static_cast<Eigen::Index>(v)];
  return piece;
}

// Each iris piece is a disc seen from the front (the face looks toward +Z): centred on its
// front-most vertex, as wide as the piece across the view (x, y). The disc is painted over the
// iris and over the sclera in front of it (ICT-FaceKit's sclera is the whole eyeball, its cornea
// included, and hides the iris from an opaque render), with a pupil of `fraction` of its radius.
void paint_irises(const Mesh& mesh, std::vector<Paint>& paint, double fraction) {
  const std::vector<int> piece = pieces(mesh, paint, Paint::Iris);
  const int count = piece.empty() ? 0 : *std::max_element(piece.begin(), piece.end()) + 1;
  std::vector<int> front(static_cast<size_t>(count), -1);
  for (size_t v = 0; v < paint.size(); ++v) {
    if (piece[v] < 0) continue;
    int& f = front[static_cast<size_t>(piece[v])];
    if (f < 0 || mesh.V(static_cast<Eigen::Index>(v), 2) > mesh.V(f, 2)) f = static_cast<int>(v);
  }
  auto across = [&](size_t v, int f) {
    return (mesh.V.row(static_cast<Eigen::Index>(v)).head<2>() - mesh.V.row(f).head<2>()).norm();
  };
  std::vector<double> radius(static_cast<size_t>(count), 0.0);
  for (size_t v = 0; v < paint.size(); ++v)
    if (piece[v] >= 0) {
      const size_t p = static_cast<size_t>(piece[v]);
      radius[p] = std::max(radius[p], across(v, front[p]));
    }
  struct Disc {
    int centre;
    double radius;
  };
  std::vector<Disc> discs;
  for (size_t p = 0; p < radius.size(); ++p)
    if (front[p] >= 0 && radius[p] > 0) discs.push_back({front[p], radius[p]});
  for (size_t v = 0; v < paint.size(); ++v) {
    if (paint[v] != Paint::Iris && paint[v] != Paint::Sclera) continue;
    for (const Disc& d : discs) {
      const double t = across(v, d.centre);
      if (t > d.radius) continue;
      if (paint[v] == Paint::Sclera && mesh.V(static_cast<Eigen::Index>(v), 2) < mesh.V(d.centre, 2) - d.radius) continue;
      paint[v] = t <= fraction * d.radius ? Paint::Pupil : Paint::Iris;
    }
  }
}

// A region's boundary runs midway between feature points, a ragged line on the mesh, not the
// vermilion border or the brow's edge: a few rounds of averaging over mesh edges soften it.
void soften(const Mesh& mesh, VertexColors& c, const std::vector<char>& soft, int rounds) {
  const Eigen::Index n = c.rows();
  for (int r = 0; r < rounds; ++r) {
    Eigen::MatrixXd sum = Eigen::MatrixXd::Zero(n, 3);
    Eigen::VectorXd count = Eigen::VectorXd::Zero(n);
    for (Eigen::Index f = 0; f < mesh.F.rows(); ++f)
      for (int k = 0; k < 3; ++k) {
        const int a = mesh.F(f, k), b = mesh.F(f, (k + 1) % 3);
        if (!soft[static_cast<size_t>(a)] || !soft[static_cast<size_t>(b)]) continue;
        sum.row(a) += c.row(b).head<3>().cast<double>();
        sum.row(b) += c.row(a).head<3>().cast<double>();
        count[a] += 1;
        count[b] += 1;
      }
    for (Eigen::Index v = 0; v < n; ++v)
      if (count[v] > 0)
        for (int k = 0; k < 3; ++k) c(v, k) = static_cast<std::uint8_t>(std::lround(0.5 * c(v, k) + 0.5 * sum(v, k) / count[v]));
  }
}

}  // namespace

const std::string& face_paint_version() {
  static const std::string v = "face-paint-1";
  return v;
}

VertexColors face_paint(const Mesh& mesh, const std::vector<std::string>& names, const std::vector<int>& vertices) {
  const Eigen::Index n = mesh.V.rows();
  if (names.size() != vertices.size())
    throw Error(fmt::format("face paint: {} feature point names for {} vertices", names.size(), vertices.size()));
  for (size_t k = 0; k < vertices.size(); ++k)
    if (vertices[k] < 0 || vertices[k] >= n)
      throw Error(fmt::format("face paint: feature point '{}' is vertex {}, the mesh has {} vertices", names[k], vertices[k], n));
  if (mesh.C.rows() == n && n > 0) return mesh.C;

  Mesh tri = mesh;
  if (tri.F.rows() == 0) triangulate(tri);
  std::vector<Paint> paint(static_cast<size_t>(n), Paint::Skin);
  std::vector<char> soft(static_cast<size_t>(n), 1);  // painted by region, not by a named part

  if (!vertices.empty()) {
    // Regions first; the parts' names, where a mesh has them, are more precise and win.
    std::vector<int> seeds;
    std::vector<std::string> seed_names;
    std::unordered_set<int> used;
    for (size_t k = 0; k < vertices.size(); ++k)
      if (used.insert(vertices[k]).second) {
        seeds.push_back(vertices[k]);
        seed_names.push_back(names[k]);
      }
    PartitionOptions po;
    po.method = PartitionMethod::Geodesic;
    po.progress = false;
    po.measure_recovery = false;
    const Partition part = partition_mesh(tri, seeds, nullptr, po);
    for (Eigen::Index v = 0; v < n; ++v)
      if (part.labels[v] >= 0) paint[static_cast<size_t>(v)] = region_paint(seed_names[static_cast<size_t>(part.labels[v])]);
  }
  if (!tri.poly_part.empty())
    for (int p = 0; p < tri.num_polygons(); ++p) {
      const Paint pp = part_paint(tri.parts[static_cast<size_t>(tri.poly_part[static_cast<size_t>(p)])]);
      if (pp == Paint::Skin) continue;
      for (const int v : tri.polygon(p)) {
        paint[static_cast<size_t>(v)] = pp;
        soft[static_cast<size_t>(v)] = 0;
      }
    }
  // The pupil is about 40% of the iris's width in indoor light (4-5 mm of a 12 mm iris).
  paint_irises(tri, paint, 0.4);

  VertexColors out(n, 4);
  for (Eigen::Index v = 0; v < n; ++v) {
    const Rgba c = rgba(paint[static_cast<size_t>(v)]);
    for (int k = 0; k < 4; ++k) out(v, k) = c[static_cast<size_t>(k)];
  }
  soften(tri, out, soft, 4);
  return out;
}

}  // namespace hanimface
