#include "hanimface/retarget/track_transfer.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>
#include <Eigen/SVD>

#include <algorithm>
#include <unordered_map>

namespace hanimface {

namespace {

Eigen::Vector3d rest_point(const FaceModel& m, int j) {
  return m.mesh.V.row(m.feature_vertices[static_cast<size_t>(j)]).transpose();
}

// Whether a neighbourhood spans a plane at least (a line of points gives no rotation about it).
bool spans_a_plane(const Eigen::MatrixXd& P) {
  if (P.rows() < 4) return false;
  const Eigen::MatrixXd c = P.rowwise() - P.colwise().mean();
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::MatrixXd>(c).singularValues();
  return sv[0] > 0.0 && sv[1] > 0.2 * sv[0];
}

}  // namespace

TrackTransfer transfer_tracks(const FaceModel& source, const FaceModel& target, const Tracks& source_tracks,
                              const TrackTransferOptions& options) {
  const int Ks = source.num_features(), Kt = target.num_features();
  if (source_tracks.positions.cols() != 3 * Ks)
    throw Error(fmt::format("retarget tracks: the tracks have {} feature points, the source model {}",
                            source_tracks.positions.cols() / 3, Ks));
  std::unordered_map<std::string, int> in_source;
  for (int j = 0; j < Ks; ++j) in_source.emplace(source.region_names[static_cast<size_t>(j)], j);
  // source_of[t]: the source point of target point t, -1 when the source has none.
  std::vector<int> source_of(static_cast<size_t>(Kt), -1), target_of(static_cast<size_t>(Ks), -1);
  TrackTransfer out;
  for (int t = 0; t < Kt; ++t)
    if (const auto it = in_source.find(target.region_names[static_cast<size_t>(t)]); it != in_source.end()) {
      source_of[static_cast<size_t>(t)] = it->second;
      target_of[static_cast<size_t>(it->second)] = t;
      ++out.shared;
    }
  if (out.shared < options.min_shared)
    throw Error(
        fmt::format("retarget tracks: the source model ({} points) and the target model ({} points) share {} "
                    "feature points by name, at least {} are needed",
                    Ks, Kt, out.shared, options.min_shared));
  for (int j = 0; j < Ks; ++j)
    if (target_of[static_cast<size_t>(j)] < 0) out.unused.push_back(source.region_names[static_cast<size_t>(j)]);

  Eigen::MatrixXd A(out.shared, 3), B(out.shared, 3);
  for (int t = 0, i = 0; t < Kt; ++t)
    if (const int j = source_of[static_cast<size_t>(t)]; j >= 0) {
      A.row(i) = rest_point(source, j).transpose();
      B.row(i++) = rest_point(target, t).transpose();
    }
  out.similarity = fit_similarity(A, B);
  const Similarity& global = out.similarity;

  // Per target point, the map of a source displacement into the target's head frame.
  std::vector<int> block_of(static_cast<size_t>(Ks), -1);
  for (size_t b = 0; b < source.blocks.size(); ++b)
    if (source.blocks[b].region >= 0 && source.blocks[b].region < Ks)
      block_of[static_cast<size_t>(source.blocks[b].region)] = static_cast<int>(b);
  std::vector<Eigen::Matrix3d> carry(static_cast<size_t>(Kt), Eigen::Matrix3d::Zero());
  for (int t = 0; t < Kt; ++t) {
    const int j = source_of[static_cast<size_t>(t)];
    if (j < 0) continue;
    Eigen::Matrix3d local = Eigen::Matrix3d::Identity();
    if (options.local_frames && block_of[static_cast<size_t>(j)] >= 0) {
      std::vector<int> hood;  // source points, the point itself first
      for (int d : source.blocks[static_cast<size_t>(block_of[static_cast<size_t>(j)])].drivers)
        if (d >= 0 && d < Ks && target_of[static_cast<size_t>(d)] >= 0 && std::find(hood.begin(), hood.end(), d) == hood.end())
          hood.push_back(d);
      if (std::find(hood.begin(), hood.end(), j) == hood.end()) hood.insert(hood.begin(), j);
      Eigen::MatrixXd P(static_cast<Eigen::Index>(hood.size()), 3), Q(static_cast<Eigen::Index>(hood.size()), 3);
      for (size_t h = 0; h < hood.size(); ++h) {
        P.row(static_cast<Eigen::Index>(h)) = global.apply(rest_point(source, hood[h])).transpose();
        Q.row(static_cast<Eigen::Index>(h)) = rest_point(target, target_of[static_cast<size_t>(hood[h])]).transpose();
      }
      if (spans_a_plane(P) && spans_a_plane(Q)) {
        const Similarity s = fit_similarity(P, Q);
        const double scale = std::clamp(s.s, 1.0 / options.max_local_scale, options.max_local_scale);
        local = scale * s.R;
      }
    }
    carry[static_cast<size_t>(t)] = global.s * local * global.R;
  }

  const MatrixXfR dr = feature_displacements(source, source_tracks);
  const int F = source_tracks.num_frames();
  Tracks& tr = out.tracks;
  tr.names = target.region_names;
  tr.frames = source_tracks.frames;
  tr.positions.resize(F, 3 * Kt);
  tr.observed.assign(static_cast<size_t>(Kt), 0);
  for (int t = 0; t < Kt; ++t) tr.observed[static_cast<size_t>(t)] = source_of[static_cast<size_t>(t)] >= 0 ? 1 : 0;
  // The head pose conjugated by the similarity: x -> S M S^-1 x, S(x) = sRx + t.
  if (!source_tracks.poses.empty()) {
    const Eigen::Quaterniond Rg(global.R);
    for (const RigidPose& p : source_tracks.poses) {
      RigidPose q;
      q.rotation = (Rg * p.rotation * Rg.conjugate()).normalized();
      q.translation = global.s * global.R * p.translation + global.t - (q.rotation * global.t);
      tr.poses.push_back(q);
    }
  }
  for (int k = 0; k < F; ++k)
    for (int t = 0; t < Kt; ++t) {
      Eigen::Vector3d x = rest_point(target, t);
      if (const int j = source_of[static_cast<size_t>(t)]; j >= 0)
        x += carry[static_cast<size_t>(t)] * dr.block(k, 3 * j, 1, 3).transpose().cast<double>();
      if (!tr.poses.empty()) x = tr.poses[static_cast<size_t>(k)].apply(x);
      tr.positions.block(k, 3 * t, 1, 3) = x.transpose().cast<float>();
    }
  return out;
}

}  // namespace hanimface
