#pragma once
/// \file Where the eyelids and the lips meet: the gap of each opening, found from a face's feature
/// points, and how much of it a displacement closes. A blink must close the target's own lids, a
/// mouthClose bring its own lips together (docs/retarget.md): the retarget measures the gap on
/// both faces and the evaluation judges it.

#include "hanimface/mesh/annotations.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <optional>
#include <string>
#include <vector>

namespace hanimface {

/// The face's left and up directions from its feature points: left from the mirrored pairs
/// (`Left_x` minus `Right_x`), up from the chin to the forehead and brows, made orthogonal.
/// Nothing when the points give neither.
struct FaceAxes {
  Eigen::Vector3d left, up;
};
std::optional<FaceAxes> face_axes(const FeaturePoints& points);

enum class Opening { LeftEye, RightEye, Mouth };
/// "left eye", "right eye", "mouth".
const char* opening_name(Opening o);

/// The opening an ARKit-style shape closes by its name: eyeBlink_L / eyeBlinkLeft the left eye,
/// eyeBlink_R the right one, mouthClose the mouth (the lips jawOpen parts); nothing for others.
std::optional<Opening> closed_by(const std::string& shape_name);

/// One opening of a face: the lowest vertex of its upper lid (lip) and the highest of its lower
/// one, along the face's up, in a column a fifth of the opening wide through its middle and within a
/// quarter of the opening behind the lid's frontmost point there (not the inside of a socket); the
/// vertices of both lids (lips).
struct OpeningGap {
  int upper = -1, lower = -1;
  Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  double width = 0.0;           ///< of the opening along the face's left
  std::vector<int> upper_part;  ///< vertices of the upper lid (lip) regions
  std::vector<int> lower_part;
  double gap(const Eigen::MatrixXd& V, const Eigen::MatrixXd* d1 = nullptr, const Eigen::MatrixXd* d2 = nullptr) const;
};

/// The opening of `mesh` from its points and the region of every vertex (FaceAnatomy::region:
/// the point whose grown region holds it): the lids are the regions under the LOE 1 regions
/// `<Side>_upper_eyelid` and `<Side>_lower_eyelid`, the lips those under the upper and lower
/// vermilion. Nothing when the points do not name them.
std::optional<OpeningGap> find_opening(const Mesh& mesh, const FeaturePoints& points, const Eigen::VectorXi& region, Opening o);

/// The share of the gap that `delta` closes: 1 - gap after / gap before, the gap before being the
/// rest's or, with `base`, the gap with base applied (mouthClose closes what jawOpen opens).
/// NaN when the gap before is nil.
double closure(const Mesh& mesh, const OpeningGap& g, const Eigen::MatrixXd& delta, const Eigen::MatrixXd* base = nullptr);

}  // namespace hanimface
