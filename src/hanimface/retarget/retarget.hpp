#pragma once
/// \file Carrying expression shapes from one face to another (docs/retarget.md).
///
/// Three ways, on the same correspondence (retarget/correspondence.hpp):
/// - `Surface` (the default): each target skin vertex takes the displacement of its point on the
///   warped source skin, smoothed over the source to the target's own resolution, rotated and
///   scaled by the similarity between the faces; eyeballs and teeth move rigidly with their source
///   counterparts (the rotation of the source's eyeball about the target's centre; the source
///   bone's rigid motion carried through the similarity), and a target's lower teeth whose source
///   has none follow the rigid motion of its chin's skin.
/// - `DeformationTransfer`: Sumner and Popović 2004 (retarget/deformation_transfer.hpp).
/// - `RbfWarp`: the shared feature points' displacements, turned and scaled by the similarity,
///   interpolated over the target by an RBF (phi = r): what a user gets from points alone.
/// A shape that moves anatomy the target lacks (teeth on a face mask) loses that part, and says so.

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/retarget/correspondence.hpp"
#include "hanimface/retarget/deformation_transfer.hpp"

#include <Eigen/Core>

#include <memory>
#include <string>
#include <vector>

namespace hanimface {

class Progress;

enum class RetargetMethod { Surface, DeformationTransfer, RbfWarp };
/// "surface", "deformation-transfer" (or "dt"), "rbf"; Error listing them otherwise.
RetargetMethod parse_retarget_method(const std::string& name);
std::string retarget_method_name(RetargetMethod method);

struct RetargetOptions {
  /// Smoothing of the source's displacements before they are sampled, as a radius in the target's
  /// mean edge lengths: the detail of a finer source that the target cannot show is not carried
  /// (0: none).
  double smoothing = 1.0;
  /// A target vertex further than this share of the face size from the warped source's surface
  /// takes less of its motion, none beyond twice the distance: surface the source lacks stays put.
  double reach = 0.05;
  /// A shape whose motion lies by more than this share (of its squared displacement) on anatomy
  /// the target lacks gets a warning.
  double missing_share = 0.05;
  CorrespondenceOptions correspondence;
  DeformationTransferOptions deformation_transfer;
};

/// What a shape lost: per anatomy the target lacks, the share of the shape's motion on it.
struct MissingMotion {
  Anatomy anatomy = Anatomy::Skin;
  double share = 0.0;
};

/// Carries shapes of `source` to `target`: the correspondence is made once, then each shape is a
/// few products (the deformation transfer's system is factorised per shape).
class Retargeter {
 public:
  /// Error as correspond(); the points are matched by name.
  Retargeter(const Mesh& source, const FeaturePoints& source_points, const Mesh& target, const FeaturePoints& target_points,
             const RetargetOptions& options = {});
  ~Retargeter();
  Retargeter(Retargeter&&) noexcept;
  Retargeter& operator=(Retargeter&&) noexcept;

  const Correspondence& correspondence() const;
  /// The target displacements (#V_target by 3) of a source shape (#V_source by 3 displacements).
  Eigen::MatrixXd carry(const Eigen::MatrixXd& source_delta, RetargetMethod method = RetargetMethod::Surface) const;
  /// The parts of the shape's motion on anatomy the target lacks, above options.missing_share.
  std::vector<MissingMotion> missing(const Eigen::MatrixXd& source_delta) const;
  /// Every shape of `source` (over the source mesh given at construction) onto the target: a set
  /// over the target mesh with the source's names. One warning line per shape that lost motion.
  BlendshapeSet carry_all(const BlendshapeSet& source, RetargetMethod method, std::vector<std::string>* warnings = nullptr,
                          Progress* progress = nullptr) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hanimface
