#pragma once
/// \file Which vertices of the mouth interior ride on the mandible and which on the skull, and the
/// mandible's motion as a linear function of its feature points.
///
/// The region catalog binds every region to a bone through its LOE 1 ancestor's H-Anim feature:
/// Lower_teeth and Tongue to `jaw`, Upper_teeth to `skull`. A partition spreads these labels badly
/// inside the mouth (the gums and tongue are one mesh with only tongue feature points on it, and a
/// tooth without a feature point joins the nearest one, sometimes in the other jaw), so the binding
/// is decided per vertex from the geometry: teeth are the connected components labelled only with
/// teeth regions; one holding a teeth feature point takes its region's bone, any other goes by the
/// side of the occlusal plane its centroid lies on (halfway between the upper and the lower teeth
/// that hold feature points); every other vertex of a teeth or tongue region takes the bone of the
/// nearest tooth vertex, except that a tongue-region vertex nearer to its region's point than to
/// any tooth is the tongue's body and rides on the mandible. On ICT-FaceKit that binds 95% of the
/// gums and tongue as jawOpen moves them (docs/codec.md).
///
/// The mandible is rigid, and a rigid motion is affine: the least-squares affine fit to the jaw
/// feature points' displacements reproduces it exactly, and the fitted field at a position x is a
/// fixed linear combination of those displacements, with the same weights for x, y and z. Those
/// weights are the codec's prior for a jaw-bound vertex; a skull-bound one's prior is no motion
/// (the head pose is removed before fitting).

#include "hanimface/mesh/mesh.hpp"
#include "hanimface/mesh/topology.hpp"

#include <Eigen/Core>

#include <string>
#include <vector>

namespace hanimface {

enum class Bone : signed char { None = -1, Skull = 0, Jaw = 1 };

struct JawBinding {
  std::vector<Bone> bone;         ///< per vertex; None outside teeth and tongue regions
  std::vector<int> jaw_features;  ///< feature point (region) indices on the mandible
  /// Per vertex: lines the mouth (not on a bone, and much nearer to a bone-bound vertex than to its
  /// region's representative: the mouth socket behind the lips, the inner lips; lining_factor).
  std::vector<char> lining;
  /// 4 by #jaw_features: the affine fit's coefficients [a0; A] from the jaw features' displacements.
  Eigen::MatrixXd affine;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();  ///< the jaw features' mean rest position
  bool active() const { return !jaw_features.empty(); }
  /// Weights over jaw_features giving the fitted mandible displacement at rest position x.
  Eigen::VectorXd weights_at(const Eigen::Vector3d& x) const;
};

struct JawBindingOptions {
  /// The jaw feature points must span 3D: the smallest singular value of their centred positions
  /// at least this fraction of the largest, otherwise no binding (an affine fit would extrapolate).
  double min_spread = 0.05;
  /// A vertex on no bone lines the mouth when a bone-bound vertex is nearer than this fraction of
  /// the distance to its region's representative. At 1 the lip skin of a face with thin lips over
  /// its teeth counts as lining (the procedural head: 1,424 skin vertices); at 0.5 none does there,
  /// and ICT-FaceKit's mouth socket stays lining (1,996 of its 2,046 vertices).
  double lining_factor = 0.5;
};

/// The binding for a labelled mesh whose regions are named as in the catalog at `loe`. Inactive
/// (empty jaw_features, every bone None) when the regions carry fewer than 4 jaw feature points,
/// they do not span 3D, or no teeth are found. `adjacency` over mesh.V.
JawBinding bind_jaw(const Mesh& mesh, const Adjacency& adjacency, const Eigen::VectorXi& labels,
                    const std::vector<int>& feature_vertices, const std::vector<std::string>& region_names, int loe,
                    const JawBindingOptions& options = {});

}  // namespace hanimface
