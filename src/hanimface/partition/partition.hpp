#pragma once
/// \file Region partitioning from feature points (paper §2): repetitive region expansion (by
/// rounds, or by edge-length distance), clustered PCA (Sattler, Sarlette, Klein, SCA 2005), and
/// the paper's hybrid of the two.

#include "hanimface/mesh/mesh.hpp"

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

enum class PartitionMethod {
  Expand,        ///< repetitive region expansion: all regions grow by one ring of neighbours per round
  Geodesic,      ///< expansion by edge-length distance (multi-source Dijkstra)
  ClusteredPca,  ///< Sattler et al.: k-means-like iteration with per-region PCA bases
  Hybrid,        ///< expansion, then boundary vertices move to the region whose basis fits them best
};
PartitionMethod parse_partition_method(const std::string& name);  ///< expand|geodesic|cpca|hybrid
std::string method_name(PartitionMethod method);

/// What happens to a connected component that holds no feature point (ICT-FaceKit has 32 teeth,
/// eyelashes, lacrimal fluid ... as separate components).
enum class OrphanRule {
  /// The whole component joins the region of the feature point nearest to it in space; where its
  /// part (OBJ object, group and material) holds feature points on other components, the region of
  /// the seeded component of that part whose centroid is nearest (a tooth joins a tooth).
  NearestFeature,
  Static,  ///< the component gets label -1 ("static") and takes no part in the motion model
};

struct PartitionOptions {
  PartitionMethod method = PartitionMethod::Expand;
  OrphanRule orphans = OrphanRule::NearestFeature;
  int basis = 4;                  ///< PCA basis vectors per region (cpca, hybrid)
  int max_iterations = 50;        ///< cpca and hybrid iteration limit
  double tolerance = 1e-3;        ///< stop when the relative change of the total error is below this
  bool kmeans_plus_plus = false;  ///< cpca: k-means++ centres instead of the feature points
  /// cpca: skip the residuals of regions that a bound proves cannot be a vertex's least (the bound
  /// follows how far each region's mean and subspace moved since the residual was computed). The
  /// assignments are those of computing every changed region's residuals; off only to check that.
  bool prune = true;
  /// cpca, hybrid: start each region's eigen-solve from its previous basis (same convergence test).
  bool warm_start = true;
  unsigned seed = 1;             ///< for k-means++
  bool progress = true;          ///< progress bar on a terminal
  bool measure_recovery = true;  ///< fill Partition::recovery_rmse when an animation is given
};

/// One iteration of cpca or hybrid.
struct PartitionIteration {
  double error = 0.0;  ///< total squared reconstruction error after the iteration
  int moved = 0;       ///< vertices that changed region
  double seconds = 0.0;
};

struct Partition {
  Eigen::VectorXi labels;  ///< #V region index (index into the feature points), -1 static
  std::vector<int> feature_vertices;
  std::vector<PartitionIteration> history;  ///< empty for expansion
  /// Linear PCA recovery error with `basis` vectors per region: RMSE per vertex and frame in mesh
  /// units (0 when no animation was given).
  double recovery_rmse = 0.0;
  int num_regions() const { return static_cast<int>(feature_vertices.size()); }
};

/// Partition `mesh` into one region per feature vertex. `anim` is needed for ClusteredPca and
/// Hybrid (Error otherwise), and when given the recovery error is measured for any method.
/// Errors: a feature vertex out of range or used twice, no feature points, an animation whose
/// vertex count differs from the mesh's, fewer frames than the basis size.
Partition partition_mesh(const Mesh& mesh, const std::vector<int>& feature_vertices, const Animation* anim,
                         const PartitionOptions& options = {});

/// Trajectory matrix: row v is vertex v's positions over all frames (x y z per frame), minus its
/// own mean over the frames, so that rows compare motion, not place. #V by 3#frames.
Eigen::MatrixXd trajectory_matrix(const Animation& anim);

/// Linear recovery error of `labels` (#V, -1 skipped) with `basis` PCA vectors per region on the
/// trajectory matrix: RMSE per vertex and frame.
double pca_recovery_rmse(const Eigen::MatrixXd& trajectories, const Eigen::VectorXi& labels, int num_regions, int basis);

}  // namespace hanimface
