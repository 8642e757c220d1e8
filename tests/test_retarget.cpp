#include "hanimface/core/error.hpp"
#include "hanimface/eval/retarget_eval.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "hanimface/mesh/mesh.hpp"
#include "hanimface/procedural/head.hpp"
#include "hanimface/retarget/deformation_transfer.hpp"
#include "hanimface/retarget/retarget.hpp"
#include "hanimface/retarget/track_transfer.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

using namespace hanimface;

namespace {

Eigen::MatrixXd shape_delta(const BlendshapeSet& set, int s) {
  const int n = set.neutral.num_vertices();
  Eigen::MatrixXd d(n, 3);
  for (int v = 0; v < n; ++v)
    for (int j = 0; j < 3; ++j) d(v, j) = set.deltas(s, 3 * v + j);
  return d;
}

// The procedural head bent smoothly into another identity: the chin and jaw forward, the face's
// sides back, the nose lifted, the lower face longer (tests/test_transfer.cpp uses the same bend).
// Every shape is bent with it, so the new face moves in the generator's own style: a retarget
// onto it has only its own error left.
struct Identity {
  BlendshapeSet shapes;
  FeaturePoints points;
};

Eigen::Vector3d bend(const Eigen::Vector3d& p, const Eigen::Vector3d& nose, double s) {
  const Eigen::Vector3d u = (p - nose) / s;
  Eigen::Vector3d q = p;
  q.z() += 0.28 * s * std::pow(std::max(0.0, -u.y()), 2) - 0.25 * s * u.x() * u.x();
  q.y() += 0.08 * s * std::exp(-(u.x() * u.x() + u.y() * u.y()) / 0.02) - 0.2 * s * std::pow(std::max(0.0, -u.y()), 2);
  return q;
}

Identity bent_identity(const ProceduralHead& head) {
  const Mesh& a = head.shapes.neutral;
  const Eigen::Vector3d nose = a.V.row(head.landmark("pronasale")).transpose();
  const double s = (a.V.row(head.landmark("l_exocanthion")) - a.V.row(head.landmark("r_exocanthion"))).norm();
  Identity out;
  out.shapes = head.shapes;
  for (int v = 0; v < a.num_vertices(); ++v) out.shapes.neutral.V.row(v) = bend(a.V.row(v).transpose(), nose, s).transpose();
  for (int k = 0; k < head.shapes.num_shapes(); ++k)
    for (int v = 0; v < a.num_vertices(); ++v) {
      const Eigen::Vector3d p = a.V.row(v).transpose();
      const Eigen::Vector3d moved = p + shape_delta(head.shapes, k).row(v).transpose();
      const Eigen::Vector3d d = bend(moved, nose, s) - out.shapes.neutral.V.row(v).transpose();
      for (int j = 0; j < 3; ++j) out.shapes.deltas(k, 3 * v + j) = static_cast<float>(d[j]);
    }
  out.points = make_feature_points(out.shapes.neutral, 3, place_procedural_head_loe3(head));
  return out;
}

// The same face with its vertices in another order (and its triangles with them).
struct Shuffled {
  Mesh mesh;
  FeaturePoints points;
  std::vector<int> new_of_old;
};

Shuffled shuffled(const Mesh& mesh, const FeaturePoints& points, unsigned seed) {
  const int n = mesh.num_vertices();
  std::vector<int> old_of_new(static_cast<size_t>(n));
  std::iota(old_of_new.begin(), old_of_new.end(), 0);
  std::mt19937 rng(seed);
  std::shuffle(old_of_new.begin(), old_of_new.end(), rng);
  Shuffled out;
  out.new_of_old.assign(static_cast<size_t>(n), 0);
  for (int k = 0; k < n; ++k) out.new_of_old[static_cast<size_t>(old_of_new[static_cast<size_t>(k)])] = k;
  Eigen::MatrixXd V(n, 3);
  for (int k = 0; k < n; ++k) V.row(k) = mesh.V.row(old_of_new[static_cast<size_t>(k)]);
  Eigen::MatrixXi F = mesh.F;
  for (int f = 0; f < F.rows(); ++f)
    for (int j = 0; j < 3; ++j) F(f, j) = out.new_of_old[static_cast<size_t>(mesh.F(f, j))];
  out.mesh = mesh_from_triangles(V, F);
  out.points = points;
  for (int& v : out.points.vertices) v = out.new_of_old[static_cast<size_t>(v)];
  out.points.mesh_hash.clear();
  return out;
}

double mean_ratio(const RetargetEval& e, RetargetMethod m) {
  for (const auto& s : e.summary)
    if (s.method == m) return s.mean;
  return 1e9;
}

}  // namespace

// Same generator, same style, another identity: what remains is the method's own error. Measured
// (mean over the 11 shapes, of "no motion"): surface 0.144, deformation transfer 0.208, RBF warp 0.433.
TEST(Retarget, OntoAnotherIdentityOfTheSameGeneratorOnlyTheMethodsErrorRemains) {
  HeadOptions o;
  o.resolution = 64;
  const ProceduralHead head = make_procedural_head(o);
  const FeaturePoints points = make_feature_points(head.shapes.neutral, 3, place_procedural_head_loe3(head));
  const Identity other = bent_identity(head);
  const RetargetEval e =
      evaluate_retarget(head.shapes, points, other.shapes, other.points, match_shapes_by_name(head.shapes, other.shapes), {});
  ASSERT_GE(e.shapes.size(), 10u);
  const double surface = mean_ratio(e, RetargetMethod::Surface), rbf = mean_ratio(e, RetargetMethod::RbfWarp);
  std::printf("identity -> identity: surface %.3f, deformation transfer %.3f, rbf %.3f of no motion\n", surface,
              mean_ratio(e, RetargetMethod::DeformationTransfer), rbf);
  EXPECT_LT(surface, 0.15);
  EXPECT_LT(surface, 0.5 * rbf);
}

// The generator's own other identity (HeadOptions' proportions: a wider face, a longer jaw, a larger
// nose, thicker lips, eyes further apart), whose shapes are the exact answer. Measured (mean over
// the 11 shapes, of "no motion"): surface 0.080, deformation transfer 0.162, RBF warp 0.430.
TEST(Retarget, OntoAnotherProceduralIdentity) {
  HeadOptions o;
  o.resolution = 64;
  const ProceduralHead head = make_procedural_head(o);
  const ProceduralHead other = make_procedural_head(second_identity(o));
  const FeaturePoints points = make_feature_points(head.shapes.neutral, 3, place_procedural_head_loe3(head));
  // The identity's points on the same anatomical vertices as the head's (the generator knows them):
  // its own recipe places 34 of the 122 elsewhere (by distances its proportions change, up to
  // 1.7 cm), which is the placement's choice, not the method's error (0.212 with those).
  const FeaturePoints other_points = make_feature_points(other.shapes.neutral, 3, place_procedural_head_loe3(head));
  const RetargetEval e =
      evaluate_retarget(head.shapes, points, other.shapes, other_points, match_shapes_by_name(head.shapes, other.shapes), {});
  ASSERT_GE(e.shapes.size(), 10u);
  const double surface = mean_ratio(e, RetargetMethod::Surface), dt = mean_ratio(e, RetargetMethod::DeformationTransfer),
               rbf = mean_ratio(e, RetargetMethod::RbfWarp);
  std::printf("procedural identity -> identity: surface %.3f, deformation transfer %.3f, rbf %.3f of no motion\n", surface, dt,
              rbf);
  EXPECT_LT(surface, 0.15);
  EXPECT_LT(surface, 0.5 * rbf);
  EXPECT_LT(surface, 0.7 * dt);
}

// The correspondence comes from the points' names and the surfaces: the target's vertex order
// must not change what it gets.
TEST(Retarget, AShuffledTargetVertexOrderGivesTheSameShapes) {
  HeadOptions o;
  o.resolution = 48;
  const ProceduralHead head = make_procedural_head(o);
  const FeaturePoints points = make_feature_points(head.shapes.neutral, 3, place_procedural_head_loe3(head));
  const Identity other = bent_identity(head);
  const Shuffled mixed = shuffled(other.shapes.neutral, other.points, 7);
  // Both as bare triangles: the shuffled copy has no polygon groups to carry over.
  const Mesh plain = mesh_from_triangles(other.shapes.neutral.V, other.shapes.neutral.F);
  const Retargeter straight(head.shapes.neutral, points, plain, other.points);
  const Retargeter crossed(head.shapes.neutral, points, mixed.mesh, mixed.points);
  for (const char* name : {"jawOpen", "eyeBlink_L", "mouthSmile_R", "browInnerUp"}) {
    const int s = head.shapes.find(name);
    ASSERT_GE(s, 0) << name;
    const Eigen::MatrixXd d = shape_delta(head.shapes, s);
    for (RetargetMethod m : {RetargetMethod::Surface, RetargetMethod::DeformationTransfer, RetargetMethod::RbfWarp}) {
      const Eigen::MatrixXd a = straight.carry(d, m), b = crossed.carry(d, m);
      Eigen::MatrixXd back(a.rows(), 3);
      for (int v = 0; v < a.rows(); ++v) back.row(v) = b.row(mixed.new_of_old[static_cast<size_t>(v)]);
      // Equal up to the order of floating-point sums (the region growing that tells lips from
      // skin breaks no ties by index).
      EXPECT_LT((a - back).norm(), 1e-6 * std::max(1e-12, a.norm())) << name << " by " << retarget_method_name(m);
    }
  }
}

// A face mask (skin only) gets no eyeball or teeth motion, and the shapes that moved them say so.
TEST(Retarget, ATargetWithoutTeethGetsAWarningForTheShapesThatMoveThem) {
  HeadOptions o;
  o.resolution = 48;
  const ProceduralHead head = make_procedural_head(o);
  const FeaturePoints points = make_feature_points(head.shapes.neutral, 3, place_procedural_head_loe3(head));
  const HeadPart* skin = head.part("skin");
  ASSERT_NE(skin, nullptr);
  const Mesh& full = head.shapes.neutral;
  std::vector<int> keep(static_cast<size_t>(full.num_vertices()), -1);
  int n = 0;
  for (int v = skin->first_vertex; v < skin->first_vertex + skin->vertex_count; ++v) keep[static_cast<size_t>(v)] = n++;
  std::vector<Eigen::Vector3i> tris;
  for (int f = 0; f < full.F.rows(); ++f) {
    const Eigen::Vector3i t(keep[static_cast<size_t>(full.F(f, 0))], keep[static_cast<size_t>(full.F(f, 1))],
                            keep[static_cast<size_t>(full.F(f, 2))]);
    if (t.minCoeff() >= 0) tris.push_back(t);
  }
  Eigen::MatrixXd V(n, 3);
  Eigen::MatrixXi F(static_cast<Eigen::Index>(tris.size()), 3);
  for (int v = 0; v < full.num_vertices(); ++v)
    if (keep[static_cast<size_t>(v)] >= 0) V.row(keep[static_cast<size_t>(v)]) = full.V.row(v);
  for (size_t f = 0; f < tris.size(); ++f) F.row(static_cast<Eigen::Index>(f)) = tris[f].transpose();
  const Mesh mask = mesh_from_triangles(V, F);
  FeaturePoints mask_points;
  mask_points.loe = 3;
  for (int i = 0; i < points.size(); ++i) {
    const int v = keep[static_cast<size_t>(points.vertices[static_cast<size_t>(i)])];
    if (v < 0) continue;
    mask_points.names.push_back(points.names[static_cast<size_t>(i)]);
    mask_points.vertices.push_back(v);
  }
  mask_points.positions.resize(static_cast<Eigen::Index>(mask_points.vertices.size()), 3);
  for (size_t i = 0; i < mask_points.vertices.size(); ++i)
    mask_points.positions.row(static_cast<Eigen::Index>(i)) = V.row(mask_points.vertices[i]);
  ASSERT_LT(mask_points.size(), points.size());

  const Retargeter r(full, points, mask, mask_points);
  EXPECT_EQ(r.correspondence().target.has(Anatomy::LowerBone), false);
  std::vector<std::string> warnings;
  const BlendshapeSet out = r.carry_all(head.shapes, RetargetMethod::Surface, &warnings);
  EXPECT_EQ(out.num_shapes(), head.shapes.num_shapes());
  EXPECT_EQ(out.neutral.num_vertices(), n);
  auto warned = [&](const std::string& shape) {
    return std::any_of(warnings.begin(), warnings.end(),
                       [&](const std::string& w) { return w.find("'" + shape + "'") != std::string::npos; });
  };
  EXPECT_TRUE(warned("jawOpen"));
  EXPECT_FALSE(warned("browInnerUp"));
  // The skin still moves: the chin drops in jawOpen.
  const int jaw = out.find("jawOpen");
  ASSERT_GE(jaw, 0);
  EXPECT_GT(out.deltas.row(jaw).cwiseAbs().maxCoeff(), 0.5f);
}

// Sumner and Popovic's transfer of a shape that is one linear map A of the whole source carries
// R A R^T onto a target turned by R: every triangle's gradient is the same, and only a translation
// per connected part is left free (held by the tiny pull to rest).
TEST(Retarget, DeformationTransferCarriesALinearShapeThroughTheRotation) {
  HeadOptions o;
  o.resolution = 40;
  const ProceduralHead head = make_procedural_head(o);
  const Mesh& a = head.shapes.neutral;
  Eigen::Matrix3d A;
  A << 1.05, 0.02, 0.0, 0.0, 0.97, 0.03, 0.01, 0.0, 1.02;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Eigen::Vector3d(0.3, 1.0, 0.2).normalized()).toRotationMatrix();
  const Eigen::MatrixXd target_V = a.V * R.transpose();
  std::vector<int> same(static_cast<size_t>(a.F.rows()));
  std::iota(same.begin(), same.end(), 0);
  const DeformationTransfer dt(target_V, a.F, a.V, a.F, same, std::vector<int>(static_cast<size_t>(a.num_vertices()), -1), R);
  const Eigen::MatrixXd out = dt.transfer(a.V * (A - Eigen::Matrix3d::Identity()).transpose());
  const Eigen::MatrixXd want = target_V * (R * A * R.transpose() - Eigen::Matrix3d::Identity()).transpose();
  // Each part of the head (skin, eyeballs, teeth) keeps a free translation: compare edges.
  double error = 0.0, size = 0.0;
  for (int f = 0; f < a.F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int i = a.F(f, k), j = a.F(f, (k + 1) % 3);
      error += (out.row(j) - out.row(i) - want.row(j) + want.row(i)).squaredNorm();
      size += (want.row(j) - want.row(i)).squaredNorm();
    }
  // Measured: 1.9e-4, the pull to rest; without the rotation it would be percent.
  EXPECT_LT(std::sqrt(error / size), 1e-3);
}

TEST(Retarget, ShapeMatchTablesRefuseMalformedLines) {
  const test::TempDir dir;
  const auto good = dir / "good.csv";
  test::write_text(good, "# target,source\njawOpen,jawOpen\nmouthSmile,mouthSmileLeft+mouthSmileRight\n\n");
  const auto m = read_shape_matches(good);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[1].sources.size(), 2u);
  // The header is the first entry, after comments too; later it would name a shape.
  const auto headed = dir / "headed.csv";
  test::write_text(headed, "# a table\n\ntarget,source\njawOpen,jawOpen\ntarget,source\n");
  const auto h = read_shape_matches(headed);
  ASSERT_EQ(h.size(), 2u);
  EXPECT_EQ(h[0].target, "jawOpen");
  EXPECT_EQ(h[1].target, "target");
  for (const char* bad : {"jawOpen\n", "jawOpen,\n", ",jawOpen\n", "a,b,c\n", "a,b+\n"}) {
    const auto p = dir / "bad.csv";
    test::write_text(p, bad);
    try {
      read_shape_matches(p);
      ADD_FAILURE() << "accepted: " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("bad.csv"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(read_shape_matches(dir / "absent.csv"), Error);
}

// ICT-FaceKit's shapes onto the ARKit reference face (no shape of its own used), then a Live Link
// Face CSV drives the retargeted set: in the frame where only JawOpen is 1 the chin drops by the
// source's drop, relative to the face's height (nasal root to chin), within 30%. Measured: 0.97
// (ICT-FaceKit 0.288 of the face height, the ARKit face 0.279).
TEST(RealData, IctOntoTheArkitFaceDrivenByALiveLinkRecording) {
  const auto ict = test::shared_data() / "ict-facekit" / "FaceXModel";
  const auto arkit = test::shared_data() / "arkit-reference-face" / "Neutral.obj";
  if (!std::filesystem::exists(ict) || !std::filesystem::exists(arkit))
    GTEST_SKIP() << "real data not found: ict-facekit, arkit-reference-face";
  HANIMFACE_SKIP_WHEN_SANITIZED("reading ICT-FaceKit's 53 shapes takes minutes there");
  const BlendshapeSet source = read_blendshape_folder(ict);
  const FeaturePoints sp = place_feature_points(source.neutral, PlacementPreset::IctFaceKit, 3);
  const Mesh target = read_obj(arkit);
  const FeaturePoints tp = transfer_points(source.neutral, sp, target).points;
  const Retargeter r(source.neutral, sp, target, tp);
  std::vector<std::string> warnings;
  const BlendshapeSet carried = r.carry_all(source, RetargetMethod::Surface, &warnings);
  ASSERT_EQ(carried.num_shapes(), source.num_shapes());
  // The ARKit face is a mask: ICT-FaceKit's teeth and eyeballs have nowhere to go.
  EXPECT_FALSE(warnings.empty());

  const std::string header = "Timecode,BlendShapeCount,EyeBlinkLeft,JawOpen,MouthClose,TongueOut\n";
  const std::string csv = header + "00:00:00:00.000,4,0,0,0,0\n00:00:00:01.000,4,0,1,0,0\n";
  const WeightCurves curves = match_weights_to_shapes(parse_weights_csv(csv, "live.csv"), carried, "live.csv");
  const Animation frames = evaluate_blendshapes(carried, curves);
  ASSERT_EQ(frames.frames.rows(), 2);
  auto point = [](const FeaturePoints& p, const std::string& name) {
    const auto it = std::find(p.names.begin(), p.names.end(), name);
    return it == p.names.end() ? -1 : p.vertices[static_cast<size_t>(it - p.names.begin())];
  };
  auto drop = [&](const Mesh& rest, const Eigen::RowVector3d& chin_moved, const FeaturePoints& p) {
    const int chin = point(p, "Mental_protuberance"), root = point(p, "Nasal_root");
    Eigen::RowVector3d up = rest.V.row(root) - rest.V.row(chin);
    const double height = up.norm();
    return -(chin_moved - rest.V.row(chin)).dot(up / height) / height;
  };
  const int tc = point(tp, "Mental_protuberance");
  ASSERT_GE(tc, 0);
  const Eigen::RowVector3d moved = frames.frames.block(1, 3 * tc, 1, 3).cast<double>();
  const int jaw = source.find("jawOpen"), sc = point(sp, "Mental_protuberance");
  const Eigen::RowVector3d source_moved = source.neutral.V.row(sc) + source.deltas.block(jaw, 3 * sc, 1, 3).cast<double>();
  const double want = drop(source.neutral, source_moved, sp), got = drop(target, moved, tp);
  std::printf("chin drop in the JawOpen frame: ICT-FaceKit %.3f, the ARKit face %.3f of the face height\n", want, got);
  EXPECT_GT(got, 0.7 * want);
  EXPECT_LT(got, 1.3 * want);
}

// Tracks of one face played on another face's model: the bent identity's own model decodes the
// head's tracks carried into its frames. Measured (RMSE over the moving vertices, of "no motion"):
// the global similarity 0.194, with local frames 0.182, the displacements as they come 0.269.
TEST(Retarget, TracksOfOneFaceDriveAnotherFacesModel) {
  HeadOptions o;
  o.resolution = 48;
  const ProceduralHead head = make_procedural_head(o);
  const FeaturePoints points = make_feature_points(head.shapes.neutral, 3, place_procedural_head_loe3(head));
  const Identity other = bent_identity(head);
  const auto model_of = [](const BlendshapeSet& set, const FeaturePoints& p) {
    const RegionLabels L = test::expansion_labels(set.neutral, p);
    CodecOptions co;
    co.remove_rigid = false;
    return fit_face_model(set.neutral, evaluate_blendshapes(set, test::every_shape_blended(set)).frames, L.feature_vertices,
                          L.labels, L.region_names, 3, co);
  };
  const FaceModel source = model_of(head.shapes, points), target = model_of(other.shapes, other.points);
  const WeightCurves curves = test::every_shape_blended(head.shapes);
  const Animation performed = evaluate_blendshapes(head.shapes, curves);
  const Animation truth = evaluate_blendshapes(other.shapes, curves);
  const Tracks tracks = tracks_from_frames(source, performed.frames);

  const auto error = [&](const Tracks& t) {
    const MatrixXfR out = decode(target, t);
    double err = 0.0, still = 0.0;
    for (int k = 0; k < truth.num_frames(); ++k)
      for (int v = 0; v < target.num_vertices(); ++v) {
        const Eigen::Vector3d g = truth.frames.block(k, 3 * v, 1, 3).transpose().cast<double>();
        const Eigen::Vector3d rest = target.mesh.V.row(v).transpose();
        if ((g - rest).norm() < 1e-6) continue;
        err += (out.block(k, 3 * v, 1, 3).transpose().cast<double>() - g).squaredNorm();
        still += (rest - g).squaredNorm();
      }
    return std::sqrt(err / still);
  };
  const TrackTransfer global = transfer_tracks(source, target, tracks);
  TrackTransferOptions lo;
  lo.local_frames = true;
  const TrackTransfer local = transfer_tracks(source, target, tracks, lo);
  EXPECT_EQ(global.shared, target.num_features());
  EXPECT_TRUE(global.unused.empty());
  // As they come: the source's displacements put on the target's rest points unchanged.
  Tracks raw = global.tracks;
  const MatrixXfR dr = feature_displacements(source, tracks);
  for (int k = 0; k < raw.num_frames(); ++k)
    for (int t = 0; t < target.num_features(); ++t)
      raw.positions.block(k, 3 * t, 1, 3) =
          (target.mesh.V.row(target.feature_vertices[static_cast<size_t>(t)]).cast<float>() + dr.block(k, 3 * t, 1, 3));
  const double e_local = error(local.tracks), e_global = error(global.tracks), e_raw = error(raw);
  std::printf("tracks onto another identity (of no motion): global similarity %.3f, local frames %.3f, as they come %.3f\n",
              e_global, e_local, e_raw);
  EXPECT_LT(e_global, 0.22);
  EXPECT_LT(e_global, 0.8 * e_raw);
  EXPECT_LT(e_local, e_global);

  // A head that turns and moves: the target's turns the same way and moves as far in its own size
  // (the pose conjugated by the faces' similarity), and its decode is the unmoved one under that pose.
  RigidPose p;
  p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d(0.3, 1.0, 0.1).normalized()));
  p.translation = Eigen::Vector3d(1.5, -0.5, 2.0);
  Tracks moving = tracks;
  moving.poses.assign(static_cast<size_t>(moving.num_frames()), p);
  for (int k = 0; k < moving.num_frames(); ++k)
    for (int j = 0; j < source.num_features(); ++j)
      moving.positions.block(k, 3 * j, 1, 3) =
          p.apply(tracks.positions.block(k, 3 * j, 1, 3).transpose().cast<double>()).transpose().cast<float>();
  const TrackTransfer moved = transfer_tracks(source, target, moving);
  ASSERT_EQ(moved.tracks.poses.size(), static_cast<size_t>(moving.num_frames()));
  const RigidPose q = moved.tracks.poses[0];
  const Similarity& S = moved.similarity;
  for (int j = 0; j < source.num_features(); j += 10) {
    const Eigen::Vector3d x = source.mesh.V.row(source.feature_vertices[static_cast<size_t>(j)]).transpose();
    EXPECT_LT((S.apply(p.apply(x)) - q.apply(S.apply(x))).norm(), 1e-6 * S.s) << j;
  }
  const MatrixXfR still_out = decode(target, global.tracks), moved_out = decode(target, moved.tracks);
  double worst = 0.0;
  for (int k = 0; k < still_out.rows(); k += 7)
    for (int v = 0; v < target.num_vertices(); v += 13)
      worst = std::max(worst, (q.apply(still_out.block(k, 3 * v, 1, 3).transpose().cast<double>()) -
                               moved_out.block(k, 3 * v, 1, 3).transpose().cast<double>())
                                  .norm());
  EXPECT_LT(worst, 1e-3);

  // Points only one face has: left to the target's fill, named in `unused`.
  FaceModel fewer = target;
  fewer.region_names[0] = "not_in_the_source";
  const TrackTransfer partial = transfer_tracks(source, fewer, tracks);
  EXPECT_EQ(partial.shared, target.num_features() - 1);
  EXPECT_EQ(partial.tracks.observed[0], 0);
  ASSERT_EQ(partial.unused.size(), 1u);
  EXPECT_EQ(partial.unused[0], source.region_names[0]);
  // Nothing shared: one error naming both counts.
  for (auto& n : fewer.region_names) n += "_x";
  try {
    (void)transfer_tracks(source, fewer, tracks);
    ADD_FAILURE() << "no error for models that share no point";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("share 0 feature points"), std::string::npos) << e.what();
  }
}

// ICT-FaceKit's tracks (its 53 shapes, one frame each) drive the ARKit reference face's own model
// through the commands a user runs: the points carried over by `landmarks transfer`, both faces
// partitioned and encoded, `tracks`, then `decode --retarget-from`. Each decoded frame is judged
// against the ARKit face's own shape of the same name: RMSE over the vertices that shape moves, of
// "no motion". Measured: mean 0.674, median 0.601 over 49 shapes (docs/retarget.md).
TEST(RealData, IctTracksDriveTheArkitFacesModel) {
  const auto ict = test::shared_data() / "ict-facekit" / "FaceXModel";
  const auto arkit = test::shared_data() / "arkit-reference-face";
  if (!std::filesystem::exists(ict) || !std::filesystem::exists(arkit))
    GTEST_SKIP() << "real data not found: ict-facekit, arkit-reference-face";
  HANIMFACE_SKIP_WHEN_SANITIZED("encoding ICT-FaceKit's 53 shapes takes minutes there");
  test::TempDir dir;
  const auto in = [&](const char* name) { return (dir / name).string(); };
  const std::string ict_points =
      (std::filesystem::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / "ict-facekit-loe3.json").string();
  const std::string ict_mesh = (ict / "generic_neutral_mesh.obj").string(), ark_mesh = (arkit / "Neutral.obj").string();
  for (const std::string& c :
       {fmt::format("landmarks transfer --from {} --points {} --to {} -o {}", ict_mesh, ict_points, ark_mesh, in("ark.json")),
        fmt::format("partition {} --points {} -o {}", ict_mesh, ict_points, in("ict-labels.json")),
        fmt::format("partition {} --points {} -o {}", ark_mesh, in("ark.json"), in("ark-labels.json")),
        fmt::format("encode --mesh {} --anim {} --labels {} --points {} --no-rigid -o {}", ict_mesh, ict.string(),
                    in("ict-labels.json"), ict_points, in("ict.hfm")),
        fmt::format("encode --mesh {} --anim {} --labels {} --points {} --no-rigid -o {}", ark_mesh, arkit.string(),
                    in("ark-labels.json"), in("ark.json"), in("ark.hfm")),
        fmt::format("tracks {} --from-frames {} -o {}", in("ict.hfm"), ict.string(), in("ict.csv"))}) {
    const test::CliRun r = test::run_cli(c);
    ASSERT_EQ(r.code, 0) << c << "\n" << r.out;
  }
  const test::CliRun r = test::run_cli(
      fmt::format("decode {} --tracks {} --retarget-from {} -o {}", in("ark.hfm"), in("ict.csv"), in("ict.hfm"), in("out.pc2")));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("99 shared"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("not used (Upper_anterior_teeth"), std::string::npos) << r.out;  // the mask has no teeth

  const BlendshapeSet source = read_blendshape_folder(ict), target = read_blendshape_folder(arkit);
  const Animation out = read_pc2(in("out.pc2"), &target.neutral.V);
  ASSERT_EQ(out.num_frames(), source.num_shapes());
  std::vector<double> ratios;
  for (const ShapeMatch& m : match_shapes_by_name(source, target)) {
    if (m.sources.size() != 1 || m.side != 0) continue;
    const int s = source.find(m.sources[0]), t = target.find(m.target);
    double err = 0.0, own = 0.0;
    for (int v = 0; v < target.neutral.num_vertices(); ++v) {
      const Eigen::Vector3d d = target.deltas.block(t, 3 * v, 1, 3).transpose().cast<double>();
      if (d.norm() < 1e-9) continue;
      const Eigen::Vector3d got =
          out.frames.block(s, 3 * v, 1, 3).transpose().cast<double>() - target.neutral.V.row(v).transpose();
      err += (got - d).squaredNorm();
      own += d.squaredNorm();
    }
    if (own > 0.0) ratios.push_back(std::sqrt(err / own));
  }
  ASSERT_GE(ratios.size(), 45u);
  const double mean = std::accumulate(ratios.begin(), ratios.end(), 0.0) / static_cast<double>(ratios.size());
  std::sort(ratios.begin(), ratios.end());
  std::printf("ICT-FaceKit tracks on the ARKit face's model: %zu shapes, mean %.3f, median %.3f of no motion\n", ratios.size(),
              mean, ratios[ratios.size() / 2]);
  EXPECT_LT(mean, 0.70);
}
