#include "hanimface/tracking/landmark_tracks.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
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

namespace {

/// Refines the similarity T0 (src -> dst, 3 by n each) by Gauss-Newton on residuals whose
/// component along the camera axis is weighted by sqrt(depth_weight): with a weight below 1 the
/// image-plane positions, which MediaPipe measures, decide the rotation more than its depths do.
Eigen::Matrix4d refine_pose(const Eigen::Matrix4d& T0, const Eigen::MatrixXd& src, const Eigen::MatrixXd& dst,
                            const ViewAxes& axes, double depth_weight) {
  Eigen::Matrix3d W;
  W.row(0) = axes.right.transpose();
  W.row(1) = axes.up.transpose();
  W.row(2) = std::sqrt(std::max(0.0, depth_weight)) * axes.toward.transpose();
  double s = std::cbrt(T0.topLeftCorner<3, 3>().determinant());
  Eigen::Matrix3d R = T0.topLeftCorner<3, 3>() / s;
  Eigen::Vector3d t = T0.topRightCorner<3, 1>();
  for (int it = 0; it < 8; ++it) {
    Eigen::Matrix<double, 7, 7> H = Eigen::Matrix<double, 7, 7>::Identity() * 1e-9;
    Eigen::Matrix<double, 7, 1> g = Eigen::Matrix<double, 7, 1>::Zero();
    for (Eigen::Index i = 0; i < src.cols(); ++i) {
      const Eigen::Vector3d q = s * R * src.col(i);
      Eigen::Matrix<double, 3, 7> J;
      J.block<3, 3>(0, 0) << 0, q.z(), -q.y(), -q.z(), 0, q.x(), q.y(), -q.x(), 0;  // -[q]x
      J.col(3) = q;
      J.block<3, 3>(0, 4).setIdentity();
      J = (W * J).eval();
      const Eigen::Vector3d e = W * (q + t - dst.col(i));
      H.noalias() += J.transpose() * J;
      g.noalias() += J.transpose() * e;
    }
    const Eigen::Matrix<double, 7, 1> d = -H.ldlt().solve(g);
    if (!d.allFinite()) break;
    const Eigen::Vector3d w = d.head<3>();
    if (w.norm() > 0) R = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix() * R;
    s *= std::exp(d[3]);
    t += d.tail<3>();
    if (d.norm() < 1e-12) break;
  }
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = s * R;
  T.topRightCorner<3, 1>() = t;
  return T;
}

/// The similarity taking the rigid landmarks of `ref` onto those of `P` (4x4), refitted on the
/// share that agrees best: a landmark near a brow may still move a little.
Eigen::Matrix4d fit_pose(const std::vector<int>& rigid, const Eigen::MatrixXd& ref, const Eigen::MatrixXd& P,
                         const ViewAxes& axes, const LandmarkTrackOptions& options) {
  const Eigen::Index R = static_cast<Eigen::Index>(rigid.size());
  Eigen::MatrixXd src(3, R), dst(3, R);
  for (Eigen::Index i = 0; i < R; ++i) {
    src.col(i) = ref.row(rigid[static_cast<size_t>(i)]).transpose();
    dst.col(i) = P.row(rigid[static_cast<size_t>(i)]).transpose();
  }
  const bool refine = options.pose_depth_weight != 1.0 && options.fit_scale;
  Eigen::Matrix4d T = Eigen::umeyama(src, dst, options.fit_scale);
  if (refine) T = refine_pose(T, src, dst, axes, options.pose_depth_weight);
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
  return refine ? refine_pose(T, s2, d2, axes, options.pose_depth_weight) : T;
}

/// `P` (#L by 3) taken back through the similarity T: x -> (sR)^-1 (x - t).
Eigen::MatrixXd undo(const Eigen::Matrix4d& T, const Eigen::MatrixXd& P) {
  const Eigen::Matrix3d inv = T.topLeftCorner<3, 3>().inverse();
  return ((P.rowwise() - T.topRightCorner<3, 1>().transpose()) * inv.transpose()).eval();
}

/// The pose refitted to the landmarks `use` of `ref` moved by the expression the basis B (3L by k,
/// orthonormal columns) finds in the head frame, alternating (block coordinate descent on one
/// least-squares objective: each step lowers it).
Eigen::Matrix4d fit_pose_joint(const Eigen::MatrixXd& ref, const Eigen::MatrixXd& P, Eigen::Matrix4d T, const Eigen::MatrixXd& B,
                               const std::vector<int>& use, const LandmarkTrackOptions& options) {
  const Eigen::Index L = ref.rows(), U = static_cast<Eigen::Index>(use.size());
  Eigen::MatrixXd src(3, U), dst(3, U);
  for (Eigen::Index i = 0; i < U; ++i) dst.col(i) = P.row(use[static_cast<size_t>(i)]).transpose();
  for (int it = 0; it < options.joint_iterations; ++it) {
    const Eigen::MatrixXd D = undo(T, P) - ref;
    Eigen::VectorXd d(3 * L);
    for (Eigen::Index l = 0; l < L; ++l) d.segment<3>(3 * l) = D.row(l).transpose();
    const Eigen::VectorXd e = B * (B.transpose() * d);
    for (Eigen::Index i = 0; i < U; ++i) {
      const Eigen::Index l = use[static_cast<size_t>(i)];
      src.col(i) = ref.row(l).transpose() + e.segment<3>(3 * l);
    }
    T = Eigen::umeyama(src, dst, options.fit_scale);
  }
  return T;
}

/// The row (of `head`, frames' head-frame landmarks flattened) nearest the per-coordinate median
/// over the rows: the sequence's most typical face, which in a performance that returns to rest
/// between expressions, or in speech, is the least expressive one.
size_t typical_row(const std::vector<Eigen::MatrixXd>& head) {
  const size_t F = head.size();
  const Eigen::Index n = head.front().size();
  Eigen::VectorXd median(n);
  std::vector<double> column(F);
  for (Eigen::Index c = 0; c < n; ++c) {
    for (size_t f = 0; f < F; ++f) column[f] = head[f].data()[c];
    std::nth_element(column.begin(), column.begin() + static_cast<std::ptrdiff_t>(F / 2), column.end());
    median[c] = column[F / 2];
  }
  size_t best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (size_t f = 0; f < F; ++f) {
    const double d = (Eigen::Map<const Eigen::VectorXd>(head[f].data(), n) - median).squaredNorm();
    if (d < best_d) best_d = d, best = f;
  }
  return best;
}

/// Which kept row is the performer's neutral (-1: the map's rest render), by the options.
int neutral_row(const LandmarkMap& map, const LandmarkFrames& frames, const std::vector<int>& kept,
                const std::vector<Eigen::MatrixXd>& P, const LandmarkTrackOptions& options) {
  if (options.neutral == NeutralReference::Rest) return -1;
  if (options.neutral == NeutralReference::Frame) {
    for (size_t row = 0; row < kept.size(); ++row)
      if (frames.frames[kept[row]] == options.neutral_frame) return static_cast<int>(row);
    const bool present = std::find(frames.frames.begin(), frames.frames.end(), options.neutral_frame) != frames.frames.end();
    throw Error(
        fmt::format("landmark tracks: neutral frame {} {}", options.neutral_frame,
                    present ? "has no face"
                            : fmt::format("is not among the frames ({} to {})", frames.frames.front(), frames.frames.back())));
  }
  std::vector<Eigen::MatrixXd> head;
  for (const Eigen::MatrixXd& p : P) head.push_back(undo(fit_pose(map.rigid, map.rest, p, map.camera.axes, options), p));
  return static_cast<int>(typical_row(head));
}

}  // namespace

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
  const int L = frames.num_landmarks;
  Tracks t;
  for (const auto& o : map.features) t.names.push_back(o.name);
  std::vector<int> kept;
  std::vector<Eigen::MatrixXd> P;  // per kept frame, its landmarks in mesh coordinates
  for (int f = 0; f < frames.num_frames(); ++f) {
    if (!frames.found[f]) {
      inf.skipped.push_back(frames.frames[f]);
      continue;
    }
    kept.push_back(f);
    Eigen::MatrixXd lm(L, 3);
    for (int l = 0; l < L; ++l) lm.row(l) = X.block(f, 3 * l, 1, 3);
    P.push_back(landmarks_in_mesh(map, lm, frames.widths[f], frames.heights[f]));
  }
  // The reference face the displacements are measured from. The map's rest render is the mesh
  // itself; a performer's neutral frame is their own face, placed on the mesh by a similarity (T0)
  // of the rigid landmarks, so that the identity between the two does not arrive as expression.
  const int nrow = neutral_row(map, frames, kept, P, options);
  inf.neutral_frame = nrow < 0 ? -1 : frames.frames[kept[static_cast<size_t>(nrow)]];
  const Eigen::MatrixXd& ref = nrow < 0 ? map.rest : P[static_cast<size_t>(nrow)];
  const Eigen::Matrix4d T0 =
      nrow < 0 ? Eigen::Matrix4d::Identity() : fit_pose(map.rigid, map.rest, ref, map.camera.axes, options);
  const Eigen::MatrixXd ref_mesh = undo(T0, ref);  // the reference in the mesh's frame (map.rest at rest)
  t.positions.resize(static_cast<Eigen::Index>(kept.size()), 3 * K);
  inf.landmark_displacements.resize(static_cast<Eigen::Index>(kept.size()), 3 * L);
  const Eigen::Index R = static_cast<Eigen::Index>(map.rigid.size());
  const Eigen::MatrixXd& B = options.expression_basis;
  if (B.size() != 0 && B.rows() != 3 * L)
    throw Error(fmt::format("landmark tracks: the expression basis has {} rows, expected {} (3 per landmark)", B.rows(), 3 * L));
  std::vector<int> near_surface;
  for (int l = 0; l < L; ++l)
    if (map.residual[l] <= 0.03 * map.diagonal) near_surface.push_back(l);
  for (size_t row = 0; row < kept.size(); ++row) {
    const int f = kept[row];
    // The head pose: the mesh's frame to this frame, through the reference face.
    Eigen::Matrix4d T = nrow < 0 ? fit_pose(map.rigid, map.rest, P[row], map.camera.axes, options)
                                 : Eigen::Matrix4d(fit_pose(map.rigid, ref, P[row], map.camera.axes, options) * T0);
    if (B.size() != 0 && near_surface.size() >= 3) T = fit_pose_joint(ref_mesh, P[row], T, B, near_surface, options);
    const Eigen::Matrix3d sR = T.topLeftCorner<3, 3>();
    const double s = std::cbrt(sR.determinant());
    const Eigen::Matrix3d Rm = sR / s;
    const Eigen::Vector3d tv = T.topRightCorner<3, 1>();
    double rms = 0;
    for (Eigen::Index i = 0; i < R; ++i) {
      const int l = map.rigid[static_cast<size_t>(i)];
      rms += (sR * ref_mesh.row(l).transpose() + tv - P[row].row(l).transpose()).squaredNorm();
    }
    inf.scale.push_back(s);
    inf.pose_rms.push_back(std::sqrt(rms / static_cast<double>(R)));
    // Head frame: undo the pose; a landmark's displacement is its head-frame position less the
    // reference's, so MediaPipe's own bias (and, with a neutral frame, the performer's identity) cancels.
    const Eigen::MatrixXd D = undo(T, P[row]) - ref_mesh;
    for (int l = 0; l < L; ++l) inf.landmark_displacements.block(static_cast<Eigen::Index>(row), 3 * l, 1, 3) = D.row(l);
    for (int k = 0; k < K; ++k) {
      const auto& o = map.features[static_cast<size_t>(k)];
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      for (size_t j = 0; j < o.landmarks.size(); ++j) d += o.weights[j] * D.row(o.landmarks[j]).transpose();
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

Tracks bridge_missing_frames(const Tracks& tracks, const std::vector<int>& frames) {
  if (tracks.num_frames() == 0) throw Error("tracks: no frame to bridge from");
  if (static_cast<int>(tracks.frames.size()) != tracks.num_frames())
    throw Error("tracks: frame numbers and positions differ in count");
  Tracks out;
  out.names = tracks.names;
  out.observed = tracks.observed;
  out.positions.resize(static_cast<Eigen::Index>(frames.size()), tracks.positions.cols());
  const bool posed = !tracks.poses.empty();
  size_t next = 0;  // the first held frame at or after the current one
  for (size_t i = 0; i < frames.size(); ++i) {
    const double f = frames[i];
    while (next < tracks.frames.size() && tracks.frames[next] < f) ++next;
    const Eigen::Index r = static_cast<Eigen::Index>(i);
    size_t a = next, b = next;  // interpolate between held frames a <= f <= b
    if (next == tracks.frames.size()) a = b = next - 1;
    else if (tracks.frames[next] != f && next > 0) a = next - 1;
    const double u = a == b ? 0.0 : (f - tracks.frames[a]) / (tracks.frames[b] - tracks.frames[a]);
    const Eigen::Index ra = static_cast<Eigen::Index>(a), rb = static_cast<Eigen::Index>(b);
    const float w = static_cast<float>(u);
    out.positions.row(r) = (1.0f - w) * tracks.positions.row(ra) + w * tracks.positions.row(rb);
    if (posed) {
      RigidPose p;
      p.rotation = tracks.poses[a].rotation.slerp(u, tracks.poses[b].rotation);
      p.translation = (1.0 - u) * tracks.poses[a].translation + u * tracks.poses[b].translation;
      out.poses.push_back(p);
    }
    out.frames.push_back(f);
  }
  return out;
}

}  // namespace hanimface
