#include "hanimface/tracking/landmark_map.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/json_file.hpp"
#include "hanimface/landmarks/transfer.hpp"

#include <fmt/format.h>
#include <Eigen/QR>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace hanimface {

namespace fs = std::filesystem;

const std::vector<int>& mediapipe_rigid_landmarks() {
  // Forehead (upper rows, above the brows' reach), the nose bridge between the eyes, the temples.
  static const std::vector<int> ids = {10, 151, 109, 338, 67,  297, 103, 332, 54,  284,
                                       21, 251, 168, 6,   197, 195, 162, 389, 127, 356};
  return ids;
}

namespace {

/// Vertices in pixel coordinates and depth, for casting many rays through one camera.
struct ScreenMesh {
  Eigen::MatrixXd P;  // #V by 3: x, y, depth
  const Eigen::MatrixXi* F = nullptr;
  ScreenMesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& Fm, const RenderCamera& cam) : F(&Fm) {
    P.resize(V.rows(), 3);
    for (Eigen::Index v = 0; v < V.rows(); ++v) {
      const Eigen::Vector3d p = V.row(v).transpose();
      const Eigen::Vector2d s = cam.pixel(p);
      P.row(v) << s.x(), s.y(), p.dot(cam.axes.toward);
    }
  }
  int cast(double x, double y, Eigen::Vector3d* bary, double* depth) const {
    int best = -1;
    double best_d = -std::numeric_limits<double>::infinity();
    Eigen::Vector3d best_w = Eigen::Vector3d::Zero();
    for (Eigen::Index f = 0; f < F->rows(); ++f) {
      const int a = (*F)(f, 0), b = (*F)(f, 1), c = (*F)(f, 2);
      const double x0 = P(a, 0), y0 = P(a, 1), x1 = P(b, 0), y1 = P(b, 1), x2 = P(c, 0), y2 = P(c, 1);
      if (x < std::min({x0, x1, x2}) || x > std::max({x0, x1, x2}) || y < std::min({y0, y1, y2}) || y > std::max({y0, y1, y2}))
        continue;
      const double area2 = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
      if (std::abs(area2) < 1e-12) continue;
      const double w0 = ((x1 - x) * (y2 - y) - (x2 - x) * (y1 - y)) / area2;
      const double w1 = ((x2 - x) * (y0 - y) - (x0 - x) * (y2 - y)) / area2;
      const double w2 = 1.0 - w0 - w1;
      if (w0 < -1e-9 || w1 < -1e-9 || w2 < -1e-9) continue;
      const double d = w0 * P(a, 2) + w1 * P(b, 2) + w2 * P(c, 2);
      if (d > best_d) {
        best_d = d;
        best = static_cast<int>(f);
        best_w = {w0, w1, w2};
      }
    }
    if (bary) *bary = best_w;
    if (depth) *depth = best_d;
    return best;
  }
};

const Eigen::MatrixXi& triangles_of(const Mesh& mesh, Mesh& scratch) {
  if (mesh.F.rows() > 0 || mesh.num_polygons() <= 0) return mesh.F;
  scratch = mesh;
  triangulate(scratch);
  return scratch.F;
}

/// Barycentrics of p's projection onto triangle (a, b, c).
Eigen::Vector3d barycentric_of(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                               const Eigen::Vector3d& c) {
  const Eigen::Vector3d v0 = b - a, v1 = c - a, v2 = p - a;
  const double d00 = v0.dot(v0), d01 = v0.dot(v1), d11 = v1.dot(v1), d20 = v2.dot(v0), d21 = v2.dot(v1);
  const double den = d00 * d11 - d01 * d01;
  if (std::abs(den) < 1e-300) return {1, 0, 0};
  const double v = (d11 * d20 - d01 * d21) / den, w = (d00 * d21 - d01 * d20) / den;
  return {1 - v - w, v, w};
}

}  // namespace

Image tracking_render(const Mesh& mesh, const Eigen::MatrixXd& V, const BoundingBox& box, int size, RenderCamera* camera,
                      const VertexColors& paint) {
  RenderOptions o;
  o.width = o.height = size;
  o.view = View::Front;
  o.draw_borders = o.draw_point_names = o.draw_legend = o.draw_region_numbers = false;
  o.fit_box = box;
  RenderInfo info;
  RenderLayers layers;
  layers.colors = paint;
  Image img = render_mesh(mesh, V, layers, o, &info);
  if (camera) *camera = info.camera;
  return img;
}

int cast_ray(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const RenderCamera& camera, double x, double y,
             Eigen::Vector3d* barycentric, double* depth) {
  return ScreenMesh(V, F, camera).cast(x, y, barycentric, depth);
}

Eigen::MatrixXd landmarks_in_mesh(const LandmarkMap& map, const Eigen::MatrixXd& lm, int width, int height) {
  if (width <= 0 || height <= 0) throw Error(fmt::format("landmarks: image size {}x{} must be positive", width, height));
  Eigen::MatrixXd out(lm.rows(), 3);
  // x is normalised by the frame's width, y by its height (z by the width): back to the frame's
  // pixels, read as pixels of the render. A frame of another size or aspect ratio then differs
  // from the render by a similarity (the face larger, or elsewhere), which the head pose absorbs.
  const double sx = width, sy = height;
  for (Eigen::Index l = 0; l < lm.rows(); ++l) {
    const double depth = map.depth_offset + map.depth_scale * (-lm(l, 2) * sx / map.camera.scale);
    out.row(l) = map.camera.unproject(lm(l, 0) * sx, lm(l, 1) * sy, depth).transpose();
  }
  return out;
}

LandmarkMap map_landmarks(const Mesh& mesh, const Eigen::MatrixXd& lm, const RenderCamera& camera, int width, int height,
                          const LandmarkMapOptions& options) {
  Mesh scratch;
  const Eigen::MatrixXi& F = triangles_of(mesh, scratch);
  if (F.rows() == 0) throw Error("landmark map: the mesh has no polygons to cast the landmarks onto");
  if (lm.cols() != 3 || lm.rows() == 0 || !lm.allFinite()) throw Error("landmark map: expected finite landmarks, L by 3");
  if (width <= 0 || height <= 0) throw Error("landmark map: the render's size must be positive");
  const Eigen::Index L = lm.rows();
  LandmarkMap map;
  map.mesh_hash = position_hash_hex(mesh.V);
  map.num_vertices = mesh.num_vertices();
  map.diagonal = bounding_box(mesh.V).diagonal();
  map.image_width = width;
  map.image_height = height;
  map.camera = camera;
  map.triangle.assign(static_cast<size_t>(L), -1);
  map.hit.assign(static_cast<size_t>(L), false);
  map.barycentric = Eigen::MatrixXd::Zero(L, 3);
  map.surface = Eigen::MatrixXd::Zero(L, 3);
  const ScreenMesh screen(mesh.V, F, camera);
  std::vector<double> hit_depth(static_cast<size_t>(L), 0.0);
  for (Eigen::Index l = 0; l < L; ++l) {
    Eigen::Vector3d w;
    double d = 0;
    const int f = screen.cast(lm(l, 0) * width, lm(l, 1) * height, &w, &d);
    if (f < 0) continue;
    map.hit[static_cast<size_t>(l)] = true;
    map.triangle[static_cast<size_t>(l)] = f;
    map.barycentric.row(l) = w.transpose();
    for (int k = 0; k < 3; ++k) map.surface.row(l) += w[k] * mesh.V.row(F(f, k));
    hit_depth[static_cast<size_t>(l)] = d;
  }
  // Depth = offset + scale * (-z in mesh units), least squares on the hits, refitted without the
  // worst fifth (landmarks on the silhouette hit whatever lies behind the face's outline).
  std::vector<Eigen::Index> use;
  for (Eigen::Index l = 0; l < L; ++l)
    if (map.hit[static_cast<size_t>(l)]) use.push_back(l);
  if (use.size() < 3)
    throw Error(fmt::format("landmark map: only {} of {} landmarks fall on the mesh in its render", use.size(), L));
  auto fit = [&](const std::vector<Eigen::Index>& ids) {
    Eigen::MatrixXd A(static_cast<Eigen::Index>(ids.size()), 2);
    Eigen::VectorXd b(static_cast<Eigen::Index>(ids.size()));
    for (size_t i = 0; i < ids.size(); ++i) {
      A(static_cast<Eigen::Index>(i), 0) = 1.0;
      A(static_cast<Eigen::Index>(i), 1) = -lm(ids[i], 2) * width / camera.scale;
      b(static_cast<Eigen::Index>(i)) = hit_depth[static_cast<size_t>(ids[i])];
    }
    const Eigen::Vector2d x = A.colPivHouseholderQr().solve(b);
    map.depth_offset = x[0];
    map.depth_scale = x[1];
  };
  fit(use);
  for (int round = 0; round < 2; ++round) {
    std::vector<std::pair<double, Eigen::Index>> err;
    for (Eigen::Index l : use) {
      const double d = map.depth_offset + map.depth_scale * (-lm(l, 2) * width / camera.scale);
      err.emplace_back(std::abs(d - hit_depth[static_cast<size_t>(l)]), l);
    }
    std::sort(err.begin(), err.end());
    std::vector<Eigen::Index> keep;
    for (size_t i = 0; i < std::max<size_t>(3, err.size() * 4 / 5); ++i) keep.push_back(err[i].second);
    fit(keep);
  }
  map.rest = landmarks_in_mesh(map, lm, width, height);
  map.residual.resize(L);
  for (Eigen::Index l = 0; l < L; ++l) {
    if (!map.hit[static_cast<size_t>(l)]) {
      // A ray beside the mesh: the surface point nearest the landmark's 3D position.
      int tri = -1;
      const Eigen::Vector3d p = map.rest.row(l).transpose();
      const Eigen::Vector3d q = closest_point_on_mesh(mesh, p, &tri);
      if (tri < 0 || tri >= F.rows()) throw Error("landmark map: no closest point on the mesh");
      map.triangle[static_cast<size_t>(l)] = tri;
      map.barycentric.row(l) = barycentric_of(q, mesh.V.row(F(tri, 0)).transpose(), mesh.V.row(F(tri, 1)).transpose(),
                                              mesh.V.row(F(tri, 2)).transpose())
                                   .transpose();
      map.surface.row(l) = q.transpose();
    }
    map.residual[l] = (map.rest.row(l) - map.surface.row(l)).norm();
  }
  for (int id : mediapipe_rigid_landmarks())
    if (id < L && map.residual[id] <= options.max_rigid_residual * map.diagonal) map.rigid.push_back(id);
  return map;
}

void observe_features(LandmarkMap& map, const Mesh& mesh, const std::vector<std::string>& names, const std::vector<int>& vertices,
                      const ObserveOptions& options) {
  if (names.size() != vertices.size()) throw Error("observe features: names and vertices differ in count");
  Mesh scratch;
  const Eigen::MatrixXi& F = triangles_of(mesh, scratch);
  const ScreenMesh screen(mesh.V, F, map.camera);
  map.features.clear();
  const double R = options.radius * map.diagonal;
  for (size_t i = 0; i < names.size(); ++i) {
    const int v = vertices[i];
    if (v < 0 || v >= mesh.num_vertices())
      throw Error(fmt::format("observe features: point '{}' has vertex {} outside the mesh", names[i], v));
    const Eigen::Vector3d p = mesh.V.row(v).transpose();
    const Eigen::Vector2d px = map.camera.pixel(p);
    double front = 0;
    if (screen.cast(px.x(), px.y(), nullptr, &front) < 0) continue;
    if (front - p.dot(map.camera.axes.toward) > options.hidden_tolerance * map.diagonal)
      continue;  // behind the lips, the back of the head
    std::vector<std::pair<double, int>> near;
    for (int l = 0; l < map.num_landmarks(); ++l) {
      if (map.residual[l] > options.max_residual * map.diagonal) continue;
      near.emplace_back((map.surface.row(l).transpose() - p).norm(), l);
    }
    const size_t k = std::min<size_t>(static_cast<size_t>(std::max(1, options.neighbours)), near.size());
    if (k == 0) continue;
    std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(k), near.end());
    if (near[0].first > R) continue;
    ObservedFeature o;
    o.name = names[i];
    o.vertex = v;
    o.distance = near[0].first;
    const double eps = 1e-6 * map.diagonal;
    double sum = 0;
    for (size_t j = 0; j < k; ++j) {
      const double w = 1.0 / (near[j].first * near[j].first + eps * eps);
      o.landmarks.push_back(near[j].second);
      o.weights.push_back(w);
      sum += w;
    }
    for (double& w : o.weights) w /= sum;
    map.features.push_back(std::move(o));
  }
}

void write_landmark_map(const fs::path& path, const LandmarkMap& map) {
  nlohmann::json j;
  j["format"] = "hanimface-landmark-map";
  j["version"] = 1;
  j["mesh_hash"] = map.mesh_hash;
  j["num_vertices"] = map.num_vertices;
  j["diagonal"] = map.diagonal;
  j["image"] = {map.image_width, map.image_height};
  j["paint"] = map.paint;
  const auto& c = map.camera;
  j["camera"] = {{"right", {c.axes.right.x(), c.axes.right.y(), c.axes.right.z()}},
                 {"up", {c.axes.up.x(), c.axes.up.y(), c.axes.up.z()}},
                 {"toward", {c.axes.toward.x(), c.axes.toward.y(), c.axes.toward.z()}},
                 {"scale", c.scale},
                 {"u_centre", c.u_centre},
                 {"v_centre", c.v_centre},
                 {"x_centre", c.x_centre},
                 {"y_centre", c.y_centre}};
  j["depth"] = {{"offset", map.depth_offset}, {"scale", map.depth_scale}};
  nlohmann::json lms = nlohmann::json::array();
  for (int l = 0; l < map.num_landmarks(); ++l) {
    lms.push_back({{"triangle", map.triangle[l]},
                   {"barycentric", {map.barycentric(l, 0), map.barycentric(l, 1), map.barycentric(l, 2)}},
                   {"surface", {map.surface(l, 0), map.surface(l, 1), map.surface(l, 2)}},
                   {"rest", {map.rest(l, 0), map.rest(l, 1), map.rest(l, 2)}},
                   {"residual", map.residual[l]},
                   {"hit", static_cast<bool>(map.hit[l])}});
  }
  j["landmarks"] = std::move(lms);
  j["rigid"] = map.rigid;
  nlohmann::json feats = nlohmann::json::array();
  for (const auto& o : map.features)
    feats.push_back(
        {{"name", o.name}, {"vertex", o.vertex}, {"landmarks", o.landmarks}, {"weights", o.weights}, {"distance", o.distance}});
  j["features"] = std::move(feats);
  write_file_atomic(path, [&](std::ostream& os) { os << j.dump(1) << '\n'; });
}

namespace {

Eigen::Vector3d vec3(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 3) throw std::runtime_error("expected [x, y, z]");
  Eigen::Vector3d v(j[0].get<double>(), j[1].get<double>(), j[2].get<double>());
  if (!v.allFinite()) throw std::runtime_error("expected finite numbers");
  return v;
}

}  // namespace

LandmarkMap read_landmark_map(const fs::path& path) {
  const nlohmann::json j = read_json_document(path, "hanimface-landmark-map", "landmark map");
  LandmarkMap m;
  std::string where = "header";
  try {
    m.mesh_hash = j.at("mesh_hash").get<std::string>();
    m.num_vertices = json_int(j.at("num_vertices"));
    m.diagonal = j.at("diagonal").get<double>();
    m.image_width = json_int(j.at("image").at(0));
    m.image_height = json_int(j.at("image").at(1));
    m.paint = j.value("paint", std::string());
    if (m.image_width <= 0 || m.image_height <= 0 || !(m.diagonal > 0))
      throw std::runtime_error("expected a positive image size and diagonal");
    where = "camera";
    const auto& c = j.at("camera");
    m.camera.axes.right = vec3(c.at("right"));
    m.camera.axes.up = vec3(c.at("up"));
    m.camera.axes.toward = vec3(c.at("toward"));
    m.camera.scale = c.at("scale").get<double>();
    m.camera.u_centre = c.at("u_centre").get<double>();
    m.camera.v_centre = c.at("v_centre").get<double>();
    m.camera.x_centre = c.at("x_centre").get<double>();
    m.camera.y_centre = c.at("y_centre").get<double>();
    if (!(m.camera.scale > 0)) throw std::runtime_error("expected a positive scale");
    m.depth_offset = j.at("depth").at("offset").get<double>();
    m.depth_scale = j.at("depth").at("scale").get<double>();
    const auto& lms = j.at("landmarks");
    const Eigen::Index L = static_cast<Eigen::Index>(lms.size());
    if (L == 0) throw std::runtime_error("no landmarks");
    m.barycentric.resize(L, 3);
    m.surface.resize(L, 3);
    m.rest.resize(L, 3);
    m.residual.resize(L);
    for (Eigen::Index l = 0; l < L; ++l) {
      where = fmt::format("landmark {}", l);
      const auto& e = lms.at(static_cast<size_t>(l));
      m.triangle.push_back(json_int(e.at("triangle")));
      m.barycentric.row(l) = vec3(e.at("barycentric")).transpose();
      m.surface.row(l) = vec3(e.at("surface")).transpose();
      m.rest.row(l) = vec3(e.at("rest")).transpose();
      m.residual[l] = e.at("residual").get<double>();
      m.hit.push_back(e.at("hit").get<bool>());
    }
    where = "rigid";
    m.rigid = json_ints(j.at("rigid"));
    for (int r : m.rigid)
      if (r < 0 || r >= L) throw std::runtime_error(fmt::format("landmark {} is outside 0..{}", r, L - 1));
    for (const auto& f : j.at("features")) {
      ObservedFeature o;
      o.name = f.at("name").get<std::string>();
      where = "feature " + excerpt(o.name);
      o.vertex = json_int(f.at("vertex"));
      o.landmarks = json_ints(f.at("landmarks"));
      o.weights = f.at("weights").get<std::vector<double>>();
      o.distance = f.at("distance").get<double>();
      if (o.landmarks.empty() || o.landmarks.size() != o.weights.size())
        throw std::runtime_error("expected as many weights as landmarks");
      for (int l : o.landmarks)
        if (l < 0 || l >= L) throw std::runtime_error(fmt::format("landmark {} is outside 0..{}", l, L - 1));
      if (o.vertex < 0 || o.vertex >= m.num_vertices)
        throw std::runtime_error(fmt::format("vertex {} is outside the mesh", o.vertex));
      m.features.push_back(std::move(o));
    }
  } catch (const nlohmann::json::exception& e) {
    throw ParseError(path, where, json_error_message(e.what()));
  } catch (const std::runtime_error& e) {
    throw ParseError(path, where, e.what());
  }
  return m;
}

}  // namespace hanimface
