#pragma once
/// \file Feature-point tracks of one face played on another face's model (docs/retarget.md,
/// "Tracks from another face").
///
/// The two models share feature points by name (the catalog's region names). Each shared point's
/// displacement in the source's head frame is carried into the target's:
/// - turned and scaled by the similarity (Umeyama) of the shared points' rest positions, the
///   faces' global frame and size;
/// - optionally (TrackTransferOptions::local_frames) also by the point's local frame: the
///   similarity, after the global one, between its own and its neighbouring regions' rest points on
///   the two faces (the drivers of its region in the source model). It helps where one face is a
///   smooth bend of the other and hurts between faces made by different artists (docs/retarget.md),
///   so it is off by default;
/// - the head pose conjugated by the global similarity (the same rotation, its translation in the
///   target's size).
/// Target points the source does not have are left to the target model's fill (Tracks::observed).

#include "hanimface/expression/codec.hpp"
#include "hanimface/landmarks/transfer.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace hanimface {

struct TrackTransferOptions {
  /// Carry each point's displacement through its local frame too (false: the global similarity only).
  bool local_frames = false;
  /// A point's local scale relative to the global one is kept within [1 / this, this].
  double max_local_scale = 2.0;
  /// Fewest shared points for the global similarity.
  int min_shared = 4;
};

struct TrackTransfer {
  Tracks tracks;                    ///< over the target model's points; observed = shared
  int shared = 0;                   ///< feature points both models have
  std::vector<std::string> unused;  ///< source points the target does not have
  Similarity similarity;            ///< of the shared points' rest positions, source to target
};

/// The tracks of `source` (its region names) as tracks of `target`. Error naming both models' point
/// counts when fewer than options.min_shared points are shared, or when the tracks are not over the
/// source's points.
TrackTransfer transfer_tracks(const FaceModel& source, const FaceModel& target, const Tracks& source_tracks,
                              const TrackTransferOptions& options = {});

}  // namespace hanimface
