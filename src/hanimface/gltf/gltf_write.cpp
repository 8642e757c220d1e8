#include "hanimface/gltf/gltf_write.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/gltf/gltf_meshopt_write.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/render/render.hpp"

// The implementation lives in Debian's libtinygltf (gltf_read.cpp says why no macro here).
#include <tiny_gltf.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <unistd.h>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <sstream>

namespace hanimface {

namespace fs = std::filesystem;

GltfLayout parse_gltf_layout(const std::string& name) {
  if (name == "single") return GltfLayout::Single;
  if (name == "segments") return GltfLayout::Segments;
  throw Error(fmt::format("unknown glTF layout '{}' (expected single or segments)", name));
}

namespace {

[[noreturn]] void fail(const std::string& what) { throw Error("export-gltf: " + what); }

tinygltf::Value to_value(const nlohmann::json& j) {
  if (j.is_boolean()) return tinygltf::Value(j.get<bool>());
  if (j.is_number_integer()) return tinygltf::Value(j.get<int>());
  if (j.is_number()) return tinygltf::Value(j.get<double>());
  if (j.is_string()) return tinygltf::Value(j.get<std::string>());
  if (j.is_array()) {
    tinygltf::Value::Array a;
    a.reserve(j.size());
    for (const auto& e : j) a.push_back(to_value(e));
    return tinygltf::Value(std::move(a));
  }
  if (j.is_object()) {
    tinygltf::Value::Object o;
    for (const auto& [k, v] : j.items()) o[k] = to_value(v);
    return tinygltf::Value(std::move(o));
  }
  return tinygltf::Value();
}

/// One level of the region extras: the regions of `loe` present in the labels, their colours and
/// the level's index of every label.
struct Level {
  int loe = 0;
  std::vector<std::string> names;
  std::vector<Rgb> colors;
  std::vector<int> of_label;
};

struct Checked {
  int loe = 0;                   ///< the labels' catalog level, 0 when the names are not catalog regions
  std::vector<Level> levels;     ///< coarsest first; one level (the labels as given) without a catalog level
  std::vector<int> curve_shape;  ///< per curve, its shape
};

void check_mesh(const Mesh& m) {
  const int nv = m.num_vertices();
  if (nv == 0) fail("the mesh has no vertices");
  if (!m.V.allFinite()) fail("the mesh has a NaN or infinite position");
  if (m.num_polygons() == 0) fail("the mesh has no polygons");
  for (int p = 0; p < m.num_polygons(); ++p)
    for (int v : m.polygon(p))
      if (v < 0 || v >= nv) fail(fmt::format("polygon {} has corner {} out of range (the mesh has {} vertices)", p, v, nv));
}

// The levels of the region extras, coarsest first: the catalog ancestors of the labels' regions at
// every level down to theirs, or the labels as given when they are not catalog regions.
void add_levels(const Mesh& m, const RegionLabels& L, Checked& c) {
  const int nv = m.num_vertices();
  Eigen::MatrixXi F = m.F;
  if (F.rows() == 0 && m.num_polygons() > 0) {
    Mesh t = m;
    triangulate(t);
    F = t.F;
  }
  auto add_level = [&](int loe, std::vector<std::string> names, std::vector<int> of_label) {
    Eigen::VectorXi coarse(nv);
    for (int v = 0; v < nv; ++v) coarse[v] = L.labels[v] < 0 ? -1 : of_label[static_cast<size_t>(L.labels[v])];
    Level level{loe, std::move(names), {}, std::move(of_label)};
    level.colors = region_colors(F, coarse, static_cast<int>(level.names.size()));
    c.levels.push_back(std::move(level));
  };
  if (c.loe == 0) {
    std::vector<int> same(L.region_names.size());
    for (size_t r = 0; r < same.size(); ++r) same[r] = static_cast<int>(r);
    add_level(L.loe, L.region_names, same);
  } else {
    for (int loe = 1; loe <= c.loe; ++loe) {
      if (loe == c.loe) {
        std::vector<int> same(L.region_names.size());
        for (size_t r = 0; r < same.size(); ++r) same[r] = static_cast<int>(r);
        add_level(loe, L.region_names, same);
        continue;
      }
      // Ancestors at this level, in catalog order, of the regions present.
      std::set<int> present;
      for (const std::string& n : L.region_names) present.insert(ancestor_at(*find_region(c.loe, n), loe).index);
      std::vector<int> slot(regions_at_loe(loe).size(), -1);
      std::vector<std::string> names;
      for (int idx : present) {
        slot[static_cast<size_t>(idx)] = static_cast<int>(names.size());
        names.push_back(regions_at_loe(loe)[static_cast<size_t>(idx)].name);
      }
      std::vector<int> of_label;
      for (const std::string& n : L.region_names)
        of_label.push_back(slot[static_cast<size_t>(ancestor_at(*find_region(c.loe, n), loe).index)]);
      add_level(loe, std::move(names), std::move(of_label));
    }
  }
}

void check_labels(const ExportFace& face, const GltfExportOptions& o, Checked& c) {
  const Mesh& m = face.mesh;
  const int nv = m.num_vertices();
  const RegionLabels& L = face.labels;
  const bool labelled = L.labels.size() > 0;
  if (!labelled && o.layout == GltfLayout::Segments) fail("the segments layout needs region labels");
  if (!labelled) return;
  if (L.labels.size() != nv) fail(fmt::format("{} region labels for a mesh of {} vertices", L.labels.size(), nv));
  if (L.num_regions() >= kGltfNoRegion)
    fail(fmt::format("{} regions; _REGION holds at most {}", L.num_regions(), kGltfNoRegion - 1));
  for (Eigen::Index v = 0; v < L.labels.size(); ++v)
    if (L.labels[v] < -1 || L.labels[v] >= L.num_regions())
      fail(fmt::format("label {} of vertex {} out of range (there are {} regions; -1 = none)", L.labels[v], v, L.num_regions()));
  // The catalog level: the labels' own, else the finest one that names every region.
  auto all_found = [&](int loe) {
    for (const std::string& n : L.region_names)
      if (!find_region(loe, n)) return false;
    return !L.region_names.empty();
  };
  if (L.loe >= 1 && L.loe <= kMaxLoe && all_found(L.loe)) c.loe = L.loe;
  for (int loe = kMaxLoe; loe >= 1 && c.loe == 0 && L.loe == 0; --loe)
    if (all_found(loe)) c.loe = loe;
  add_levels(m, L, c);
}

void check_points(const ExportFace& face) {
  const int nv = face.mesh.num_vertices();
  if (face.points) {
    const FeaturePoints& P = *face.points;
    if (static_cast<int>(P.vertices.size()) != P.size() || P.positions.rows() != P.size() ||
        (P.size() > 0 && P.positions.cols() != 3))
      fail(fmt::format("feature points disagree in count ({} names, {} vertices, {} positions)", P.size(), P.vertices.size(),
                       P.positions.rows()));
    if (!P.positions.allFinite()) fail("a feature point position is NaN or infinite");
    for (int i = 0; i < P.size(); ++i)
      if (P.vertices[static_cast<size_t>(i)] < 0 || P.vertices[static_cast<size_t>(i)] >= nv)
        fail(fmt::format("feature point '{}' has vertex {} out of range (the mesh has {} vertices)",
                         P.names[static_cast<size_t>(i)], P.vertices[static_cast<size_t>(i)], nv));
  }
}

void check_expressions(const ExportFace& face) {
  const int nv = face.mesh.num_vertices();
  if (face.expressions) {
    const BlendshapeSet& S = *face.expressions;
    if (S.deltas.rows() != S.num_shapes() || S.deltas.cols() != 3 * static_cast<Eigen::Index>(nv))
      fail(fmt::format("expression deltas are {} by {}, expected {} shapes by 3 x {} vertices", S.deltas.rows(), S.deltas.cols(),
                       S.num_shapes(), nv));
    if (!S.deltas.allFinite()) fail("an expression delta is NaN or infinite");
    std::set<std::string> seen;
    for (const std::string& n : S.names) {
      if (n.empty()) fail("an expression has an empty name");
      if (!seen.insert(n).second) fail(fmt::format("expression name '{}' used twice", n));
    }
  }
}

void check_curves(const ExportFace& face, Checked& c) {
  if (face.curves) {
    const WeightCurves& W = *face.curves;
    if (!face.expressions) fail("weight curves given without expressions");
    if (W.W.rows() != static_cast<Eigen::Index>(W.times.size()) || W.W.cols() != static_cast<Eigen::Index>(W.names.size()))
      fail(fmt::format("weight curves are {} by {}, expected {} times by {} names", W.W.rows(), W.W.cols(), W.times.size(),
                       W.names.size()));
    if (W.times.empty()) fail("weight curves without frames");
    if (!W.W.allFinite()) fail("a weight is NaN or infinite");
    for (size_t k = 0; k < W.times.size(); ++k) {
      if (!std::isfinite(W.times[k])) fail(fmt::format("time {} of the weight curves is not finite", k));
      // glTF animation inputs increase strictly.
      if (k > 0 && !(static_cast<float>(W.times[k] - W.times[0]) > static_cast<float>(W.times[k - 1] - W.times[0])))
        fail(fmt::format("weight curve times do not increase at frame {} ({} after {})", k, W.times[k], W.times[k - 1]));
    }
    std::set<std::string> seen;
    for (const std::string& n : W.names) {
      const int s = face.expressions->find(n);
      if (s < 0) fail(fmt::format("weight curve '{}' names no expression", n));
      if (!seen.insert(n).second) fail(fmt::format("weight curve '{}' given twice", n));
      c.curve_shape.push_back(s);
    }
  }
}

void check_poses(const ExportFace& face) {
  if (!face.poses.empty()) {
    if (!face.curves || face.poses.size() != face.curves->times.size())
      fail(fmt::format("{} head poses for {} animation keys", face.poses.size(), face.curves ? face.curves->times.size() : 0));
    for (size_t k = 0; k < face.poses.size(); ++k)
      if (!face.poses[k].rotation.coeffs().allFinite() || !face.poses[k].translation.allFinite())
        fail(fmt::format("head pose {} is not finite", k));
  }
}

Checked check(const ExportFace& face, const GltfExportOptions& o) {
  Checked c;
  check_mesh(face.mesh);
  check_labels(face, o, c);
  check_points(face);
  check_expressions(face);
  check_curves(face, c);
  check_poses(face);
  return c;
}

/// Appends data to the one buffer and describes it.
class Builder {
 public:
  explicit Builder(tinygltf::Model& m) : m_(m) { m_.buffers.resize(1); }

  int view(const void* data, size_t bytes, int target) {
    auto& buf = m_.buffers[0].data;
    while (buf.size() % 4) buf.push_back(0);
    tinygltf::BufferView bv;
    bv.buffer = 0;
    bv.byteOffset = buf.size();
    bv.byteLength = bytes;
    if (target > 0) bv.target = target;
    const auto* p = static_cast<const unsigned char*>(data);
    buf.insert(buf.end(), p, p + bytes);
    m_.bufferViews.push_back(bv);
    return static_cast<int>(m_.bufferViews.size()) - 1;
  }

  int accessor(int view, int component_type, int type, size_t count) {
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = component_type;
    a.type = type;
    a.count = count;
    m_.accessors.push_back(a);
    return static_cast<int>(m_.accessors.size()) - 1;
  }
  tinygltf::Accessor& at(int accessor) { return m_.accessors[static_cast<size_t>(accessor)]; }
  void set_stride(int view, size_t stride) { m_.bufferViews[static_cast<size_t>(view)].byteStride = stride; }

  /// float VEC3 / VEC4 / SCALAR data with exact min and max (the validator checks them).
  int floats(const std::vector<float>& data, int type, int components, bool bounds, int target) {
    const int a = accessor(view(data.data(), data.size() * sizeof(float), target), TINYGLTF_COMPONENT_TYPE_FLOAT, type,
                           data.size() / static_cast<size_t>(components));
    if (bounds) set_bounds(a, data, components);
    return a;
  }
  /// Integer VEC3 data (8 or 16 bits a component) padded to 4 or 8 bytes a vertex, as vertex
  /// attributes must be aligned; with min and max unless normalized (normals need none).
  int ints(const std::vector<int>& data, int bits, bool normalized) {
    const size_t n = data.size() / 3, cs = bits == 8 ? 1 : 2, stride = 4 * cs;
    std::vector<unsigned char> bytes(n * stride, 0);
    for (size_t i = 0; i < data.size(); ++i) {
      unsigned char* q = bytes.data() + (i / 3) * stride + (i % 3) * cs;
      if (cs == 1) *reinterpret_cast<std::int8_t*>(q) = static_cast<std::int8_t>(data[i]);
      else {
        const auto v = static_cast<std::int16_t>(data[i]);
        std::memcpy(q, &v, 2);
      }
    }
    const int view = this->view(bytes.data(), bytes.size(), TINYGLTF_TARGET_ARRAY_BUFFER);
    set_stride(view, stride);
    const int a = accessor(view, cs == 1 ? TINYGLTF_COMPONENT_TYPE_BYTE : TINYGLTF_COMPONENT_TYPE_SHORT, TINYGLTF_TYPE_VEC3, n);
    at(a).normalized = normalized;
    if (!normalized) {
      std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -std::numeric_limits<double>::infinity());
      for (size_t i = 0; i < data.size(); ++i) {
        lo[i % 3] = std::min(lo[i % 3], static_cast<double>(data[i]));
        hi[i % 3] = std::max(hi[i % 3], static_cast<double>(data[i]));
      }
      at(a).minValues = lo;
      at(a).maxValues = hi;
    }
    return a;
  }
  void set_bounds(int a, const std::vector<float>& data, int components) {
    std::vector<double> lo(static_cast<size_t>(components), std::numeric_limits<double>::infinity()),
        hi(static_cast<size_t>(components), -std::numeric_limits<double>::infinity());
    for (size_t i = 0; i < data.size(); ++i) {
      const size_t c = i % static_cast<size_t>(components);
      lo[c] = std::min(lo[c], static_cast<double>(data[i]));
      hi[c] = std::max(hi[c], static_cast<double>(data[i]));
    }
    at(a).minValues = lo;
    at(a).maxValues = hi;
  }

 private:
  tinygltf::Model& m_;
};

/// A morph target's POSITION deltas for one primitive: dense, sparse or empty, whichever holds
/// the entries in the fewest bytes.
int target_accessor(Builder& b, const float* row, double scale, const std::vector<int>& vertices, float min_disp,
                    bool allow_sparse, GltfExportStats& stats) {
  const size_t n = vertices.size();
  // Scaled in double and rounded once; a scale of 1 leaves the floats as they are.
  auto delta = [&](size_t i, int c) { return static_cast<float>(scale * row[3 * static_cast<size_t>(vertices[i]) + c]); };
  std::vector<std::uint32_t> moved;
  for (size_t i = 0; i < n; ++i)
    if (std::abs(delta(i, 0)) > min_disp || std::abs(delta(i, 1)) > min_disp || std::abs(delta(i, 2)) > min_disp)
      moved.push_back(static_cast<std::uint32_t>(i));
  stats.target_entries += static_cast<long long>(moved.size());
  std::vector<float> values;
  values.reserve(3 * moved.size());
  for (std::uint32_t i : moved)
    for (int c = 0; c < 3; ++c) values.push_back(delta(i, c));
  const bool short_indices = n <= 65536;
  const size_t index_bytes = short_indices ? 2 : 4;
  if (moved.empty()) {
    // No bufferView: all zeros.
    const int a = b.accessor(-1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
    b.at(a).minValues = {0, 0, 0};
    b.at(a).maxValues = {0, 0, 0};
    ++stats.empty_targets;
    return a;
  }
  if (!allow_sparse || moved.size() * (12 + index_bytes) >= n * 12) {
    std::vector<float> dense(3 * n, 0.0f);
    for (size_t j = 0; j < moved.size(); ++j)
      for (int c = 0; c < 3; ++c) dense[3 * moved[j] + static_cast<size_t>(c)] = values[3 * j + static_cast<size_t>(c)];
    ++stats.dense_targets;
    return b.floats(dense, TINYGLTF_TYPE_VEC3, 3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  const int a = b.accessor(-1, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
  std::vector<float> bounds = values;
  if (moved.size() < n) bounds.insert(bounds.end(), {0.0f, 0.0f, 0.0f});  // the vertices left at zero
  b.set_bounds(a, bounds, 3);
  tinygltf::Accessor& acc = b.at(a);
  acc.sparse.isSparse = true;
  acc.sparse.count = static_cast<int>(moved.size());
  if (short_indices) {
    std::vector<std::uint16_t> idx(moved.begin(), moved.end());
    acc.sparse.indices.bufferView = b.view(idx.data(), idx.size() * 2, 0);
    acc.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT;
  } else {
    acc.sparse.indices.bufferView = b.view(moved.data(), moved.size() * 4, 0);
    acc.sparse.indices.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
  }
  acc.sparse.indices.byteOffset = 0;
  b.at(a).sparse.values.bufferView = b.view(values.data(), values.size() * sizeof(float), 0);
  b.at(a).sparse.values.byteOffset = 0;
  ++stats.sparse_targets;
  return a;
}

nlohmann::json rgb_json(const std::vector<Rgb>& colors) {
  nlohmann::json out = nlohmann::json::array();
  for (const Rgb& c : colors) out.push_back({c[0], c[1], c[2]});
  return out;
}

/// Per target, the weight range a written weight 0 and 1 stand for: w' = (w - offset) / scale, the
/// deltas times scale and offset times the deltas in the base (offset 0 and scale 1: as given).
struct UnitWeights {
  std::vector<double> offset, scale;
  int rescaled = 0;
};

// A target's range is widened to hold 0 so that -offset / scale, the rest pose's weight, is within
// [0, 1] too: a player without the animation shows the rest, and no importer widens a slider for it.
UnitWeights unit_weights(const ExportFace& face, const Checked& c, int nshapes, bool enabled) {
  UnitWeights u;
  u.offset.assign(static_cast<size_t>(nshapes), 0.0);
  u.scale.assign(static_cast<size_t>(nshapes), 1.0);
  if (!enabled || !face.curves) return u;
  const MatrixXfR& W = face.curves->W;
  for (size_t j = 0; j < c.curve_shape.size(); ++j) {
    const double lo = W.col(static_cast<Eigen::Index>(j)).minCoeff(), hi = W.col(static_cast<Eigen::Index>(j)).maxCoeff();
    if (lo >= 0.0 && hi <= 1.0) continue;
    const size_t s = static_cast<size_t>(c.curve_shape[j]);
    u.offset[s] = std::min(lo, 0.0);
    u.scale[s] = std::max(hi, 0.0) - u.offset[s];
    ++u.rescaled;
  }
  return u;
}

/// The base positions: the rest mesh plus every target's offset times its deltas.
Eigen::MatrixXd base_positions(const ExportFace& face, const UnitWeights& u) {
  Eigen::MatrixXd base = face.mesh.V;
  for (size_t s = 0; s < u.offset.size(); ++s) {
    if (u.offset[s] == 0.0) continue;
    const float* row = face.expressions->deltas.row(static_cast<Eigen::Index>(s)).data();
    for (Eigen::Index v = 0; v < base.rows(); ++v)
      for (int k = 0; k < 3; ++k) base(v, k) += u.offset[s] * row[3 * v + k];
  }
  return base;
}

/// compress: positions and deltas as integers q, position = center + step q (the mesh node's
/// translation and scale), deltas = step q.
struct Quantization {
  int bits = 0;  ///< 0: floats
  double step = 1.0;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double bound = 0.0;  ///< mesh units
  int q(double x) const { return static_cast<int>(std::lround(x / step)); }
};

/// Per target, the largest weight written at any key or as its default (0 without a curve).
std::vector<double> largest_weights(const ExportFace& face, const Checked& c, const UnitWeights& u) {
  std::vector<double> w(u.scale.size(), 0.0);
  for (size_t j = 0; j < c.curve_shape.size(); ++j) {
    const size_t s = static_cast<size_t>(c.curve_shape[j]);
    const double hi = face.curves->W.col(static_cast<Eigen::Index>(j)).cast<double>().maxCoeff();
    w[s] = std::max((hi - u.offset[s]) / u.scale[s], -u.offset[s] / u.scale[s]);
  }
  return w;
}

double largest_component(const float* row, Eigen::Index n, double scale) {
  double m = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) m = std::max(m, std::abs(scale * row[i]));
  return m;
}

// The grid's half width R: the base's half extent, or a larger delta. Targets mapped into [0, 1]
// are then scaled to fill it (their weights shrink as much), so that the grid's fixed step is a
// small part of each of them and not of the largest one alone.
double fill_grid(const ExportFace& face, const Eigen::MatrixXd& base, UnitWeights& u, Eigen::Vector3d& center) {
  const Eigen::Vector3d lo = base.colwise().minCoeff(), hi = base.colwise().maxCoeff();
  center = 0.5 * (lo + hi);
  double R = 0.5 * (hi - lo).maxCoeff();
  const Eigen::Index n = face.expressions ? face.expressions->deltas.cols() : 0;
  std::vector<double> largest(u.scale.size());
  for (size_t s = 0; s < u.scale.size(); ++s) {
    largest[s] = largest_component(face.expressions->deltas.row(static_cast<Eigen::Index>(s)).data(), n, u.scale[s]);
    R = std::max(R, largest[s]);
  }
  if (!(R > 0)) R = 1.0;
  for (size_t s = 0; s < u.scale.size(); ++s)
    if ((u.offset[s] != 0.0 || u.scale[s] != 1.0) && largest[s] > 0) u.scale[s] *= R / largest[s];
  return R;
}

// The error bound of a grid: per vertex the base's rounding plus each target's rounding times its
// largest weight, the largest over the vertices.
double grid_bound(const ExportFace& face, const Eigen::MatrixXd& base, const UnitWeights& u, const std::vector<double>& wmax,
                  const Quantization& q) {
  const Eigen::Index nv = base.rows();
  Eigen::VectorXd e(nv);
  for (Eigen::Index v = 0; v < nv; ++v) {
    Eigen::Vector3d d;
    for (int k = 0; k < 3; ++k) d[k] = q.center[k] + q.step * q.q(base(v, k) - q.center[k]) - base(v, k);
    e[v] = d.norm();
  }
  for (size_t s = 0; s < wmax.size(); ++s) {
    if (wmax[s] == 0.0) continue;
    const float* row = face.expressions->deltas.row(static_cast<Eigen::Index>(s)).data();
    for (Eigen::Index v = 0; v < nv; ++v) {
      Eigen::Vector3d d;
      for (int k = 0; k < 3; ++k) {
        const double x = u.scale[s] * row[3 * v + k];
        d[k] = q.step * q.q(x) - x;
      }
      e[v] += wmax[s] * d.norm();
    }
  }
  return e.maxCoeff();
}

/// The fewest bits (8 or 16) whose grid meets the budget; Error when 16 do not.
Quantization choose_grid(const ExportFace& face, const Checked& c, const Eigen::MatrixXd& base, UnitWeights& u, double budget) {
  if (!(budget > 0) || !std::isfinite(budget)) fail(fmt::format("the error budget {} is not a positive fraction", budget));
  Quantization q;
  const double R = fill_grid(face, base, u, q.center);
  const std::vector<double> wmax = largest_weights(face, c, u);
  const double diag = bounding_box(face.mesh.V).diagonal();
  for (int bits : {8, 16}) {
    q.bits = bits;
    q.step = R / ((1 << (bits - 1)) - 1);
    q.bound = grid_bound(face, base, u, wmax, q);
    if (q.bound <= budget * diag) return q;
  }
  fail(fmt::format("compressed, 16-bit positions and deltas err by up to {:.3g} of the diagonal, more than the budget {:.3g}",
                   q.bound / diag, budget));
}

// The pieces: one with every vertex, or one per region.
std::vector<LabelPiece> export_pieces(const ExportFace& face, const GltfExportOptions& o) {
  const Mesh& m = face.mesh;
  const int nv = m.num_vertices();
  std::vector<LabelPiece> pieces;
  if (o.layout == GltfLayout::Segments) {
    // A region whose polygons all went to its neighbours draws nothing (glTF has no empty
    // primitives); its vertices are in those neighbours' primitives.
    for (LabelPiece& p : split_by_labels(m, face.labels.labels, face.labels.num_regions()))
      if (!p.polygons.empty()) pieces.push_back(std::move(p));
  } else {
    LabelPiece all;
    all.vertices.resize(static_cast<size_t>(nv));
    for (int v = 0; v < nv; ++v) all.vertices[static_cast<size_t>(v)] = v;
    all.owned = nv;
    all.polygons.resize(static_cast<size_t>(m.num_polygons()));
    for (int p = 0; p < m.num_polygons(); ++p) all.polygons[static_cast<size_t>(p)] = p;
    pieces.push_back(std::move(all));
  }
  return pieces;
}

tinygltf::Material skin_material() {
  tinygltf::Material mat;
  mat.name = "skin";
  mat.pbrMetallicRoughness.baseColorFactor = {0.8, 0.62, 0.52, 1.0};
  mat.pbrMetallicRoughness.metallicFactor = 0.0;
  mat.pbrMetallicRoughness.roughnessFactor = 0.7;
  mat.doubleSided = true;  // faces are open surfaces, seen from inside through the mouth
  return mat;
}

Eigen::MatrixXd rest_normals(const Mesh& m) {
  Eigen::MatrixXi F = m.F;
  if (F.rows() == 0) {
    Mesh t = m;
    triangulate(t);
    F = t.F;
  }
  return vertex_normals(m.V, F);
}

// The primitive of one piece: its vertex attributes, triangles and morph targets. `local` maps
// vertices to the piece's (-1 elsewhere, as it is left).
// POSITION (floats, or the grid's integers) and NORMAL (floats, or normalized bytes) of a piece.
void positions_and_normals(Builder& b, tinygltf::Primitive& prim, const std::vector<int>& vertices, const Eigen::MatrixXd& base,
                           const Eigen::MatrixXd& N, bool normals, const Quantization& q) {
  const size_t n = vertices.size();
  if (q.bits) {
    std::vector<int> pos(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) pos[3 * i + static_cast<size_t>(k)] = q.q(base(vertices[i], k) - q.center[k]);
    prim.attributes["POSITION"] = b.ints(pos, q.bits, false);
  } else {
    std::vector<float> pos(3 * n);
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) pos[3 * i + static_cast<size_t>(k)] = static_cast<float>(base(vertices[i], k));
    prim.attributes["POSITION"] = b.floats(pos, TINYGLTF_TYPE_VEC3, 3, true, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
  if (!normals) return;
  std::vector<float> nrm(3 * n);
  for (size_t i = 0; i < n; ++i) {
    Eigen::Vector3d v = N.row(vertices[i]).transpose();
    if (!(v.squaredNorm() > 0.5)) v = Eigen::Vector3d::UnitZ();
    v.normalize();
    for (int k = 0; k < 3; ++k) nrm[3 * i + static_cast<size_t>(k)] = static_cast<float>(v[k]);
  }
  if (q.bits) {
    std::vector<int> bytes(nrm.size());
    for (size_t i = 0; i < nrm.size(); ++i) bytes[i] = static_cast<int>(std::lround(127.0f * nrm[i]));
    prim.attributes["NORMAL"] = b.ints(bytes, 8, true);
  } else {
    prim.attributes["NORMAL"] = b.floats(nrm, TINYGLTF_TYPE_VEC3, 3, false, TINYGLTF_TARGET_ARRAY_BUFFER);
  }
}

/// compress: a morph target's deltas on the grid, dense (meshopt packs the zeros; an accessor
/// without data when it moves nothing).
int grid_target(Builder& b, const float* row, double scale, const std::vector<int>& vertices, const Quantization& q,
                GltfExportStats& stats) {
  std::vector<int> d(3 * vertices.size());
  long long moved = 0;
  for (size_t i = 0; i < vertices.size(); ++i) {
    bool any = false;
    for (int k = 0; k < 3; ++k) {
      const int x = q.q(scale * row[3 * static_cast<size_t>(vertices[i]) + k]);
      d[3 * i + static_cast<size_t>(k)] = x;
      any |= x != 0;
    }
    moved += any;
  }
  stats.target_entries += moved;
  if (moved == 0) {
    const int a = b.accessor(-1, q.bits == 8 ? TINYGLTF_COMPONENT_TYPE_BYTE : TINYGLTF_COMPONENT_TYPE_SHORT, TINYGLTF_TYPE_VEC3,
                             vertices.size());
    b.at(a).minValues = {0, 0, 0};
    b.at(a).maxValues = {0, 0, 0};
    ++stats.empty_targets;
    return a;
  }
  ++stats.dense_targets;
  return b.ints(d, q.bits, false);
}

tinygltf::Primitive primitive(Builder& b, const ExportFace& face, const GltfExportOptions& o, const LabelPiece& piece,
                              const Eigen::MatrixXd& base, const Eigen::MatrixXd& N, const UnitWeights& u, const Quantization& q,
                              std::vector<int>& local, GltfExportStats& stats) {
  const Mesh& m = face.mesh;
  const int nv = m.num_vertices();
  const bool labelled = face.labels.labels.size() > 0;
  const int nshapes = face.expressions ? face.expressions->num_shapes() : 0;
  const bool colors = m.C.rows() == nv;
  const size_t n = piece.vertices.size();
  for (size_t i = 0; i < n; ++i) local[static_cast<size_t>(piece.vertices[i])] = static_cast<int>(i);
  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.material = 0;
  positions_and_normals(b, prim, piece.vertices, base, N, o.normals, q);
  if (colors) {
    std::vector<std::uint8_t> rgba(4 * n);
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < 4; ++k) rgba[4 * i + static_cast<size_t>(k)] = m.C(piece.vertices[i], k);
    const int a = b.accessor(b.view(rgba.data(), rgba.size(), TINYGLTF_TARGET_ARRAY_BUFFER),
                             TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE, TINYGLTF_TYPE_VEC4, n);
    b.at(a).normalized = true;
    prim.attributes["COLOR_0"] = a;
  }
  if (labelled) {
    // Vertex attributes are aligned to 4 bytes: one unsigned short and two bytes of padding each.
    std::vector<std::uint16_t> reg(2 * n, 0);
    for (size_t i = 0; i < n; ++i) {
      const int l = face.labels.labels[piece.vertices[i]];
      reg[2 * i] = l < 0 ? kGltfNoRegion : static_cast<std::uint16_t>(l);
    }
    const int view = b.view(reg.data(), reg.size() * 2, TINYGLTF_TARGET_ARRAY_BUFFER);
    b.set_stride(view, 4);
    prim.attributes["_REGION"] = b.accessor(view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, n);
    nlohmann::json pe = {{"region", piece.label >= 0 ? nlohmann::json(face.labels.region_names[static_cast<size_t>(piece.label)])
                                                     : nlohmann::json(nullptr)},
                         {"owned_vertices", piece.owned}};
    if (o.layout == GltfLayout::Segments) prim.extras = to_value(pe);
  }
  // Triangles: polygons fanned from their first corner, as triangulate() does.
  std::vector<std::uint32_t> idx;
  for (int p : piece.polygons) {
    const auto poly = m.polygon(p);
    for (size_t k = 1; k + 1 < poly.size(); ++k)
      for (int v : {poly[0], poly[k], poly[k + 1]}) idx.push_back(static_cast<std::uint32_t>(local[static_cast<size_t>(v)]));
  }
  if (n <= 65535) {
    std::vector<std::uint16_t> i16(idx.begin(), idx.end());
    prim.indices = b.accessor(b.view(i16.data(), i16.size() * 2, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT, TINYGLTF_TYPE_SCALAR, i16.size());
  } else {
    prim.indices = b.accessor(b.view(idx.data(), idx.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                              TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, idx.size());
  }
  for (int s = 0; s < nshapes; ++s) {
    const float* row = face.expressions->deltas.row(s).data();
    const double scale = u.scale[static_cast<size_t>(s)];
    prim.targets.push_back(
        {{"POSITION", q.bits ? grid_target(b, row, scale, piece.vertices, q, stats)
                             : target_accessor(b, row, scale, piece.vertices, o.min_displacement, o.sparse, stats)}});
  }
  for (int v : piece.vertices) local[static_cast<size_t>(v)] = -1;
  stats.vertices += static_cast<int>(n);
  stats.triangles += static_cast<int>(idx.size() / 3);
  ++stats.primitives;
  return prim;
}

// Mesh extras: the target names (the convention three.js, Blender and Babylon.js read) and ours.
void set_mesh_extras(tinygltf::Mesh& gm, const ExportFace& face, const Checked& c, const UnitWeights& u, int nshapes) {
  const bool labelled = face.labels.labels.size() > 0;
  nlohmann::json extras = nlohmann::json::object();
  if (nshapes > 0) {
    extras["targetNames"] = face.expressions->names;
    // The rest pose (0 written as 0, not -0, for targets as given); a float, as a player reads it.
    for (size_t s = 0; s < static_cast<size_t>(nshapes); ++s)
      gm.weights.push_back(u.offset[s] == 0.0 ? 0.0 : static_cast<float>(-u.offset[s] / u.scale[s]));
  }
  if (labelled) {
    nlohmann::json h = {{"format", "hanimface-gltf"},
                        {"version", 1},
                        {"loe", c.loe},
                        {"catalog_version", kCatalogVersion},
                        {"no_region", kGltfNoRegion},
                        {"regions", face.labels.region_names}};
    if (!face.labels.method.empty()) h["method"] = face.labels.method;
    nlohmann::json levels = nlohmann::json::array();
    for (const Level& l : c.levels)
      levels.push_back({{"loe", l.loe}, {"regions", l.names}, {"colors", rgb_json(l.colors)}, {"of_region", l.of_label}});
    h["levels"] = levels;
    extras["hanimface"] = h;
  }
  if (!extras.empty()) gm.extras = to_value(extras);
}

// The mesh's node, with the feature points as its children. On a grid the mesh gets a child node
// of its own that scales the grid back (returned: the node the weights animate), so that neither
// the head pose channels nor the feature points meet that scale.
int add_nodes(tinygltf::Model& model, const ExportFace& face, const GltfExportOptions& o, const Quantization& q) {
  tinygltf::Node root;
  root.name = o.name;
  int mesh_node = 0;
  if (q.bits) {
    tinygltf::Node grid;
    grid.name = o.name + "_mesh";
    grid.mesh = 0;
    grid.translation = {q.center[0], q.center[1], q.center[2]};
    grid.scale = {q.step, q.step, q.step};
    root.children.push_back(1);
    model.nodes.push_back(root);
    model.nodes.push_back(grid);
    mesh_node = 1;
  } else {
    root.mesh = 0;
    model.nodes.push_back(root);
  }
  if (face.points) {
    const FeaturePoints& P = *face.points;
    for (int i = 0; i < P.size(); ++i) {
      tinygltf::Node n;
      n.name = P.names[static_cast<size_t>(i)];
      // Rounded to float one component at a time: in a braced list, GCC 12.2's SLP vectorizer at -O3
      // dropped the rounding of two of the three once this code had a function of its own.
      for (int k = 0; k < 3; ++k) n.translation.push_back(static_cast<double>(static_cast<float>(P.positions(i, k))));
      n.extras = to_value({{"feature_point", true}, {"vertex", P.vertices[static_cast<size_t>(i)]}});
      model.nodes[0].children.push_back(static_cast<int>(model.nodes.size()));
      model.nodes.push_back(std::move(n));
    }
  }
  return mesh_node;
}

void add_animation(tinygltf::Model& model, Builder& b, const ExportFace& face, const Checked& c, const UnitWeights& u,
                   int nshapes, int mesh_node, GltfExportStats& stats) {
  const WeightCurves& W = *face.curves;
  const size_t keys = W.times.size();
  std::vector<float> times(keys), weights(keys * static_cast<size_t>(nshapes), 0.0f);
  for (size_t k = 0; k < keys; ++k) times[k] = static_cast<float>(W.times[k] - W.times[0]);
  for (size_t j = 0; j < c.curve_shape.size(); ++j) {
    const size_t s = static_cast<size_t>(c.curve_shape[j]);
    const bool as_given = u.offset[s] == 0.0 && u.scale[s] == 1.0;
    for (size_t k = 0; k < keys; ++k) {
      const float w = W.W(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(j));
      // The ends map to exactly 0 and 1; clamped against rounding in between.
      weights[k * static_cast<size_t>(nshapes) + s] =
          as_given ? w : std::clamp(static_cast<float>((w - u.offset[s]) / u.scale[s]), 0.0f, 1.0f);
    }
  }
  tinygltf::Animation anim;
  anim.name = "expressions";
  const int input = b.floats(times, TINYGLTF_TYPE_SCALAR, 1, true, 0);
  auto channel = [&](int output, const char* path, int node) {
    tinygltf::AnimationSampler s;
    s.input = input;
    s.output = output;
    s.interpolation = "LINEAR";
    anim.samplers.push_back(s);
    tinygltf::AnimationChannel ch;
    ch.sampler = static_cast<int>(anim.samplers.size()) - 1;
    ch.target_node = node;
    ch.target_path = path;
    anim.channels.push_back(ch);
  };
  if (nshapes > 0) channel(b.floats(weights, TINYGLTF_TYPE_SCALAR, 1, false, 0), "weights", mesh_node);
  if (!face.poses.empty()) {
    std::vector<float> rot, tr;
    Eigen::Quaterniond prev = Eigen::Quaterniond::Identity();
    for (const RigidPose& p : face.poses) {
      Eigen::Quaterniond q = p.rotation.normalized();
      if (q.dot(prev) < 0) q.coeffs() *= -1.0;  // the shorter arc between keys
      prev = q;
      for (double x : {q.x(), q.y(), q.z(), q.w()}) rot.push_back(static_cast<float>(x));
      for (int k = 0; k < 3; ++k) tr.push_back(static_cast<float>(p.translation[k]));
    }
    channel(b.floats(rot, TINYGLTF_TYPE_VEC4, 4, false, 0), "rotation", 0);
    channel(b.floats(tr, TINYGLTF_TYPE_VEC3, 3, false, 0), "translation", 0);
  }
  stats.keys = static_cast<int>(keys);
  model.animations.push_back(std::move(anim));
}

tinygltf::Model build(const ExportFace& face, const GltfExportOptions& o, const Checked& c, GltfExportStats& stats) {
  const Mesh& m = face.mesh;
  const int nv = m.num_vertices();
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = o.generator;
  Builder b(model);

  const std::vector<LabelPiece> pieces = export_pieces(face, o);
  model.materials.push_back(skin_material());
  const Eigen::MatrixXd N = o.normals ? rest_normals(m) : Eigen::MatrixXd();
  const int nshapes = face.expressions ? face.expressions->num_shapes() : 0;

  tinygltf::Mesh gm;
  gm.name = o.name;
  UnitWeights u = unit_weights(face, c, nshapes, o.unit_weights);
  const Eigen::MatrixXd base = u.rescaled > 0 ? base_positions(face, u) : m.V;
  Quantization q;
  if (o.compress) {
    q = choose_grid(face, c, base, u, o.error_budget);
    stats.position_bits = q.bits;
    stats.max_error = q.bound / bounding_box(m.V).diagonal();
    for (const char* e : {"KHR_mesh_quantization"}) {
      model.extensionsUsed.push_back(e);
      model.extensionsRequired.push_back(e);
    }
  }
  std::vector<int> local(static_cast<size_t>(nv), -1);
  for (const LabelPiece& piece : pieces) gm.primitives.push_back(primitive(b, face, o, piece, base, N, u, q, local, stats));
  stats.targets = nshapes;
  stats.rescaled_targets = u.rescaled;
  set_mesh_extras(gm, face, c, u, nshapes);
  model.meshes.push_back(std::move(gm));

  const int mesh_node = add_nodes(model, face, o, q);
  stats.nodes = static_cast<int>(model.nodes.size());
  tinygltf::Scene scene;
  scene.name = o.name;
  scene.nodes = {0};
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  if (face.curves) add_animation(model, b, face, c, u, nshapes, mesh_node, stats);
  model.buffers[0].name = "data";
  return model;
}

}  // namespace

GltfExportStats export_gltf(const fs::path& path, const ExportFace& face, const GltfExportOptions& options) {
  const std::string ext = lower_extension(path);
  if (ext != ".glb" && ext != ".gltf") fail(fmt::format("{}: expected a .glb or .gltf file name", path.string()));
  const Checked checked = check(face, options);
  GltfExportStats stats;
  tinygltf::Model model = build(face, options, checked, stats);
  if (options.compress) {
    const detail::MeshoptPatch patch = detail::meshopt_compress(model);
    std::ostringstream os;
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToStream(&model, os, /*prettyPrint=*/options.pretty && ext != ".glb",
                                       /*writeBinary=*/ext == ".glb"))
      throw IoError(fmt::format("{}: tinygltf could not write the file", path.string()));
    const std::string bytes = detail::apply_meshopt_patch(os.str(), ext == ".glb", patch);
    write_file_atomic(path, [&](std::ostream& out) { out.write(bytes.data(), static_cast<std::streamsize>(bytes.size())); });
    stats.bytes = bytes.size();
    return stats;
  }

  // tinygltf writes to a file name: write a temporary beside the target, then rename it.
  static std::atomic<unsigned> counter{0};
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (fs::is_directory(path, ec)) throw IoError(fmt::format("{}: is a folder, cannot write a file there", path.string()));
  const fs::path tmp = parent / fmt::format(".{}.tmp{}.{}{}", path.stem().string(), ::getpid(), counter++, ext);
  tinygltf::TinyGLTF writer;
  const bool glb = ext == ".glb";
  const bool ok = writer.WriteGltfSceneToFile(&model, tmp.string(), /*embedImages=*/true, /*embedBuffers=*/true,
                                              /*prettyPrint=*/options.pretty && !glb, /*writeBinary=*/glb);
  if (!ok) {
    fs::remove(tmp, ec);
    throw IoError(fmt::format("{}: tinygltf could not write the file", path.string()));
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw IoError(fmt::format("{}: cannot rename the written file into place", path.string()));
  }
  stats.bytes = static_cast<size_t>(fs::file_size(path));
  return stats;
}

}  // namespace hanimface
