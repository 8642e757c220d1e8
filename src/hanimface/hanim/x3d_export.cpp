#include "hanimface/hanim/x3d_export.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>
#include <pugixml.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>
#include <set>
#include <sstream>
#include <unordered_map>

namespace hanimface {

namespace fs = std::filesystem;

X3dLayout parse_x3d_layout(const std::string& name) {
  if (name == "segments") return X3dLayout::Segments;
  if (name == "skin") return X3dLayout::Skin;
  throw Error(fmt::format("unknown X3D layout '{}' (expected segments or skin)", name));
}

namespace {

// Shortest text that reads back as the same float: std::to_chars without a precision.
void put(std::string& s, float x) {
  if (x == 0.0f) x = 0.0f;  // no "-0"
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  if (!s.empty()) s += ' ';
  s.append(buf, r.ptr);
}
void put(std::string& s, double x) {
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  if (!s.empty()) s += ' ';
  s.append(buf, r.ptr);
}
void put(std::string& s, int x) {
  char buf[16];
  const auto r = std::to_chars(buf, buf + sizeof buf, x);
  if (!s.empty()) s += ' ';
  s.append(buf, r.ptr);
}
std::string num(double x) {
  std::string s;
  put(s, x);
  return s;
}
std::string vec3(const Eigen::Vector3d& v) {
  std::string s;
  for (int c = 0; c < 3; ++c) put(s, static_cast<float>(v[c]));
  return s;
}

// MFString value: each string in double quotes, quotes and backslashes escaped.
std::string mfstring(const std::vector<std::string>& items) {
  std::string s;
  for (const std::string& item : items) {
    if (!s.empty()) s += ' ';
    s += '"';
    for (char c : item) {
      if (c == '"' || c == '\\') s += '\\';
      s += c;
    }
    s += '"';
  }
  return s;
}

// DEF values are xs:ID: an NCName (letters, digits, '_', '-', '.', not starting with a digit,
// '-' or '.').
std::string ncname(const std::string& name) {
  std::string out;
  for (char c : name) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.';
    out += ok ? c : '_';
  }
  if (out.empty() || std::isdigit(static_cast<unsigned char>(out[0])) || out[0] == '-' || out[0] == '.') out = "_" + out;
  return out;
}

class Defs {
 public:
  std::string make(const std::string& wanted) {
    std::string base = ncname(wanted), name = base;
    for (int k = 2; !used_.insert(name).second; ++k) name = fmt::format("{}_{}", base, k);
    return name;
  }

 private:
  std::set<std::string> used_;
};

const char* kFaceJoints[] = {"temporomandibular", "l_eyeball_joint", "r_eyeball_joint"};

// The skeleton joint a region's geometry hangs from: by the H-Anim feature of its LOE 1 ancestor.
std::string joint_of(const Region* region) {
  if (!region) return "skullbase";
  const std::string& f = ancestor_at(*region, 1).hanim_feature;
  if (f == "jaw" || f == "temporomandibular") return "temporomandibular";
  if (f.rfind("l_eyeball", 0) == 0) return "l_eyeball_joint";
  if (f.rfind("r_eyeball", 0) == 0) return "r_eyeball_joint";
  return "skullbase";
}

pugi::xml_node add(pugi::xml_node parent, const char* type) { return parent.append_child(type); }
void attr(pugi::xml_node n, const char* name, const std::string& value) { n.append_attribute(name).set_value(value.c_str()); }

pugi::xml_node metadata_set(pugi::xml_node parent) {
  pugi::xml_node m = add(parent, "MetadataSet");
  attr(m, "containerField", "metadata");
  attr(m, "name", "hanimface");
  return m;
}
void meta_ints(pugi::xml_node set, const char* name, const std::string& values) {
  pugi::xml_node m = add(set, "MetadataInteger");
  attr(m, "containerField", "value");
  attr(m, "name", name);
  attr(m, "value", values);
}
void meta_strings(pugi::xml_node set, const char* name, const std::vector<std::string>& values) {
  pugi::xml_node m = add(set, "MetadataString");
  attr(m, "containerField", "value");
  attr(m, "name", name);
  attr(m, "value", mfstring(values));
}

struct Checked {
  int loe = 0;
  std::vector<const Region*> regions;  // per label index
  std::vector<const Region*> point_regions;
  std::vector<int> curve_shape;  // per curve, its shape
};

Checked check(const ExportFace& face) {
  Checked c;
  const Mesh& m = face.mesh;
  const int nv = m.num_vertices();
  if (nv == 0) throw Error("export-x3d: the mesh has no vertices");
  if (!m.V.allFinite()) throw Error("export-x3d: the mesh has a NaN or infinite position");
  for (int p = 0; p < m.num_polygons(); ++p)
    for (int v : m.polygon(p))
      if (v < 0 || v >= nv)
        throw Error(fmt::format("export-x3d: polygon {} has corner {} out of range (the mesh has {} vertices)", p, v, nv));
  const RegionLabels& L = face.labels;
  if (L.labels.size() != nv)
    throw Error(fmt::format("export-x3d: {} region labels for a mesh of {} vertices", L.labels.size(), nv));
  for (Eigen::Index v = 0; v < L.labels.size(); ++v)
    if (L.labels[v] < -1 || L.labels[v] >= L.num_regions())
      throw Error(fmt::format("export-x3d: label {} of vertex {} out of range (there are {} regions; -1 = none)", L.labels[v], v,
                              L.num_regions()));
  if (L.loe < 0 || L.loe > kMaxLoe) throw Error(fmt::format("export-x3d: labels LOE {} is not 1, 2 or 3", L.loe));
  auto all_found = [&](int loe) {
    for (const std::string& n : L.region_names)
      if (!find_region(loe, n)) return false;
    return true;
  };
  c.loe = L.loe;
  if (c.loe == 0)
    for (int loe = kMaxLoe; loe >= 1 && c.loe == 0; --loe)
      if (all_found(loe)) c.loe = loe;
  if (c.loe == 0) c.loe = kMaxLoe;  // reported per name below
  for (size_t r = 0; r < L.region_names.size(); ++r) {
    const Region* region = find_region(c.loe, L.region_names[r]);
    if (!region)
      throw Error(
          fmt::format("export-x3d: region '{}' (label {}) is not a region of the LOE {} catalog "
                      "(docs/regions.md)",
                      L.region_names[r], r, c.loe));
    c.regions.push_back(region);
  }
  if (face.points) {
    const FeaturePoints& P = *face.points;
    if (static_cast<int>(P.vertices.size()) != P.size() || P.positions.rows() != P.size() ||
        (P.size() > 0 && P.positions.cols() != 3))
      throw Error(fmt::format("export-x3d: feature points disagree in count ({} names, {} vertices, {} positions)", P.size(),
                              P.vertices.size(), P.positions.rows()));
    if (!P.positions.allFinite()) throw Error("export-x3d: a feature point position is NaN or infinite");
    for (int i = 0; i < P.size(); ++i) {
      if (P.vertices[static_cast<size_t>(i)] < 0 || P.vertices[static_cast<size_t>(i)] >= nv)
        throw Error(fmt::format("export-x3d: feature point '{}' has vertex {} out of range (the mesh has {} vertices)",
                                P.names[static_cast<size_t>(i)], P.vertices[static_cast<size_t>(i)], nv));
      const Region* region = nullptr;
      for (int loe : {P.loe, c.loe, 1, 2, 3})
        if (loe >= 1 && loe <= kMaxLoe && !region) region = find_region(loe, P.names[static_cast<size_t>(i)]);
      if (!region)
        throw Error(
            fmt::format("export-x3d: feature point '{}' is not named after a catalog region", P.names[static_cast<size_t>(i)]));
      c.point_regions.push_back(region);
    }
  }
  if (const int k = first_moving_pose(face.poses, bounding_box(m.V).diagonal()); k >= 0)
    throw Error(
        fmt::format("export-x3d: the tracks carry head motion (frame {}), which displacers cannot express; export tracks "
                    "without it",
                    k));
  if (face.expressions) {
    const BlendshapeSet& S = *face.expressions;
    if (S.deltas.rows() != S.num_shapes() || S.deltas.cols() != 3 * static_cast<Eigen::Index>(nv))
      throw Error(fmt::format("export-x3d: expression deltas are {} by {}, expected {} shapes by 3 x {} vertices",
                              S.deltas.rows(), S.deltas.cols(), S.num_shapes(), nv));
    if (!S.deltas.allFinite()) throw Error("export-x3d: an expression delta is NaN or infinite");
    std::set<std::string> seen;
    for (const std::string& n : S.names) {
      if (n.empty()) throw Error("export-x3d: an expression has an empty name");
      if (!seen.insert(n).second) throw Error(fmt::format("export-x3d: expression name '{}' used twice", n));
    }
  }
  if (face.curves) {
    const WeightCurves& W = *face.curves;
    if (!face.expressions) throw Error("export-x3d: weight curves given without expressions");
    if (W.W.rows() != static_cast<Eigen::Index>(W.times.size()) || W.W.cols() != static_cast<Eigen::Index>(W.names.size()))
      throw Error(fmt::format("export-x3d: weight curves are {} by {}, expected {} times by {} names", W.W.rows(), W.W.cols(),
                              W.times.size(), W.names.size()));
    if (W.times.empty()) throw Error("export-x3d: weight curves without frames");
    if (!W.W.allFinite()) throw Error("export-x3d: a weight is NaN or infinite");
    for (size_t k = 0; k < W.times.size(); ++k) {
      if (!std::isfinite(W.times[k])) throw Error(fmt::format("export-x3d: time {} of the weight curves is not finite", k));
      if (k > 0 && W.times[k] < W.times[k - 1])
        throw Error(
            fmt::format("export-x3d: weight curve times decrease at frame {} ({} after {})", k, W.times[k], W.times[k - 1]));
    }
    std::set<std::string> seen;
    for (const std::string& n : W.names) {
      const int s = face.expressions->find(n);
      if (s < 0) throw Error(fmt::format("export-x3d: weight curve '{}' names no expression", n));
      if (!seen.insert(n).second) throw Error(fmt::format("export-x3d: weight curve '{}' given twice", n));
      c.curve_shape.push_back(s);
    }
  }
  return c;
}

class Writer {
 public:
  Writer(const ExportFace& face, const X3dExportOptions& options, const Checked& checked)
      : face_(face), o_(options), c_(checked), nv_(face.mesh.num_vertices()) {}
  std::string run(X3dExportStats& stats);

 private:
  struct Segment {
    int label = -1;  // -1: the unlabelled vertices
    std::string name, def, coord_def;
    std::vector<int> points;  // original vertex per local point; owned vertices first
    int owned = 0;
    std::vector<int> polygons;  // original polygon indices
    pugi::xml_node node;
  };
  void build_segments();
  pugi::xml_node write_joint(pugi::xml_node parent, const std::string& name, const Eigen::Vector3d& center, bool root);
  void write_geometry(pugi::xml_node shape_parent, const std::vector<int>& points, const std::vector<int>& polygons,
                      const std::vector<int>& local, const std::string& coord_def, bool skin);
  void write_site(pugi::xml_node parent, int i);
  pugi::xml_node write_displacer(pugi::xml_node parent, const std::string& owner, int shape,
                                 const std::vector<std::pair<int, int>>& entries);  // (local index, vertex)
  pugi::xml_node write_head(pugi::xml_document& doc, bool skin);
  void write_viewpoint(pugi::xml_node scene, const BoundingBox& box, const Eigen::Vector3d& mid);
  pugi::xml_node write_humanoid(pugi::xml_node scene, bool skin);
  struct Skeleton {
    pugi::xml_node skullbase;
    std::map<std::string, pugi::xml_node> joint_node;  // by joint name
  };
  Skeleton write_skeleton(pugi::xml_node humanoid, const BoundingBox& box, const Eigen::Vector3d& mid, bool skin);
  void write_humanoid_meta(pugi::xml_node humanoid, bool skin);
  void write_segments(const std::map<std::string, pugi::xml_node>& joint_node, int np, int nshapes);
  std::vector<std::vector<int>> sites_per_segment(int np) const;
  void write_segment_displacers(int nshapes);
  void write_skull(pugi::xml_node skullbase, int np, int nshapes);
  void write_references(pugi::xml_node humanoid, bool skin);
  void write_animation(pugi::xml_node scene);

  const ExportFace& face_;
  const X3dExportOptions& o_;
  const Checked& c_;
  int nv_;
  Defs defs_;
  std::vector<Segment> segments_;
  std::vector<std::string> joint_defs_, segment_defs_, site_defs_;
  std::vector<std::vector<std::string>> shape_displacers_;  // per shape, displacer DEFs
  X3dExportStats stats_;
};

void Writer::build_segments() {
  for (LabelPiece& piece : split_by_labels(face_.mesh, face_.labels.labels, face_.labels.num_regions())) {
    Segment seg;
    seg.label = piece.label;
    seg.name = piece.label >= 0 ? c_.regions[static_cast<size_t>(piece.label)]->hanim_name : std::string("unlabelled");
    seg.points = std::move(piece.vertices);
    seg.owned = piece.owned;
    seg.polygons = std::move(piece.polygons);
    segments_.push_back(std::move(seg));
  }
}

pugi::xml_node Writer::write_joint(pugi::xml_node parent, const std::string& name, const Eigen::Vector3d& center, bool root) {
  pugi::xml_node j = add(parent, "HAnimJoint");
  const std::string def = defs_.make("hanim_" + name);
  attr(j, "DEF", def);
  attr(j, "name", name);
  attr(j, "center", vec3(center));
  if (root) attr(j, "containerField", "skeleton");
  joint_defs_.push_back(def);
  ++stats_.joints;
  return j;
}

void Writer::write_geometry(pugi::xml_node parent, const std::vector<int>& points, const std::vector<int>& polygons,
                            const std::vector<int>& local, const std::string& coord_def, bool skin) {
  const Mesh& m = face_.mesh;
  pugi::xml_node shape = add(parent, "Shape");
  if (skin) attr(shape, "containerField", "skin");
  pugi::xml_node app = add(shape, "Appearance");
  pugi::xml_node mat = add(app, "Material");
  attr(mat, "diffuseColor", "0.8 0.62 0.52");
  attr(mat, "specularColor", "0.1 0.1 0.1");
  pugi::xml_node ifs = add(shape, "IndexedFaceSet");
  attr(ifs, "solid", "false");
  attr(ifs, "creaseAngle", "1.2");
  std::string index;
  index.reserve(polygons.size() * 20);
  for (int p : polygons) {
    for (int v : m.polygon(p)) put(index, local[static_cast<size_t>(v)]);
    put(index, -1);
  }
  attr(ifs, "coordIndex", index);
  const bool colors = m.C.rows() == nv_;
  if (colors) attr(ifs, "colorPerVertex", "true");
  pugi::xml_node coord = add(ifs, "Coordinate");
  attr(coord, "DEF", coord_def);
  std::string pts;
  pts.reserve(points.size() * 30);
  for (int v : points)
    for (int c = 0; c < 3; ++c) put(pts, static_cast<float>(m.V(v, c)));
  attr(coord, "point", pts);
  if (colors) {
    pugi::xml_node col = add(ifs, "Color");
    std::string cs;
    for (int v : points)
      for (int c = 0; c < 3; ++c) put(cs, static_cast<float>(m.C(v, c) / 255.0));
    attr(col, "color", cs);
  }
}

void Writer::write_site(pugi::xml_node parent, int i) {
  const FeaturePoints& P = *face_.points;
  pugi::xml_node s = add(parent, "HAnimSite");
  const std::string name = c_.point_regions[static_cast<size_t>(i)]->hanim_name + "_pt";
  const std::string def = defs_.make("hanim_" + name);
  attr(s, "DEF", def);
  attr(s, "name", name);
  attr(s, "translation", vec3(P.positions.row(i).transpose()));
  pugi::xml_node meta = metadata_set(s);
  meta_ints(meta, "vertex", std::to_string(P.vertices[static_cast<size_t>(i)]));
  meta_ints(meta, "point", std::to_string(i));  // sites sit in their segments: this keeps the points' order
  site_defs_.push_back(def);
  ++stats_.sites;
}

pugi::xml_node Writer::write_displacer(pugi::xml_node parent, const std::string& owner, int shape,
                                       const std::vector<std::pair<int, int>>& entries) {
  const BlendshapeSet& S = *face_.expressions;
  const std::string& sname = S.names[static_cast<size_t>(shape)];
  pugi::xml_node d = add(parent, "HAnimDisplacer");
  const std::string def = defs_.make(owner + "_" + sname);
  attr(d, "DEF", def);
  attr(d, "name", owner + "_" + sname);
  float w0 = 0.0f;
  if (face_.curves)
    for (size_t k = 0; k < c_.curve_shape.size(); ++k)
      if (c_.curve_shape[k] == shape) w0 = face_.curves->W(0, static_cast<Eigen::Index>(k));
  attr(d, "weight", num(static_cast<double>(w0)));
  std::string index, disp;
  index.reserve(entries.size() * 7);
  disp.reserve(entries.size() * 30);
  for (const auto& [local, v] : entries) {
    put(index, local);
    for (int c = 0; c < 3; ++c) put(disp, S.deltas(shape, 3 * v + c));
  }
  attr(d, "coordIndex", index);
  attr(d, "displacements", disp);
  shape_displacers_[static_cast<size_t>(shape)].push_back(def);
  ++stats_.displacers;
  stats_.displaced_vertices += static_cast<long long>(entries.size());
  return d;
}

pugi::xml_node Writer::write_head(pugi::xml_document& doc, bool skin) {
  pugi::xml_node decl = doc.append_child(pugi::node_declaration);
  decl.append_attribute("version") = "1.0";
  decl.append_attribute("encoding") = "UTF-8";
  doc.append_child(pugi::node_doctype)
      .set_value("X3D PUBLIC \"ISO//Web3D//DTD X3D 4.0//EN\" \"https://www.web3d.org/specifications/x3d-4.0.dtd\"");
  pugi::xml_node x3d = add(doc, "X3D");
  attr(x3d, "profile", "Immersive");
  attr(x3d, "version", "4.0");
  attr(x3d, "xmlns:xsd", "http://www.w3.org/2001/XMLSchema-instance");
  attr(x3d, "xsd:noNamespaceSchemaLocation", "https://www.web3d.org/specifications/x3d-4.0.xsd");
  pugi::xml_node head = add(x3d, "head");
  pugi::xml_node comp = add(head, "component");
  attr(comp, "name", "HAnim");
  attr(comp, "level", "1");
  auto meta = [&](const char* name, const std::string& content) {
    pugi::xml_node n = add(head, "meta");
    attr(n, "name", name);
    attr(n, "content", content);
  };
  meta("generator", "hanimface export-x3d");
  meta("description", fmt::format("H-Anim facial model: {} regions at LOE {}, {} layout", face_.labels.num_regions(), c_.loe,
                                  skin ? "skin" : "segments"));
  meta("reference", "docs/x3d-export.md");
  pugi::xml_node scene = add(x3d, "Scene");
  return scene;
}

void Writer::write_viewpoint(pugi::xml_node scene, const BoundingBox& box, const Eigen::Vector3d& mid) {
  pugi::xml_node nav = add(scene, "NavigationInfo");
  attr(nav, "type", "\"EXAMINE\" \"ANY\"");
  pugi::xml_node vp = add(scene, "Viewpoint");
  attr(vp, "DEF", defs_.make("front_view"));
  attr(vp, "description", "face, front");
  const double fov = 0.785398;
  const double extent = std::max(box.max.y() - box.min.y(), box.max.x() - box.min.x());
  const double distance = 0.5 * extent / std::tan(0.5 * fov) * 1.15 + 0.5 * (box.max.z() - box.min.z());
  attr(vp, "position", vec3(Eigen::Vector3d(mid.x(), mid.y(), mid.z() + distance)));
  attr(vp, "centerOfRotation", vec3(mid));
  attr(vp, "fieldOfView", num(fov));
}

pugi::xml_node Writer::write_humanoid(pugi::xml_node scene, bool skin) {
  pugi::xml_node humanoid = add(scene, "HAnimHumanoid");
  attr(humanoid, "DEF", defs_.make("hanim_" + o_.humanoid_name));
  attr(humanoid, "name", o_.humanoid_name);
  attr(humanoid, "version", "2.0");
  attr(humanoid, "skeletalConfiguration", "BASIC");
  std::vector<std::string> info = {"humanoidVersion=2.0", "authorName=hanimface export-x3d",
                                   fmt::format("hanimfaceLoe={}", c_.loe),
                                   fmt::format("hanimfaceLayout={}", skin ? "skin" : "segments")};
  info.insert(info.end(), o_.info.begin(), o_.info.end());
  attr(humanoid, "info", mfstring(info));
  return humanoid;
}

// Joints the model has parts for.
Writer::Skeleton Writer::write_skeleton(pugi::xml_node humanoid, const BoundingBox& box, const Eigen::Vector3d& mid, bool skin) {
  const Mesh& m = face_.mesh;
  const Eigen::VectorXi& labels = face_.labels.labels;
  std::map<std::string, std::pair<Eigen::Vector3d, int>> joint_sum;
  for (int v = 0; v < nv_; ++v) {
    const int l = labels[v];
    auto& [sum, n] = joint_sum[joint_of(l >= 0 ? c_.regions[static_cast<size_t>(l)] : nullptr)];
    if (n == 0) sum.setZero();
    sum += m.V.row(v).transpose();
    ++n;
  }
  std::vector<std::string> face_joints;
  for (const char* j : kFaceJoints)
    if (joint_sum.count(j)) face_joints.push_back(j);
  attr(humanoid, "loa", face_joints.empty() ? "1" : "3");
  auto center_of = [&](const std::string& j) -> Eigen::Vector3d {
    const auto it = joint_sum.find(j);
    return it == joint_sum.end() || it->second.second == 0 ? mid : Eigen::Vector3d(it->second.first / it->second.second);
  };

  write_humanoid_meta(humanoid, skin);

  const Eigen::Vector3d base(mid.x(), box.min.y(), mid.z());
  pugi::xml_node root = write_joint(humanoid, "humanoid_root", base, true);
  pugi::xml_node vl5 = write_joint(root, "vl5", base, false);
  pugi::xml_node skullbase = write_joint(vl5, "skullbase", center_of("skullbase"), false);
  std::map<std::string, pugi::xml_node> joint_node = {{"skullbase", skullbase}};
  for (const std::string& j : face_joints) joint_node[j] = write_joint(skullbase, j, center_of(j), false);
  return {skullbase, std::move(joint_node)};
}

void Writer::write_humanoid_meta(pugi::xml_node humanoid, bool skin) {
  const Mesh& m = face_.mesh;
  const Eigen::VectorXi& labels = face_.labels.labels;
  pugi::xml_node hmeta = metadata_set(humanoid);
  meta_ints(hmeta, "version", "1");
  meta_ints(hmeta, "vertex_count", std::to_string(nv_));
  meta_ints(hmeta, "polygon_count", std::to_string(m.num_polygons()));
  meta_ints(hmeta, "loe", std::to_string(c_.loe));
  meta_strings(hmeta, "region_names", face_.labels.region_names);
  if (!face_.labels.method.empty()) meta_strings(hmeta, "method", {face_.labels.method});
  if (face_.expressions) meta_strings(hmeta, "expressions", face_.expressions->names);
  if (face_.curves) meta_strings(hmeta, "curves", face_.curves->names);
  if (skin) {
    std::string ls;
    ls.reserve(static_cast<size_t>(nv_) * 4);
    for (int v = 0; v < nv_; ++v) put(ls, labels[v]);
    meta_ints(hmeta, "labels", ls);
  }
}

void Writer::write_segments(const std::map<std::string, pugi::xml_node>& joint_node, int np, int nshapes) {
  build_segments();
  const std::vector<std::vector<int>> sites_of = sites_per_segment(np);
  // Copies of a vertex: (segment, local index), the owner first.
  std::vector<int> copy_offsets(static_cast<size_t>(nv_) + 1, 0);
  std::vector<std::vector<int>> local_of(segments_.size());
  for (size_t s = 0; s < segments_.size(); ++s) {
    Segment& seg = segments_[s];
    std::vector<int> local(static_cast<size_t>(nv_), -1);
    for (size_t k = 0; k < seg.points.size(); ++k) local[static_cast<size_t>(seg.points[k])] = static_cast<int>(k);
    for (int v : seg.points) ++copy_offsets[static_cast<size_t>(v) + 1];
    seg.def = defs_.make("hanim_" + seg.name);
    seg.coord_def = defs_.make(seg.name + "_coord");
    const Region* region = seg.label >= 0 ? c_.regions[static_cast<size_t>(seg.label)] : nullptr;
    seg.node = add(joint_node.at(joint_of(region)), "HAnimSegment");
    attr(seg.node, "DEF", seg.def);
    attr(seg.node, "name", seg.name);
    pugi::xml_node sm = metadata_set(seg.node);
    meta_ints(sm, "region", std::to_string(seg.label));
    meta_ints(sm, "owned", std::to_string(seg.owned));
    std::string vs, ps;
    for (int v : seg.points) put(vs, v);
    for (int p : seg.polygons) put(ps, p);
    meta_ints(sm, "vertices", vs);
    meta_ints(sm, "polygons", ps);
    write_geometry(seg.node, seg.points, seg.polygons, local, seg.coord_def, false);
    for (int i : sites_of[s]) write_site(seg.node, i);
    segment_defs_.push_back(seg.def);
    ++stats_.segments;
    local_of[s] = std::move(local);
  }
  write_segment_displacers(nshapes);
}

// The feature points' sites per segment: in the segment of their region, else in the one that owns
// their vertex.
std::vector<std::vector<int>> Writer::sites_per_segment(int np) const {
  std::map<const Region*, int> seg_of_region;
  for (size_t s = 0; s < segments_.size(); ++s)
    if (segments_[s].label >= 0) seg_of_region.emplace(c_.regions[static_cast<size_t>(segments_[s].label)], static_cast<int>(s));
  std::vector<int> seg_of_vertex(static_cast<size_t>(nv_));
  for (size_t s = 0; s < segments_.size(); ++s)
    for (int k = 0; k < segments_[s].owned; ++k)
      seg_of_vertex[static_cast<size_t>(segments_[s].points[static_cast<size_t>(k)])] = static_cast<int>(s);
  std::vector<std::vector<int>> sites_of(segments_.size());
  for (int i = 0; i < np; ++i) {
    const auto it = seg_of_region.find(c_.point_regions[static_cast<size_t>(i)]);
    sites_of[static_cast<size_t>(it != seg_of_region.end()
                                     ? it->second
                                     : seg_of_vertex[static_cast<size_t>(face_.points->vertices[static_cast<size_t>(i)])])]
        .push_back(i);
  }
  return sites_of;
}

// Displacers: per shape, one per segment it moves, listing every copy of a moved vertex.
void Writer::write_segment_displacers(int nshapes) {
  if (nshapes == 0) return;
  const BlendshapeSet& S = *face_.expressions;
  std::vector<std::vector<std::pair<int, int>>> bucket(segments_.size());
  std::vector<std::vector<std::pair<int, int>>> copies(static_cast<size_t>(nv_));
  for (size_t s = 0; s < segments_.size(); ++s)
    for (size_t k = 0; k < segments_[s].points.size(); ++k)
      copies[static_cast<size_t>(segments_[s].points[k])].emplace_back(static_cast<int>(s), static_cast<int>(k));
  // Per segment and shape, displacers are appended after the coord field, in shape order.
  std::vector<std::vector<std::pair<int, std::vector<std::pair<int, int>>>>> per_segment(segments_.size());
  for (int sh = 0; sh < nshapes; ++sh) {
    const float* row = S.deltas.row(sh).data();
    for (int v = 0; v < nv_; ++v) {
      const float* d = row + 3 * v;
      if (std::abs(d[0]) <= o_.min_displacement && std::abs(d[1]) <= o_.min_displacement && std::abs(d[2]) <= o_.min_displacement)
        continue;
      for (const auto& [s, k] : copies[static_cast<size_t>(v)]) bucket[static_cast<size_t>(s)].emplace_back(k, v);
    }
    for (size_t s = 0; s < segments_.size(); ++s)
      if (!bucket[s].empty()) {
        std::sort(bucket[s].begin(), bucket[s].end());
        per_segment[s].emplace_back(sh, std::move(bucket[s]));
        bucket[s].clear();
      }
  }
  for (size_t s = 0; s < segments_.size(); ++s) {
    if (per_segment[s].empty()) continue;
    if (o_.segment_coord) {
      pugi::xml_node use = add(segments_[s].node, "Coordinate");
      attr(use, "USE", segments_[s].coord_def);
      attr(use, "containerField", "coord");
    }
    for (const auto& [sh, entries] : per_segment[s]) write_displacer(segments_[s].node, segments_[s].name, sh, entries);
  }
}

void Writer::write_skull(pugi::xml_node skullbase, int np, int nshapes) {
  pugi::xml_node skull = add(skullbase, "HAnimSegment");
  const std::string def = defs_.make("hanim_skull");
  attr(skull, "DEF", def);
  attr(skull, "name", "skull");
  for (int i = 0; i < np; ++i) write_site(skull, i);
  segment_defs_.push_back(def);
  ++stats_.segments;
  for (int sh = 0; sh < nshapes; ++sh) {
    const float* row = face_.expressions->deltas.row(sh).data();
    std::vector<std::pair<int, int>> entries;
    for (int v = 0; v < nv_; ++v) {
      const float* d = row + 3 * v;
      if (std::abs(d[0]) > o_.min_displacement || std::abs(d[1]) > o_.min_displacement || std::abs(d[2]) > o_.min_displacement)
        entries.emplace_back(v, v);
    }
    if (!entries.empty()) write_displacer(skullbase, "skullbase", sh, entries);
  }
}

// Reference lists, then the skin (its Coordinate DEF'd inside the skin geometry and USE'd as
// skinCoord, so the DEF precedes the USE as X3D requires).
void Writer::write_references(pugi::xml_node humanoid, bool skin) {
  const Mesh& m = face_.mesh;
  for (const std::string& d : joint_defs_)
    attr(add(humanoid, "HAnimJoint"), "USE", d), attr(humanoid.last_child(), "containerField", "joints");
  for (const std::string& d : segment_defs_)
    attr(add(humanoid, "HAnimSegment"), "USE", d), attr(humanoid.last_child(), "containerField", "segments");
  for (const std::string& d : site_defs_)
    attr(add(humanoid, "HAnimSite"), "USE", d), attr(humanoid.last_child(), "containerField", "sites");
  if (skin) {
    std::vector<int> all(static_cast<size_t>(nv_)), polys(static_cast<size_t>(m.num_polygons()));
    for (int v = 0; v < nv_; ++v) all[static_cast<size_t>(v)] = v;
    for (int p = 0; p < m.num_polygons(); ++p) polys[static_cast<size_t>(p)] = p;
    const std::string coord_def = defs_.make("skin_coord");
    write_geometry(humanoid, all, polys, all, coord_def, true);
    pugi::xml_node use = add(humanoid, "Coordinate");
    attr(use, "USE", coord_def);
    attr(use, "containerField", "skinCoord");
  }
}

// Animation: one clock, one interpolator per animated shape, routed to all its displacers.
void Writer::write_animation(pugi::xml_node scene) {
  const WeightCurves& W = *face_.curves;
  const double t0 = W.times.front();
  const double span = W.times.back() - t0;
  const double cycle = span > 0.0 ? span : 1.0;
  const std::string clock = defs_.make("hanimface_clock");
  pugi::xml_node ts = add(scene, "TimeSensor");
  attr(ts, "DEF", clock);
  attr(ts, "cycleInterval", num(cycle));
  attr(ts, "loop", o_.loop ? "true" : "false");
  std::string keys;
  for (double t : W.times) put(keys, static_cast<float>((t - t0) / cycle));
  for (size_t k = 0; k < c_.curve_shape.size(); ++k) {
    const int sh = c_.curve_shape[k];
    if (shape_displacers_[static_cast<size_t>(sh)].empty()) continue;  // the shape moves nothing
    pugi::xml_node in = add(scene, "ScalarInterpolator");
    const std::string def = defs_.make("weight_" + face_.expressions->names[static_cast<size_t>(sh)]);
    attr(in, "DEF", def);
    attr(in, "key", keys);
    std::string values;
    for (Eigen::Index f = 0; f < W.W.rows(); ++f) put(values, W.W(f, static_cast<Eigen::Index>(k)));
    attr(in, "keyValue", values);
    ++stats_.interpolators;
    pugi::xml_node r = add(scene, "ROUTE");
    attr(r, "fromNode", clock);
    attr(r, "fromField", "fraction_changed");
    attr(r, "toNode", def);
    attr(r, "toField", "set_fraction");
    for (const std::string& d : shape_displacers_[static_cast<size_t>(sh)]) {
      pugi::xml_node rr = add(scene, "ROUTE");
      attr(rr, "fromNode", def);
      attr(rr, "fromField", "value_changed");
      attr(rr, "toNode", d);
      attr(rr, "toField", "weight");
    }
  }
}

std::string Writer::run(X3dExportStats& stats) {
  const bool skin = o_.layout == X3dLayout::Skin;
  const int nshapes = face_.expressions ? face_.expressions->num_shapes() : 0;
  shape_displacers_.assign(static_cast<size_t>(nshapes), {});

  pugi::xml_document doc;
  pugi::xml_node scene = write_head(doc, skin);
  const BoundingBox box = bounding_box(face_.mesh.V);
  const Eigen::Vector3d mid = 0.5 * (box.min + box.max);
  if (o_.viewpoint) write_viewpoint(scene, box, mid);
  pugi::xml_node humanoid = write_humanoid(scene, skin);
  const Skeleton skeleton = write_skeleton(humanoid, box, mid, skin);

  // Sites per region segment (segments layout) or in one skull segment (skin layout).
  const int np = face_.points ? face_.points->size() : 0;
  if (!skin) write_segments(skeleton.joint_node, np, nshapes);
  else write_skull(skeleton.skullbase, np, nshapes);
  write_references(humanoid, skin);
  if (face_.curves) write_animation(scene);

  std::ostringstream out;
  doc.save(out, "  ", pugi::format_default, pugi::encoding_utf8);
  std::string text = out.str();
  stats_.bytes = text.size();
  stats = stats_;
  return text;
}

}  // namespace

std::string x3d_document(const ExportFace& face, const X3dExportOptions& options, X3dExportStats* stats) {
  const Checked checked = check(face);
  X3dExportStats s;
  std::string text = Writer(face, options, checked).run(s);
  if (stats) *stats = s;
  return text;
}

X3dExportStats export_x3d(const fs::path& path, const ExportFace& face, const X3dExportOptions& options) {
  X3dExportStats stats;
  const std::string text = x3d_document(face, options, &stats);
  write_file_atomic(path, [&](std::ostream& os) { os.write(text.data(), static_cast<std::streamsize>(text.size())); });
  return stats;
}

}  // namespace hanimface
