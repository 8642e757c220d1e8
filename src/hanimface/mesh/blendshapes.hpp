#pragma once
/// \file A blendshape set (neutral mesh plus named shape deltas) and weight curves that drive it.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace hanimface {

/// Named expression shapes of one topology: shape s moves vertex v by deltas.row(s)[3v..3v+2].
struct BlendshapeSet {
  Mesh neutral;
  std::vector<std::string> names;  ///< #shapes
  MatrixXfR deltas;                ///< #shapes by 3#V, shape minus neutral
  int num_shapes() const { return static_cast<int>(names.size()); }
  /// Index of a shape by name, -1 when absent.
  int find(const std::string& name) const;
};

/// Weights over time: W(k, s) is the weight of shape names[s] at frame k.
struct WeightCurves {
  std::vector<std::string> names;  ///< #shapes named by the curves
  MatrixXfR W;                     ///< #frames by #shapes
  std::vector<double> times;       ///< #frames, seconds
  double fps = 30.0;
  /// Rigid head rotation per frame, radians: #frames by 3 (yaw, pitch, roll), or empty. Yaw turns
  /// about the mesh's up axis (+Y), pitch about the subject's left (+X), roll about the front
  /// (+Z), each right-handed: positive yaw turns the face toward the subject's left, positive
  /// pitch lowers the chin, positive roll tips the head toward the subject's right shoulder.
  Eigen::MatrixXd head_rotation;
  /// Eye rotations per frame, radians, same axes: #frames by 6 (left eye yaw, pitch, roll, right
  /// eye yaw, pitch, roll), or empty.
  Eigen::MatrixXd eye_rotation;
};

/// frames(k) = neutral + sum_s W(k,s) * delta_s for every frame of the curves. Curve names must
/// all be shapes of the set (Error naming the first unknown one); shapes without a curve stay at 0.
/// Eye rotations, when the curves have them, then turn each eyeball (find_eyeballs) about its
/// centre: only when no shape of the curves already moves the eyeball vertices (ICT-FaceKit's
/// eyeLook shapes do) and the mesh has both eyeballs; else they are skipped with a warning. The
/// head rotation, last, turns every vertex about head_pivot(neutral).
Animation evaluate_blendshapes(const BlendshapeSet& set, const WeightCurves& curves);

/// The point a rigid head rotation turns about: the middle of the bottom face of the bounding box
/// (a head-and-neck mesh turns where its neck is cut).
Eigen::Vector3d head_pivot(const Mesh& mesh);

/// R = Ry(yaw) Rx(pitch) Rz(roll) in the convention of WeightCurves::head_rotation.
Eigen::Matrix3d yaw_pitch_roll(double yaw, double pitch, double roll);

/// An eyeball of a mesh: its vertices, the centre and radius of its sphere.
struct Eyeball {
  std::vector<int> vertices;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0.0;
};
/// The left (+X) and right eyeballs, or an empty result when the mesh does not have exactly one on
/// each side. An eyeball is the parts named `*eyeball*`, `*sclera*`, `*iris*` or `*cornea*` with
/// `left`/`l_`/`_l` or `right`/`r_`/`_r` in the name (the procedural head; ICT-FaceKit's
/// `M_ScleraLeft`, `M_IrisLeft` materials), else a connected component whose vertices lie on a sphere (RMS within 5%
/// of its radius, all around its centre, radius under 10% of the bounding-box diagonal) together
/// with the components inside that sphere (an iris); the pair is the two largest such spheres of
/// similar radius on either side of the midline.
std::vector<Eyeball> find_eyeballs(const Mesh& mesh);

/// One frame per shape at weight 1 (the shape itself), frame names = shape names.
Animation shapes_as_frames(const BlendshapeSet& set);

}  // namespace hanimface
