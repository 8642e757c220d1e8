#pragma once
/// \file The region codec (paper §3): per region a representative vertex (its feature point), the
/// region's boundary vertices driven by transformation matrices of representative-vertex motion, and
/// the interior by 3D mean value coordinates of a closed cage around the region. With the matrices
/// and coordinates fixed, decoding is one sparse linear operator D (3#V by 3#K):
///   x(t) = R(t) (x_rest + D dr(t)) + T(t),
/// dr(t) the feature-point displacements in the head frame and (R, T) the rigid head pose.
/// D is stored and evaluated as one dense block per region (its vertices by its drivers).

#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/mesh/rigid.hpp"

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <algorithm>
#include <string>
#include <vector>

namespace hanimface {

class Progress;

enum class CodecVariant {
  /// The paper's method: boundary vertices driven by the representative vertices of the regions they
  /// touch, interior vertices by mean value coordinates only.
  Paper,
  /// Boundary vertices driven by the own and every neighbouring region's representative vertex, and
  /// an interior correction fitted to what the boundary does not explain (docs/codec.md).
  Region,
};
CodecVariant parse_codec_variant(const std::string& name);  ///< "paper" | "region"
std::string variant_name(CodecVariant variant);

struct CodecOptions {
  CodecVariant variant = CodecVariant::Region;
  /// Ridge weight of the boundary matrices relative to the mean training energy of their drivers.
  double boundary_ridge = 1e-2;
  /// Ridge weight of the interior correction, relative as above.
  double interior_ridge = 1e-2;
  /// Absolute ridge floor: as if every driver had moved this fraction of the bounding-box diagonal
  /// in every training frame. Directions training never excited fall back to the geometric prior
  /// instead of exploding (docs/method.md, "Design points").
  double ridge_floor = 1e-3;
  /// The cage apex sits this fraction of the region's radius above the representative vertex, along
  /// the region's mean normal, so that a bulging patch lies inside its cage (docs/codec.md). The
  /// apex moves with the representative vertex.
  double apex_lift = 0.25;
  /// Improved variant: scalar weights per vertex and driver instead of 3 by 3 matrices: a third of
  /// the decode work, a ninth of the operator, and on ICT-FaceKit a lower error on expressions the
  /// training never saw (docs/codec.md). The paper variant always fits full matrices.
  bool isotropic = true;
  /// Interior vertices whose mean value coordinates sum to more than this in absolute value (the
  /// cage folds over itself) are interpolated by inverse-square distance instead.
  double mvc_bound = 3.0;
  /// Improved variant: regions with fewer drivers than this take the nearest other representatives.
  int min_drivers = 6;
  /// Improved variant: how the rows of skin vertices (on no bone and not lining the mouth) are
  /// interpolated where training shows nothing. LocalRbf: every such vertex gets its own ridge row
  /// over the region's drivers, shrunk towards a radial basis interpolation (phi = r, constant
  /// term) through the representative vertices of its region and the regions it borders, which
  /// respects the surface (the lips are not neighbours across the mouth) and generalises to
  /// motion the training never showed. Cage: the boundary rows shrunk towards an inverse-distance
  /// blend and the interior by mean value coordinates on the region's closed cage, plus a
  /// correction (docs/codec.md compares them).
  enum class SkinPrior { LocalRbf, Cage };
  SkinPrior skin_prior = SkinPrior::LocalRbf;
  /// Ridge weight of the skin rows (LocalRbf) relative to the mean training energy of their drivers:
  /// large, so that training refines the prior instead of replacing it (the in-span correction
  /// below restores what training showed).
  double skin_ridge = 10.0;
  /// Improved variant: teeth, gums and tongue fall back to the motion of the bone they ride on
  /// (expression/jaw.hpp) where the training shows nothing: the mandible's fitted rigid motion, or
  /// none for the skull. Needs the catalog's region names and at least 4 jaw feature points.
  bool jaw_prior = true;
  /// Improved variant: the in-span correction (docs/codec.md): the training motion the region
  /// operator misses, kept as sparse displacement modes whose weights are solved from the feature
  /// displacements, so that motion inside the span of the training frames decodes as training
  /// showed it while other motion falls back to the region operator.
  bool span_correction = true;
  /// A training frame joins the correction's basis when more than this share of its feature
  /// displacements is not explained by the frames already in it (the frames moving fewest vertices
  /// are tried first, so that a shape set yields one mode per shape).
  double correction_basis_tolerance = 0.01;
  /// Ridge weight of the mode weights' solve relative to the mean feature energy of the modes.
  double correction_ridge = 1e-5;
  /// Entries of a mode displacing a vertex by less than this fraction of the bounding-box diagonal
  /// are dropped.
  double correction_tolerance = 1e-5;
  /// Names of the training frames (optional, #F): the modes are named after the frames they came from.
  const std::vector<std::string>* frame_names = nullptr;
  /// Remove rigid head motion before fitting (Kabsch on the vertices that move least).
  bool remove_rigid = true;
  RigidVertexOptions rigid;
  bool parallel = true;
  Progress* progress = nullptr;
};

/// Consecutive vertices decoded together in registers (8 floats: one AVX register).
inline constexpr int kDecodeLanes = 8;

/// One region's rows of the decoder: A (3 #vertices by 3 #drivers, or #vertices by #drivers when
/// isotropic), row 3i+c = coordinate c of
/// vertices[i], column 3j+c' = coordinate c' of feature point drivers[j] (drivers[0] = own).
struct RegionBlock {
  int region = -1;
  std::vector<int> vertices;
  std::vector<int> drivers;
  Eigen::MatrixXf A;
  int num_boundary = 0;  ///< vertices[0..num_boundary) are boundary vertices, then the interior
  /// A is #vertices by #drivers: one weight per vertex and driver for x, y and z alike (a multiple
  /// of the identity per 3 by 3 block).
  bool isotropic = false;
  int mvc_fallbacks = 0;  ///< fit diagnostics (not stored): interior vertices not given mean value coordinates
};

/// One mode of the in-span correction: a sparse displacement field over the rest mesh (head frame).
struct CorrectionMode {
  std::string name;           ///< "correction_" + the training frame it was made from
  std::vector<int> vertices;  ///< ascending, the vertices it moves
  MatrixXfR displacements;    ///< #vertices by 3
};

/// The in-span correction: mode weights w = G dr (G #modes by 3#K), added displacement
/// sum_m w_m mode_m. Linear in dr like the region operator, so the whole decoder stays one linear
/// map: x = rest + D dr + M G dr (M the modes as columns).
struct SpanCorrection {
  Eigen::MatrixXf G;
  std::vector<CorrectionMode> modes;
  int num_modes() const { return static_cast<int>(modes.size()); }
  bool empty() const { return modes.empty(); }
};

/// A fitted model: everything `decode` needs, and what a `.hfm` file holds.
struct FaceModel {
  int loe = 0;
  CodecVariant variant = CodecVariant::Region;
  Mesh mesh;                              ///< rest mesh (positions and polygons)
  std::vector<std::string> region_names;  ///< #K, index = region = feature point
  std::vector<int> feature_vertices;      ///< #K
  std::vector<RegionBlock> blocks;        ///< one per region with vertices
  std::vector<int> rigid_vertices;        ///< the vertices the head pose is fitted on
  /// Derived (index_blocks), when every block is isotropic: the operator in chunks of kDecodeLanes
  /// consecutive vertices, chunk c starting at vertex c kDecodeLanes. Chunk c has entries
  /// chunk_begin[c] .. chunk_begin[c+1], one per driver any of its vertices uses: the driver's
  /// first column in a displacement row (entry_driver, 3 k) and kDecodeLanes weights
  /// (entry_weights, zero where a vertex does not use that driver or is static). Decoding writes
  /// each chunk's values already interleaved, with no permutation pass. Empty otherwise.
  std::vector<int> chunk_begin;
  std::vector<int> entry_driver;
  std::vector<float> entry_weights;
  SpanCorrection correction;  ///< empty for the paper variant or without training
  /// The training frames' feature motion (missing_points.hpp): principal directions of their
  /// feature displacements scaled by their RMS (#directions by 3#K). Fills the feature points a set
  /// of tracks leaves out; no rows without training.
  Eigen::MatrixXf feature_motion;
  /// Derived (index_blocks), with the chunk layout above: the correction's modes in the same chunks,
  /// chunk c's entries mode_begin[c] .. mode_begin[c+1], each a mode (mode_entry) and 3 kDecodeLanes
  /// displacements (mode_weights: the chunk's x, then y, then z).
  std::vector<int> mode_begin;
  std::vector<int> mode_entry;
  std::vector<float> mode_weights;
  int num_vertices() const { return static_cast<int>(mesh.V.rows()); }
  int num_features() const { return static_cast<int>(feature_vertices.size()); }
};

/// Fit a model. `frames` #F by 3#V absolute training positions; `labels` #V region per vertex
/// (-1: static, never moves), region k's representative vertex is feature_vertices[k] and must carry
/// label k. Throws Error on inconsistent sizes or labels.
FaceModel fit_face_model(const Mesh& mesh, const MatrixXfR& frames, const std::vector<int>& feature_vertices,
                         const Eigen::VectorXi& labels, const std::vector<std::string>& region_names, int loe,
                         const CodecOptions& options = {});

/// Fill FaceModel's derived decode layout from the blocks (fit and read do it).
void index_blocks(FaceModel& model);

/// Per-frame feature-point positions (world coordinates) and, when present, the rigid head pose.
struct Tracks {
  std::vector<std::string> names;  ///< #K region names
  MatrixXfR positions;             ///< #F by 3#K
  std::vector<RigidPose> poses;    ///< #F or empty (identity)
  std::vector<double> frames;      ///< frame numbers, #F
  /// #K: 0 where the tracks do not give the point (its columns of positions are then ignored and
  /// filled from the others, missing_points.hpp). Empty: every point is given.
  std::vector<char> observed;
  int num_frames() const { return static_cast<int>(positions.rows()); }
  bool observes_all() const { return std::find(observed.begin(), observed.end(), 0) == observed.end(); }
};

/// The tracks of full frames: the head pose by Kabsch on the model's rigid vertices, and the feature
/// vertices' positions.
Tracks tracks_from_frames(const FaceModel& model, const MatrixXfR& frames, double start_frame = 0.0, double frame_step = 1.0);

/// dr: #F by 3#K feature displacements in the head frame (pose removed, rest subtracted), the points
/// the tracks leave out filled from the others (missing_points.hpp).
MatrixXfR feature_displacements(const FaceModel& model, const Tracks& tracks);

struct DecodeOptions {
  bool parallel = true;  ///< threads over frame batches, or over regions for fewer frames (TBB)
  int batch = 8;         ///< frames per dense block product
};

/// out (#F by 3#V) = D dr for every frame: per-region dense products, batched over frames.
void decode_displacements(const FaceModel& model, const MatrixXfR& dr, MatrixXfR& out, const DecodeOptions& options = {});

/// Absolute positions of every frame of the tracks (rest + D dr, then the head pose).
MatrixXfR decode(const FaceModel& model, const Tracks& tracks, const DecodeOptions& options = {});

/// D as one sparse matrix (3#V by 3#K) of the same numbers the blocks hold: the region operator,
/// without the in-span correction.
Eigen::SparseMatrix<float, Eigen::RowMajor> decoder_operator(const FaceModel& model);

/// The correction's modes as one sparse matrix M (3#V by #modes): the decode is D dr + M (G dr).
Eigen::SparseMatrix<float, Eigen::RowMajor> correction_operator(const FaceModel& model);

/// The decoder as shapes over the rest mesh: the region operator's columns, one per feature point
/// and axis, named `<region>_x`, `<region>_y`, `<region>_z`, then the correction's modes by their
/// names. Weighting the columns by the feature displacements, the modes by their weights G dr, and
/// summing is the decode (what the X3D exporter writes as HAnimDisplacers).
BlendshapeSet decoder_columns(const FaceModel& model);

/// The weights of decoder_columns for the tracks (time = frame / fps): each feature coordinate's
/// displacement, then each mode's weight.
/// The head pose is not part of it: Error when the tracks carry a pose other than the identity.
WeightCurves tracks_as_weights(const FaceModel& model, const Tracks& tracks, double fps);

}  // namespace hanimface
