#include "hanimface/io/annotations.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/mesh/topology.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <limits>
#include <ostream>

namespace hanimface {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json parse_json(const fs::path& path) {
  const std::string text = read_file_bytes(path);
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    throw ParseError(path, at_byte(static_cast<std::int64_t>(e.byte)), "invalid JSON: " + json_error_message(e.what()));
  } catch (const json::exception& e) {
    throw ParseError(path, "", "invalid JSON: " + json_error_message(e.what()));
  }
}

std::string type_of(const json& j) {
  if (j.is_number_integer()) return "an integer";
  if (j.is_number()) return "a number";
  return std::string(j.type_name());
}

const json& member(const json& object, const char* key, const fs::path& path, const std::string& where) {
  const auto it = object.find(key);
  if (it == object.end()) throw ParseError(path, where.empty() ? "top level" : where, fmt::format("missing member \"{}\"", key));
  return *it;
}

void expect_object(const json& j, const fs::path& path, const std::string& where) {
  if (!j.is_object())
    throw ParseError(path, where.empty() ? "top level" : where, fmt::format("expected an object, got {}", type_of(j)));
}

void expect_array(const json& j, const fs::path& path, const std::string& where) {
  if (!j.is_array()) throw ParseError(path, where, fmt::format("expected an array, got {}", type_of(j)));
}

int as_int(const json& j, const fs::path& path, const std::string& where) {
  if (!j.is_number_integer()) throw ParseError(path, where, fmt::format("expected an integer, got {}", type_of(j)));
  if (j.is_number_unsigned()) {
    const auto u = j.get<std::uint64_t>();
    if (u > static_cast<std::uint64_t>(std::numeric_limits<int>::max()))
      throw ParseError(path, where, fmt::format("integer {} is too large", u));
    return static_cast<int>(u);
  }
  const auto i = j.get<std::int64_t>();
  if (i < std::numeric_limits<int>::min() || i > std::numeric_limits<int>::max())
    throw ParseError(path, where, fmt::format("integer {} is out of range", i));
  return static_cast<int>(i);
}

double as_number(const json& j, const fs::path& path, const std::string& where) {
  if (!j.is_number()) throw ParseError(path, where, fmt::format("expected a number, got {}", type_of(j)));
  const double v = j.get<double>();
  if (!std::isfinite(v)) throw ParseError(path, where, "expected a finite number");
  return v;
}

std::string as_string(const json& j, const fs::path& path, const std::string& where) {
  if (!j.is_string()) throw ParseError(path, where, fmt::format("expected a string, got {}", type_of(j)));
  return j.get<std::string>();
}

std::string_view trim(std::string_view s) {
  const auto not_space = [](char c) { return c != ' ' && c != '\t' && c != '\r' && c != '\n' && c != '\f' && c != '\v'; };
  while (!s.empty() && !not_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && !not_space(s.back())) s.remove_suffix(1);
  return s;
}

}  // namespace

RegionLabels read_labels_json(const fs::path& path) {
  const json doc = parse_json(path);
  expect_object(doc, path, "");
  RegionLabels out;
  if (const auto it = doc.find("loe"); it != doc.end()) out.loe = as_int(*it, path, "loe");
  if (const auto it = doc.find("method"); it != doc.end()) out.method = as_string(*it, path, "method");

  const json& regions = member(doc, "regions", path, "");
  expect_array(regions, path, "regions");
  for (size_t r = 0; r < regions.size(); ++r) {
    const std::string where = fmt::format("regions[{}]", r);
    expect_object(regions[r], path, where);
    out.region_names.push_back(as_string(member(regions[r], "name", path, where), path, where + ".name"));
    int feature = -1;
    if (const auto it = regions[r].find("feature_vertex"); it != regions[r].end() && !it->is_null()) {
      feature = as_int(*it, path, where + ".feature_vertex");
      if (feature < 0) throw ParseError(path, where + ".feature_vertex", fmt::format("vertex index {} is negative", feature));
    }
    out.feature_vertices.push_back(feature);
  }

  const json& labels = member(doc, "labels", path, "");
  expect_array(labels, path, "labels");
  const int num_regions = out.num_regions();
  out.labels.resize(static_cast<Eigen::Index>(labels.size()));
  for (size_t v = 0; v < labels.size(); ++v) {
    const std::string where = fmt::format("labels[{}]", v);
    const int label = as_int(labels[v], path, where);
    if (label < -1 || label >= num_regions)
      throw ParseError(
          path, where,
          fmt::format("region index {} is outside [-1, {}] ({} regions listed)", label, num_regions - 1, num_regions));
    out.labels[static_cast<Eigen::Index>(v)] = label;
  }
  return out;
}

FeaturePoints read_points_json(const fs::path& path) {
  const json doc = parse_json(path);
  expect_object(doc, path, "");
  FeaturePoints out;
  if (const auto it = doc.find("loe"); it != doc.end()) out.loe = as_int(*it, path, "loe");
  if (const auto it = doc.find("mesh"); it != doc.end()) {
    expect_object(*it, path, "mesh");
    if (const auto v = it->find("vertices"); v != it->end()) {
      out.mesh_vertices = as_int(*v, path, "mesh.vertices");
      if (out.mesh_vertices < 0) throw ParseError(path, "mesh.vertices", "expected a vertex count >= 0");
    }
    if (const auto h = it->find("hash"); h != it->end()) out.mesh_hash = as_string(*h, path, "mesh.hash");
  }
  const json& points = member(doc, "points", path, "");
  expect_array(points, path, "points");
  out.positions.resize(static_cast<Eigen::Index>(points.size()), 3);
  for (size_t p = 0; p < points.size(); ++p) {
    const std::string where = fmt::format("points[{}]", p);
    const json& point = points[p];
    expect_object(point, path, where);
    out.names.push_back(as_string(member(point, "region", path, where), path, where + ".region"));
    const int vertex = as_int(member(point, "vertex", path, where), path, where + ".vertex");
    if (vertex < 0) throw ParseError(path, where + ".vertex", fmt::format("vertex index {} is negative", vertex));
    out.vertices.push_back(vertex);
    const json& position = member(point, "position", path, where);
    if (!position.is_array() || position.size() != 3)
      throw ParseError(path, where + ".position",
                       fmt::format("expected an array of 3 numbers, got {}",
                                   position.is_array() ? fmt::format("{} elements", position.size()) : type_of(position)));
    for (int k = 0; k < 3; ++k)
      out.positions(static_cast<Eigen::Index>(p), k) = as_number(position[k], path, fmt::format("{}.position[{}]", where, k));
  }
  return out;
}

void write_points_json(const fs::path& path, const FeaturePoints& points) {
  const size_t n = points.names.size();
  if (points.vertices.size() != n || static_cast<size_t>(points.positions.rows()) != n || (n > 0 && points.positions.cols() != 3))
    throw Error(fmt::format("{}: feature points disagree: {} names, {} vertices, {}x{} positions", path.string(), n,
                            points.vertices.size(), points.positions.rows(), points.positions.cols()));
  json doc;
  doc["loe"] = points.loe;
  json mesh = json::object();
  if (points.mesh_vertices >= 0) mesh["vertices"] = points.mesh_vertices;
  if (!points.mesh_hash.empty()) mesh["hash"] = points.mesh_hash;
  doc["mesh"] = mesh;
  json list = json::array();
  for (size_t p = 0; p < n; ++p) {
    const auto i = static_cast<Eigen::Index>(p);
    list.push_back({{"region", points.names[p]},
                    {"vertex", points.vertices[p]},
                    {"position", {points.positions(i, 0), points.positions(i, 1), points.positions(i, 2)}}});
  }
  doc["points"] = std::move(list);
  const std::string text = doc.dump(2) + "\n";
  write_file_atomic(path, [&](std::ostream& os) { os.write(text.data(), static_cast<std::streamsize>(text.size())); });
}

Eigen::VectorXd read_values_text(const fs::path& path) {
  const std::string text = read_file_bytes(path);
  reject_bare_cr(text, path);
  std::vector<double> values;
  size_t start = 0;
  std::int64_t line = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    ++line;
    const std::string_view s = trim(std::string_view(text).substr(start, end - start));
    start = end + 1;
    if (s.empty() || s.front() == '#') continue;
    double v = 0;
    // from_chars rejects a leading '+', which hand-written files do use.
    const std::string_view digits = s.front() == '+' ? s.substr(1) : s;
    const auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
    if (ec == std::errc::result_out_of_range)
      throw ParseError(path, at_line(line), fmt::format("number '{}' is out of the double range", excerpt(s)));
    if (ec != std::errc() || ptr != digits.data() + digits.size())
      throw ParseError(path, at_line(line), fmt::format("expected one number per line, got '{}'", excerpt(s)));
    if (!std::isfinite(v)) throw ParseError(path, at_line(line), fmt::format("value '{}' is not a finite number", excerpt(s)));
    values.push_back(v);
  }
  return Eigen::Map<const Eigen::VectorXd>(values.data(), static_cast<Eigen::Index>(values.size()));
}

void check_labels(const RegionLabels& labels, const Mesh& mesh, const fs::path& file) {
  if (labels.labels.size() != mesh.num_vertices())
    throw ParseError(file, "labels",
                     fmt::format("{} labels for a mesh with {} vertices", labels.labels.size(), mesh.num_vertices()));
  for (size_t r = 0; r < labels.feature_vertices.size(); ++r)
    if (labels.feature_vertices[r] >= mesh.num_vertices())
      throw ParseError(
          file, fmt::format("regions[{}].feature_vertex", r),
          fmt::format("vertex {} is out of range for a mesh with {} vertices", labels.feature_vertices[r], mesh.num_vertices()));
}

void check_points(const FeaturePoints& points, const Mesh& mesh, const fs::path& file) {
  if (points.mesh_vertices >= 0 && points.mesh_vertices != mesh.num_vertices())
    throw ParseError(file, "mesh.vertices",
                     fmt::format("points were placed on a mesh with {} vertices, this mesh has {}", points.mesh_vertices,
                                 mesh.num_vertices()));
  for (size_t p = 0; p < points.vertices.size(); ++p)
    if (points.vertices[p] < 0 || points.vertices[p] >= mesh.num_vertices())
      throw ParseError(
          file, fmt::format("points[{}].vertex", p),
          fmt::format("vertex {} is out of range for a mesh with {} vertices", points.vertices[p], mesh.num_vertices()));
}

void check_values(const Eigen::VectorXd& values, const Mesh& mesh, const fs::path& file) {
  if (values.size() != mesh.num_vertices())
    throw ParseError(
        file, "",
        fmt::format("{} values for a mesh with {} vertices (expected one per vertex)", values.size(), mesh.num_vertices()));
}

void write_labels_json(const std::filesystem::path& path, const Mesh& mesh, const Eigen::VectorXi& labels,
                       const std::vector<std::string>& region_names, const std::vector<int>& feature_vertices, int loe,
                       const std::string& method) {
  const int K = static_cast<int>(region_names.size());
  if (labels.size() != mesh.num_vertices())
    throw Error(fmt::format("{}: {} labels for {} vertices", path.string(), labels.size(), mesh.num_vertices()));
  if (feature_vertices.size() != region_names.size())
    throw Error(fmt::format("{}: {} feature vertices for {} regions", path.string(), feature_vertices.size(), K));
  const RegionGraph g = region_graph(mesh, labels, K);
  nlohmann::json doc;
  doc["loe"] = loe;
  doc["method"] = method;
  doc["labels"] = std::vector<int>(labels.data(), labels.data() + labels.size());
  nlohmann::json regions = nlohmann::json::array();
  for (int r = 0; r < K; ++r)
    regions.push_back({{"name", region_names[static_cast<size_t>(r)]},
                       {"feature_vertex", feature_vertices[static_cast<size_t>(r)]},
                       {"size", g.sizes[static_cast<size_t>(r)]},
                       {"neighbors", g.neighbors[static_cast<size_t>(r)]},
                       {"boundary_vertices", g.boundary_vertices[static_cast<size_t>(r)]}});
  doc["regions"] = regions;
  const std::string text = doc.dump();
  write_file_atomic(path, [&](std::ostream& o) { o << text << '\n'; });
}

}  // namespace hanimface
