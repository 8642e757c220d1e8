// Face tracking: the landmark CSV, MediaPipe in chromium, the landmark->mesh map, the One Euro
// filter and landmarks -> tracks.
#include "test_support.hpp"

#include "hanimface/eval/closed_loop.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/procedural/head.hpp"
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

// ICT-FaceKit's front render: MediaPipe's landmarks cast onto its surface with a median residual
// under 1% of the diagonal, and landmarks of known anatomy near ICT's own 68 landmarks
// (Multi-PIE order): the eyes' inner corners, the lips' midline and the mouth corners.
TEST(TrackLandmarkMap, IctFaceKitMapHasASmallResidualAndLandsOnItsAnatomy) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  if (const std::string why = tracker_unavailable(); !why.empty()) GTEST_SKIP() << "the tracker cannot run: " << why;
  test::TempDir dir;
  const Mesh mesh = read_mesh(data_path);
  RenderCamera camera;
  write_png(dir / "rest.png", tracking_render(mesh, mesh.V, bounding_box(mesh.V), 640, &camera));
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
  for (const auto& [mp, pie] : pairs)
    EXPECT_LT((map.surface.row(mp) - mesh.V.row(ict68[static_cast<size_t>(pie)])).norm(), 0.01 * map.diagonal)
        << "MediaPipe " << mp << " vs Multi-PIE " << pie;
  EXPECT_GE(map.rigid.size(), 15u);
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
