#pragma once
/// \file Feature points from what a tracker sees, for the closed loop (tracking/closed_loop.hpp).
/// A camera never sees the teeth, tongue, mouth lining, ears or the back of the head; tracks of a
/// face from video give only some of a model's feature points. The missing points' displacements
/// are filled from the observed ones by one linear map W (3#missing by 3#observed), so the whole
/// decode stays linear in what was seen (the model's own fill, from what its .hfm stores, is
/// expression/missing_points.hpp; this one is fitted from training frames at hand, and can learn
/// the tracker's response to them):
/// - geometry: a radial basis interpolation (phi = r with an affine part) of the observed
///   displacements over the feature points' rest positions, the same for x, y and z;
/// - training, where given: a ridge regression of the missing displacements on the observed ones
///   over training frames, shrunk towards the geometric map, so that directions the training never
///   excited fall back to geometry instead of to zero (docs/method.md, "Design points"), with an absolute floor;
/// - training seen through the tracker, where given: the observed displacements are measurements
///   (a tracker's landmarks underestimate motion, most of all along the camera axis), so every
///   feature point, the observed ones too, is regressed on the measured ones of the training
///   frames, shrunk towards the geometric map (identity for the observed points).

#include "hanimface/expression/codec.hpp"
#include "hanimface/mesh/space_interpolation.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace hanimface {

struct MissingPointOptions {
  RbfOptions rbf;
  /// Ridge weight relative to the observed displacements' mean training energy per coordinate.
  double ridge_relative = 1e-3;
  /// Absolute floor of the ridge weight: as if every observed coordinate had moved this fraction of
  /// the bounding-box diagonal in every training frame.
  double ridge_floor = 1e-3;
};

/// Fills the missing feature points' displacements (head frame) from the observed ones.
class MissingPointFill {
 public:
  /// `rest` #V by 3, `features` #K feature vertices, `observed` indices into 0..K-1 (ascending, no
  /// repeats, at least 4 not in one plane for the geometric map). `training` (optional, #F by 3K
  /// feature displacements) fits the regression. Error on out-of-range or repeated indices.
  /// `measured` (optional, #F by 3#observed): the observed points' displacements in the same
  /// training frames as a tracker measured them; the map then also re-estimates the observed points.
  void fit(const Eigen::MatrixXd& rest, const std::vector<int>& features, const std::vector<int>& observed,
           const MatrixXfR* training = nullptr, const MissingPointOptions& options = {}, const MatrixXfR* measured = nullptr);
  /// #F by 3#observed (in the order of `observed`) to #F by 3K displacements of every feature point.
  MatrixXfR fill(const MatrixXfR& observed_displacements) const;
  /// A fill from its maps (a saved calibration): `K` feature points, `observed` ascending indices,
  /// `map` 3#missing by 3#observed, `observed_map` 3#observed by 3#observed. Error on other sizes.
  static MissingPointFill from_maps(int K, const std::vector<int>& observed, Eigen::MatrixXd map, Eigen::MatrixXd observed_map,
                                    bool trained);
  int num_features() const { return K_; }
  const std::vector<int>& observed() const { return observed_; }
  const std::vector<int>& missing() const { return missing_; }
  bool trained() const { return trained_; }
  /// 3#missing by 3#observed.
  const Eigen::MatrixXd& map() const { return W_; }
  /// 3#observed by 3#observed: the identity unless fitted on measured displacements.
  const Eigen::MatrixXd& observed_map() const { return Wobs_; }

 private:
  int K_ = 0;
  std::vector<int> observed_, missing_;
  Eigen::MatrixXd W_, Wobs_;
  bool trained_ = false;
};

/// Indices into the model's regions of the tracks' names; Error naming the first name the model
/// does not have, or a repeated one.
std::vector<int> observed_regions(const FaceModel& model, const std::vector<std::string>& names);

/// Full tracks (every model region, in model order, with the tracks' poses) from tracks of only
/// some regions: their displacements in the head frame through `fill` (fitted with
/// observed_regions of these names). Decoding the result is the missing-points decode.
Tracks complete_tracks(const FaceModel& model, const Tracks& partial, const MissingPointFill& fill);

}  // namespace hanimface
