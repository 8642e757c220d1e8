#include "hanimface/catalog/catalog.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <cstdio>
#include <map>
#include <set>

using namespace hanimface;
using hanimface::test::TempDir;

namespace {

std::filesystem::path shipped_points(int loe) {
  return std::filesystem::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / fmt::format("ict-facekit-loe{}.json", loe);
}

bool face_area(const std::string& region, int loe) {
  static const std::set<std::string> areas = {"eye", "eyebrow", "nose", "mouth", "forehead", "cheek", "chin", "temple"};
  const Region* r = find_region(loe, region);
  return r && areas.count(r->area) > 0;
}

// The 24 rotations that take the axes onto the axes (signed permutation matrices, det +1).
std::vector<Eigen::Matrix3d> axis_rotations() {
  std::vector<Eigen::Matrix3d> out;
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& p : perms)
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
      for (int c = 0; c < 3; ++c) R(p[c], c) = (signs >> c) & 1 ? -1.0 : 1.0;
      if (R.determinant() > 0) out.push_back(R);
    }
  return out;
}

}  // namespace

TEST(Transfer, SimilarityRecoversScaleRotationTranslation) {
  const Eigen::MatrixXd A = Eigen::MatrixXd::Random(20, 3);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.5, -2, 3);
  const Eigen::MatrixXd B = ((2.5 * R * A.transpose()).colwise() + t).transpose();
  const Similarity T = fit_similarity(A, B);
  EXPECT_NEAR(T.s, 2.5, 1e-12);
  EXPECT_LT((T.R - R).norm(), 1e-12);
  EXPECT_LT((T.t - t).norm(), 1e-12);
  const Similarity rigid = fit_similarity(A, ((R * A.transpose()).colwise() + t).transpose(), false);
  EXPECT_DOUBLE_EQ(rigid.s, 1.0);
  EXPECT_LT((rigid.R - R).norm(), 1e-12);
  // A mirror image is not a rotation: the fit keeps det R = +1.
  Eigen::MatrixXd M = A;
  M.col(0) *= -1;
  EXPECT_NEAR(fit_similarity(A, M).R.determinant(), 1.0, 1e-12);
}

TEST(Transfer, ClosestPointOnMesh) {
  Eigen::MatrixXd V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  const Mesh m = mesh_from_triangles(V, F);
  EXPECT_LT((closest_point_on_mesh(m, {0.2, 0.3, 5}) - Eigen::Vector3d(0.2, 0.3, 0)).norm(), 1e-15);
  EXPECT_LT((closest_point_on_mesh(m, {-1, -1, 0}) - Eigen::Vector3d(0, 0, 0)).norm(), 1e-15);
  EXPECT_LT((closest_point_on_mesh(m, {1, 1, 0}) - Eigen::Vector3d(0.5, 0.5, 0)).norm(), 1e-15);
  EXPECT_LT((closest_point_on_mesh(m, {0.5, -2, 1}) - Eigen::Vector3d(0.5, 0, 0)).norm(), 1e-15);
}

TEST(Transfer, ProceduralHeadToACoarserRemeshOfItself) {
  // Different topology, known answer: the recipes place the same anatomical points on both.
  const ProceduralHead fine = make_procedural_head();
  HeadOptions coarse_options;
  coarse_options.resolution = 72;
  const ProceduralHead coarse = make_procedural_head(coarse_options);
  const Mesh& a = fine.shapes.neutral;
  const Mesh& b = coarse.shapes.neutral;
  ASSERT_NE(a.num_vertices(), b.num_vertices());
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(fine));
  const FeaturePoints truth = make_feature_points(b, 3, place_procedural_head_loe3(coarse));
  const TransferResult r = transfer_points(a, pa, b);
  ASSERT_EQ(r.points.size(), truth.size());
  EXPECT_EQ(check_feature_points(r.points, b, 3, false, "transferred").errors, std::vector<std::string>{});
  std::vector<double> face;
  for (size_t i = 0; i < r.report.size(); ++i)
    if (r.report[i].face_area)
      face.push_back(
          (r.points.positions.row(static_cast<Eigen::Index>(i)) - truth.positions.row(static_cast<Eigen::Index>(i))).norm());
  std::sort(face.begin(), face.end());
  ASSERT_GT(face.size(), 60u);
  // Documented in docs/landmarks.md: the median face-area point lands within 1 cm (2.8% of the
  // 36 cm diagonal) of where the recipes put it.
  EXPECT_LT(face[face.size() / 2], 1.0);
  EXPECT_LT(r.median_face_residual, 0.02 * r.target_diagonal);
}

// The procedural head onto a copy of itself bent smoothly out of shape: the answer is each recipe
// vertex's bent position. A similarity alone cannot follow the bend. The non-rigid fit brings the
// fitted face at least 5 times closer to the target surface than the rigid fit (measured: 8 times,
// 0.017 against 0.137 cm median), covers more of it, and lands the points closer to the answer
// (measured: 0.213 against 0.247 cm median; both are held back by the shift along the surface,
// which surface fitting cannot see).
TEST(Transfer, TheNonRigidFitFollowsASmoothBendThatARigidFitCannot) {
  const ProceduralHead head = make_procedural_head();
  const Mesh& a = head.shapes.neutral;
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(head));
  // Face coordinates: the nose tip at 0, the outer eye corners 1 apart.
  const Eigen::Vector3d nose = a.V.row(head.landmark("pronasale")).transpose();
  const double s = (a.V.row(head.landmark("l_exocanthion")) - a.V.row(head.landmark("r_exocanthion"))).norm();
  Mesh b = a;
  for (int v = 0; v < b.num_vertices(); ++v) {
    const Eigen::Vector3d p = a.V.row(v).transpose(), u = (p - nose) / s;
    // A bend out of the face's shape: the chin and jaw pushed forward (2.5 cm at the chin), the
    // sides of the face drawn back, the nose tip lifted, the lower face a little longer.
    Eigen::Vector3d q = p;
    q.z() += 0.28 * s * std::pow(std::max(0.0, -u.y()), 2) - 0.25 * s * u.x() * u.x();
    q.y() += 0.08 * s * std::exp(-(u.x() * u.x() + u.y() * u.y()) / 0.02) - 0.2 * s * std::pow(std::max(0.0, -u.y()), 2);
    b.V.row(v) = q.transpose();
  }
  auto median_error = [&](const TransferResult& r) {
    std::vector<double> e;
    for (int i = 0; i < r.points.size(); ++i) {
      if (!r.report[static_cast<size_t>(i)].face_area) continue;
      const int k = static_cast<int>(std::find(pa.names.begin(), pa.names.end(), r.points.names[static_cast<size_t>(i)]) -
                                     pa.names.begin());
      e.push_back((r.points.positions.row(i) - b.V.row(pa.vertices[static_cast<size_t>(k)])).norm());
    }
    std::sort(e.begin(), e.end());
    return e.empty() ? 1e9 : e[e.size() / 2];
  };
  TransferOptions rigid;
  rigid.nonrigid_iterations = 0;
  rigid.accept_poor = true;
  const TransferResult fitted = transfer_points(a, pa, b);
  const TransferResult stiff = transfer_points(a, pa, b, std::nullopt, rigid);
  const double e_fit = median_error(fitted), e_rigid = median_error(stiff);
  std::printf(
      "bent head: median face-point error %.3f cm after the non-rigid fit, %.3f cm rigid; median residual %.3f, %.3f cm; "
      "coverage %.2f, %.2f\n",
      e_fit, e_rigid, fitted.median_face_residual, stiff.median_face_residual, fitted.fitted_coverage, stiff.fitted_coverage);
  EXPECT_GT(fitted.fitted_coverage, stiff.fitted_coverage);
  EXPECT_LT(5.0 * fitted.median_face_residual, stiff.median_face_residual);
  EXPECT_LT(1.1 * e_fit, e_rigid);
}

// A head whose skull is larger than the source's (hair, say): the scalp lies further out than the
// absent distance, and is found outwards; a face mask has nothing out there and leaves it out.
TEST(Transfer, ScalpPointsAreFoundOutwardsOnALargerSkullAndLeftOutOnAMask) {
  const ProceduralHead head = make_procedural_head();
  const Mesh& a = head.shapes.neutral;  // +y up, +z front, the tragi near z = 0
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(head));
  Mesh big = a;
  const Eigen::RowVector3d centre(0.0, 1.0, 0.0);
  for (Eigen::Index v = 0; v < big.V.rows(); ++v) {
    const double behind = std::clamp(-a.V(v, 2) / 3.0, 0.0, 1.0), above = std::clamp((a.V(v, 1) + 2.0) / 3.0, 0.0, 1.0);
    big.V.row(v) = centre + (a.V.row(v) - centre) * (1.0 + 0.2 * behind * above);
  }
  const TransferResult r = transfer_points(a, pa, big);
  for (const char* name : {"Parietal_scalp", "Occipital_scalp"}) {
    const auto it = std::find_if(r.report.begin(), r.report.end(), [&](const TransferredPoint& p) { return p.region == name; });
    ASSERT_NE(it, r.report.end()) << name << " left out";
    EXPECT_TRUE(it->outward) << name;
    // On the pushed-out scalp: as far from the centre as the source point, times the push.
    const auto src = std::find(pa.names.begin(), pa.names.end(), name) - pa.names.begin();
    const double from_centre = (big.V.row(it->vertex) - centre).norm(), source = (pa.positions.row(src) - centre).norm();
    EXPECT_NEAR(from_centre / source, 1.2, 0.05) << name;
  }
  TransferOptions never;
  never.outer_reach = 0.0;
  const TransferResult off = transfer_points(a, pa, big, std::nullopt, never);
  EXPECT_TRUE(
      std::any_of(off.left_out.begin(), off.left_out.end(), [](const LeftOutPoint& l) { return l.region == "Occipital_scalp"; }));

  // The face mask: the polygons with every corner in front of the ears. The head's other vertices
  // stay in it, used by no polygon: loose vertices are no surface, and no point may land on them.
  std::vector<Eigen::RowVector3i> kept;
  for (Eigen::Index f = 0; f < a.F.rows(); ++f)
    if (a.V(a.F(f, 0), 2) > 2.0 && a.V(a.F(f, 1), 2) > 2.0 && a.V(a.F(f, 2), 2) > 2.0) kept.push_back(a.F.row(f));
  Eigen::MatrixXi F(static_cast<Eigen::Index>(kept.size()), 3);
  for (size_t f = 0; f < kept.size(); ++f) F.row(static_cast<Eigen::Index>(f)) = kept[f];
  const TransferResult mask = transfer_points(a, pa, mesh_from_triangles(a.V, F));
  for (const char* name : {"Parietal_scalp", "Occipital_scalp", "Posterior_neck"})
    EXPECT_TRUE(std::any_of(mask.left_out.begin(), mask.left_out.end(), [&](const LeftOutPoint& l) { return l.region == name; }))
        << name << " placed on a face mask";
}

TEST(Transfer, RefusesAPoorFit) {
  const ProceduralHead head = make_procedural_head();
  const Mesh& a = head.shapes.neutral;
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(head));
  // A flat plate is no face: the fitted face points stay far from it.
  constexpr int n = 30;
  Eigen::MatrixXd V((n + 1) * (n + 1), 3);
  Eigen::MatrixXi F(2 * n * n, 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) V.row(j * (n + 1) + i) << i - n / 2, j - n / 2, 0;
  for (int j = 0, f = 0; j < n; ++j)
    for (int i = 0; i < n; ++i, f += 2) {
      const int c = j * (n + 1) + i;
      F.row(f) << c, c + 1, c + n + 2;
      F.row(f + 1) << c, c + n + 2, c + n + 1;
    }
  const Mesh plate = mesh_from_triangles(V, F);
  TransferOptions o;
  o.max_median_residual = 0.001;
  EXPECT_THROW_MSG(transfer_points(a, pa, plate, std::nullopt, o), Error, "poor fit");
  // Accepted, it comes back marked poor, with a low confidence.
  o.accept_poor = true;
  const TransferResult r = transfer_points(a, pa, plate, std::nullopt, o);
  EXPECT_FALSE(r.poor.empty());
  EXPECT_LT(r.confidence, 0.5);
}

TEST(Transfer, ParseAxis) {
  EXPECT_EQ(parse_axis("+z", "--up"), Eigen::Vector3d::UnitZ());
  EXPECT_EQ(parse_axis("-Y", "--up"), -Eigen::Vector3d::UnitY());
  EXPECT_EQ(parse_axis("x", "--front"), Eigen::Vector3d::UnitX());
  EXPECT_THROW_MSG(parse_axis("up", "--up"), Error, "--up 'up'", "+x");
}

// ICT-FaceKit onto copies of itself turned every axis-aligned way and three arbitrary ways: the
// shipped points must come back, turned the same way (the bar: 90% of the face-area points within
// 2% of the diagonal).
class TransferTurnedIct : public ::testing::TestWithParam<int> {};

TEST_P(TransferTurnedIct, ShippedPointsComeBack) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const int k = GetParam();
  // Each case takes seconds; under the sanitizers (ten times slower) three of them run, two
  // axis-aligned and one arbitrary: the code path is the same for every orientation.
  if (HANIMFACE_SANITIZED && k % 12 != 0) GTEST_SKIP() << "sanitizer build: orientations 0, 12 and 24 (Release runs all 27)";
  static const Mesh ict = read_mesh(data_path);
  const FeaturePoints points = read_points_json(shipped_points(3));
  Eigen::Matrix3d R;
  if (k < 24) R = axis_rotations()[static_cast<size_t>(k)];
  else {
    const Eigen::Vector3d axes[3] = {{1, 2, 3}, {-2, 0.5, 1}, {0.3, -1, -0.2}};
    const double angles[3] = {0.7, 2.4, -1.9};
    R = Eigen::AngleAxisd(angles[k - 24], axes[k - 24].normalized()).toRotationMatrix();
  }
  Mesh turned = ict;
  const Eigen::RowVector3d shift(3.0, -20.0, 7.5);
  turned.V = (ict.V * R.transpose()).rowwise() + shift;
  const TransferResult r = transfer_points(ict, points, turned);
  const double diag = bounding_box(turned.V).diagonal();
  int face = 0, near = 0;
  for (int i = 0; i < r.points.size(); ++i) {
    const std::string& name = r.points.names[static_cast<size_t>(i)];
    if (!face_area(name, 3)) continue;
    const auto it = std::find(points.names.begin(), points.names.end(), name);
    ASSERT_NE(it, points.names.end());
    const Eigen::RowVector3d expected = points.positions.row(it - points.names.begin()) * R.transpose() + shift;
    ++face;
    near += (r.points.positions.row(i) - expected).norm() <= 0.02 * diag;
  }
  ASSERT_GT(face, 60);
  // docs/landmarks.md's table comes from these lines.
  std::printf("orientation %d: %d of %d face-area points within 2%% of the diagonal, scale %.4f, confidence %.2f\n", k, near,
              face, r.scale, r.confidence);
  EXPECT_GE(near, 0.9 * face) << near << " of " << face << " face-area points within 2% of the diagonal";
  EXPECT_NEAR(r.scale, 1.0, 0.01);
  EXPECT_LT((r.rotation - R).norm(), 0.05);
  EXPECT_GT(r.confidence, 0.5);
  EXPECT_TRUE(r.left_out.empty()) << r.left_out.front().region;  // ICT has every part
}

INSTANTIATE_TEST_SUITE_P(Orientations, TransferTurnedIct, ::testing::Range(0, 27));

// The alignment comes from the mesh, not the point set: the scale onto MediaPipe's canonical face
// is the same at every level.
TEST(Transfer, IctOntoMediaPipeHasOneScaleAtEveryLevel) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const Mesh ict = read_mesh(data_path);
  const std::filesystem::path mp = test::shared_data() / "mediapipe-canonical" / "canonical_face_model.obj";
  if (!std::filesystem::exists(mp)) GTEST_SKIP() << "real data not found: mediapipe-canonical";
  const Mesh target = read_mesh(mp);
  std::vector<double> scales;
  for (int loe = 1; loe <= 3; ++loe) {
    SCOPED_TRACE(loe);
    const FeaturePoints points = read_points_json(shipped_points(loe));
    const TransferResult r = transfer_points(ict, points, target);
    scales.push_back(r.scale);
    EXPECT_GT(r.confidence, 0.5);
    // The pupils land on the eyes, either side of the nose, level with each other: not on the
    // nose bridge.
    const auto at = [&](const char* name) {
      const auto it = std::find(r.points.names.begin(), r.points.names.end(), name);
      return it == r.points.names.end()
                 ? std::optional<Eigen::Vector3d>()
                 : std::optional<Eigen::Vector3d>(r.points.positions.row(it - r.points.names.begin()).transpose());
    };
    const auto lb = at("Left_eyebrow") ? at("Left_eyebrow") : at("Left_medial_eyebrow");
    const auto rb = at("Right_eyebrow") ? at("Right_eyebrow") : at("Right_medial_eyebrow");
    ASSERT_TRUE(lb && rb);
    EXPECT_GT((*lb - *rb).norm(), 0.2 * bounding_box(target.V).diagonal() / 3);
    // No tooth or tongue point on this face without a mouth: they are left out.
    for (const std::string& n : r.points.names) {
      const Region* reg = find_region(loe, n);
      ASSERT_NE(reg, nullptr);
      EXPECT_TRUE(reg->area != "teeth" && reg->area != "tongue") << n << " placed on a face without teeth";
    }
    for (const auto& p : points.names) {
      const Region* reg = find_region(loe, p);
      // Nor scalp or neck: the mask ends at the hairline and the chin, and nothing lies outwards.
      if (reg->area == "teeth" || reg->area == "tongue" || reg->area == "scalp" || reg->area == "neck") {
        EXPECT_TRUE(std::any_of(r.left_out.begin(), r.left_out.end(), [&](const LeftOutPoint& l) { return l.region == p; }))
            << p << " placed";
      }
    }
  }
  std::printf("MediaPipe scales at LOE 1, 2, 3: %.4f %.4f %.4f\n", scales[0], scales[1], scales[2]);
  const auto [lo, hi] = std::minmax_element(scales.begin(), scales.end());
  EXPECT_LT(*hi / *lo, 1.05) << "LOE 1/2/3 scales " << scales[0] << " " << scales[1] << " " << scales[2];
}

TEST(Transfer, IctOntoTheJinFace) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const Mesh ict = read_mesh(data_path);
  const std::filesystem::path jin_file = test::shared_data() / "web3d-jin-loe1" / "JinJawDrop.x3d";
  if (!std::filesystem::exists(jin_file)) GTEST_SKIP() << "real data not found: web3d-jin-loe1";
  const X3dImport jin = import_x3d(jin_file);
  // The independent answer: the shipped Jin points, one per Jin segment (its centroid rule).
  const FeaturePoints own =
      read_points_json(std::filesystem::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks" / "jin-loe1.json");
  const auto own_at = [&](const std::string& name) {
    const auto it = std::find(own.names.begin(), own.names.end(), name);
    return Eigen::Vector3d(own.positions.row(it - own.names.begin()).transpose());
  };
  const double face = (0.5 * (own_at("Left_pupil") + own_at("Right_pupil")) - own_at("Chin")).norm();
  for (int loe : {1, 3}) {
    SCOPED_TRACE(loe);
    const FeaturePoints points = read_points_json(shipped_points(loe));
    const TransferResult r = transfer_points(ict, points, jin.mesh);
    EXPECT_GT(r.confidence, 0.5);
    // What the non-rigid fit achieves (docs/landmarks.md): a rigid fit covers about 70% of the
    // face, the fit above 90%, and the median face point ends within 0.3% of the diagonal.
    EXPECT_GT(r.fitted_coverage, 0.9);
    EXPECT_GT(r.fitted_coverage, r.coverage + 0.15);
    EXPECT_LT(r.median_face_residual, 0.003 * r.target_diagonal);
    // Per LOE 1 region, the mean of its transferred points against Jin's own point: within 15% of
    // the face up or down on average (no longer a quarter of the face too high), the median point
    // within a fifth of the face.
    std::map<std::string, std::pair<Eigen::Vector3d, int>> groups;
    for (int i = 0; i < r.points.size(); ++i) {
      const std::string& name = r.points.names[static_cast<size_t>(i)];
      if (!face_area(name, loe)) continue;
      auto& g = groups[ancestor_at(*find_region(loe, name), 1).name];
      if (g.second == 0) g.first.setZero();
      g.first += r.points.positions.row(i).transpose();
      ++g.second;
    }
    ASSERT_GT(groups.size(), 25u);
    double rise = 0;
    std::vector<double> dist;
    for (const auto& [name, g] : groups) {
      const Eigen::Vector3d d = g.first / g.second - own_at(name);
      rise += d.y();
      dist.push_back(d.norm());
    }
    std::sort(dist.begin(), dist.end());
    EXPECT_LT(std::abs(rise / static_cast<double>(groups.size())), 0.15 * face);
    EXPECT_LT(dist[dist.size() / 2], 0.2 * face);
    if (loe == 3) {
      // Jin's scalp lies far outside ICT-FaceKit's skull once the faces agree (its hair), so no
      // surface is near the fitted scalp points; found outwards they land on Jin's own
      // Occipital_scalp segment (which covers its whole scalp) and are kept.
      const auto segment = std::find(jin.region_names.begin(), jin.region_names.end(), "Occipital_scalp");
      ASSERT_NE(segment, jin.region_names.end());
      for (const char* name : {"Frontal_scalp", "Parietal_scalp", "Occipital_scalp"}) {
        const auto it = std::find(r.points.names.begin(), r.points.names.end(), name);
        ASSERT_NE(it, r.points.names.end()) << name << " left out";
        EXPECT_EQ(jin.labels[r.points.vertices[static_cast<size_t>(it - r.points.names.begin())]],
                  segment - jin.region_names.begin())
            << name;
      }
    }
  }
}

TEST(Transfer, AMirroredTargetFaceStillGetsItsOwnLeftAndRight) {
  // A mirror image of the head (x negated, polygons re-wound so they face outward): a face whose
  // anatomical left is again +X. No reflection is tried, so the left points land on +X.
  const ProceduralHead head = make_procedural_head();
  const Mesh& a = head.shapes.neutral;
  const FeaturePoints pa = make_feature_points(a, 3, place_procedural_head_loe3(head));
  Mesh m = a;
  m.V.col(0) *= -1;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) std::swap(m.F(f, 1), m.F(f, 2));
  const TransferResult r = transfer_points(a, pa, m);
  for (int i = 0; i < r.points.size(); ++i) {
    const Region* reg = find_region(3, r.points.names[static_cast<size_t>(i)]);
    if (reg->side == Side::Left && face_area(reg->name, 3)) {
      EXPECT_GT(r.points.positions(i, 0), 0.0) << reg->name;
    }
  }
  EXPECT_FALSE(r.flipped_winding);
  // The same mesh without re-winding faces inward: reported.
  Mesh inward = a;
  inward.V.col(0) *= -1;
  EXPECT_TRUE(transfer_points(a, pa, inward).flipped_winding);
}

TEST(Transfer, KnownAxesRestrictTheSearch) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const Mesh ict = read_mesh(data_path);
  const FeaturePoints points = read_points_json(shipped_points(1));
  // Z up, face toward -Y (a Blender export).
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  Mesh turned = ict;
  turned.V = ict.V * R.transpose();
  TransferOptions o;
  o.target_up = Eigen::Vector3d::UnitZ();
  o.target_front = -Eigen::Vector3d::UnitY();
  const TransferResult r = transfer_points(ict, points, turned, std::nullopt, o);
  EXPECT_LT((r.rotation - R).norm(), 0.05);
  // Axes that contradict the mesh (upside down) are obeyed, and the fit shows it.
  o.target_up = -Eigen::Vector3d::UnitZ();
  o.accept_poor = true;
  const TransferResult wrong = transfer_points(ict, points, turned, std::nullopt, o);
  EXPECT_GT((wrong.rotation * Eigen::Vector3d::UnitY()).dot(-Eigen::Vector3d::UnitZ()), std::cos(35.0 * M_PI / 180.0));
  EXPECT_LT(wrong.coverage, r.coverage - 0.2);
}

TEST(Transfer, CommandLineExitsNonZeroOnAPoorFit) {
  TempDir dir;
  const ProceduralHead head = make_procedural_head();
  write_obj(dir / "head.obj", head.shapes.neutral);
  write_points_json(dir / "p.json", make_feature_points(head.shapes.neutral, 3, place_procedural_head_loe3(head)));
  // A flat plate: nothing face-like to fit.
  std::string plate;
  for (int j = 0; j <= 30; ++j)
    for (int i = 0; i <= 30; ++i) plate += fmt::format("v {} {} 0\n", i - 15, j - 15);
  for (int j = 0; j < 30; ++j)
    for (int i = 0; i < 30; ++i)
      plate += fmt::format("f {} {} {} {}\n", j * 31 + i + 1, j * 31 + i + 2, j * 31 + i + 33, j * 31 + i + 32);
  test::write_text(dir / "plate.obj", plate);
  const std::string base =
      fmt::format("landmarks transfer --from '{}' --points '{}' --to '{}' -o '{}'", (dir / "head.obj").string(),
                  (dir / "p.json").string(), (dir / "plate.obj").string(), (dir / "out.json").string());
  auto r = test::run_cli(base);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("poor fit"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "out.json"));
  r = test::run_cli(base + " --accept-poor");
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("warning: poor fit"), std::string::npos) << r.out;
  EXPECT_TRUE(std::filesystem::exists(dir / "out.json"));
  r = test::run_cli(base + " --up +q");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("--up '+q'"), std::string::npos) << r.out;
  r = test::run_cli(base + " --up +y --front +y");
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("perpendicular"), std::string::npos) << r.out;
}
