#include "hanimface/tracking/landmark_tracks.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace hanimface {

Eigen::MatrixXd one_euro_filter(const Eigen::MatrixXd& X, double fps, const OneEuroOptions& o) {
  if (!o.enabled) return X;
  if (!(fps > 0) || !(o.min_cutoff > 0) || !(o.d_cutoff > 0) || !(o.beta >= 0))
    throw Error(fmt::format("One Euro filter: fps {}, min_cutoff {}, d_cutoff {} must be positive and beta {} >= 0", fps,
                            o.min_cutoff, o.d_cutoff, o.beta));
  const double dt = 1.0 / fps;
  const auto alpha = [dt](double cutoff) {
    const double tau = 1.0 / (2.0 * std::numbers::pi * cutoff);
    return 1.0 / (1.0 + tau / dt);
  };
  const double a_d = alpha(o.d_cutoff);
  Eigen::MatrixXd Y = X;
  for (Eigen::Index c = 0; c < X.cols(); ++c) {
    bool started = false;
    double prev = 0, dprev = 0;
    for (Eigen::Index r = 0; r < X.rows(); ++r) {
      const double x = X(r, c);
      if (!std::isfinite(x)) {
        started = false;
        continue;
      }
      if (!started) {
        prev = x;
        dprev = 0;
        started = true;
        Y(r, c) = x;
        continue;
      }
      const double dx = a_d * (x - prev) / dt + (1 - a_d) * dprev;
      const double a = alpha(o.min_cutoff + o.beta * std::abs(dx));
      const double y = a * x + (1 - a) * prev;
      Y(r, c) = y;
      prev = y;
      dprev = dx;
    }
  }
  return Y;
}

std::vector<int> choose_rigid_landmarks(const LandmarkMap& map, const LandmarkFrames& still, int count, double max_residual) {
  if (still.num_landmarks != map.num_landmarks())
    throw Error(
        fmt::format("rigid landmarks: the frames have {} landmarks, the map {}", still.num_landmarks, map.num_landmarks()));
  if (still.num_found() == 0) throw Error("rigid landmarks: no frame has a face");
  std::vector<double> ms(static_cast<size_t>(map.num_landmarks()), 0.0);
  for (int f = 0; f < still.num_frames(); ++f) {
    if (!still.found[f]) continue;
    const Eigen::MatrixXd P = landmarks_in_mesh(map, still.frame(f), still.widths[f], still.heights[f]);
    for (int l = 0; l < map.num_landmarks(); ++l) ms[static_cast<size_t>(l)] += (P.row(l) - map.rest.row(l)).squaredNorm();
  }
  std::vector<std::pair<double, int>> order;
  for (int l = 0; l < map.num_landmarks(); ++l)
    if (map.residual[l] <= max_residual * map.diagonal) order.emplace_back(ms[static_cast<size_t>(l)], l);
  if (static_cast<int>(order.size()) < count)
    throw Error(fmt::format("rigid landmarks: {} landmarks lie on the surface, {} wanted", order.size(), count));
  std::partial_sort(order.begin(), order.begin() + count, order.end());
  std::vector<int> out;
  for (int i = 0; i < count; ++i) out.push_back(order[static_cast<size_t>(i)].second);
  std::sort(out.begin(), out.end());
  return out;
}

Tracks landmark_tracks(const LandmarkMap& map, const Eigen::MatrixXd& rest, const LandmarkFrames& frames,
                       const LandmarkTrackOptions& options, LandmarkTrackInfo* info) {
  if (frames.num_landmarks != map.num_landmarks())
    throw Error(
        fmt::format("landmark tracks: the frames have {} landmarks, the map {}", frames.num_landmarks, map.num_landmarks()));
  if (map.features.empty()) throw Error("landmark tracks: the map observes no feature point (give the map feature points)");
  if (map.rigid.size() < 3)
    throw Error(fmt::format("landmark tracks: {} rigid landmarks on the map; the pose needs 3", map.rigid.size()));
  if (frames.num_found() == 0) throw Error("landmark tracks: no frame has a face");
  for (const auto& o : map.features)
    if (o.vertex < 0 || o.vertex >= rest.rows())
      throw Error(fmt::format("landmark tracks: feature '{}' has vertex {} outside the mesh", o.name, o.vertex));
  LandmarkTrackInfo local;
  LandmarkTrackInfo& inf = info ? *info : local;
  inf = {};
  const Eigen::MatrixXd X = one_euro_filter(frames.coords, options.fps, options.filter);
  const int K = static_cast<int>(map.features.size());
  Tracks t;
  for (const auto& o : map.features) t.names.push_back(o.name);
  std::vector<int> kept;
  for (int f = 0; f < frames.num_frames(); ++f) {
    if (frames.found[f]) kept.push_back(f);
    else inf.skipped.push_back(frames.frames[f]);
  }
  t.positions.resize(static_cast<Eigen::Index>(kept.size()), 3 * K);
  inf.landmark_displacements.resize(static_cast<Eigen::Index>(kept.size()), 3 * frames.num_landmarks);
  const Eigen::Index R = static_cast<Eigen::Index>(map.rigid.size());
  Eigen::MatrixXd src(3, R);
  for (Eigen::Index i = 0; i < R; ++i) src.col(i) = map.rest.row(map.rigid[static_cast<size_t>(i)]).transpose();
  for (size_t row = 0; row < kept.size(); ++row) {
    const int f = kept[row];
    Eigen::MatrixXd lm(frames.num_landmarks, 3);
    for (int l = 0; l < frames.num_landmarks; ++l) lm.row(l) = X.block(f, 3 * l, 1, 3);
    const Eigen::MatrixXd P = landmarks_in_mesh(map, lm, frames.widths[f], frames.heights[f]);
    Eigen::MatrixXd dst(3, R);
    for (Eigen::Index i = 0; i < R; ++i) dst.col(i) = P.row(map.rigid[static_cast<size_t>(i)]).transpose();
    Eigen::Matrix4d T = Eigen::umeyama(src, dst, options.fit_scale);
    // Refit on the rigid landmarks that agree best: a landmark near a brow may still move a little.
    {
      std::vector<std::pair<double, Eigen::Index>> err;
      for (Eigen::Index i = 0; i < R; ++i)
        err.emplace_back((T.topLeftCorner<3, 3>() * src.col(i) + T.topRightCorner<3, 1>() - dst.col(i)).norm(), i);
      std::sort(err.begin(), err.end());
      const Eigen::Index keep = std::max<Eigen::Index>(3, static_cast<Eigen::Index>(std::lround(options.rigid_keep * R)));
      Eigen::MatrixXd s2(3, keep), d2(3, keep);
      for (Eigen::Index i = 0; i < keep; ++i) {
        s2.col(i) = src.col(err[static_cast<size_t>(i)].second);
        d2.col(i) = dst.col(err[static_cast<size_t>(i)].second);
      }
      T = Eigen::umeyama(s2, d2, options.fit_scale);
    }
    const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
    const double s = std::cbrt(sR.determinant());
    const Eigen::Matrix3d Rm = sR / s;
    const Eigen::Vector3d tv = T.topRightCorner<3, 1>();
    double rms = 0;
    for (Eigen::Index i = 0; i < R; ++i) rms += (sR * src.col(i) + tv - dst.col(i)).squaredNorm();
    inf.scale.push_back(s);
    inf.pose_rms.push_back(std::sqrt(rms / static_cast<double>(R)));
    // Head frame: undo the similarity; the displacement of a landmark is its head-frame position
    // less its rest position, so MediaPipe's own bias at rest cancels.
    const Eigen::Matrix3d inv = Rm.transpose() / s;
    for (int l = 0; l < frames.num_landmarks; ++l)
      inf.landmark_displacements.block(static_cast<Eigen::Index>(row), 3 * l, 1, 3) =
          (inv * (P.row(l).transpose() - tv) - map.rest.row(l).transpose()).transpose();
    for (int k = 0; k < K; ++k) {
      const auto& o = map.features[static_cast<size_t>(k)];
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      for (size_t j = 0; j < o.landmarks.size(); ++j) {
        const int l = o.landmarks[j];
        const Eigen::Vector3d head = inv * (P.row(l).transpose() - tv);
        d += o.weights[j] * (head - map.rest.row(l).transpose());
      }
      const Eigen::Vector3d& toward = map.camera.axes.toward;
      d -= (1.0 - options.depth_weight) * d.dot(toward) * toward;
      const Eigen::Vector3d x = Rm * (rest.row(o.vertex).transpose() + d) + tv / s;
      for (int c = 0; c < 3; ++c) t.positions(static_cast<Eigen::Index>(row), 3 * k + c) = static_cast<float>(x[c]);
    }
    RigidPose pose;
    pose.rotation = Eigen::Quaterniond(Rm);
    pose.translation = tv / s;
    t.poses.push_back(pose);
    t.frames.push_back(frames.frames[f]);
  }
  return t;
}

}  // namespace hanimface
