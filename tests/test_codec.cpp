// The region codec: mean value coordinates, rigid fits, fitting and decoding, and the model file.

#include "test_support.hpp"

#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/missing_points.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/expression/mvc.hpp"
#include "hanimface/hanim/x3d_export.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/mesh/rigid.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"

#include <Eigen/Geometry>

#include <cstring>
#include <limits>
#include <random>

using namespace hanimface;
using hanimface::test::TempDir;

namespace {

/// A closed cage: the unit cube's 12 triangles, outward oriented.
void cube(Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  V.resize(8, 3);
  for (int i = 0; i < 8; ++i) V.row(i) << (i & 1), (i >> 1) & 1, (i >> 2) & 1;
  F.resize(12, 3);
  F << 0, 2, 1, 1, 2, 3, 4, 5, 6, 5, 7, 6, 0, 1, 4, 1, 5, 4, 2, 6, 3, 3, 6, 7, 0, 4, 2, 2, 4, 6, 1, 3, 5, 3, 7, 5;
}

/// A curved open grid (a piece of a cylinder) with a square hole, n by n vertices.
Mesh curved_patch(int n, bool hole) {
  Eigen::MatrixXd V(n * n, 3);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double a = 1.2 * (static_cast<double>(i) / (n - 1) - 0.5);
      V.row(i * n + j) << std::sin(a), static_cast<double>(j) / (n - 1) - 0.5, std::cos(a);
    }
  std::vector<Eigen::Vector3i> tris;
  for (int i = 0; i + 1 < n; ++i)
    for (int j = 0; j + 1 < n; ++j) {
      if (hole && i >= n / 3 && i < n / 3 + 2 && j >= n / 3 && j < n / 3 + 2) continue;
      const int a = i * n + j, b = a + 1, c = a + n, d = c + 1;
      tris.emplace_back(a, c, b);
      tris.emplace_back(b, c, d);
    }
  Eigen::MatrixXi F(static_cast<int>(tris.size()), 3);
  for (size_t t = 0; t < tris.size(); ++t) F.row(static_cast<int>(t)) = tris[t].transpose();
  return mesh_from_triangles(V, F);
}

/// A smooth, nonlinear deformation field over a patch, mixed from `k` fixed bases by weights `w`.
MatrixXfR frames_from(const Mesh& mesh, const Eigen::MatrixXd& W) {
  const int nv = mesh.num_vertices();
  MatrixXfR frames(W.rows(), 3 * nv);
  for (int f = 0; f < W.rows(); ++f)
    for (int v = 0; v < nv; ++v) {
      const Eigen::Vector3d p = mesh.V.row(v);
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d.z() += W(f, 0) * 0.05 * std::exp(-8 * (p.x() * p.x() + p.y() * p.y()));  // a puff
      d.y() += W(f, 1) * 0.04 * std::max(0.0, p.x());                            // one side lifts
      d.x() += W(f, 2) * 0.03 * std::sin(3 * p.y());                             // a shear
      frames.block(f, 3 * v, 1, 3) = (p + d).transpose().cast<float>();
    }
  return frames;
}

struct Fixture {
  Mesh mesh;
  std::vector<int> features;
  Eigen::VectorXi labels;
  std::vector<std::string> names;
  MatrixXfR train;
};

Fixture make_fixture(int n = 21) {
  Fixture fx;
  fx.mesh = curved_patch(n, true);
  fx.features = {2 * n + 2, 2 * n + n - 3, (n - 3) * n + 2, (n - 3) * n + n - 3, (n / 2) * n + n / 2 + 3};
  fx.names = {"a", "b", "c", "d", "e"};
  fx.labels = partition_mesh(fx.mesh, fx.features, nullptr).labels;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1, 1);
  Eigen::MatrixXd W(24, 3);
  for (int i = 0; i < W.size(); ++i) W.data()[i] = U(rng);
  fx.train = frames_from(fx.mesh, W);
  return fx;
}

double max_abs(const MatrixXfR& a, const MatrixXfR& b) { return (a - b).cwiseAbs().maxCoeff(); }

/// `n` frames of the mesh at rest (#V positions per row).
MatrixXfR rest_frames(const Mesh& mesh, int n) {
  MatrixXfR rest(n, 3 * mesh.num_vertices());
  for (int f = 0; f < n; ++f)
    for (int v = 0; v < mesh.num_vertices(); ++v) rest.block(f, 3 * v, 1, 3) = mesh.V.row(v).cast<float>();
  return rest;
}

}  // namespace

TEST(Mvc, ReproduceLinearFunctionsInsideAndOutsideAClosedCage) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  cube(V, F);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> U(-0.5, 1.5);
  for (int t = 0; t < 200; ++t) {
    const Eigen::Vector3d x(U(rng), U(rng), U(rng));
    const Eigen::VectorXd w = mean_value_coordinates(x, V, F);
    EXPECT_NEAR(w.sum(), 1.0, 1e-10);
    EXPECT_LT((V.transpose() * w - x).norm(), 1e-9) << x.transpose();
    // a linear function f(p) = a.p + b is interpolated exactly
    const Eigen::Vector3d a(0.3, -2.0, 1.5);
    EXPECT_NEAR((V * a).dot(w) + 0.7 * w.sum(), a.dot(x) + 0.7, 1e-9);
  }
  // strictly inside the cube, mean value coordinates are positive
  const Eigen::VectorXd w = mean_value_coordinates(Eigen::Vector3d(0.3, 0.6, 0.5), V, F);
  EXPECT_GT(w.minCoeff(), 0.0);
}

TEST(Mvc, OnTheCageVerticesAndFaces) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  cube(V, F);
  Eigen::VectorXd w = mean_value_coordinates(V.row(5).transpose(), V, F);
  EXPECT_DOUBLE_EQ(w[5], 1.0);
  EXPECT_DOUBLE_EQ(w.sum(), 1.0);
  // the centre of the bottom face z = 0 (triangles 0 2 1, 1 2 3): only those corners weigh
  w = mean_value_coordinates(Eigen::Vector3d(0.25, 0.5, 0.0), V, F);
  EXPECT_LT((V.transpose() * w - Eigen::Vector3d(0.25, 0.5, 0.0)).norm(), 1e-12);
  for (int j = 4; j < 8; ++j) EXPECT_EQ(w[j], 0.0);
}

TEST(Mvc, RegionCageOfACurvedHoledPatchGivesTheRestShapeBack) {
  const Mesh patch = curved_patch(15, true);
  const auto loops = boundary_loops(patch.F, patch.num_vertices());
  ASSERT_EQ(loops.size(), 2u);  // the outer border and the hole
  const int apex = 7 * 15 + 9;
  const RegionCage cage = make_region_cage(patch.V, loops, patch.V.row(apex).transpose());
  // closed: every cage edge is used by exactly two triangles
  EXPECT_TRUE(boundary_loops(cage.F, static_cast<int>(cage.V.rows())).empty());
  double worst = 0.0;
  for (int v = 0; v < patch.num_vertices(); ++v) {
    const Eigen::VectorXd w = cage.fold * mean_value_coordinates(patch.V.row(v).transpose(), cage.V, cage.F);
    Eigen::Vector3d x = w[cage.apex()] * patch.V.row(apex).transpose();
    for (int j = 0; j < cage.apex(); ++j) x += w[j] * patch.V.row(cage.loop_vertices[static_cast<size_t>(j)]).transpose();
    worst = std::max(worst, (x - patch.V.row(v).transpose()).norm());
  }
  EXPECT_LT(worst, 1e-8);
}

TEST(Rigid, KabschRecoversRotationAndTranslation) {
  std::mt19937 rng(5);
  std::normal_distribution<double> N(0, 1);
  Eigen::MatrixXd P(30, 3);
  for (int i = 0; i < P.size(); ++i) P.data()[i] = N(rng);
  const Eigen::Quaterniond q = Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -1).normalized()));
  const Eigen::Vector3d t(0.5, -3, 2);
  const Eigen::MatrixXd Q = (P * q.toRotationMatrix().transpose()).rowwise() + t.transpose();
  const RigidPose pose = kabsch(P, Q);
  EXPECT_LT(pose.rotation.angularDistance(q), 1e-12);
  EXPECT_LT((pose.translation - t).norm(), 1e-12);
  // a mirror image is not a rotation: Kabsch still returns a proper rotation
  Eigen::MatrixXd M = P;
  M.col(0) *= -1;
  EXPECT_NEAR(kabsch(P, M).rotation.toRotationMatrix().determinant(), 1.0, 1e-12);
}

TEST(Codec, RestPoseAndFeaturePointsDecodeExactly) {
  // Zero feature motion gives the rest whatever the operator; the representative vertices of
  // moved frames must land exactly on their tracked positions, which only a right operator does
  // (its rows for a representative vertex are the identity on its own driver).
  const Fixture fx = make_fixture();
  for (CodecVariant variant : {CodecVariant::Paper, CodecVariant::Region}) {
    CodecOptions opt;
    opt.variant = variant;
    const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, opt);
    const MatrixXfR rest = rest_frames(fx.mesh, 1);
    const MatrixXfR out = decode(model, tracks_from_frames(model, rest));
    const double diag = bounding_box(fx.mesh.V).diagonal();
    EXPECT_LE(max_abs(out, rest), 1e-5 * diag) << variant_name(variant);
    const Tracks tracks = tracks_from_frames(model, fx.train);
    const MatrixXfR moved = decode(model, tracks);
    double worst = 0.0;
    for (int f = 0; f < tracks.num_frames(); ++f)
      for (int k = 0; k < model.num_features(); ++k)
        for (int c = 0; c < 3; ++c)
          worst = std::max<double>(
              worst, std::abs(moved(f, 3 * fx.features[static_cast<size_t>(k)] + c) - tracks.positions(f, 3 * k + c)));
    EXPECT_LE(worst, 1e-5 * diag) << variant_name(variant);
  }
}

TEST(Codec, RigidlyMovedFaceDecodesExactly) {
  Fixture fx = make_fixture();
  // training in which the left columns of the patch stay still: those become the rigid vertices
  for (int f = 0; f < fx.train.rows(); ++f)
    for (int v = 0; v < fx.mesh.num_vertices(); ++v)
      if (fx.mesh.V(v, 0) < -0.3) fx.train.block(f, 3 * v, 1, 3) = fx.mesh.V.row(v).cast<float>();
  const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1);
  ASSERT_FALSE(model.rigid_vertices.empty());
  for (int v : model.rigid_vertices) EXPECT_LT(fx.mesh.V(v, 0), -0.3);

  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.3, -0.2, 0.5);
  // frame 0: the rest pose moved; frame 1: an expression moved the same way
  MatrixXfR moved(2, 3 * fx.mesh.num_vertices());
  for (int v = 0; v < fx.mesh.num_vertices(); ++v) {
    moved.block(0, 3 * v, 1, 3) = (R * fx.mesh.V.row(v).transpose() + t).transpose().cast<float>();
    const Eigen::Vector3d e = fx.train.block(3, 3 * v, 1, 3).transpose().cast<double>();
    moved.block(1, 3 * v, 1, 3) = (R * e + t).transpose().cast<float>();
  }
  const Tracks tracks = tracks_from_frames(model, moved);
  ASSERT_EQ(tracks.poses.size(), 2u);
  EXPECT_LT((tracks.poses[0].rotation.toRotationMatrix() - R).norm(), 1e-5);
  const MatrixXfR out = decode(model, tracks);
  const double diag = bounding_box(fx.mesh.V).diagonal();
  EXPECT_LE((out.row(0) - moved.row(0)).cwiseAbs().maxCoeff(), 1e-5 * diag);
  // the expression itself is only approximated, but by the same error as without the motion
  MatrixXfR still(1, moved.cols());
  still.row(0) = fx.train.row(3);
  const MatrixXfR ref = decode(model, tracks_from_frames(model, still));
  const MatrixXfR back = decode(model, tracks).row(1);
  double worst = 0.0;
  for (int v = 0; v < fx.mesh.num_vertices(); ++v) {
    const Eigen::Vector3d a = back.block(0, 3 * v, 1, 3).transpose().cast<double>();
    const Eigen::Vector3d b = R * ref.block(0, 3 * v, 1, 3).transpose().cast<double>() + t;
    worst = std::max(worst, (a - b).norm());
  }
  EXPECT_LE(worst, 1e-5 * diag);
}

/// The three kinds of model the CLI makes: the improved variant with one weight per driver (the
/// default) or 3x3 matrices (--region-weights matrices), and the paper's (3x3 matrices).
static std::vector<std::pair<std::string, CodecOptions>> model_kinds() {
  CodecOptions matrices;
  matrices.isotropic = false;
  CodecOptions paper;
  paper.variant = CodecVariant::Paper;
  return {{"isotropic", CodecOptions{}}, {"matrices", matrices}, {"paper", paper}};
}

TEST(Codec, OperatorAndRegionBlocksAgree) {
  for (const auto& [kind, options] : model_kinds()) {
    SCOPED_TRACE(kind);
    const Fixture fx = make_fixture();
    const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, options);
    const bool isotropic = kind == "isotropic";
    for (const RegionBlock& b : model.blocks) ASSERT_EQ(b.isotropic, isotropic);
    EXPECT_EQ(model.chunk_begin.empty(), !isotropic);  // the chunked layout serves isotropic models only
    const Eigen::SparseMatrix<float, Eigen::RowMajor> D = decoder_operator(model);
    ASSERT_EQ(D.rows(), 3 * fx.mesh.num_vertices());
    ASSERT_EQ(D.cols(), 3 * model.num_features());
    // The decode is the region operator plus the in-span correction's modes driven by G dr (the
    // improved variant's; the paper's has none).
    ASSERT_EQ(model.correction.modes.empty(), kind == "paper");
    const Eigen::SparseMatrix<float, Eigen::RowMajor> M = correction_operator(model);
    const Eigen::MatrixXf G = model.correction.G;
    ASSERT_EQ(M.cols(), G.rows());
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> U(-0.05f, 0.05f);
    MatrixXfR dr(70, D.cols());  // more than one batch
    for (int i = 0; i < dr.size(); ++i) dr.data()[i] = U(rng);
    MatrixXfR blocks, serial;
    decode_displacements(model, dr, blocks);
    DecodeOptions one;
    one.parallel = false;
    decode_displacements(model, dr, serial, one);
    MatrixXfR small_batches;
    one.batch = 7;
    decode_displacements(model, dr, small_batches, one);
    const MatrixXfR sparse = (D * dr.transpose() + M * (G * dr.transpose())).transpose();
    EXPECT_LT(max_abs(blocks, sparse), 1e-6);
    EXPECT_EQ(max_abs(blocks, serial), 0.0);  // threads own disjoint rows: the same sums
    EXPECT_LT(max_abs(blocks, small_batches), 1e-6);
    // every vertex has a row, and the representative vertices follow their feature points exactly
    for (int k = 0; k < model.num_features(); ++k)
      for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(D.coeff(3 * fx.features[static_cast<size_t>(k)] + c, 3 * k + c), 1.0f);
    // 3x3 blocks couple the axes: some x row must read a y or z column.
    if (!isotropic) {
      double cross = 0.0;
      for (int r = 0; r < D.outerSize(); r += 3)
        for (Eigen::SparseMatrix<float, Eigen::RowMajor>::InnerIterator it(D, r); it; ++it)
          if (it.col() % 3 != 0) cross = std::max<double>(cross, std::abs(it.value()));
      EXPECT_GT(cross, 0.0);
    }
  }
}

TEST(Codec, ChunkedDecodeKeepsStaticVerticesStillAndHandlesThePartialChunk) {
  Fixture fx = make_fixture();
  const int nv = fx.mesh.num_vertices();
  ASSERT_NE(nv % kDecodeLanes, 0) << "the fixture should end in a partial chunk";
  // the last row of the patch is static (in no region); a chunk mixes static and moving vertices
  for (int v = nv - 21 + 3; v < nv; ++v) fx.labels[v] = -1;
  const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1);
  ASSERT_EQ(model.chunk_begin.size(), static_cast<size_t>((nv + kDecodeLanes - 1) / kDecodeLanes + 1));
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> U(-0.05f, 0.05f);
  MatrixXfR dr(5, 3 * model.num_features());
  for (int i = 0; i < dr.size(); ++i) dr.data()[i] = U(rng);
  MatrixXfR out = MatrixXfR::Constant(5, 3 * nv, 7.0f);  // stale values must be overwritten
  DecodeOptions one;
  one.parallel = false;
  decode_displacements(model, dr, out, one);
  const Eigen::MatrixXf G = model.correction.G;
  const MatrixXfR sparse =
      (decoder_operator(model) * dr.transpose() + correction_operator(model) * (G * dr.transpose())).transpose();
  EXPECT_LT(max_abs(out, sparse), 1e-6);
  // The fixture's training moves the static rows too: neither the operator nor the correction may.
  for (int v = nv - 21 + 3; v < nv; ++v) EXPECT_EQ(out.block(0, 3 * v, 5, 3).cwiseAbs().maxCoeff(), 0.0f) << v;
  EXPECT_GT(out.leftCols(3 * (nv - 21)).cwiseAbs().maxCoeff(), 0.0f);
}

TEST(Codec, TrainingFramesAreReproducedAndTheImprovedVariantIsCloser) {
  const Fixture fx = make_fixture();
  double err[2];
  for (int i = 0; i < 2; ++i) {
    CodecOptions opt;
    opt.variant = i == 0 ? CodecVariant::Paper : CodecVariant::Region;
    const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, opt);
    const MatrixXfR out = decode(model, tracks_from_frames(model, fx.train));
    err[i] = std::sqrt((out - fx.train).squaredNorm() / static_cast<double>(out.size()));
  }
  const MatrixXfR rest = rest_frames(fx.mesh, 1);
  const double motion = std::sqrt((fx.train.rowwise() - rest.row(0)).squaredNorm() / static_cast<double>(fx.train.size()));
  std::printf("training RMSE: motion %.5f, paper %.5f, region %.5f\n", motion, err[0], err[1]);
  EXPECT_LT(err[0], 0.5 * motion);  // the paper's method explains most of the motion
  EXPECT_LT(err[1], 0.5 * err[0]);  // the interior correction removes most of the rest
}

TEST(Codec, SpanCorrectionReproducesTheTrainingSpanAndVanishesWithoutIt) {
  const Fixture fx = make_fixture();
  const double diag = bounding_box(fx.mesh.V).diagonal();
  // Frames the training never saw, mixed from the same three motions (inside the training span).
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> U(-1, 1);
  Eigen::MatrixXd W(6, 3);
  for (int i = 0; i < W.size(); ++i) W.data()[i] = U(rng);
  const MatrixXfR test = frames_from(fx.mesh, W);
  auto worst_error = [&](const CodecOptions& o) {
    const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, o);
    const MatrixXfR out = decode(model, tracks_from_frames(model, test));
    double worst = 0.0;
    for (int v = 0; v < fx.mesh.num_vertices(); ++v)
      worst = std::max(
          worst, static_cast<double>(
                     (out.block(0, 3 * v, out.rows(), 3) - test.block(0, 3 * v, test.rows(), 3)).rowwise().norm().maxCoeff()));
    return std::pair{worst, model.correction.modes.size()};
  };
  CodecOptions exact;
  exact.correction_tolerance = 1e-7;  // keep every entry: only the weights' ridge remains
  exact.remove_rigid = false;         // the frames are then linear in the three motions
  const auto [with, modes] = worst_error(exact);
  EXPECT_EQ(modes, 3u);  // one mode per independent motion of the training
  EXPECT_LT(with, 1e-4 * diag);
  CodecOptions off = exact;
  off.span_correction = false;
  const auto [without, no_modes] = worst_error(off);
  EXPECT_EQ(no_modes, 0u);
  EXPECT_GT(without, 10 * with);  // what the region operator alone misses
  // Training that shows no motion leaves nothing to correct.
  const FaceModel still = fit_face_model(fx.mesh, rest_frames(fx.mesh, 2), fx.features, fx.labels, fx.names, 1);
  EXPECT_TRUE(still.correction.modes.empty());
  EXPECT_EQ(still.correction.G.rows(), 0);
}

TEST(Codec, SpanCorrectionStaysBoundedOnMotionTheTrainingNeverShowed) {
  Fixture fx = make_fixture();
  // Train on the puff and the lift only; test on the shear alone.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(-1, 1);
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(24, 3);
  for (int f = 0; f < 24; ++f) W(f, 0) = U(rng), W(f, 1) = U(rng);
  fx.train = frames_from(fx.mesh, W);
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(3, 3);
  S(0, 2) = 1.0, S(1, 2) = -1.0, S(2, 2) = 0.5;
  const MatrixXfR test = frames_from(fx.mesh, S);
  const MatrixXfR rest = rest_frames(fx.mesh, 1);
  auto max_motion = [&](const MatrixXfR& frames) {
    double m = 0.0;
    for (int v = 0; v < fx.mesh.num_vertices(); ++v)
      m = std::max(m, static_cast<double>(
                          (frames.block(0, 3 * v, frames.rows(), 3).rowwise() - Eigen::RowVector3f(rest.block(0, 3 * v, 1, 3)))
                              .rowwise()
                              .norm()
                              .maxCoeff()));
    return m;
  };
  CodecOptions on;
  on.remove_rigid = false;
  CodecOptions off = on;
  off.span_correction = false;
  const FaceModel with = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, on);
  const FaceModel without = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, off);
  ASSERT_FALSE(with.correction.modes.empty());
  const MatrixXfR a = decode(with, tracks_from_frames(with, test)), b = decode(without, tracks_from_frames(without, test));
  // The decode moves no vertex much further than the truth does, and the correction's share is small.
  EXPECT_LT(max_motion(a), 1.5 * max_motion(test));
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 0.25 * max_motion(test));
}

TEST(Codec, BadInputs) {
  const Fixture fx = make_fixture();
  Eigen::VectorXi bad = fx.labels;
  bad[fx.features[1]] = 0;
  EXPECT_THROW_MSG(fit_face_model(fx.mesh, fx.train, fx.features, bad, fx.names, 1), Error, "not in its own region");
  EXPECT_THROW_MSG(fit_face_model(fx.mesh, fx.train.leftCols(30), fx.features, fx.labels, fx.names, 1), Error,
                   "animation has 10 vertices");
  std::vector<int> out_of_range = fx.features;
  out_of_range[0] = 100000;
  EXPECT_THROW_MSG(fit_face_model(fx.mesh, fx.train, out_of_range, fx.labels, fx.names, 1), Error, "out of range");
  EXPECT_THROW_MSG(parse_codec_variant("fancy"), Error, "paper or region");
}

TEST(ModelFile, ACorrectionModeOverNoVertexRoundTrips) {
  // Every entry of a mode can fall under the tolerance: the file then holds a mode of 0 vertices.
  const Fixture fx = make_fixture();
  FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1);
  ASSERT_GE(model.correction.modes.size(), 2u);
  model.correction.modes[0].vertices.clear();
  model.correction.modes[0].displacements.resize(0, 3);
  index_blocks(model);
  const FaceModel back = parse_model(model_bytes(model), "m.hfm");
  ASSERT_EQ(back.correction.modes.size(), model.correction.modes.size());
  EXPECT_TRUE(back.correction.modes[0].vertices.empty());
  EXPECT_EQ(back.correction.modes[1].vertices, model.correction.modes[1].vertices);
  const MatrixXfR a = decode(model, tracks_from_frames(model, fx.train)), b = decode(back, tracks_from_frames(back, fx.train));
  EXPECT_EQ(max_abs(a, b), 0.0f);
}

TEST(ModelFile, RoundTripsExactly) {
  const Fixture fx = make_fixture();
  const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 2);
  TempDir dir;
  write_model(dir / "m.hfm", model);
  const FaceModel back = read_model(dir / "m.hfm");
  EXPECT_EQ(back.loe, 2);
  EXPECT_EQ(back.variant, model.variant);
  EXPECT_EQ(back.region_names, model.region_names);
  EXPECT_EQ(back.feature_vertices, model.feature_vertices);
  EXPECT_EQ(back.rigid_vertices, model.rigid_vertices);
  EXPECT_EQ(back.mesh.V, model.mesh.V);
  EXPECT_EQ(back.mesh.poly_vertices, model.mesh.poly_vertices);
  ASSERT_EQ(back.blocks.size(), model.blocks.size());
  for (size_t b = 0; b < back.blocks.size(); ++b) {
    EXPECT_EQ(back.blocks[b].vertices, model.blocks[b].vertices);
    EXPECT_EQ(back.blocks[b].drivers, model.blocks[b].drivers);
    EXPECT_EQ(back.blocks[b].A, model.blocks[b].A);
  }
  EXPECT_EQ(model_bytes(back), model_bytes(model));
  EXPECT_NE(model_summary_json(back).find("\"variant\": \"region\""), std::string::npos);
}

TEST(ModelFile, EveryKindOfBlockRoundTripsAndDecodesTheSame) {
  const Fixture fx = make_fixture(9);
  const std::vector<int> features = {10, 16, 60, 70};
  const Eigen::VectorXi labels = partition_mesh(fx.mesh, features, nullptr).labels;
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> U(-0.05f, 0.05f);
  MatrixXfR dr(3, 12);
  for (int i = 0; i < dr.size(); ++i) dr.data()[i] = U(rng);
  for (const auto& [kind, options] : model_kinds()) {
    SCOPED_TRACE(kind);
    const FaceModel model = fit_face_model(fx.mesh, fx.train, features, labels, {"a", "b", "c", "d"}, 1, options);
    const std::string bytes = model_bytes(model);
    const FaceModel back = parse_model(bytes, "m.hfm");
    EXPECT_EQ(model_bytes(back), bytes);
    EXPECT_EQ(back.variant, model.variant);
    ASSERT_EQ(back.blocks.size(), model.blocks.size());
    for (size_t b = 0; b < back.blocks.size(); ++b) {
      EXPECT_EQ(back.blocks[b].isotropic, model.blocks[b].isotropic);
      EXPECT_EQ(back.blocks[b].A, model.blocks[b].A);
      EXPECT_EQ(back.blocks[b].num_boundary, model.blocks[b].num_boundary);
    }
    MatrixXfR a, c;
    decode_displacements(model, dr, a);
    decode_displacements(back, dr, c);
    EXPECT_EQ(a, c);
  }
}

/// Byte offset, in the file, of the first block's header (region, n, d, boundary, kind).
static size_t first_block_offset(const FaceModel& m) {
  size_t at = 20 + 7 * 4 + 8 + static_cast<size_t>(m.num_vertices()) * 24 + m.mesh.poly_offsets.size() * 4 +
              m.mesh.poly_vertices.size() * 4;
  for (const auto& n : m.region_names) at += 4 + n.size();
  return at + 4 * (m.feature_vertices.size() + m.rigid_vertices.size());
}

/// The file with the payload bytes at `at` replaced by `value`, behind a correct checksum.
static std::string patched(const std::string& file, size_t at, std::uint32_t value) {
  std::string payload = file.substr(20, file.size() - 28);
  std::memcpy(payload.data() + (at - 20), &value, 4);
  return model_file_bytes(payload);
}

TEST(ModelFile, ContentChecksBehindAValidChecksum) {
  const Fixture fx = make_fixture(9);
  const FaceModel model = fit_face_model(fx.mesh, fx.train, {10, 16, 60, 70},
                                         partition_mesh(fx.mesh, {10, 16, 60, 70}, nullptr).labels, {"a", "b", "c", "d"}, 1);
  const std::string bytes = model_bytes(model);
  ASSERT_EQ(model_file_bytes(bytes.substr(20, bytes.size() - 28)), bytes);
  ASSERT_NO_THROW(parse_model(bytes, "m.hfm"));
  const size_t block = first_block_offset(model);
  std::uint32_t region = 0;
  std::memcpy(&region, bytes.data() + block, 4);
  ASSERT_EQ(region, static_cast<std::uint32_t>(model.blocks[0].region));  // the layout is as computed
  const auto msg = [](const std::string& b) {
    try {
      parse_model(b, "m.hfm");
    } catch (const ParseError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_NE(msg(patched(bytes, block + 16, 2)).find("unknown kind 2"), std::string::npos);
  EXPECT_NE(msg(patched(bytes, block, 99)).find("a block region 99 out of range"), std::string::npos);
  EXPECT_NE(msg(patched(bytes, block + 4, 0)).find("has no vertices"), std::string::npos);
  EXPECT_NE(msg(patched(bytes, block + 12, 1000000)).find("boundary count exceeds"), std::string::npos);
  // A feature vertex past the mesh, a polygon corner past the mesh, a bad first offset.
  const size_t features = block - 4 * (model.feature_vertices.size() + model.rigid_vertices.size());
  EXPECT_NE(msg(patched(bytes, features, 100000)).find("a feature vertex 100000 out of range"), std::string::npos);
  const size_t offsets = 20 + 7 * 4 + 8 + static_cast<size_t>(model.num_vertices()) * 24;
  const size_t corners = offsets + model.mesh.poly_offsets.size() * 4;
  EXPECT_NE(msg(patched(bytes, corners, 100000)).find("a polygon corner vertex 100000 out of range"), std::string::npos);
  EXPECT_NE(msg(patched(bytes, offsets, 1)).find("polygon 0 has fewer than 3 corners"), std::string::npos);
  EXPECT_NE(msg(patched(bytes, offsets + 4, 2147483647)).find("exceeds"), std::string::npos);
  // The first block's first vertex repeated in the second block.
  FaceModel twice = model;
  twice.blocks[1].vertices[0] = twice.blocks[0].vertices[0];
  EXPECT_NE(msg(model_bytes(twice)).find("appears in two blocks"), std::string::npos);
  // Non-finite numbers: a rest position (with the hash of the changed mesh) and an operator entry.
  FaceModel nan_rest = model;
  nan_rest.mesh.V(3, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(msg(model_bytes(nan_rest)).find("rest position of vertex 3 is not finite"), std::string::npos);
  FaceModel inf_entry = model;
  inf_entry.blocks[2].A(0, 0) = std::numeric_limits<float>::infinity();
  EXPECT_NE(msg(model_bytes(inf_entry)).find("block 2 operator has a non-finite entry"), std::string::npos);
  FaceModel foreign_driver = model;
  foreign_driver.blocks[1].drivers[0] = (foreign_driver.blocks[1].region + 1) % 4;
  EXPECT_NE(msg(model_bytes(foreign_driver)).find("first driver"), std::string::npos);
}

TEST(ModelFile, RejectsEveryTruncationAndByteFlip) {
  const Fixture fx = make_fixture(9);
  const FaceModel model = fit_face_model(fx.mesh, fx.train, {10, 16, 60, 70},
                                         partition_mesh(fx.mesh, {10, 16, 60, 70}, nullptr).labels, {"a", "b", "c", "d"}, 1);
  const std::string bytes = model_bytes(model);
  for (size_t n = 0; n < bytes.size(); ++n)
    EXPECT_THROW(parse_model(std::string_view(bytes).substr(0, n), "m.hfm"), ParseError) << n;
  std::mt19937 rng(11);
  for (int t = 0; t < 400; ++t) {
    std::string b = bytes;
    const size_t at = rng() % b.size();
    b[at] = static_cast<char>(b[at] ^ static_cast<char>(1 + rng() % 255));
    EXPECT_THROW(parse_model(b, "m.hfm"), ParseError) << at;
  }
  EXPECT_THROW_MSG(parse_model(bytes + "x", "m.hfm"), ParseError, "unexpected bytes after the checksum");
  std::string v4 = bytes;
  v4[8] = 4;
  EXPECT_THROW_MSG(parse_model(v4, "m.hfm"), ParseError, "version 4 is not supported");
  EXPECT_THROW_MSG(parse_model("hello", "m.hfm"), ParseError, "not a hanimface model");
}

TEST(Tracks, CsvRoundTripAndMalformedInput) {
  Tracks t;
  t.names = {"mouth", "nose"};
  t.positions.resize(2, 6);
  t.positions << 1, 2, 3, 4, 5, 6, 0.5f, -1e-3f, 7, 8, 9, 10;
  t.frames = {0, 1};
  t.poses.resize(2);
  t.poses[1].rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()));
  t.poses[1].translation = {1, 2, 3};
  TempDir dir;
  write_tracks_csv(dir / "t.csv", t);
  const Tracks back = read_tracks_csv(dir / "t.csv", t.names);
  EXPECT_EQ(back.names, t.names);
  EXPECT_EQ(back.positions, t.positions);
  ASSERT_EQ(back.poses.size(), 2u);
  EXPECT_LT(back.poses[1].rotation.angularDistance(t.poses[1].rotation), 1e-12);
  EXPECT_EQ(back.poses[1].translation, t.poses[1].translation);

  using hanimface::test::write_text;
  write_text(dir / "a.csv", "frame,mouth_x,mouth_y\n0,1,2\n");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "a.csv"), ParseError, "a.csv", "line 1", "triples");
  write_text(dir / "b.csv", "frame,mouth_x,mouth_y,mouth_z\n0,1,2\n");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "b.csv"), ParseError, "line 2", "3 fields");
  write_text(dir / "c.csv", "frame,mouth_x,mouth_y,mouth_z\n0,1,zz,3\n");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "c.csv"), ParseError, "line 2", "mouth_y", "not a finite number");
  write_text(dir / "d.csv", "frame,nose_x,nose_y,nose_z\n0,1,2,3\n");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "d.csv", {"mouth"}), ParseError, "d.csv", "line 1",
                   "'nose_x' names no region of the model");
  write_text(dir / "dup.csv", "frame,nose_x,nose_y,nose_z,nose_x,nose_y,nose_z\n0,1,2,3,1,2,3\n");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "dup.csv", {"mouth", "nose"}), ParseError, "line 1", "'nose' has columns twice");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "dup.csv"), ParseError, "line 1", "'nose' has columns twice");  // without a model too
  write_text(dir / "e.csv", "frame,mouth_x,mouth_y,mouth_z\n");
  EXPECT_THROW_MSG(read_tracks_csv(dir / "e.csv"), ParseError, "no frames");
}

TEST(Tracks, ColumnsMayComeInAnyOrderAndLeaveRegionsOut) {
  TempDir dir;
  using hanimface::test::write_text;
  write_text(dir / "t.csv", "frame,nose_x,nose_y,nose_z,chin_x,chin_y,chin_z\n0,1,2,3,4,5,6\n1,7,8,9,10,11,12\n");
  const Tracks t = read_tracks_csv(dir / "t.csv", {"chin", "ear", "nose"});
  EXPECT_EQ(t.names, (std::vector<std::string>{"chin", "ear", "nose"}));
  ASSERT_EQ(t.positions.cols(), 9);
  EXPECT_EQ(t.positions.row(1), (Eigen::RowVectorXf(9) << 10, 11, 12, 0, 0, 0, 7, 8, 9).finished());
  EXPECT_EQ(t.observed, (std::vector<char>{1, 0, 1}));
  // Written back, the left-out region stays out.
  write_tracks_csv(dir / "back.csv", t);
  const std::string text = read_file_bytes(dir / "back.csv");
  EXPECT_EQ(text.substr(0, text.find('\n')), "frame,chin_x,chin_y,chin_z,nose_x,nose_y,nose_z");
  const Tracks again = read_tracks_csv(dir / "back.csv", t.names);
  EXPECT_EQ(again.positions, t.positions);
  EXPECT_EQ(again.observed, t.observed);
  // Every region given, in another order: nothing flagged.
  write_text(dir / "all.csv", "frame,nose_x,nose_y,nose_z,chin_x,chin_y,chin_z\n0,1,2,3,4,5,6\n");
  EXPECT_TRUE(read_tracks_csv(dir / "all.csv", {"chin", "nose"}).observed.empty());
}

namespace {

/// The points no camera sees: teeth, tongue, the mouth's lining, ears, scalp, the back of the neck.
std::vector<char> camera_visible(const std::vector<std::string>& names) {
  std::vector<char> seen;
  for (const std::string& n : names) {
    bool hidden = false;
    for (const char* part :
         {"teeth", "Tongue", "tongue", "mucosa", "auricle", "tragus", "scalp", "Posterior_neck", "lateral_neck"})
      hidden = hidden || n.find(part) != std::string::npos;
    seen.push_back(hidden ? 0 : 1);
  }
  return seen;
}

/// The procedural head at LOE 3 with expansion regions, encoded on its shapes (or on no frame).
struct EncodedHead {
  ProceduralHead head = make_procedural_head();
  FeaturePoints points;
  FaceModel model;
  explicit EncodedHead(bool trained) {
    const Mesh& mesh = head.shapes.neutral;
    points = place_feature_points(mesh, PlacementPreset::ProceduralHead, 3);
    const RegionLabels part = hanimface::test::expansion_labels(mesh, points);
    const MatrixXfR frames = trained ? shapes_as_frames(head.shapes).frames : MatrixXfR(0, 3 * mesh.num_vertices());
    model = fit_face_model(mesh, frames, points.vertices, part.labels, points.names, 3);
  }
};

}  // namespace

// The ridge both fills share: its two forms agree; with a tiny lambda it recovers a map the
// samples determine; in a direction the samples never excite it keeps the prior.
TEST(MissingPoints, RidgeTowardsAPriorInBothFormsKeepsThePriorWhereSamplesAreSilent) {
  std::mt19937 rng(3);
  std::normal_distribution<double> N(0.0, 1.0);
  auto random = [&](int r, int c) {
    Eigen::MatrixXd M(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) M(i, j) = N(rng);
    return M;
  };
  const int p = 6, q = 4;
  const Eigen::MatrixXd Wtrue = random(q, p), W0 = random(q, p);
  // Few samples (the n by n form): they span 3 of the 6 input directions.
  Eigen::MatrixXd X = random(3, p);
  const Eigen::MatrixXd few = ridge_towards(X, X * Wtrue.transpose(), W0, 1e-12);
  EXPECT_LT((X * few.transpose() - X * Wtrue.transpose()).norm(), 1e-8);
  // A direction orthogonal to every sample: the prior's answer, untouched.
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(X, Eigen::ComputeFullV);
  const Eigen::VectorXd silent = svd.matrixV().col(p - 1);
  EXPECT_LT((few * silent - W0 * silent).norm(), 1e-8);
  // Many samples (the p by p form) determine the map.
  const Eigen::MatrixXd Xm = random(20, p);
  EXPECT_LT((ridge_towards(Xm, Xm * Wtrue.transpose(), W0, 1e-12) - Wtrue).norm(), 1e-8);
  // The same problem in both forms: 6 samples stacked from the 3 (n = p takes the p by p form).
  Eigen::MatrixXd X2(6, p);
  X2 << X, X;
  const Eigen::MatrixXd Y2 = X2 * Wtrue.transpose() + 0.1 * random(6, q);
  const Eigen::MatrixXd a = ridge_towards(X2, Y2, W0, 0.3);                        // p by p
  const Eigen::MatrixXd b = ridge_towards(X2.topRows(5), Y2.topRows(5), W0, 0.3);  // n by n
  const Eigen::MatrixXd Gp = X2.topRows(5).transpose() * X2.topRows(5) + 0.3 * Eigen::MatrixXd::Identity(p, p);
  const Eigen::MatrixXd direct = (Gp.ldlt().solve(X2.topRows(5).transpose() * Y2.topRows(5) + 0.3 * W0.transpose())).transpose();
  EXPECT_LT((b - direct).norm(), 1e-10);
  Eigen::MatrixXd Kn = X2 * X2.transpose() + 0.3 * Eigen::MatrixXd::Identity(6, 6);
  const Eigen::MatrixXd pushed = W0 + (Y2 - X2 * W0.transpose()).transpose() * Kn.ldlt().solve(X2);
  EXPECT_LT((a - pushed).norm(), 1e-10);
  EXPECT_THROW(ridge_towards(X, random(2, q), W0, 1.0), Error);
}

TEST(MissingPoints, AnAffineMotionIsFilledExactlyWithoutTraining) {
  // Without training the fill is the radial basis interpolation, which carries affine motion.
  const EncodedHead encoded(false);
  const FaceModel& model = encoded.model;
  const FeaturePoints& points = encoded.points;
  const Mesh& mesh = model.mesh;
  EXPECT_EQ(model.feature_motion.rows(), 0);
  const std::vector<char> seen = camera_visible(points.names);
  const int K = model.num_features();
  ASSERT_GT(std::count(seen.begin(), seen.end(), 0), 20);
  Eigen::Matrix3d A;
  A << 0.01, 0.02, 0, -0.03, 0.005, 0.01, 0, 0.02, -0.01;
  const Eigen::Vector3d b(0.1, -0.2, 0.05);
  MatrixXfR truth(1, 3 * K);
  for (int k = 0; k < K; ++k)
    truth.block(0, 3 * k, 1, 3) =
        (A * mesh.V.row(points.vertices[static_cast<size_t>(k)]).transpose() + b).transpose().cast<float>();
  MatrixXfR dr = truth;
  for (int k = 0; k < K; ++k)
    if (!seen[static_cast<size_t>(k)]) dr.block(0, 3 * k, 1, 3).setConstant(1e3f);  // ignored
  fill_missing_points(model, seen, dr);
  EXPECT_LT(max_abs(dr, truth), 1e-4 * truth.cwiseAbs().maxCoeff());
  EXPECT_THROW_MSG(fill_missing_points(model, std::vector<char>(static_cast<size_t>(K), 0), dr), Error, "observe none");
  EXPECT_THROW_MSG(fill_missing_points(model, std::vector<char>(3, 1), dr), Error, "3 observed-point flags");
}

TEST(MissingPoints, TrackedPointsDecodeLikeAllPointsWhereTrainingDeterminesTheRest) {
  // The procedural head encoded at LOE 3 on its shapes; its own animation (mixes of the shapes)
  // decoded from the points a camera sees matches the decode from every point, and the points the
  // camera misses come back.
  const EncodedHead encoded(true);
  const FaceModel& model = encoded.model;
  const FeaturePoints& points = encoded.points;
  const Mesh& mesh = model.mesh;
  ASSERT_GT(model.feature_motion.rows(), 0);
  const Animation anim = evaluate_blendshapes(encoded.head.shapes, procedural_head_curves(encoded.head, 24));
  const Tracks all = tracks_from_frames(model, anim.frames);
  Tracks seen = all;
  seen.observed = camera_visible(points.names);
  for (int k = 0; k < model.num_features(); ++k)
    if (!seen.observed[static_cast<size_t>(k)]) seen.positions.middleCols(3 * k, 3).setZero();
  const double diag = bounding_box(mesh.V).diagonal();
  const MatrixXfR dr_all = feature_displacements(model, all), dr_seen = feature_displacements(model, seen);
  const double motion = dr_all.cwiseAbs().maxCoeff();
  ASSERT_GT(motion, 1e-3 * diag);
  EXPECT_LT(max_abs(dr_seen, dr_all), 0.02 * motion);
  const MatrixXfR full = decode(model, all), partial = decode(model, seen);
  EXPECT_LT(max_abs(partial, full), 2e-3 * diag);
  // The same frames with the hidden points filled by geometry alone are further off: the training
  // is what tells where the teeth and tongue went.
  FaceModel untrained = model;
  untrained.feature_motion.resize(0, 3 * model.num_features());
  EXPECT_GT(max_abs(feature_displacements(untrained, seen), dr_all), 5 * max_abs(dr_seen, dr_all));
}

TEST(MissingPoints, MotionTheTrainingNeverShowedStaysBounded) {
  // A motion of the observed points outside the training span (a shear the shapes never make): the
  // filled points move no further than the observed ones.
  const EncodedHead encoded(true);
  const FaceModel& model = encoded.model;
  const std::vector<char> seen = camera_visible(encoded.points.names);
  const int K = model.num_features();
  std::mt19937 rng(4);
  std::normal_distribution<float> N(0.0f, 0.05f);
  MatrixXfR dr(4, 3 * K);
  for (int i = 0; i < dr.size(); ++i) dr.data()[i] = N(rng);
  const float observed_max = dr.cwiseAbs().maxCoeff();
  fill_missing_points(model, seen, dr);
  EXPECT_TRUE(dr.allFinite());
  EXPECT_LT(dr.cwiseAbs().maxCoeff(), 3.0f * observed_max);
}

TEST(ModelFile, FeatureMotionRoundTripsAndVersion2FilesStillRead) {
  const Fixture fx = make_fixture();
  CodecOptions linear;
  linear.remove_rigid = false;  // the frames are then linear in the fixture's three motions
  const FaceModel model = fit_face_model(fx.mesh, fx.train, fx.features, fx.labels, fx.names, 1, linear);
  ASSERT_EQ(model.feature_motion.rows(), 3);
  const FaceModel back = parse_model(model_bytes(model), "m.hfm");
  EXPECT_EQ(back.feature_motion, model.feature_motion);
  // A version 2 file: the same payload without the feature motion (its count and floats at the end).
  const std::string file = model_bytes(model);
  const std::string payload = file.substr(20, file.size() - 28);
  const std::string v2_payload = payload.substr(0, payload.size() - 4 - static_cast<size_t>(model.feature_motion.size()) * 4);
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a, as the format's checksum
  for (unsigned char c : v2_payload) h = (h ^ c) * 1099511628211ull;
  std::string v2 = file.substr(0, 8);
  const std::uint32_t version = 2;
  const std::uint64_t size = v2_payload.size();
  v2.append(reinterpret_cast<const char*>(&version), 4).append(reinterpret_cast<const char*>(&size), 8).append(v2_payload);
  v2.append(reinterpret_cast<const char*>(&h), 8);
  const FaceModel old = parse_model(v2, "old.hfm");
  EXPECT_EQ(old.feature_motion.rows(), 0);
  EXPECT_EQ(old.correction.num_modes(), model.correction.num_modes());
  const MatrixXfR a = decode(model, tracks_from_frames(model, fx.train)), b = decode(old, tracks_from_frames(old, fx.train));
  EXPECT_EQ(max_abs(a, b), 0.0f);
  // A direction count beyond the feature coordinates is refused behind a valid checksum.
  std::string bad = payload;
  const size_t at = payload.size() - 4 - static_cast<size_t>(model.feature_motion.size()) * 4;
  const std::uint32_t huge = 1000;
  std::memcpy(bad.data() + at, &huge, 4);
  EXPECT_THROW_MSG(parse_model(model_file_bytes(bad), "m.hfm"), ParseError, "feature motion");
}

TEST(Codec, DecoderColumnsAsX3dDisplacersPlayTheDecode) {
  // The procedural head at LOE 3 with its hybrid-free expansion regions: encode its shapes, export
  // the decoder as displacers driven by the tracks, import the file, and blend what came back.
  const ProceduralHead head = make_procedural_head();
  const Mesh& mesh = head.shapes.neutral;
  const FeaturePoints points = place_feature_points(mesh, PlacementPreset::ProceduralHead, 1);
  const RegionLabels part = hanimface::test::expansion_labels(mesh, points);
  const FaceModel model =
      fit_face_model(mesh, shapes_as_frames(head.shapes).frames, points.vertices, part.labels, points.names, 1);
  const Animation anim = evaluate_blendshapes(head.shapes, procedural_head_curves(head));
  const MatrixXfR some = anim.frames.topRows(12);
  Tracks tracks = tracks_from_frames(model, some);
  const MatrixXfR decoded = decode(model, tracks);

  ExportFace face;
  face.mesh = mesh;
  face.labels.loe = 1;
  face.labels.labels = part.labels;
  face.labels.region_names = points.names;
  face.expressions = decoder_columns(model);
  face.curves = tracks_as_weights(model, tracks, 30.0);
  ASSERT_EQ(face.expressions->num_shapes(), 3 * model.num_features() + static_cast<int>(model.correction.modes.size()));
  EXPECT_FALSE(model.correction.modes.empty());
  TempDir dir;
  X3dExportOptions xo;
  xo.layout = X3dLayout::Skin;
  export_x3d(dir / "codec.x3d", face, xo);
  const X3dImport back = import_x3d(dir / "codec.x3d");
  ASSERT_TRUE(back.curves.has_value());
  const Animation played = evaluate_blendshapes(back.expressions, *back.curves);
  ASSERT_EQ(played.num_frames(), some.rows());
  // the browser's sum of weighted displacers is our decode, to the written float precision
  EXPECT_LT((played.frames - decoded).cwiseAbs().maxCoeff(), 1e-4 * bounding_box(mesh.V).diagonal());
  // head motion cannot be a displacer: refused with a clear message
  tracks.poses.assign(static_cast<size_t>(tracks.num_frames()), RigidPose{});
  tracks.poses[3].translation = {1, 0, 0};
  EXPECT_THROW_MSG(tracks_as_weights(model, tracks, 30.0), Error, "head motion (frame 3)");
}
