#include "hanimface/tracking/calibration.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/json_file.hpp"
#include "hanimface/render/render.hpp"

#include <fmt/format.h>
#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace hanimface {

namespace fs = std::filesystem;

LandmarkMap map_face(const Mesh& mesh, const std::vector<std::string>& names, const std::vector<int>& features, int size,
                     const ObserveOptions& observe, const std::string& what, const fs::path& png, bool painted) {
  RenderCamera camera;
  const Image image = tracking_render(mesh, mesh.V, bounding_box(mesh.V), size, &camera,
                                      painted ? face_paint(mesh, names, features) : VertexColors());
  const TempFolder dir("map");
  write_png(dir.path / "rest.png", image);
  const LandmarkFrames lm = track_still(dir.path / "rest.png");
  if (!png.empty()) write_png(png, image);
  if (!lm.found[0])
    throw Error(
        fmt::format("{}: MediaPipe found no face in the front render ({}x{}); a face looking toward +Z, Y up, is expected", what,
                    size, size));
  LandmarkMap map = map_landmarks(mesh, lm.frame(0), camera, size, size);
  if (painted) map.paint = face_paint_version();
  observe_features(map, mesh, names, features, observe);
  return map;
}

MatrixXfR head_frame_displacements(const Tracks& tracks, const Eigen::MatrixXd& rest, const std::vector<int>& vertices) {
  MatrixXfR out(tracks.num_frames(), 3 * static_cast<Eigen::Index>(vertices.size()));
  for (int f = 0; f < tracks.num_frames(); ++f)
    for (size_t i = 0; i < vertices.size(); ++i) {
      Eigen::Vector3d p = tracks.positions.block(f, 3 * static_cast<Eigen::Index>(i), 1, 3).transpose().cast<double>();
      if (!tracks.poses.empty()) p = tracks.poses[static_cast<size_t>(f)].unapply(p);
      out.block(f, 3 * static_cast<Eigen::Index>(i), 1, 3) = (p - rest.row(vertices[i]).transpose()).transpose().cast<float>();
    }
  return out;
}

LandmarkFrames track_training_frames(const Mesh& mesh, const MatrixXfR& train, const LandmarkMap& map,
                                     const TrackerCalibrationOptions& o, const VertexColors& paint) {
  if (train.rows() == 0) throw Error("calibration: no training frames");
  if (train.cols() != 3 * mesh.V.rows())
    throw Error(
        fmt::format("calibration: the training frames have {} columns, the mesh {} vertices", train.cols(), mesh.V.rows()));
  const TempFolder work("calibration", o.work_dir);
  const fs::path& dir = work.path;
  const BoundingBox box = bounding_box(mesh.V);
  std::vector<fs::path> files;
  for (Eigen::Index f = 0; f < train.rows(); ++f) {
    files.push_back(dir / fmt::format("train_{:04d}.png", f));
    Eigen::MatrixXd V(mesh.V.rows(), 3);
    for (Eigen::Index v = 0; v < mesh.V.rows(); ++v) V.row(v) = train.block(f, 3 * v, 1, 3).cast<double>();
    write_png(files.back(), tracking_render(mesh, V, box, map.image_width, nullptr, paint));
  }
  TrackerOptions to;
  to.passes = o.passes;
  to.progress = o.progress;
  return track_images(files, to);
}

namespace {

// Indices into `names` of the map's observed feature points (ascending, as observe_features lists
// them for the same names).
std::vector<int> observed_indices(const LandmarkMap& map, const std::vector<std::string>& names) {
  std::unordered_map<std::string, int> index;
  for (size_t k = 0; k < names.size(); ++k) index.emplace(names[k], static_cast<int>(k));
  std::vector<int> out;
  for (const auto& f : map.features) {
    const auto it = index.find(f.name);
    if (it == index.end()) throw Error(fmt::format("calibration: the map observes '{}', which is not a feature point", f.name));
    if (!out.empty() && it->second <= out.back())
      throw Error("calibration: the map lists its feature points in another order than the feature points given");
    out.push_back(it->second);
  }
  if (out.empty()) throw Error("calibration: the map observes no feature point");
  return out;
}

// The leading right singular vectors of the calibration frames' landmark displacements from the
// map's rest, in the mesh's frame: the head is still in them, so this is how MediaPipe's landmarks
// move with this face's expressions, its own spurious turning of the head included.
Eigen::MatrixXd landmark_expression_basis(const LandmarkMap& map, const LandmarkFrames& frames, int k) {
  const Eigen::Index L = map.num_landmarks();
  std::vector<Eigen::VectorXd> rows;
  for (int f = 0; f < frames.num_frames(); ++f) {
    if (!frames.found[static_cast<size_t>(f)]) continue;
    const Eigen::MatrixXd D = landmarks_in_mesh(map, frames.frame(f), frames.widths[f], frames.heights[f]) - map.rest;
    Eigen::VectorXd d(3 * L);
    for (Eigen::Index l = 0; l < L; ++l) d.segment<3>(3 * l) = D.row(l).transpose();
    rows.push_back(std::move(d));
  }
  if (rows.empty() || k <= 0) return {};
  Eigen::MatrixXd X(static_cast<Eigen::Index>(rows.size()), 3 * L);
  for (size_t r = 0; r < rows.size(); ++r) X.row(static_cast<Eigen::Index>(r)) = rows[r].transpose();
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(X, Eigen::ComputeThinV);
  const Eigen::Index keep = std::min<Eigen::Index>(k, svd.matrixV().cols());
  return svd.matrixV().leftCols(keep);
}

}  // namespace

TrackerCalibration fit_tracker_calibration(const LandmarkMap& map_in, const Eigen::MatrixXd& rest,
                                           const std::vector<std::string>& names, const std::vector<int>& features,
                                           const MatrixXfR& train, const LandmarkFrames& cal,
                                           const TrackerCalibrationOptions& o) {
  if (names.size() != features.size()) throw Error("calibration: feature names and vertices differ in count");
  if (cal.num_frames() != train.rows())
    throw Error(fmt::format("calibration: {} tracked frames for {} training frames", cal.num_frames(), train.rows()));
  if (cal.num_found() == 0) throw Error("calibration: the tracker found the face in none of the training frames");
  TrackerCalibration c;
  c.mesh_hash = position_hash_hex(rest);
  c.num_vertices = static_cast<int>(rest.rows());
  c.feature_names = names;
  c.feature_vertices = features;
  const std::vector<int> observed = observed_indices(map_in, names);
  for (const auto& f : map_in.features) c.observed_names.push_back(f.name);
  LandmarkMap map = map_in;
  if (o.rigid > 0) map.rigid = choose_rigid_landmarks(map, cal, o.rigid, o.max_residual);
  c.rigid = map.rigid;
  c.paint = map_in.paint;
  // Unfiltered: consecutive calibration frames are unrelated expressions.
  LandmarkTrackOptions to = o.tracks;
  to.filter.enabled = false;
  to.neutral = NeutralReference::Rest;
  c.expression_basis = landmark_expression_basis(map, cal, o.expression_basis);
  to.expression_basis = c.expression_basis;
  const Tracks tracks = landmark_tracks(map, rest, cal, to);
  std::vector<int> obs_vertices;
  for (int k : observed) obs_vertices.push_back(features[static_cast<size_t>(k)]);
  const MatrixXfR measured = head_frame_displacements(tracks, rest, obs_vertices);
  MatrixXfR truth(tracks.num_frames(), 3 * static_cast<Eigen::Index>(features.size()));
  Eigen::Index row = 0;
  for (int f = 0; f < cal.num_frames(); ++f) {
    if (!cal.found[static_cast<size_t>(f)]) continue;
    for (size_t k = 0; k < features.size(); ++k)
      truth.block(row, 3 * static_cast<Eigen::Index>(k), 1, 3) =
          train.block(f, 3 * static_cast<Eigen::Index>(features[k]), 1, 3) - rest.row(features[k]).cast<float>();
    ++row;
  }
  c.frames = static_cast<int>(row);
  c.reach.assign(features.size(), 0.0);
  for (Eigen::Index r = 0; r < truth.rows(); ++r)
    for (size_t k = 0; k < features.size(); ++k)
      c.reach[k] = std::max(c.reach[k], static_cast<double>(truth.block(r, 3 * static_cast<Eigen::Index>(k), 1, 3).norm()));
  c.fill.fit(rest, features, observed, &truth, o.missing, &measured);
  return c;
}

TrackerCalibration calibrate_tracker(const Mesh& mesh, const LandmarkMap& map, const std::vector<std::string>& names,
                                     const std::vector<int>& features, const MatrixXfR& train,
                                     const TrackerCalibrationOptions& o) {
  // The frames must look as the map's rest render did, or the displacements measured against its
  // landmarks would carry the change of look.
  const VertexColors paint = map.paint.empty() ? VertexColors() : face_paint(mesh, names, features);
  if (!map.paint.empty() && map.paint != face_paint_version())
    throw Error(
        fmt::format("calibration: the landmark map was rendered with paint '{}', this version draws '{}': make the "
                    "map again with hanimface landmark-map",
                    map.paint, face_paint_version()));
  const LandmarkFrames cal = track_training_frames(mesh, train, map, o, paint);
  return fit_tracker_calibration(map, mesh.V, names, features, train, cal, o);
}

void check_calibration(const TrackerCalibration& cal, const Eigen::MatrixXd& rest, const LandmarkMap& map,
                       const std::string& cal_file) {
  const std::string hash = position_hash_hex(rest);
  if (cal.num_vertices != rest.rows() || cal.mesh_hash != hash)
    throw Error(
        fmt::format("{}: a calibration made for another face ({} vertices, hash {}; this mesh has {}, {}): calibrate "
                    "this face with `hanimface calibrate`",
                    cal_file, cal.num_vertices, cal.mesh_hash, rest.rows(), hash));
  for (int r : cal.rigid)
    if (r >= map.num_landmarks())
      throw Error(fmt::format("{}: rigid landmark {} is outside the map's {} landmarks", cal_file, r, map.num_landmarks()));
  if (cal.expression_basis.size() != 0 && cal.expression_basis.rows() != 3 * map.num_landmarks())
    throw Error(fmt::format("{}: its expression basis is for {} landmarks, the map has {}", cal_file,
                            cal.expression_basis.rows() / 3, map.num_landmarks()));
  if (cal.paint != map.paint)
    throw Error(fmt::format("{}: made from renders painted '{}', the landmark map's render is '{}': calibrate again", cal_file,
                            cal.paint.empty() ? "gray" : cal.paint, map.paint.empty() ? "gray" : map.paint));
  std::vector<std::string> seen;
  for (const auto& f : map.features) seen.push_back(f.name);
  if (seen != cal.observed_names)
    throw Error(fmt::format("{}: made with a landmark map observing {} feature points, this map observes {}", cal_file,
                            cal.observed_names.size(), seen.size()));
}

Tracks calibrated_tracks(const TrackerCalibration& cal, const Eigen::MatrixXd& rest, const Tracks& observed) {
  if (observed.names != cal.observed_names)
    throw Error("calibration: the tracks' feature points are not the ones the calibration observed");
  std::vector<int> vertices;
  for (int k : cal.fill.observed()) vertices.push_back(cal.feature_vertices[static_cast<size_t>(k)]);
  const MatrixXfR dr = cal.fill.fill(head_frame_displacements(observed, rest, vertices));
  Tracks t;
  t.names = cal.feature_names;
  t.poses = observed.poses;
  t.frames = observed.frames;
  t.positions.resize(dr.rows(), dr.cols());
  for (Eigen::Index f = 0; f < dr.rows(); ++f)
    for (size_t k = 0; k < cal.feature_vertices.size(); ++k) {
      const Eigen::Index c = 3 * static_cast<Eigen::Index>(k);
      Eigen::Vector3d p = rest.row(cal.feature_vertices[k]).transpose() + dr.block(f, c, 1, 3).transpose().cast<double>();
      if (!t.poses.empty()) p = t.poses[static_cast<size_t>(f)].apply(p);
      t.positions.block(f, c, 1, 3) = p.transpose().cast<float>();
    }
  return t;
}

std::vector<double> clamp_to_reach(Tracks& tracks, const TrackerCalibration& cal, const Eigen::MatrixXd& rest, double factor,
                                   double floor) {
  if (tracks.names != cal.feature_names) throw Error("calibration: the tracks are not of the calibration's feature points");
  const double extra = floor * bounding_box(rest).diagonal();
  std::vector<double> clamped;
  for (int f = 0; f < tracks.num_frames(); ++f) {
    bool any = false;
    const RigidPose pose = tracks.poses.empty() ? RigidPose{} : tracks.poses[static_cast<size_t>(f)];
    for (size_t k = 0; k < cal.feature_vertices.size(); ++k) {
      const Eigen::Index c = 3 * static_cast<Eigen::Index>(k);
      const Eigen::Vector3d r = rest.row(cal.feature_vertices[k]).transpose();
      const Eigen::Vector3d d = pose.unapply(tracks.positions.block(f, c, 1, 3).transpose().cast<double>()) - r;
      const double limit = factor * cal.reach[k] + extra;
      if (d.norm() <= limit) continue;
      tracks.positions.block(f, c, 1, 3) = pose.apply(r + d * (limit / d.norm())).transpose().cast<float>();
      any = true;
    }
    if (any) clamped.push_back(tracks.frames.empty() ? f : tracks.frames[static_cast<size_t>(f)]);
  }
  return clamped;
}

namespace {

nlohmann::json matrix_json(const Eigen::MatrixXd& M) {
  nlohmann::json rows = nlohmann::json::array();
  for (Eigen::Index r = 0; r < M.rows(); ++r) {
    std::vector<double> v(static_cast<size_t>(M.cols()));
    for (Eigen::Index c = 0; c < M.cols(); ++c) v[static_cast<size_t>(c)] = M(r, c);
    rows.push_back(std::move(v));
  }
  return rows;
}

Eigen::MatrixXd json_matrix(const nlohmann::json& j, Eigen::Index rows, Eigen::Index cols) {
  if (!j.is_array() || static_cast<Eigen::Index>(j.size()) != rows)
    throw std::runtime_error(fmt::format("expected {} rows", rows));
  // Every row's length before the allocation: a file cannot ask for more memory than it holds.
  for (Eigen::Index r = 0; r < rows; ++r) {
    const auto& row = j.at(static_cast<size_t>(r));
    if (!row.is_array() || static_cast<Eigen::Index>(row.size()) != cols)
      throw std::runtime_error(fmt::format("row {}: expected {} numbers", r, cols));
  }
  Eigen::MatrixXd M(rows, cols);
  for (Eigen::Index r = 0; r < rows; ++r) {
    const auto& row = j.at(static_cast<size_t>(r));
    for (Eigen::Index c = 0; c < cols; ++c) {
      M(r, c) = row.at(static_cast<size_t>(c)).get<double>();
      if (!std::isfinite(M(r, c))) throw std::runtime_error(fmt::format("row {}: a number that is not finite", r));
    }
  }
  return M;
}

}  // namespace

void write_calibration(const fs::path& path, const TrackerCalibration& cal) {
  nlohmann::json j;
  j["format"] = "hanimface-tracker-calibration";
  j["version"] = 1;
  j["mesh_hash"] = cal.mesh_hash;
  j["num_vertices"] = cal.num_vertices;
  j["frames"] = cal.frames;
  j["paint"] = cal.paint;
  j["rigid"] = cal.rigid;
  nlohmann::json feats = nlohmann::json::array();
  for (size_t k = 0; k < cal.feature_names.size(); ++k)
    feats.push_back({{"name", cal.feature_names[k]}, {"vertex", cal.feature_vertices[k]}});
  j["features"] = std::move(feats);
  j["observed"] = cal.observed_names;
  j["reach"] = cal.reach;
  j["trained"] = cal.fill.trained();
  j["observed_map"] = matrix_json(cal.fill.observed_map());
  j["missing_map"] = matrix_json(cal.fill.map());
  if (cal.expression_basis.size() != 0) j["expression_basis"] = matrix_json(cal.expression_basis);
  write_file_atomic(path, [&](std::ostream& os) { os << j.dump() << '\n'; });
}

TrackerCalibration read_calibration(const fs::path& path) {
  const nlohmann::json j = read_json_document(path, "hanimface-tracker-calibration", "tracker calibration");
  TrackerCalibration c;
  std::string where = "header";
  try {
    c.mesh_hash = j.at("mesh_hash").get<std::string>();
    c.num_vertices = json_int(j.at("num_vertices"));
    c.frames = json_int(j.at("frames"));
    c.paint = j.value("paint", std::string());
    if (c.num_vertices <= 0) throw std::runtime_error("expected a positive vertex count");
    where = "rigid";
    c.rigid = json_ints(j.at("rigid"));
    for (int r : c.rigid)
      if (r < 0) throw std::runtime_error(fmt::format("landmark {} is negative", r));
    where = "features";
    std::unordered_map<std::string, int> index;
    for (const auto& f : j.at("features")) {
      c.feature_names.push_back(f.at("name").get<std::string>());
      c.feature_vertices.push_back(json_int(f.at("vertex")));
      if (c.feature_vertices.back() < 0 || c.feature_vertices.back() >= c.num_vertices)
        throw std::runtime_error(fmt::format("vertex {} is outside the mesh", c.feature_vertices.back()));
      if (!index.emplace(c.feature_names.back(), static_cast<int>(index.size())).second)
        throw std::runtime_error(fmt::format("'{}' is listed twice", excerpt(c.feature_names.back())));
    }
    if (c.feature_names.empty()) throw std::runtime_error("no feature points");
    where = "observed";
    c.observed_names = j.at("observed").get<std::vector<std::string>>();
    std::vector<int> observed;
    for (const auto& n : c.observed_names) {
      const auto it = index.find(n);
      if (it == index.end()) throw std::runtime_error(fmt::format("'{}' is not one of the features", excerpt(n)));
      if (!observed.empty() && it->second <= observed.back()) throw std::runtime_error("expected the features' order, each once");
      observed.push_back(it->second);
    }
    if (observed.empty()) throw std::runtime_error("no observed feature point");
    const Eigen::Index K = static_cast<Eigen::Index>(c.feature_names.size()), O = static_cast<Eigen::Index>(observed.size());
    where = "observed_map";
    Eigen::MatrixXd Wobs = json_matrix(j.at("observed_map"), 3 * O, 3 * O);
    where = "missing_map";
    Eigen::MatrixXd W = json_matrix(j.at("missing_map"), 3 * (K - O), 3 * O);
    where = "reach";
    c.reach = j.at("reach").get<std::vector<double>>();
    if (static_cast<Eigen::Index>(c.reach.size()) != K) throw std::runtime_error(fmt::format("expected {} numbers", K));
    for (double r : c.reach)
      if (!std::isfinite(r) || r < 0) throw std::runtime_error("expected distances, not negative");
    if (j.contains("expression_basis")) {
      where = "expression_basis";
      const auto& b = j.at("expression_basis");
      if (!b.is_array() || b.empty() || b.size() % 3 != 0 || !b.at(0).is_array() || b.at(0).empty() || b.at(0).size() > b.size())
        throw std::runtime_error("expected 3 rows per landmark, each with the same count of numbers (at most the rows)");
      c.expression_basis = json_matrix(b, static_cast<Eigen::Index>(b.size()), static_cast<Eigen::Index>(b.at(0).size()));
    }
    where = "trained";
    const bool trained = j.at("trained").get<bool>();
    c.fill = MissingPointFill::from_maps(static_cast<int>(K), observed, std::move(W), std::move(Wobs), trained);
  } catch (const nlohmann::json::exception& e) {
    throw ParseError(path, where, json_error_message(e.what()));
  } catch (const std::runtime_error& e) {
    throw ParseError(path, where, e.what());
  }
  return c;
}

}  // namespace hanimface
