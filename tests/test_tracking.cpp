// Face tracking: the landmark CSV, MediaPipe in chromium, the landmark->mesh map, the One Euro
// filter, landmarks -> tracks and the tracker's calibration.
#include "test_support.hpp"

#include "hanimface/eval/closed_loop.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/procedural/head.hpp"
#include "hanimface/tracking/calibration.hpp"
#include "hanimface/tracking/face_tracker.hpp"
#include "hanimface/tracking/landmark_map.hpp"
#include "hanimface/tracking/landmark_tracks.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <functional>
#include <random>

using namespace hanimface;
namespace fs = std::filesystem;

namespace {

LandmarkFrames small_frames() {
  LandmarkFrames lm;
  lm.num_landmarks = 2;
  lm.frames = {0, 1, 3};
  lm.widths = {64, 64, 64};
  lm.heights = {48, 48, 48};
  lm.found = {true, false, true};
  const double nan = std::nan("");
  lm.coords.resize(3, 6);
  lm.coords << 0.25, 0.5, -0.01, 0.75, 0.5, 0.02, nan, nan, nan, nan, nan, nan, 0.125, 0.375, 0.0, 0.5, 0.625, -0.03125;
  return lm;
}

const char* kHeader = "frame,width,height,face,lm0_x,lm0_y,lm0_z,lm1_x,lm1_y,lm1_z\n";

}  // namespace

TEST(TrackLandmarkCsv, RoundTripKeepsFramesWithoutAFace) {
  test::TempDir dir;
  const LandmarkFrames a = small_frames();
  write_landmarks_csv(dir / "l.csv", a);
  const LandmarkFrames b = read_landmarks_csv(dir / "l.csv");
  EXPECT_EQ(b.num_landmarks, 2);
  EXPECT_EQ(b.frames, a.frames);
  EXPECT_EQ(b.widths, a.widths);
  EXPECT_EQ(b.heights, a.heights);
  EXPECT_EQ(b.found, a.found);
  EXPECT_EQ(b.num_found(), 2);
  EXPECT_TRUE(b.coords.row(1).array().isNaN().all());
  for (int r : {0, 2}) EXPECT_LT((b.coords.row(r) - a.coords.row(r)).cwiseAbs().maxCoeff(), 1e-7);
  EXPECT_DOUBLE_EQ(b.frame(2)(1, 2), -0.03125);
}

TEST(TrackLandmarkCsv, MalformedFilesGiveOneLineErrorsWithTheLine) {
  test::TempDir dir;
  struct Case {
    std::string text, where, what;
  };
  const std::string ok = "0,64,48,1,0.1,0.2,0.3,0.4,0.5,0.6\n";
  const std::vector<Case> cases = {
      {"", "line 1", "empty file"},
      {"frame,w,height,face,lm0_x,lm0_y,lm0_z\n" + ok, "line 1", "'width'"},
      {"frame,width,height,face\n0,1,1,0\n", "line 1", "0 landmark columns"},
      {"frame,width,height,face,lm0_x,lm0_y\n", "line 1", "triples"},
      {"frame,width,height,face,lm0_x,lm0_y,lm1_z\n", "line 1", "'lm0_z'"},
      {kHeader, "line 2", "no frames"},
      {std::string(kHeader) + "0,64,48,1,0.1,0.2,0.3,0.4,0.5\n", "line 2", "9 fields, the header has 10"},
      {std::string(kHeader) + ok + "1,64,48,1,0.1,x,0.3,0.4,0.5,0.6\n", "line 3", "'lm0_y'"},
      {std::string(kHeader) + "0,64,48,1,0.1,0.2,nan,0.4,0.5,0.6\n", "line 2", "finite"},
      {std::string(kHeader) + "0,64,48,2,0.1,0.2,0.3,0.4,0.5,0.6\n", "line 2", "column 4 (face)"},
      {std::string(kHeader) + "0,64,48,0,0.1,,,,,\n", "line 2", "empty landmark fields"},
      {std::string(kHeader) + "0,64,48,1,0.1,,0.3,0.4,0.5,0.6\n", "line 2", "'lm0_y'"},
      {std::string(kHeader) + "0,0,48,1,0.1,0.2,0.3,0.4,0.5,0.6\n", "line 2", "image size"},
      {std::string(kHeader) + "-1,64,48,1,0.1,0.2,0.3,0.4,0.5,0.6\n", "line 2", "frame index"},
      {std::string(kHeader) + ok + ok, "line 3", "frames must increase"},
      {std::string(kHeader) + "0,64,48,1,0.1,0.2,0.3,0.4,0.5,0.6\r\r\n", "line", "carriage return"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const fs::path p = dir / ("bad" + std::to_string(i) + ".csv");
    test::write_text(p, cases[i].text);
    const std::string name = p.string(), where = cases[i].where, what = cases[i].what;
    EXPECT_THROW_MSG(read_landmarks_csv(p), ParseError, name.c_str(), where.c_str(), what.c_str());
  }
  EXPECT_THROW(read_landmarks_csv(dir / "missing.csv"), IoError);
}

TEST(TrackLandmarkCsv, CliReportsAMalformedFileInOneLine) {
  test::TempDir dir;
  test::write_text(dir / "bad.csv", std::string(kHeader) + "0,64,48,1,0.1,0.2,0.3,0.4,0.5\n");
  const auto r = test::run_cli(fmt::format("landmark-tracks '{}' --map '{}' --mesh '{}' -o '{}'", (dir / "bad.csv").string(),
                                           (dir / "map.json").string(), (dir / "m.obj").string(), (dir / "t.csv").string()));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("hanimface: error: " + (dir / "bad.csv").string() + ":line 2: 9 fields"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "t.csv"));
}

TEST(TrackFrames, FolderListsImagesInNameOrderAndRejectsAnEmptyOne) {
  test::TempDir dir;
  for (const char* n : {"b.png", "a.JPG", "c.jpeg", "notes.txt"}) test::write_text(dir / n, "x");
  const auto files = frame_files(dir.path());
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].filename(), "a.JPG");
  EXPECT_EQ(files[1].filename(), "b.png");
  EXPECT_EQ(files[2].filename(), "c.jpeg");
  fs::create_directories(dir / "empty");
  EXPECT_THROW_MSG(frame_files(dir / "empty"), Error, "no .png");
  EXPECT_THROW_MSG(frame_files(dir / "none"), Error, "not a folder");
}

// MediaPipe in headless chromium on the procedural head's front render: a face with 478 points,
// its nose tip landmark (1) on the head's nose and the eye corners on the right sides.
TEST(TrackMediaPipe, FindsTheProceduralHeadsFaceInItsFrontRender) {
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  test::TempDir dir;
  const ProceduralHead head = make_procedural_head();
  const Mesh& mesh = head.shapes.neutral;
  RenderCamera camera;
  const Image img = tracking_render(mesh, mesh.V, bounding_box(mesh.V), 512, &camera);
  write_png(dir / "front.png", img);
  const LandmarkFrames lm = track_images({dir / "front.png"}, {});
  ASSERT_EQ(lm.num_frames(), 1);
  ASSERT_TRUE(lm.found[0]) << "no face found in the procedural head's front render";
  EXPECT_EQ(lm.num_landmarks, 478);
  EXPECT_EQ(lm.widths[0], 512);
  const Eigen::MatrixXd L = lm.frame(0);
  const Eigen::Vector2d nose = camera.pixel(mesh.V.row(head.landmark("pronasale")).transpose()) / 512.0;
  EXPECT_LT((L.row(1).head<2>().transpose() - nose).norm(), 0.05) << "nose tip " << L.row(1) << " vs " << nose.transpose();
  // 33: the subject's right eye's outer corner, on the image's left (the render is not mirrored).
  EXPECT_LT(L(33, 0), 0.5);
  EXPECT_GT(L(263, 0), 0.5);
  // The CLI on a folder: the CSV reads back with the same face.
  const auto r = test::run_cli(fmt::format("track '{}' -o '{}'", dir.path().string(), (dir / "l.csv").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const LandmarkFrames back = read_landmarks_csv(dir / "l.csv");
  ASSERT_EQ(back.num_found(), 1);
  EXPECT_LT((back.frame(0).row(1) - L.row(1)).norm(), 0.01);
}

TEST(TrackMediaPipe, ErrorNamesAnImageItCannotRead) {
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  test::TempDir dir;
  test::write_text(dir / "broken.png", "not a png");
  EXPECT_THROW_MSG(track_images({dir / "broken.png"}, {}), Error, "track:");
}

namespace {

// A bumpy height field facing +Z: z = f(x, y), a grid of (n+1)^2 vertices over [-1, 1]^2.
Mesh bump_mesh(int n = 40) {
  Mesh m;
  m.V.resize((n + 1) * (n + 1), 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double x = -1.0 + 2.0 * i / n, y = -1.0 + 2.0 * j / n;
      m.V.row(j * (n + 1) + i) << x, y, 0.3 * std::exp(-2.0 * (x * x + y * y));
    }
  m.F.resize(2 * n * n, 3);
  int f = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      m.F.row(f++) << a, b, d;
      m.F.row(f++) << a, d, c;
    }
  return m;
}

// MediaPipe-style landmarks of surface points under `camera`: x, y normalised, z = -depth in x's
// units scaled by `zs` and shifted by `z0`.
Eigen::MatrixXd fake_landmarks(const Eigen::MatrixXd& P, const RenderCamera& camera, int size, double zs, double z0) {
  Eigen::MatrixXd L(P.rows(), 3);
  for (Eigen::Index i = 0; i < P.rows(); ++i) {
    const Eigen::Vector3d p = P.row(i).transpose();
    const Eigen::Vector2d px = camera.pixel(p);
    L.row(i) << px.x() / size, px.y() / size, z0 - zs * p.dot(camera.axes.toward) * camera.scale / size;
  }
  return L;
}

}  // namespace

TEST(TrackLandmarkMap, CastsLandmarksOntoTheSurfacePointsTheyCameFrom) {
  const Mesh mesh = bump_mesh();
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 256, &camera);
  // Surface points inside triangles, not vertices: the barycentrics must be found.
  std::vector<int> tris = {10, 500, 1601, 2222, 3001, 1234, 77, 2900};
  Eigen::MatrixXd P(static_cast<Eigen::Index>(tris.size()), 3);
  const Eigen::Vector3d w(0.2, 0.3, 0.5);
  for (size_t i = 0; i < tris.size(); ++i) {
    P.row(static_cast<Eigen::Index>(i)).setZero();
    for (int k = 0; k < 3; ++k) P.row(static_cast<Eigen::Index>(i)) += w[k] * mesh.V.row(mesh.F(tris[i], k));
  }
  const Eigen::MatrixXd L = fake_landmarks(P, camera, 256, 0.5, 0.1);
  const LandmarkMap map = map_landmarks(mesh, L, camera, 256, 256);
  ASSERT_EQ(map.num_landmarks(), static_cast<int>(tris.size()));
  EXPECT_NEAR(map.depth_scale, 2.0, 1e-9);  // z was halved: the fit scales it back
  for (size_t i = 0; i < tris.size(); ++i) {
    EXPECT_TRUE(map.hit[i]);
    EXPECT_EQ(map.triangle[i], tris[i]);
    EXPECT_LT((map.barycentric.row(static_cast<Eigen::Index>(i)).transpose() - w).norm(), 1e-9);
    EXPECT_LT(map.residual[static_cast<Eigen::Index>(i)], 1e-9);
    EXPECT_LT((map.rest.row(static_cast<Eigen::Index>(i)) - P.row(static_cast<Eigen::Index>(i))).norm(), 1e-9);
  }
}

TEST(TrackLandmarkMap, ALandmarkBesideTheMeshGetsItsClosestPointAndAResidual) {
  const Mesh mesh = bump_mesh(10);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 128, &camera);
  Eigen::MatrixXd P(4, 3);
  P << 0, 0, 0.3, 0.5, 0.5, 0.3 * std::exp(-1.0), -0.5, 0.2, 0.3 * std::exp(-2.0 * 0.29), 1.2, 0, 0;  // the last beside the grid
  const LandmarkMap map = map_landmarks(mesh, fake_landmarks(P, camera, 128, 1.0, 0.0), camera, 128, 128);
  EXPECT_TRUE(map.hit[0]);
  EXPECT_FALSE(map.hit[3]);
  EXPECT_NEAR(map.surface(3, 0), 1.0, 1e-9);  // the grid's edge x = 1
  EXPECT_NEAR(map.residual[3], 0.2, 0.02);
}

TEST(TrackLandmarkMap, ObservesVisibleFeaturePointsNearLandmarksOnly) {
  const Mesh mesh = bump_mesh(20);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 128, &camera);
  Eigen::MatrixXd P(3, 3);
  for (int i = 0; i < 3; ++i) P.row(i) = mesh.V.row(220 + i);
  LandmarkMap map = map_landmarks(mesh, fake_landmarks(P, camera, 128, 1.0, 0.0), camera, 128, 128);
  // Vertex 221 is landmark 1 itself; vertex 0 is a corner far from every landmark.
  observe_features(map, mesh, {"near", "far"}, {221, 0}, {});
  ASSERT_EQ(map.features.size(), 1u);
  EXPECT_EQ(map.features[0].name, "near");
  EXPECT_EQ(map.features[0].landmarks[0], 1);
  EXPECT_GT(map.features[0].weights[0], 0.999);
}

TEST(TrackLandmarkMap, JsonRoundTripAndMalformedFiles) {
  test::TempDir dir;
  const Mesh mesh = bump_mesh(10);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 128, &camera);
  Eigen::MatrixXd P = mesh.V.topRows(30);
  LandmarkMap map = map_landmarks(mesh, fake_landmarks(P, camera, 128, 1.0, 0.0), camera, 128, 128);
  map.rigid = {0, 1, 2};
  observe_features(map, mesh, {"a"}, {5}, {});
  write_landmark_map(dir / "m.json", map);
  const LandmarkMap b = read_landmark_map(dir / "m.json");
  EXPECT_EQ(b.triangle, map.triangle);
  EXPECT_EQ(b.rigid, map.rigid);
  EXPECT_EQ(b.features.size(), 1u);
  EXPECT_LT((b.surface - map.surface).norm(), 1e-12);
  EXPECT_DOUBLE_EQ(b.camera.scale, map.camera.scale);
  nlohmann::json j = nlohmann::json::parse(read_file_bytes(dir / "m.json"));
  j["rigid"] = {0, 999};
  test::write_text(dir / "bad1.json", j.dump());
  EXPECT_THROW_MSG(read_landmark_map(dir / "bad1.json"), ParseError, "bad1.json", "rigid", "999");
  test::write_text(dir / "bad2.json", "{\"format\": \"other\"}");
  EXPECT_THROW_MSG(read_landmark_map(dir / "bad2.json"), ParseError, "not a landmark map");
  test::write_text(dir / "bad3.json", "{");
  EXPECT_THROW(read_landmark_map(dir / "bad3.json"), ParseError);
}

TEST(TrackOneEuro, ConstantPassesStepIsSmoothedAndTheFirstStepMatchesTheFormula) {
  Eigen::MatrixXd X = Eigen::MatrixXd::Constant(10, 2, 3.0);
  OneEuroOptions o;
  EXPECT_LT((one_euro_filter(X, 30, o) - X).cwiseAbs().maxCoeff(), 1e-12);
  X.col(1).tail(9).setConstant(4.0);
  const Eigen::MatrixXd Y = one_euro_filter(X, 30, o);
  // beta = 0: exponential smoothing, alpha = 1 / (1 + tau / dt), tau = 1 / (2 pi min_cutoff).
  const double a = 1.0 / (1.0 + (1.0 / (2 * M_PI)) * 30.0);
  EXPECT_NEAR(Y(1, 1), 3.0 + a, 1e-12);
  for (int r = 2; r < 10; ++r) EXPECT_GT(Y(r, 1), Y(r - 1, 1));
  EXPECT_LT(Y(9, 1), 4.0);
  // A higher beta follows fast motion more closely.
  o.beta = 10.0;
  EXPECT_GT(one_euro_filter(X, 30, o)(1, 1), Y(1, 1));
  o.enabled = false;
  EXPECT_EQ(one_euro_filter(X, 30, o), X);
  // A gap (no face) restarts the filter at the next value.
  X(4, 1) = std::nan("");
  X(5, 1) = 10.0;
  o.enabled = true;
  EXPECT_DOUBLE_EQ(one_euro_filter(X, 30, o)(5, 1), 10.0);
  o.min_cutoff = 0;
  EXPECT_THROW(one_euro_filter(X, 30, o), Error);
}

// A head moved by a known similarity, one landmark displaced in the head frame: the pose comes
// back and the feature point on that landmark moves by that displacement.
TEST(TrackLandmarkTracks, RecoversThePoseAndTheHeadFrameDisplacement) {
  const Mesh mesh = bump_mesh(20);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 256, &camera);
  // Landmarks on vertices: 6 rigid (ids 0..5), one moving (6).
  const std::vector<int> verts = {0, 20, 420, 440, 210, 105, 221};
  Eigen::MatrixXd P(7, 3);
  for (int i = 0; i < 7; ++i) P.row(i) = mesh.V.row(verts[static_cast<size_t>(i)]);
  LandmarkMap map = map_landmarks(mesh, fake_landmarks(P, camera, 256, 1.0, 0.0), camera, 256, 256);
  map.rigid = {0, 1, 2, 3, 4, 5};
  observe_features(map, mesh, {"mover"}, {221}, {});
  ASSERT_EQ(map.features.size(), 1u);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.2, Eigen::Vector3d(0.3, 1, 0.1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.1, -0.05, 0.02), d(0.03, -0.02, 0.01);
  const double s = 1.1;
  LandmarkFrames frames;
  frames.num_landmarks = 7;
  frames.frames = {0, 1};
  frames.widths = {256, 256};
  frames.heights = {256, 256};
  frames.found = {true, true};
  frames.coords.resize(2, 21);
  for (int f = 0; f < 2; ++f) {
    Eigen::MatrixXd Q(7, 3);
    for (int i = 0; i < 7; ++i) {
      Eigen::Vector3d p = P.row(i).transpose();
      if (f == 1 && i == 6) p += d;
      Q.row(i) = (f == 0 ? p : Eigen::Vector3d(s * R * p + t)).transpose();
    }
    const Eigen::MatrixXd L = fake_landmarks(Q, camera, 256, 1.0, 0.0);
    for (int i = 0; i < 7; ++i) frames.coords.block(f, 3 * i, 1, 3) = L.row(i);
  }
  LandmarkTrackOptions o;
  o.filter.enabled = false;
  o.rigid_keep = 1.0;
  LandmarkTrackInfo info;
  const Tracks tr = landmark_tracks(map, mesh.V, frames, o, &info);
  ASSERT_EQ(tr.num_frames(), 2);
  EXPECT_NEAR(info.scale[1], s, 1e-9);
  EXPECT_LT(info.pose_rms[1], 1e-9);
  EXPECT_LT((tr.poses[1].rotation.toRotationMatrix() - R).norm(), 1e-9);
  EXPECT_LT((tr.poses[1].translation - t / s).norm(), 1e-9);
  // Undo the pose: the rest position plus the displacement.
  const Eigen::Vector3d x(tr.positions(1, 0), tr.positions(1, 1), tr.positions(1, 2));
  const Eigen::Vector3d head = tr.poses[1].unapply(x);
  EXPECT_LT((head - (mesh.V.row(221).transpose() + d)).norm(), 1e-5);
  const Eigen::Vector3d x0(tr.positions(0, 0), tr.positions(0, 1), tr.positions(0, 2));
  EXPECT_LT((x0 - mesh.V.row(221).transpose()).norm(), 1e-5);
}

// MediaPipe's depths are its least certain coordinate. With depth noise on the rigid landmarks,
// the plain 3D fit (pose_depth_weight 1) is pulled off the true rotation; weighted to the image
// plane (0) it recovers the rotation and scale from the exact image positions; without noise every
// weight gives the true pose.
TEST(TrackLandmarkTracks, APoseFitWeightedToTheImagePlaneIgnoresDepthNoise) {
  const Mesh mesh = bump_mesh(20);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 256, &camera);
  const std::vector<int> verts = {0, 20, 420, 440, 220, 115, 325, 221};  // 7 rigid with depth, 1 mover
  const int L = static_cast<int>(verts.size());
  Eigen::MatrixXd P(L, 3);
  for (int i = 0; i < L; ++i) P.row(i) = mesh.V.row(verts[static_cast<size_t>(i)]);
  LandmarkMap map = map_landmarks(mesh, fake_landmarks(P, camera, 256, 1.0, 0.0), camera, 256, 256);
  map.rigid = {0, 1, 2, 3, 4, 5, 6};
  observe_features(map, mesh, {"mover"}, {221}, {});
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.15, Eigen::Vector3d(0.4, 1, 0.2).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.1, -0.05, 0.02);
  const double s = 1.1;
  const auto frames_with = [&](double depth_noise) {
    LandmarkFrames frames;
    frames.num_landmarks = L;
    frames.frames = {0, 1};
    frames.widths = {256, 256};
    frames.heights = {256, 256};
    frames.found = {true, true};
    frames.coords.resize(2, 3 * L);
    for (int f = 0; f < 2; ++f) {
      const Eigen::MatrixXd Q = f == 0 ? P : Eigen::MatrixXd(((s * P * R.transpose()).rowwise() + t.transpose()));
      const Eigen::MatrixXd lm = fake_landmarks(Q, camera, 256, 1.0, 0.0);
      for (int i = 0; i < L; ++i) {
        frames.coords.block(f, 3 * i, 1, 3) = lm.row(i);
        if (f == 1) frames.coords(f, 3 * i + 2) += depth_noise * ((i % 3) - 1.0);  // -, 0, + in turn
      }
    }
    return frames;
  };
  const auto rotation_error = [&](double noise, double weight, double* scale) {
    LandmarkTrackOptions o;
    o.filter.enabled = false;
    o.rigid_keep = 1.0;
    o.pose_depth_weight = weight;
    LandmarkTrackInfo info;
    const Tracks tr = landmark_tracks(map, mesh.V, frames_with(noise), o, &info);
    *scale = info.scale[1];
    return (tr.poses[1].rotation.toRotationMatrix() - R).norm();
  };
  double scale = 0;
  for (double w : {0.0, 1.0, 4.0}) {
    EXPECT_LT(rotation_error(0.0, w, &scale), 1e-6) << "weight " << w;
    EXPECT_NEAR(scale, s, 1e-6) << "weight " << w;
  }
  const double plain = rotation_error(0.01, 1.0, &scale);
  EXPECT_GT(plain, 3e-3);
  EXPECT_LT(rotation_error(0.01, 0.0, &scale), 1e-6) << "the 3D fit is off by " << plain;
  EXPECT_NEAR(scale, s, 1e-6);
}

// MediaPipe's "rigid" landmarks move with expression, which turns a pose fitted on them. Given how
// the landmarks move with expression (a basis, from a still head), the pose and the expression
// solved together recover the true pose and the true displacement where the rigid fit does not.
TEST(TrackLandmarkTracks, ThePoseSolvedWithTheExpressionIgnoresRigidLandmarksThatMoveWithIt) {
  const Mesh mesh = bump_mesh(20);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 256, &camera);
  std::vector<int> verts;
  for (int j = 1; j < 20; j += 3)
    for (int i = 1; i < 20; i += 3) verts.push_back(j * 21 + i);
  const int L = static_cast<int>(verts.size());
  Eigen::MatrixXd P(L, 3);
  for (int i = 0; i < L; ++i) P.row(i) = mesh.V.row(verts[static_cast<size_t>(i)]);
  LandmarkMap map = map_landmarks(mesh, fake_landmarks(P, camera, 256, 1.0, 0.0), camera, 256, 256);
  map.rigid = {0, 1, 2, 3, 4, 5, 6, 7};
  const int mover = L / 2;
  observe_features(map, mesh, {"mover"}, {verts[static_cast<size_t>(mover)]}, {});
  ASSERT_EQ(map.features.size(), 1u);
  // The expression: the mover drops, and the first rigid landmarks drift sideways with it.
  Eigen::VectorXd b = Eigen::VectorXd::Zero(3 * L);
  b(3 * mover + 1) = -1.0;
  for (int i = 0; i < 4; ++i) b(3 * i) = 0.3;
  const double amount = 0.8;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.3, 1, 0.1).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(0.1, -0.05, 0.02);
  Eigen::MatrixXd moved = P;
  for (int i = 0; i < L; ++i) moved.row(i) += amount * b.segment<3>(3 * i).transpose();
  LandmarkFrames frames;
  frames.num_landmarks = L;
  frames.frames = {0};
  frames.widths = {256};
  frames.heights = {256};
  frames.found = {true};
  frames.coords.resize(1, 3 * L);
  const Eigen::MatrixXd lm = fake_landmarks((moved * R.transpose()).rowwise() + t.transpose(), camera, 256, 1.0, 0.0);
  for (int i = 0; i < L; ++i) frames.coords.block(0, 3 * i, 1, 3) = lm.row(i);

  LandmarkTrackOptions o;
  o.filter.enabled = false;
  o.rigid_keep = 1.0;
  o.fit_scale = false;
  const auto run = [&](const Eigen::MatrixXd& basis, double* drop) {
    o.expression_basis = basis;
    o.joint_iterations = 60;
    const Tracks tr = landmark_tracks(map, mesh.V, frames, o);
    const Eigen::Vector3d x = tr.positions.row(0).transpose().cast<double>();
    const Eigen::Vector3d head = tr.poses[0].unapply(x);
    *drop = mesh.V(verts[static_cast<size_t>(mover)], 1) - head.y();
    return (tr.poses[0].rotation.toRotationMatrix() - R).norm();
  };
  double drop = 0;
  const double rigid = run(Eigen::MatrixXd(), &drop);
  EXPECT_GT(rigid, 1e-2);
  const double joint = run(b.normalized(), &drop);
  EXPECT_LT(joint, 1e-4) << "the rigid landmarks' fit is off by " << rigid;
  EXPECT_NEAR(drop, amount, 1e-3);
  EXPECT_THROW_MSG(run(Eigen::MatrixXd::Zero(3 * L + 3, 1), &drop), Error, "expression basis has");
}

namespace {

// The bump mesh seen by a camera, 7 landmarks on vertices (0..5 rigid, 6 on the feature point
// "mover"), and `n` frames at 30 fps: the head turned and shifted by a slow similarity, the mover
// displaced in the head frame by `d(f)`, every landmark coordinate with deterministic jitter of
// `jitter` (normalised image units) added. The face seen is the mesh's unless `face` says otherwise.
struct MovingHead {
  Mesh mesh;
  LandmarkMap map;
  LandmarkFrames frames;
  std::vector<Eigen::Vector3d> displacement;  // per frame, the mover's head-frame displacement (mesh size)
};

// Another performer than the mesh: their face is the mesh's scaled by `size`, with the mover's
// rest `identity` away from the mesh's; `expression` (frame, frames) gives d(f) in the mesh's size.
struct PerformerFace {
  double size = 1.0;
  Eigen::Vector3d identity = Eigen::Vector3d::Zero();
  std::function<Eigen::Vector3d(int, int)> expression = [](int f, int n) {
    const double u = static_cast<double>(f) / n;
    return Eigen::Vector3d(0.04 * std::sin(2 * M_PI * u), -0.03 * u, 0.0);
  };
};

MovingHead moving_head(int n, double jitter, double turn, const PerformerFace& face = {}) {
  MovingHead h;
  h.mesh = bump_mesh(20);
  RenderCamera camera;
  tracking_render(h.mesh, h.mesh.V, bounding_box(h.mesh.V), 256, &camera);
  const std::vector<int> verts = {0, 20, 420, 440, 210, 105, 221};
  Eigen::MatrixXd P(7, 3);
  for (int i = 0; i < 7; ++i) P.row(i) = h.mesh.V.row(verts[static_cast<size_t>(i)]);
  h.map = map_landmarks(h.mesh, fake_landmarks(P, camera, 256, 1.0, 0.0), camera, 256, 256);
  h.map.rigid = {0, 1, 2, 3, 4, 5};
  observe_features(h.map, h.mesh, {"mover"}, {221}, {});
  h.frames.num_landmarks = 7;
  h.frames.coords.resize(n, 21);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, jitter);
  for (int f = 0; f < n; ++f) {
    const double u = static_cast<double>(f) / n;
    const Eigen::Matrix3d R = Eigen::AngleAxisd(turn * u, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
    const Eigen::Vector3d t(0.05 * u, -0.03 * u, 0.0);
    const Eigen::Vector3d d = face.expression(f, n);
    h.displacement.push_back(d);
    Eigen::MatrixXd Q(7, 3);
    for (int i = 0; i < 7; ++i) {
      Eigen::Vector3d p = P.row(i).transpose();
      if (i == 6) p += face.identity + d;
      Q.row(i) = (face.size * R * p + t).transpose();
    }
    const Eigen::MatrixXd L = fake_landmarks(Q, camera, 256, 1.0, 0.0);
    for (int i = 0; i < 7; ++i)
      for (int c = 0; c < 3; ++c) h.frames.coords(f, 3 * i + c) = L(i, c) + noise(rng);
    h.frames.frames.push_back(f);
    h.frames.widths.push_back(256);
    h.frames.heights.push_back(256);
    h.frames.found.push_back(true);
  }
  return h;
}

// The mover's head-frame position per frame (the pose undone), #frames by 3.
Eigen::MatrixXd head_frame_track(const Tracks& tr) {
  Eigen::MatrixXd X(tr.num_frames(), 3);
  for (int f = 0; f < tr.num_frames(); ++f)
    X.row(f) = tr.poses[static_cast<size_t>(f)]
                   .unapply(Eigen::Vector3d(tr.positions(f, 0), tr.positions(f, 1), tr.positions(f, 2)))
                   .transpose();
  return X;
}

// RMS of the second difference over the frames: what jitter adds, what slow motion hardly has.
double jitter_of(const Eigen::MatrixXd& X) {
  double s = 0;
  for (Eigen::Index f = 1; f + 1 < X.rows(); ++f) s += (X.row(f + 1) - 2 * X.row(f) + X.row(f - 1)).squaredNorm();
  return std::sqrt(s / static_cast<double>(X.rows() - 2));
}

}  // namespace

// The default options filter the landmarks with the One Euro filter before anything else: the
// tracks equal those of the unfiltered path fed the filtered landmarks, and they jitter clearly
// less than the unfiltered tracks of the same frames.
TEST(TrackLandmarkTracks, TheDefaultFilterSmoothsTheLandmarksBeforeThePoseFit) {
  const MovingHead h = moving_head(60, 0.002, 0.15);
  const LandmarkTrackOptions defaults;
  ASSERT_TRUE(defaults.filter.enabled);
  const Tracks filtered = landmark_tracks(h.map, h.mesh.V, h.frames, defaults);
  LandmarkTrackOptions off = defaults;
  off.filter.enabled = false;
  LandmarkFrames pre = h.frames;
  pre.coords = one_euro_filter(h.frames.coords, defaults.fps, defaults.filter);
  const Tracks by_hand = landmark_tracks(h.map, h.mesh.V, pre, off);
  ASSERT_EQ(filtered.num_frames(), by_hand.num_frames());
  EXPECT_LT((filtered.positions - by_hand.positions).cwiseAbs().maxCoeff(), 1e-6);
  const Tracks raw = landmark_tracks(h.map, h.mesh.V, h.frames, off);
  const double j_filtered = jitter_of(head_frame_track(filtered)), j_raw = jitter_of(head_frame_track(raw));
  EXPECT_LT(j_filtered, 0.5 * j_raw) << "filtered " << j_filtered << ", raw " << j_raw;
}

// A head that turns by 0.4 rad and shifts over the frames while one point moves in the head frame:
// with the default pose fit (trimmed to the best 80% of the rigid landmarks), every frame's pose
// comes back and, undone, leaves the point's own displacement; the world track itself is far
// from it.
TEST(TrackLandmarkTracks, TheHeadPoseIsRemovedFromEveryFrameOfATurningHead) {
  const MovingHead h = moving_head(30, 0.0, 0.4);
  LandmarkTrackOptions o;
  o.filter.enabled = false;
  const Tracks tr = landmark_tracks(h.map, h.mesh.V, h.frames, o);
  ASSERT_EQ(tr.num_frames(), 30);
  const Eigen::MatrixXd head = head_frame_track(tr);
  double world_off = 0;
  for (int f = 0; f < tr.num_frames(); ++f) {
    const Eigen::Vector3d want = h.mesh.V.row(221).transpose() + h.displacement[static_cast<size_t>(f)];
    EXPECT_LT((head.row(f).transpose() - want).norm(), 1e-4) << "frame " << f;
    world_off = std::max(world_off, (Eigen::Vector3d(tr.positions(f, 0), tr.positions(f, 1), tr.positions(f, 2)) - want).norm());
  }
  EXPECT_GT(world_off, 0.1);  // the pose was real: without removing it the point would be far off
}

// The command a user runs, on files: by default its tracks are filtered (they jitter clearly less
// than `--no-filter`'s) and carry the head pose (undone, the mover is back at its own
// displacement; the world track is far from it).
TEST(TrackLandmarkTracks, TheCommandFiltersAndRemovesTheHeadPoseByDefault) {
  const test::TempDir dir;
  auto run = [&](const MovingHead& h, const std::string& name, const std::string& flags) {
    write_landmarks_csv(dir.path() / (name + ".csv"), h.frames);
    write_landmark_map(dir.path() / (name + ".json"), h.map);
    write_obj(dir.path() / (name + ".obj"), mesh_from_triangles(h.mesh.V, h.mesh.F));  // bump_mesh has triangles only
    const auto out = dir.path() / fmt::format("{}{}_tracks.csv", name, flags.empty() ? "" : "_raw");
    const auto r = test::run_cli(fmt::format("landmark-tracks '{}' --map '{}' --mesh '{}' {} -o '{}'",
                                             (dir.path() / (name + ".csv")).string(), (dir.path() / (name + ".json")).string(),
                                             (dir.path() / (name + ".obj")).string(), flags, out.string()));
    EXPECT_EQ(r.code, 0) << r.out;
    return read_tracks_csv(out);
  };
  const MovingHead noisy = moving_head(60, 0.002, 0.15);
  const double filtered = jitter_of(head_frame_track(run(noisy, "noisy", ""))),
               raw = jitter_of(head_frame_track(run(noisy, "noisy", "--no-filter")));
  EXPECT_LT(filtered, 0.5 * raw) << "filtered " << filtered << ", raw " << raw;

  const MovingHead turning = moving_head(30, 0.0, 0.4);
  const Tracks tr = run(turning, "turning", "--no-filter");
  ASSERT_EQ(tr.num_frames(), 30);
  const Eigen::MatrixXd head = head_frame_track(tr);
  double head_off = 0, world_off = 0;
  for (int f = 0; f < tr.num_frames(); ++f) {
    const Eigen::Vector3d want = turning.mesh.V.row(221).transpose() + turning.displacement[static_cast<size_t>(f)];
    head_off = std::max(head_off, (head.row(f).transpose() - want).norm());
    world_off = std::max(world_off, (Eigen::Vector3d(tr.positions(f, 0), tr.positions(f, 1), tr.positions(f, 2)) - want).norm());
  }
  EXPECT_LT(head_off, 1e-3);
  EXPECT_GT(world_off, 0.1);
}

namespace {

// Another performer than the mesh, 1.25 times its size with the mover's rest 0.072 away: frames
// 0..9 and 20..29 are neutral, in 10..19 the mover makes an expression.
const PerformerFace kPerformer{1.25, Eigen::Vector3d(0.06, -0.04, 0.0), [](int f, int) {
                                 return f >= 10 && f < 20 ? Eigen::Vector3d(0.03 * std::sin(M_PI * (f - 9) / 11.0), 0.02, 0.0)
                                                          : Eigen::Vector3d::Zero();
                               }};

MovingHead performer() { return moving_head(30, 0.0, 0.3, kPerformer); }

}  // namespace

// Measured from the map's rest, a performer's own face arrives as expression: the mover of a
// neutral frame is `identity` off. Measured from the performer's neutral frame, neutral frames
// are at rest and the expression comes back in the mesh's size (the performer's 1.25 removed);
// the sequence's typical frame is a neutral one here and gives the same tracks.
TEST(TrackLandmarkTracks, APerformersNeutralFrameRemovesTheirIdentity) {
  const MovingHead h = performer();
  LandmarkTrackOptions o;
  o.filter.enabled = false;
  o.rigid_keep = 1.0;
  const Eigen::Vector3d mover = h.mesh.V.row(221).transpose();
  LandmarkTrackInfo info;
  const Eigen::MatrixXd rest = head_frame_track(landmark_tracks(h.map, h.mesh.V, h.frames, o, &info));
  EXPECT_EQ(info.neutral_frame, -1);
  EXPECT_LT((rest.row(3).transpose() - mover - kPerformer.identity).norm(), 1e-4);  // identity read as expression

  o.neutral = NeutralReference::Frame;
  o.neutral_frame = 25;
  const Eigen::MatrixXd own = head_frame_track(landmark_tracks(h.map, h.mesh.V, h.frames, o, &info));
  EXPECT_EQ(info.neutral_frame, 25);
  for (int f = 0; f < 30; ++f)
    EXPECT_LT((own.row(f).transpose() - mover - h.displacement[static_cast<size_t>(f)]).norm(), 1e-4) << "frame " << f;

  o.neutral = NeutralReference::Typical;
  const Eigen::MatrixXd typical = head_frame_track(landmark_tracks(h.map, h.mesh.V, h.frames, o, &info));
  EXPECT_TRUE(info.neutral_frame < 10 || info.neutral_frame >= 20) << info.neutral_frame;
  EXPECT_LT((typical - own).cwiseAbs().maxCoeff(), 1e-4);

  o.neutral = NeutralReference::Frame;
  o.neutral_frame = 30;
  EXPECT_THROW_MSG(landmark_tracks(h.map, h.mesh.V, h.frames, o), Error, "neutral frame 30 is not among the frames (0 to 29)");
  LandmarkFrames lost = h.frames;
  lost.found[7] = false;
  o.neutral_frame = 7;
  EXPECT_THROW_MSG(landmark_tracks(h.map, h.mesh.V, lost, o), Error, "neutral frame 7 has no face");
}

// The command: --neutral-frame takes a frame number or "typical", says which frame it used, and
// refuses anything else in one line.
TEST(TrackLandmarkTracks, TheCommandTakesTheNeutralFrame) {
  const test::TempDir dir;
  const MovingHead h = performer();
  write_landmarks_csv(dir.path() / "perf.csv", h.frames);
  write_landmark_map(dir.path() / "map.json", h.map);
  write_obj(dir.path() / "mesh.obj", mesh_from_triangles(h.mesh.V, h.mesh.F));
  const auto run = [&](const std::string& neutral) {
    return test::run_cli(
        fmt::format("landmark-tracks '{0}/perf.csv' --map '{0}/map.json' --mesh '{0}/mesh.obj' --no-filter "
                    "--neutral-frame {1} -o '{0}/t_{1}.csv'",
                    dir.path().string(), neutral));
  };
  test::CliRun r = run("25");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("displacements measured from frame 25"), std::string::npos) << r.out;
  const Eigen::MatrixXd head = head_frame_track(read_tracks_csv(dir.path() / "t_25.csv"));
  EXPECT_LT((head.row(0).transpose() - h.mesh.V.row(221).transpose()).norm(), 1e-3);
  r = run("typical");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("the performer's neutral"), std::string::npos) << r.out;
  for (const char* bad : {"first", "3x", "99"}) {
    r = run(bad);
    EXPECT_NE(r.code, 0) << bad;
    EXPECT_NE(r.out.find(bad == std::string("99") ? "neutral frame 99 is not among the frames"
                                                  : "expected rest, typical or a frame number"),
              std::string::npos)
        << r.out;
    EXPECT_FALSE(fs::exists(dir.path() / fmt::format("t_{}.csv", bad))) << bad;
  }
}

// Frames without a face are bridged: positions linearly between the held frames around them, the
// rotation by slerp (a turn about one axis at a steady rate comes back exact), the ends held.
TEST(TrackLandmarkTracks, BridgesLostFramesBetweenTheFramesAroundThem) {
  Tracks t;
  t.names = {"a", "b"};
  const std::vector<int> held = {1, 2, 5, 6};
  t.positions.resize(4, 6);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, 1, 0.2).normalized();
  for (int i = 0; i < 4; ++i) {
    const double f = held[static_cast<size_t>(i)];
    t.positions.row(i) << 1 + f, 2 - f, 0.5 * f, 3 * f, 1, -f;
    RigidPose p;
    p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * f, axis));
    p.translation = Eigen::Vector3d(0.2 * f, 0, -0.1 * f);
    t.poses.push_back(p);
    t.frames.push_back(f);
  }
  const Tracks b = bridge_missing_frames(t, {0, 1, 2, 3, 4, 5, 6, 7});
  ASSERT_EQ(b.num_frames(), 8);
  EXPECT_EQ(b.names, t.names);
  for (int f = 1; f <= 6; ++f) {
    Eigen::RowVectorXf want(6);
    want << 1 + f, 2 - f, 0.5f * f, 3 * f, 1, -f;
    EXPECT_LT((b.positions.row(f) - want).norm(), 1e-5) << "frame " << f;
    EXPECT_LT(b.poses[static_cast<size_t>(f)].rotation.angularDistance(Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * f, axis))),
              1e-9)
        << "frame " << f;
    EXPECT_LT((b.poses[static_cast<size_t>(f)].translation - Eigen::Vector3d(0.2 * f, 0, -0.1 * f)).norm(), 1e-12);
  }
  EXPECT_EQ(b.positions.row(0), t.positions.row(0));  // before the first held frame: held
  EXPECT_EQ(b.positions.row(7), t.positions.row(3));  // after the last
  EXPECT_EQ(b.frames, (std::vector<double>{0, 1, 2, 3, 4, 5, 6, 7}));
  EXPECT_THROW_MSG(bridge_missing_frames(Tracks{}, {0, 1}), Error, "no frame to bridge from");
}

namespace {

// A still head making expressions for the calibration: the bump mesh with landmarks on 10
// vertices (0..5 rigid, 6..9 on the feature points m0..m3) and a feature point "hidden" (vertex
// 300) no landmark sees. In every training frame each m_i moves by its own d_i and the hidden point
// by 2 d_0, and the tracker reports half of each m_i's motion: what a calibration must learn.
struct CalibrationCase {
  Mesh mesh;
  RenderCamera camera;
  LandmarkMap map;
  Eigen::MatrixXd P;  // the landmarks' rest positions
  std::vector<std::string> names = {"m0", "m1", "m2", "m3", "hidden"};
  std::vector<int> features = {221, 225, 137, 263, 300};
  MatrixXfR train;
  LandmarkFrames cal;
};

using Motion = Eigen::Matrix<double, 4, 3>;  // one row per m_i

// Landmark frames of the head turned by `R`, shifted by `t`, with m_i at row i of `seen` off its rest.
void add_landmark_frame(LandmarkFrames& lm, const CalibrationCase& c, const Eigen::Matrix3d& R, const Eigen::Vector3d& t,
                        const Motion& seen) {
  Eigen::MatrixXd Q(10, 3);
  for (int i = 0; i < 10; ++i) {
    Eigen::Vector3d p = c.P.row(i).transpose();
    if (i >= 6) p += seen.row(i - 6).transpose();
    Q.row(i) = (R * p + t).transpose();
  }
  const Eigen::MatrixXd L = fake_landmarks(Q, c.camera, 256, 1.0, 0.0);
  const Eigen::Index f = lm.coords.rows();
  lm.num_landmarks = 10;
  lm.coords.conservativeResize(f + 1, 30);
  for (int i = 0; i < 10; ++i)
    for (int k = 0; k < 3; ++k) lm.coords(f, 3 * i + k) = L(i, k);
  lm.frames.push_back(static_cast<int>(f));
  lm.widths.push_back(256);
  lm.heights.push_back(256);
  lm.found.push_back(true);
}

CalibrationCase calibration_case() {
  CalibrationCase c;
  c.mesh = bump_mesh(20);
  tracking_render(c.mesh, c.mesh.V, bounding_box(c.mesh.V), 256, &c.camera);
  const std::vector<int> verts = {0, 20, 420, 440, 210, 105, 221, 225, 137, 263};
  c.P.resize(10, 3);
  for (int i = 0; i < 10; ++i) c.P.row(i) = c.mesh.V.row(verts[static_cast<size_t>(i)]);
  c.map = map_landmarks(c.mesh, fake_landmarks(c.P, c.camera, 256, 1.0, 0.0), c.camera, 256, 256);
  c.map.rigid = {0, 1, 2, 3, 4, 5};
  observe_features(c.map, c.mesh, c.names, c.features, {});
  std::mt19937 rng(3);
  // Motions well above the fill's ridge floor (0.1% of the diagonal per coordinate and frame).
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  const int F = 40;
  c.train.resize(F, 3 * c.mesh.V.rows());
  for (int f = 0; f < F; ++f) {
    Motion d;
    for (int i = 0; i < 4; ++i) d.row(i) << u(rng), u(rng), u(rng);
    Eigen::MatrixXd V = c.mesh.V;
    for (int i = 0; i < 4; ++i) V.row(c.features[static_cast<size_t>(i)]) += d.row(i);
    V.row(300) += 2 * d.row(0);
    for (Eigen::Index v = 0; v < V.rows(); ++v) c.train.block(f, 3 * v, 1, 3) = V.row(v).cast<float>();
    add_landmark_frame(c.cal, c, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 0.5 * d);
  }
  return c;
}

TrackerCalibrationOptions calibration_options() {
  TrackerCalibrationOptions o;
  o.rigid = 6;  // the six landmarks that stay still, chosen from the frames
  o.tracks.rigid_keep = 1.0;
  return o;
}

// A performance of a turning head whose m_i the tracker reports at half their motion d(f).
LandmarkFrames calibration_performance(const CalibrationCase& c, std::vector<Motion>& d) {
  LandmarkFrames lm;
  for (int f = 0; f < 20; ++f) {
    const double s = f / 20.0;
    Motion m;
    for (int i = 0; i < 4; ++i)
      m.row(i) << 0.04 * std::sin(2 * M_PI * s + i), -0.03 * s * (i - 1.5), 0.02 * std::cos(2 * M_PI * s - i);
    d.push_back(m);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.25 * s, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
    add_landmark_frame(lm, c, R, Eigen::Vector3d(0.05 * s, -0.02 * s, 0.0), 0.5 * d.back());
  }
  return lm;
}

// The head-frame displacement of track `k` per frame (#frames by 3).
Eigen::MatrixXd track_displacement(const Tracks& t, int k, const Eigen::Vector3d& rest) {
  Eigen::MatrixXd X(t.num_frames(), 3);
  for (int f = 0; f < t.num_frames(); ++f)
    X.row(f) = (t.poses[static_cast<size_t>(f)].unapply(t.positions.block(f, 3 * k, 1, 3).transpose().cast<double>()) - rest)
                   .transpose();
  return X;
}

}  // namespace

// The calibration learns what the tracker under-reads (m_i at half their motion) and what it
// cannot see (the hidden point at twice m0's), and its rigid landmarks are the still ones:
// tracks of a turning head come back at the true motion, for the seen and the unseen point, where
// the uncalibrated tracks give half the motion and no hidden point at all.
TEST(TrackCalibration, LearnsTheTrackersUnderReadingAndTheUnseenPoints) {
  const CalibrationCase c = calibration_case();
  const TrackerCalibration cal =
      fit_tracker_calibration(c.map, c.mesh.V, c.names, c.features, c.train, c.cal, calibration_options());
  EXPECT_EQ(cal.frames, 40);
  std::vector<int> rigid = cal.rigid;
  std::sort(rigid.begin(), rigid.end());
  EXPECT_EQ(rigid, (std::vector<int>{0, 1, 2, 3, 4, 5}));
  EXPECT_EQ(cal.observed_names, (std::vector<std::string>{"m0", "m1", "m2", "m3"}));
  EXPECT_EQ(cal.mesh_hash, position_hash_hex(c.mesh.V));

  std::vector<Motion> d;
  const LandmarkFrames perf = calibration_performance(c, d);
  LandmarkMap map = c.map;
  map.rigid = cal.rigid;
  LandmarkTrackOptions to;
  to.filter.enabled = false;
  to.rigid_keep = 1.0;
  const Tracks seen = landmark_tracks(map, c.mesh.V, perf, to);
  const Tracks full = calibrated_tracks(cal, c.mesh.V, seen);
  ASSERT_EQ(full.names, c.names);
  const Eigen::MatrixXd raw = track_displacement(seen, 0, c.mesh.V.row(221).transpose());
  const Eigen::MatrixXd mover = track_displacement(full, 0, c.mesh.V.row(221).transpose());
  const Eigen::MatrixXd hidden = track_displacement(full, 4, c.mesh.V.row(300).transpose());
  double peak = 0;
  for (int f = 0; f < 20; ++f) {
    const Eigen::Vector3d t = d[static_cast<size_t>(f)].row(0).transpose();
    peak = std::max(peak, t.norm());
    EXPECT_LT((raw.row(f).transpose() - 0.5 * t).norm(), 1e-3) << "frame " << f;  // the tracker's half
    EXPECT_LT((mover.row(f).transpose() - t).norm(), 0.03 * t.norm() + 1e-4) << "frame " << f;
    EXPECT_LT((hidden.row(f).transpose() - 2 * t).norm(), 0.06 * t.norm() + 2e-4) << "frame " << f;
  }
  EXPECT_GT(peak, 0.03);

  // The tracks must be the calibration's observed points.
  Tracks other = seen;
  std::swap(other.names[0], other.names[1]);
  EXPECT_THROW_MSG(calibrated_tracks(cal, c.mesh.V, other), Error, "not the ones the calibration observed");
  // No frame with a face, or frames that are not the training's.
  LandmarkFrames none = c.cal;
  std::fill(none.found.begin(), none.found.end(), false);
  EXPECT_THROW_MSG(fit_tracker_calibration(c.map, c.mesh.V, c.names, c.features, c.train, none, calibration_options()), Error,
                   "found the face in none");
  EXPECT_THROW_MSG(
      fit_tracker_calibration(c.map, c.mesh.V, c.names, c.features, c.train.topRows(10), c.cal, calibration_options()), Error,
      "40 tracked frames for 10 training frames");
}

// A tracker-driven decode stays within what the face's training supports: the calibration keeps
// each point's farthest training displacement, and a frame that implies more is shortened to 1.25
// times that (plus 0.5% of the diagonal), its direction kept, and named; other frames are untouched.
TEST(TrackCalibration, ClampsPointsBeyondTheirTrainingsReach) {
  const CalibrationCase c = calibration_case();
  const TrackerCalibration cal =
      fit_tracker_calibration(c.map, c.mesh.V, c.names, c.features, c.train, c.cal, calibration_options());
  ASSERT_EQ(cal.reach.size(), 5u);
  double hidden_reach = 0;
  for (Eigen::Index f = 0; f < c.train.rows(); ++f)
    hidden_reach =
        std::max(hidden_reach, static_cast<double>((c.train.block(f, 3 * 300, 1, 3) - c.mesh.V.row(300).cast<float>()).norm()));
  EXPECT_NEAR(cal.reach[4], hidden_reach, 1e-6);

  LandmarkMap map = c.map;
  map.rigid = cal.rigid;
  LandmarkTrackOptions to;
  to.filter.enabled = false;
  to.rigid_keep = 1.0;
  LandmarkFrames lm;
  Motion still = Motion::Zero(), wide = Motion::Zero();
  wide.row(0) << 0.5 * 4 * cal.reach[0], 0, 0;  // m0 seen at four times its reach
  add_landmark_frame(lm, c, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), still);
  add_landmark_frame(lm, c, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), wide);
  Tracks t = calibrated_tracks(cal, c.mesh.V, landmark_tracks(map, c.mesh.V, lm, to));
  const Tracks before = t;
  EXPECT_EQ(clamp_to_reach(t, cal, c.mesh.V), std::vector<double>{1});
  EXPECT_EQ(t.positions.row(0), before.positions.row(0));
  const double extra = 0.005 * bounding_box(c.mesh.V).diagonal();
  const Eigen::MatrixXd m0 = track_displacement(t, 0, c.mesh.V.row(221).transpose());
  const Eigen::MatrixXd m0_before = track_displacement(before, 0, c.mesh.V.row(221).transpose());
  EXPECT_NEAR(m0.row(1).norm(), 1.25 * cal.reach[0] + extra, 1e-5);
  EXPECT_GT(m0.row(1).normalized().dot(m0_before.row(1).normalized()), 1 - 1e-9);  // direction kept
  const Eigen::MatrixXd hidden = track_displacement(t, 4, c.mesh.V.row(300).transpose());
  EXPECT_LE(hidden.row(1).norm(), 1.25 * cal.reach[4] + extra + 1e-6);
}

// The file keeps the calibration exactly, is refused for another face or another map, and a
// malformed file is one ParseError naming the file and the field.
TEST(TrackCalibration, FileRoundTripHashCheckAndMalformedFiles) {
  const test::TempDir dir;
  const CalibrationCase c = calibration_case();
  TrackerCalibrationOptions options = calibration_options();
  options.expression_basis = 3;
  const TrackerCalibration cal = fit_tracker_calibration(c.map, c.mesh.V, c.names, c.features, c.train, c.cal, options);
  write_calibration(dir.path() / "cal.json", cal);
  const TrackerCalibration back = read_calibration(dir.path() / "cal.json");
  EXPECT_EQ(back.mesh_hash, cal.mesh_hash);
  EXPECT_EQ(back.rigid, cal.rigid);
  EXPECT_EQ(back.feature_names, cal.feature_names);
  EXPECT_EQ(back.feature_vertices, cal.feature_vertices);
  EXPECT_EQ(back.observed_names, cal.observed_names);
  EXPECT_EQ(back.reach, cal.reach);
  EXPECT_EQ(back.fill.trained(), true);
  EXPECT_EQ((back.fill.map() - cal.fill.map()).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((back.fill.observed_map() - cal.fill.observed_map()).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_NO_THROW(check_calibration(back, c.mesh.V, c.map, "cal.json"));

  Eigen::MatrixXd moved = c.mesh.V;
  moved(7, 2) += 1e-3;
  EXPECT_THROW_MSG(check_calibration(back, moved, c.map, "cal.json"), Error, "cal.json", "made for another face", "calibrate");
  LandmarkMap fewer = c.map;
  fewer.features.clear();
  EXPECT_THROW_MSG(check_calibration(back, c.mesh.V, fewer, "cal.json"), Error,
                   "observing 4 feature points, this map observes 0");
  // Frames rendered in another look answer the tracker differently: a calibration made from
  // gray renders does not fit a map of painted ones.
  EXPECT_EQ(back.paint, cal.paint);
  ASSERT_EQ(cal.expression_basis.cols(), 3);
  EXPECT_EQ(back.expression_basis, cal.expression_basis);
  LandmarkMap painted = c.map;
  painted.paint = face_paint_version();
  ASSERT_NE(painted.paint, cal.paint);
  EXPECT_THROW_MSG(check_calibration(back, c.mesh.V, painted, "cal.json"), Error, "cal.json", "made from renders painted",
                   "calibrate again");

  const nlohmann::json good = nlohmann::json::parse(read_file_bytes(dir.path() / "cal.json"));
  const auto bad = [&](const std::string& name, const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json j = good;
    edit(j);
    test::write_text(dir.path() / name, j.dump());
    return dir.path() / name;
  };
  EXPECT_THROW_MSG(read_calibration(bad("b1.json", [](auto& j) { j["format"] = "hanimface-landmark-map"; })), ParseError,
                   "b1.json", "not a tracker calibration");
  EXPECT_THROW_MSG(read_calibration(bad("b2.json", [](auto& j) { j["observed_map"][1].erase(0); })), ParseError, "b2.json",
                   "observed_map", "row 1: expected 12 numbers");
  EXPECT_THROW_MSG(read_calibration(bad("b3.json", [](auto& j) { j["observed"] = {"nose"}; })), ParseError, "b3.json", "observed",
                   "'nose' is not one of the features");
  EXPECT_THROW_MSG(read_calibration(bad("b4.json", [](auto& j) { j["features"][1]["vertex"] = 5000; })), ParseError, "b4.json",
                   "features", "vertex 5000 is outside the mesh");
  EXPECT_THROW_MSG(read_calibration(bad("b5.json", [](auto& j) { j["missing_map"].erase(0); })), ParseError, "b5.json",
                   "missing_map", "expected 3 rows");
  EXPECT_THROW_MSG(read_calibration(bad("b6.json", [](auto& j) { j["observed_map"][0][0] = "x"; })), ParseError, "b6.json",
                   "observed_map");
  EXPECT_THROW_MSG(read_calibration(bad("b10.json", [](auto& j) { j["rigid"][0] = 3.3e40; })), ParseError, "b10.json", "rigid",
                   "expected an integer");
  EXPECT_THROW_MSG(read_calibration(bad("b12.json", [](auto& j) { j["format"] = 2; })), ParseError, "b12.json",
                   "not a tracker calibration");
  EXPECT_THROW_MSG(read_calibration(bad("b11.json", [](auto& j) { j["version"] = 1e300; })), ParseError, "b11.json", "version");
  EXPECT_THROW_MSG(read_calibration(bad("b8.json", [](auto& j) { j["reach"][2] = -1.0; })), ParseError, "b8.json", "reach",
                   "not negative");
  EXPECT_THROW_MSG(read_calibration(bad("b9.json", [](auto& j) { j["reach"].erase(0); })), ParseError, "b9.json", "reach",
                   "expected 5 numbers");
  EXPECT_THROW_MSG(read_calibration(bad("b13.json", [](auto& j) { j["expression_basis"].erase(0); })), ParseError, "b13.json",
                   "expression_basis", "3 rows per landmark");
  EXPECT_THROW_MSG(read_calibration(bad("b14.json", [](auto& j) { j["expression_basis"][2].push_back(1.0); })), ParseError,
                   "b14.json", "expression_basis", "row 2");
  test::write_text(dir.path() / "b7.json", "{\"format\": ");
  EXPECT_THROW(read_calibration(dir.path() / "b7.json"), ParseError);
}

// `landmark-tracks --calibration`: every feature point comes out, the mover at its true motion;
// a calibration made for another face is one clear error and no file.
TEST(TrackCalibration, TheTracksCommandAppliesItAndRefusesAnotherFacesCalibration) {
  const test::TempDir dir;
  const CalibrationCase c = calibration_case();
  TrackerCalibration cal = fit_tracker_calibration(c.map, c.mesh.V, c.names, c.features, c.train, c.cal, calibration_options());
  write_calibration(dir.path() / "cal.json", cal);
  cal.mesh_hash = "0123456789abcdef";
  write_calibration(dir.path() / "other.json", cal);
  std::vector<Motion> d;
  write_landmarks_csv(dir.path() / "perf.csv", calibration_performance(c, d));
  write_landmark_map(dir.path() / "map.json", c.map);
  write_obj(dir.path() / "mesh.obj", mesh_from_triangles(c.mesh.V, c.mesh.F));
  const auto run = [&](const std::string& cal_file, const std::string& out) {
    return test::run_cli(
        fmt::format("landmark-tracks '{0}/perf.csv' --map '{0}/map.json' --mesh '{0}/mesh.obj' --no-filter --calibration "
                    "'{0}/{1}' -o '{0}/{2}'",
                    dir.path().string(), cal_file, out));
  };
  test::CliRun r = run("cal.json", "t.csv");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("5 feature points"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("4 observed and calibrated"), std::string::npos) << r.out;
  const Tracks t = read_tracks_csv(dir.path() / "t.csv");
  ASSERT_EQ(t.names, c.names);
  const Eigen::MatrixXd hidden = track_displacement(t, 4, c.mesh.V.row(300).transpose());
  const Eigen::Vector3d t5 = d[5].row(0).transpose();
  EXPECT_LT((hidden.row(5).transpose() - 2 * t5).norm(), 0.06 * t5.norm() + 2e-4);
  EXPECT_EQ(r.out.find("shortened"), std::string::npos) << r.out;  // the performance is within the training's reach
  // A frame whose m1 the tracker sees far beyond anything in training: named, and shortened.
  LandmarkFrames wide = calibration_performance(c, d);
  Motion far = Motion::Zero();
  far.row(1) << 0.0, 1.0, 0.0;
  add_landmark_frame(wide, c, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), far);
  write_landmarks_csv(dir.path() / "perf.csv", wide);
  r = run("cal.json", "t3.csv");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("landmark-tracks: in 1 of 21 frames (20) feature points move beyond 1.25 times"), std::string::npos)
      << r.out;
  r = run("other.json", "t2.csv");
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("other.json: a calibration made for another face"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir.path() / "t2.csv"));
}

// ICT-FaceKit's front render, painted as map_face paints it: MediaPipe's landmarks cast onto its
// surface with a median residual under 1% of the diagonal, and landmarks of known anatomy near
// ICT's own 68 landmarks (Multi-PIE order): the eyes' inner corners, the lips' midline and the
// mouth corners.
TEST(TrackLandmarkMap, IctFaceKitMapHasASmallResidualAndLandsOnItsAnatomy) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  test::TempDir dir;
  const Mesh mesh = read_mesh(data_path);
  const FeaturePoints points = place_feature_points(mesh, PlacementPreset::IctFaceKit, 3);
  RenderCamera camera;
  write_png(dir / "rest.png",
            tracking_render(mesh, mesh.V, bounding_box(mesh.V), 640, &camera, face_paint(mesh, points.names, points.vertices)));
  TrackerOptions to;
  to.reset_each = true;
  const LandmarkFrames lm = track_images({dir / "rest.png"}, to);
  ASSERT_TRUE(lm.found[0]);
  const LandmarkMap map = map_landmarks(mesh, lm.frame(0), camera, 640, 640);
  std::vector<double> r(map.residual.data(), map.residual.data() + map.residual.size());
  std::nth_element(r.begin(), r.begin() + static_cast<std::ptrdiff_t>(r.size() / 2), r.end());
  EXPECT_LT(r[r.size() / 2], 0.01 * map.diagonal);
  const auto vi = nlohmann::json::parse(read_file_bytes(data_path.parent_path() / "vertex_indices.json"));
  const std::vector<int> ict68 = vi.at("idx_to_landmark_verts").get<std::vector<int>>();
  // MediaPipe landmark -> Multi-PIE index.
  const std::vector<std::pair<int, int>> pairs = {{133, 39}, {362, 42}, {0, 51}, {17, 57}, {61, 48}, {291, 54}};
  for (const auto& [mp, pie] : pairs) {
    const double d = (map.surface.row(mp) - mesh.V.row(ict68[static_cast<size_t>(pie)])).norm();
    std::printf("MediaPipe %d vs Multi-PIE %d: %.3f cm\n", mp, pie, d);
    EXPECT_LT(d, 0.01 * map.diagonal) << "MediaPipe " << mp << " vs Multi-PIE " << pie;
  }
  EXPECT_GE(map.rigid.size(), 10u);
}

// The closed loop on the procedural head, short: every frame tracked, every row present and finite,
// the codec fed the true feature points near exact, the unseen teeth and tongue not observed.
TEST(TrackClosedLoop, RunsOnTheProceduralHead) {
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  const ProceduralHead head = make_procedural_head();
  const FeaturePoints points = place_feature_points(head.shapes.neutral, PlacementPreset::ProceduralHead, 1);
  ClosedLoopOptions o;
  o.performance.frames = 8;
  o.performance.head_degrees = 3.0;
  o.image_size = 512;
  o.calibration_frames = 16;
  const ClosedLoopResult r = run_closed_loop(head.shapes, points.vertices, points.names, {}, 1, o);
  EXPECT_EQ(r.frames, 8);
  EXPECT_EQ(r.frames_with_face, 8);
  EXPECT_GT(r.observed, 10);
  EXPECT_LT(r.observed, r.features);  // the tongue and teeth are never seen
  EXPECT_EQ(r.calibration_frames, 16);
  ASSERT_EQ(r.rows.size(), 9u);
  EXPECT_EQ(r.rows.front().method.rfind("no motion", 0), 0u);
  const auto& exact = r.rows.back();
  EXPECT_EQ(exact.method.rfind("codec from the true feature points", 0), 0u);
  EXPECT_LT(exact.error.moving_rmse, 0.1 * r.rows.front().error.moving_rmse);
  for (const auto& row : r.rows)
    EXPECT_TRUE(std::isfinite(row.error.mask_rmse) && std::isfinite(row.world.mask_rmse)) << row.method;
  EXPECT_EQ(r.decoded.size(), r.rows.size());
  EXPECT_EQ(r.decoded[0].rows(), 8);
  EXPECT_NE(closed_loop_markdown(r).find("model's feature motion"), std::string::npos);
  EXPECT_GE(r.rigid_landmarks.size(), 3u);
  // The rig solve names the weights it solves: the procedural head's, not ICT-FaceKit's 53.
  EXPECT_NE(closed_loop_markdown(r).find(fmt::format("| rig solve: {} weights", head.shapes.num_shapes())), std::string::npos);
}

// The commands with the real tracker: `landmark-map`, `calibrate` on the procedural head's shapes,
// then `landmark-tracks --calibration` on tracked frames of a jaw opening: every feature point comes
// out, the chin moves down, and a calibration for the neutral of another face is refused.
TEST(TrackCalibration, CalibrateCommandOnTheProceduralHead) {
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  const test::TempDir dir;
  const ProceduralHead head = make_procedural_head();
  const Mesh& mesh = head.shapes.neutral;
  const FeaturePoints points = place_feature_points(mesh, PlacementPreset::ProceduralHead, 1);
  write_blendshape_folder(dir / "shapes", head.shapes);
  write_points_json(dir / "points.json", points);
  const std::string d = dir.path().string();
  test::CliRun r = test::run_cli(
      fmt::format("landmark-map '{0}/shapes/neutral.obj' --points '{0}/points.json' --size 512 -o '{0}/map.json'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  r = test::run_cli(
      fmt::format("calibrate '{0}/shapes' --points '{0}/points.json' --map '{0}/map.json' --frames 40 -o '{0}/cal.json'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("40 of 40 rendered training frames tracked"), std::string::npos) << r.out;
  const TrackerCalibration cal = read_calibration(dir / "cal.json");
  EXPECT_EQ(cal.frames, 40);
  EXPECT_EQ(cal.feature_names, points.names);
  EXPECT_EQ(cal.rigid.size(), 24u);
  // Tracked frames of the jaw opening.
  const int jaw = head.shapes.find("jawOpen");
  ASSERT_GE(jaw, 0);
  fs::create_directories(dir / "frames");
  const VertexColors paint = face_paint(mesh, points.names, points.vertices);  // as the map and the calibration saw it
  for (int f = 0; f < 4; ++f) {
    Eigen::MatrixXd V = mesh.V;
    for (int v = 0; v < mesh.num_vertices(); ++v) V.row(v) += 0.3 * f * head.shapes.deltas.block(jaw, 3 * v, 1, 3).cast<double>();
    write_png(dir / "frames" / fmt::format("f{}.png", f), tracking_render(mesh, V, bounding_box(mesh.V), 512, nullptr, paint));
  }
  r = test::run_cli(fmt::format("track '{0}/frames' -o '{0}/lm.csv'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  r =
      test::run_cli(fmt::format("landmark-tracks '{0}/lm.csv' --map '{0}/map.json' --mesh '{0}/shapes/neutral.obj' --no-filter "
                                "--calibration '{0}/cal.json' -o '{0}/t.csv'",
                                d));
  ASSERT_EQ(r.code, 0) << r.out;
  const Tracks t = read_tracks_csv(dir / "t.csv");
  EXPECT_EQ(t.names, points.names);
  ASSERT_EQ(t.num_frames(), 4);
  // Every feature point's motion in the widest frame (the jaw at 0.9) against the truth: the
  // calibrated tracks recover most of it, the chin (which the tracker does not observe) included.
  double err = 0, motion = 0;
  for (size_t k = 0; k < points.names.size(); ++k) {
    const int v = points.vertices[k];
    const Eigen::Vector3d truth = 0.9 * head.shapes.deltas.block(jaw, 3 * v, 1, 3).transpose().cast<double>();
    const Eigen::Vector3d got = track_displacement(t, static_cast<int>(k), mesh.V.row(v).transpose()).row(3).transpose();
    err += (got - truth).squaredNorm();
    motion += truth.squaredNorm();
  }
  std::printf("calibrated jaw opening: RMS error %.3f of the motion over %zu points\n", std::sqrt(err / motion),
              points.names.size());
  EXPECT_LT(err, 0.5 * 0.5 * motion);
  const int k = static_cast<int>(std::find(points.names.begin(), points.names.end(), "Chin") - points.names.begin());
  ASSERT_LT(k, static_cast<int>(points.names.size()));
  const int v = points.vertices[static_cast<size_t>(k)];
  const double chin = track_displacement(t, k, mesh.V.row(v).transpose())(3, 1), truth = 0.9 * head.shapes.deltas(jaw, 3 * v + 1);
  ASSERT_LT(truth, 0.0);
  EXPECT_LT(chin, 0.25 * truth) << "the chin's track moves down with the jaw";
  EXPECT_GT(chin, 1.5 * truth);
  // The calibration of this head refused for a head whose neutral differs.
  Mesh other = mesh;
  other.V.col(0) *= 1.05;  // the hash is blind to a uniform scale, which a calibration does not mind
  write_obj(dir / "other.obj", other);
  r = test::run_cli(fmt::format("landmark-map '{0}/other.obj' --points '{0}/points.json' --size 512 -o '{0}/map2.json'", d));
  ASSERT_EQ(r.code, 0) << r.out;
  r =
      test::run_cli(fmt::format("landmark-tracks '{0}/lm.csv' --map '{0}/map2.json' --mesh '{0}/other.obj' "
                                "--calibration '{0}/cal.json' -o '{0}/t2.csv'",
                                d));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("a calibration made for another face"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "t2.csv"));
}

TEST(TrackClosedLoop, BoundedLeastSquaresMeetsItsBoxAndSolvesInsideIt) {
  Eigen::MatrixXd A(4, 2);
  A << 1, 0, 0, 1, 1, 1, 2, -1;
  const Eigen::Vector2d x_in(0.3, 0.6);
  Eigen::VectorXd x = bounded_least_squares(A, A * x_in, 0.0, 0.0, 1.0);
  EXPECT_LT((x - x_in).norm(), 1e-8);
  // Unconstrained optimum (2, -0.5) lies outside [0, 1]^2: the box answer is on its edges.
  x = bounded_least_squares(A, A * Eigen::Vector2d(2.0, -0.5), 0.0, 0.0, 1.0);
  EXPECT_GE(x.minCoeff(), 0.0);
  EXPECT_LE(x.maxCoeff(), 1.0);
  EXPECT_NEAR(x[0], 1.0, 1e-9);
}

// A frame of another size or aspect ratio is the render up to a similarity: the same picture at
// twice the size gives the points scaled by 2; a wider frame with the face shifted gives the
// points shifted, not stretched.
TEST(TrackLandmarkMap, FramesOfOtherSizesMapUpToASimilarity) {
  const Mesh mesh = bump_mesh(10);
  RenderCamera camera;
  tracking_render(mesh, mesh.V, bounding_box(mesh.V), 128, &camera);
  const Eigen::MatrixXd P = mesh.V.topRows(40);
  const Eigen::MatrixXd L = fake_landmarks(P, camera, 128, 1.0, 0.0);
  const LandmarkMap map = map_landmarks(mesh, L, camera, 128, 128);
  const Eigen::Matrix4d T = Eigen::umeyama(map.rest.transpose(), landmarks_in_mesh(map, L, 256, 256).transpose(), true);
  EXPECT_NEAR(std::cbrt(T.topLeftCorner<3, 3>().determinant()), 2.0, 1e-9);
  EXPECT_LT((T.topLeftCorner<3, 3>() / 2.0 - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  // 256 by 128 pixels, the face 64 pixels right of where it was: x' = (128 x + 64) / 256.
  Eigen::MatrixXd W = L;
  W.col(0) = (L.col(0) * 128.0 + Eigen::VectorXd::Constant(L.rows(), 64.0)) / 256.0;
  W.col(2) = L.col(2) * 0.5;  // z is in units of the width
  const Eigen::MatrixXd shifted = landmarks_in_mesh(map, W, 256, 128);
  const Eigen::RowVector3d shift = (camera.axes.right * (64.0 / camera.scale)).transpose();
  EXPECT_LT((shifted.rowwise() - shift - map.rest).cwiseAbs().maxCoeff(), 1e-9);
}

// A video file: ffmpeg extracts its frames and every one is tracked (skipped without ffmpeg).
TEST(TrackMediaPipe, TracksTheFramesOfAVideo) {
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  if (test::run_command("ffmpeg -version").code != 0) GTEST_SKIP() << "ffmpeg not installed (Debian package ffmpeg)";
  test::TempDir dir;
  const ProceduralHead head = make_procedural_head();
  const Mesh& mesh = head.shapes.neutral;
  const int jaw = head.shapes.find("jawOpen");
  ASSERT_GE(jaw, 0);
  for (int f = 0; f < 3; ++f) {
    Eigen::MatrixXd V = mesh.V;
    for (int v = 0; v < mesh.num_vertices(); ++v) V.row(v) += 0.4 * f * head.shapes.deltas.block(jaw, 3 * v, 1, 3).cast<double>();
    write_png(dir / fmt::format("f{}.png", f), tracking_render(mesh, V, bounding_box(mesh.V), 384));
  }
  const auto made = test::run_command(fmt::format("ffmpeg -nostdin -loglevel error -framerate 30 -i '{}' -c:v mpeg4 -q:v 2 '{}'",
                                                  (dir / "f%d.png").string(), (dir / "clip.avi").string()));
  ASSERT_EQ(made.code, 0) << made.out;
  const auto r = test::run_cli(fmt::format("track '{}' -o '{}'", (dir / "clip.avi").string(), (dir / "l.csv").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  const LandmarkFrames lm = read_landmarks_csv(dir / "l.csv");
  EXPECT_EQ(lm.num_frames(), 3);
  EXPECT_EQ(lm.num_found(), 3);
  EXPECT_EQ(lm.widths[0], 384);
  // The jaw opens: the lower lip's inner landmark (14) moves down the picture.
  EXPECT_GT(lm.coords(2, 3 * 14 + 1), lm.coords(0, 3 * 14 + 1));
}
