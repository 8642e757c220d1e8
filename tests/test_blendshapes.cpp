#include "hanimface/core/warning.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <tiny_obj_loader.h>

#include <random>

using namespace hanimface;
using hanimface::test::TempDir;
using hanimface::test::write_text;

namespace {

// A folder with a neutral triangle pair and two shapes moving one vertex each.
void make_folder(const TempDir& dir) {
  const std::string faces = "f 1 2 3\nf 1 3 4\n";
  write_text(dir / "neutral.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n" + faces);
  write_text(dir / "smile_L.obj", "v 0 0 0\nv 1 0 1\nv 1 1 0\nv 0 1 0\n" + faces);
  write_text(dir / "smile_R.obj", "v 0 0 2\nv 1 0 0\nv 1 1 0\nv 0 1 0\n" + faces);
  write_text(dir / "jawOpen.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 -1\n" + faces);
}

}  // namespace

TEST(Blendshapes, FolderGivesNamedDeltas) {
  TempDir dir;
  make_folder(dir);
  const BlendshapeSet set = read_blendshape_folder(dir.path());
  ASSERT_EQ(set.names, (std::vector<std::string>{"jawOpen", "smile_L", "smile_R"}));
  EXPECT_EQ(set.deltas.rows(), 3);
  EXPECT_EQ(set.deltas(1, 3 * 1 + 2), 1.0f);
  EXPECT_EQ(set.deltas(2, 2), 2.0f);
  EXPECT_EQ(set.deltas(0, 3 * 3 + 2), -1.0f);
  EXPECT_EQ(set.deltas.cwiseAbs().sum(), 4.0f);
}

TEST(Blendshapes, CsvFramesEvaluateTheBlend) {
  TempDir dir;
  make_folder(dir);
  write_text(dir / "w.csv", "frame,smile_L,jawOpen\n0,0,0\n1,0.5,1\n2,1,0.25\n");
  const Animation a = read_animation(dir.path(), dir / "w.csv");
  ASSERT_EQ(a.num_frames(), 3);
  EXPECT_FLOAT_EQ(a.frame(1)(1, 2), 0.5f);
  EXPECT_FLOAT_EQ(a.frame(1)(3, 2), -1.0f);
  EXPECT_FLOAT_EQ(a.frame(2)(3, 2), -0.25f);
  EXPECT_FLOAT_EQ(a.frame(2)(0, 2), 0.0f);  // smile_R has no curve: weight 0
  EXPECT_DOUBLE_EQ(a.fps, 30.0);
}

TEST(Blendshapes, TimeColumnGivesTheRate) {
  const WeightCurves c = parse_weights_csv("time,a\n0,0\n0.04,1\n0.08,0\n", "t.csv");
  EXPECT_NEAR(c.fps, 25.0, 1e-9);
  EXPECT_NEAR(c.times[2], 0.08, 1e-12);
}

TEST(Blendshapes, LiveLinkFaceLayout) {
  TempDir dir;
  make_folder(dir);
  // ARKit names: SmileLeft style and an unsided JawOpen; a rotation column is no shape (and turns
  // nothing at 0).
  const std::string csv =
      "Timecode,BlendShapeCount,Smile_Left,JawOpen,HeadYaw\n"
      "10:00:00:58.100,2,0.1,0.2,0\n"
      "10:00:00:59.100,2,0.3,0.4,0\n"
      "10:00:01:00.100,2,0.5,0.6,0\n";
  write_text(dir / "llf.csv", csv);
  const WeightCurves raw = read_weights_csv(dir / "llf.csv");
  EXPECT_EQ(raw.names, (std::vector<std::string>{"Smile_Left", "JawOpen"}));
  EXPECT_DOUBLE_EQ(raw.fps, 60.0);
  EXPECT_NEAR(raw.times[2], 2.0 / 60.0, 1e-9);
  const Animation a = read_animation(dir.path(), dir / "llf.csv");
  EXPECT_FLOAT_EQ(a.frame(2)(1, 2), 0.5f);
  EXPECT_FLOAT_EQ(a.frame(2)(3, 2), -0.6f);
}

// A Live Link Face recording as the app writes it: TongueOut (which the set lacks), the head and
// eye rotations, 60 fps timecodes of which every other row was kept.
TEST(Blendshapes, LiveLinkFaceRecordingWithHeadRotation) {
  TempDir dir;
  make_folder(dir);
  const std::string csv =
      "Timecode,BlendShapeCount,Smile_Left,JawOpen,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,"
      "LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll\n"
      "10:00:00:54.100,3,0.1,0.2,0.9,0,0,0,0.1,0,0,0.1,0,0\n"
      "10:00:00:56.100,3,0.3,0.4,0.9,0.5,0,0,0.1,0,0,0.1,0,0\n"
      "10:00:00:58.100,3,0.5,0.6,0.9,0.2,-0.3,0.4,0.1,0,0,0.1,0,0\n";
  write_text(dir / "llf.csv", csv);
  const WeightCurves raw = read_weights_csv(dir / "llf.csv");
  EXPECT_EQ(raw.names, (std::vector<std::string>{"Smile_Left", "JawOpen", "TongueOut"}));
  EXPECT_DOUBLE_EQ(raw.fps, 30.0);  // 2 frames of 60 apart
  ASSERT_EQ(raw.head_rotation.rows(), 3);
  EXPECT_DOUBLE_EQ(raw.head_rotation(2, 1), -0.3);
  ASSERT_EQ(raw.eye_rotation.rows(), 3);
  EXPECT_DOUBLE_EQ(raw.eye_rotation(0, 3), 0.1);

  WarningCollector w;
  const Animation a = read_animation(dir.path(), dir / "llf.csv");
  ASSERT_EQ(a.num_frames(), 3);
  // One warning for TongueOut, one for the eyes (this mesh has no eyeballs).
  ASSERT_EQ(w.warnings().size(), 2u);
  EXPECT_NE(w.warnings()[0].find("'TongueOut'"), std::string::npos) << w.warnings()[0];
  EXPECT_NE(w.warnings()[1].find("no pair of eyeballs"), std::string::npos) << w.warnings()[1];
  // Frame 0 has no head rotation: the blend as it is.
  EXPECT_FLOAT_EQ(a.frame(0)(1, 2), 0.1f);
  // Frames 1 and 2: the blend turned about the pivot (the middle of the box's bottom face).
  const BlendshapeSet set = read_blendshape_folder(dir.path());
  const Eigen::Vector3d pivot = head_pivot(set.neutral);
  EXPECT_LT((pivot - Eigen::Vector3d(0.5, 0, 0)).norm(), 1e-12);
  for (int k : {1, 2}) {
    const Eigen::Matrix3d R = yaw_pitch_roll(raw.head_rotation(k, 0), raw.head_rotation(k, 1), raw.head_rotation(k, 2));
    Eigen::MatrixXd blended = set.neutral.V;
    blended(1, 2) += raw.W(k, 0);  // smile_L moves vertex 1 in z
    blended(0, 2) += 2 * 0;        // smile_R has no curve
    blended(3, 2) -= raw.W(k, 1);  // jawOpen moves vertex 3 by -1 in z
    for (int v = 0; v < 4; ++v) {
      const Eigen::Vector3d expected = R * (blended.row(v).transpose() - pivot) + pivot;
      EXPECT_LT((a.frame(k).row(v).cast<double>().transpose() - expected).norm(), 1e-6) << "frame " << k << " vertex " << v;
    }
  }
}

TEST(Blendshapes, YawPitchRollFollowTheDocumentedConvention) {
  // Positive yaw turns the face (+Z) toward the subject's left (+X); positive pitch lowers the
  // chin (the face turns down, -Y); positive roll tips the top (+Y) toward the subject's right (-X).
  EXPECT_GT((yaw_pitch_roll(0.3, 0, 0) * Eigen::Vector3d::UnitZ()).x(), 0.2);
  EXPECT_LT((yaw_pitch_roll(0, 0.3, 0) * Eigen::Vector3d::UnitZ()).y(), -0.2);
  EXPECT_LT((yaw_pitch_roll(0, 0, 0.3) * Eigen::Vector3d::UnitY()).x(), -0.2);
  EXPECT_LT((yaw_pitch_roll(0.2, -0.4, 0.7).transpose() * yaw_pitch_roll(0.2, -0.4, 0.7) - Eigen::Matrix3d::Identity()).norm(),
            1e-12);
}

TEST(Blendshapes, EyeRotationsTurnTheEyeballs) {
  const ProceduralHead head = make_procedural_head();
  const std::vector<Eyeball> eyes = find_eyeballs(head.shapes.neutral);
  ASSERT_EQ(eyes.size(), 2u);
  EXPECT_GT(eyes[0].centre.x(), eyes[1].centre.x());  // left (+X) first
  EXPECT_NEAR(eyes[0].radius, eyes[1].radius, 1e-6 * eyes[0].radius);
  // The same eyeballs found from geometry alone (no part names): spheres among the components.
  Mesh unnamed = head.shapes.neutral;
  unnamed.parts.clear();
  unnamed.poly_part.clear();
  const std::vector<Eyeball> by_shape = find_eyeballs(unnamed);
  ASSERT_EQ(by_shape.size(), 2u);
  EXPECT_EQ(by_shape[0].vertices, eyes[0].vertices);
  EXPECT_LT((by_shape[1].centre - eyes[1].centre).norm(), 1e-3 * eyes[1].radius);

  // One frame, no shape weights, the left eye turned 0.3 rad (yaw), the right one not.
  WeightCurves c;
  c.names = {};
  c.W = MatrixXfR::Zero(1, 0);
  c.times = {0.0};
  c.eye_rotation = Eigen::MatrixXd::Zero(1, 6);
  c.eye_rotation(0, 0) = 0.3;
  WarningCollector w;
  const Animation a = evaluate_blendshapes(head.shapes, c);
  EXPECT_TRUE(w.warnings().empty());
  const Eigen::Matrix3d R = yaw_pitch_roll(0.3, 0, 0);
  double moved = 0;
  for (int v : eyes[0].vertices) {
    const Eigen::Vector3d p = head.shapes.neutral.V.row(v).transpose();
    const Eigen::Vector3d expected = R * (p - eyes[0].centre) + eyes[0].centre;
    EXPECT_LT((a.frame(0).row(v).cast<double>().transpose() - expected).norm(), 1e-5);
    moved = std::max(moved, (expected - p).norm());
  }
  EXPECT_GT(moved, 0.1 * eyes[0].radius);
  for (int v : eyes[1].vertices) EXPECT_LT((a.frame(0).row(v).cast<double>() - head.shapes.neutral.V.row(v)).norm(), 1e-6);
  // Everything else stays.
  double rest = 0;
  std::vector<char> eye(static_cast<size_t>(head.shapes.neutral.num_vertices()), 0);
  for (const auto& e : eyes)
    for (int v : e.vertices) eye[static_cast<size_t>(v)] = 1;
  for (int v = 0; v < head.shapes.neutral.num_vertices(); ++v)
    if (!eye[static_cast<size_t>(v)])
      rest = std::max(rest, (a.frame(0).row(v).cast<double>() - head.shapes.neutral.V.row(v)).norm());
  EXPECT_LT(rest, 1e-6);
}

TEST(Blendshapes, EyeRotationsTurnIctFaceKitsEyeballs) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/vertex_indices.json");
  const BlendshapeSet set = read_blendshape_folder(data_path.parent_path());
  const std::vector<Eyeball> eyes = find_eyeballs(set.neutral);
  ASSERT_EQ(eyes.size(), 2u);
  // ICT-FaceKit's eyeballs (its README): 21451..23020 left, 23021..24590 right, sclera and iris.
  EXPECT_EQ(eyes[0].vertices.front(), 21451);
  EXPECT_EQ(eyes[0].vertices.back(), 23020);
  EXPECT_EQ(eyes[0].vertices.size(), 1570u);
  EXPECT_EQ(eyes[1].vertices.front(), 23021);
  EXPECT_EQ(eyes[1].vertices.size(), 1570u);
  // Its eyeLook shapes move the lids, not the eyeballs: the rotations turn them.
  WeightCurves c;
  c.names = {"eyeLookUp_L"};
  c.W = MatrixXfR::Constant(1, 1, 0.5f);
  c.times = {0.0};
  c.eye_rotation = Eigen::MatrixXd::Zero(1, 6);
  c.eye_rotation(0, 1) = -0.25;  // the left eye looks up
  WarningCollector w;
  const Animation a = evaluate_blendshapes(set, c);
  EXPECT_TRUE(w.warnings().empty());
  const Eigen::Matrix3d R = yaw_pitch_roll(0, -0.25, 0);
  for (int v : {21451, 22221, 23020}) {
    const Eigen::Vector3d p = set.neutral.V.row(v).transpose();
    EXPECT_LT((a.frame(0).row(v).cast<double>().transpose() - (R * (p - eyes[0].centre) + eyes[0].centre)).norm(), 1e-4);
  }
}

TEST(Blendshapes, EyeRotationsAreSkippedWhereShapesAlreadyTurnTheEyes) {
  ProceduralHead head = make_procedural_head();
  const std::vector<Eyeball> eyes = find_eyeballs(head.shapes.neutral);
  ASSERT_EQ(eyes.size(), 2u);
  // A shape that moves the left eyeball (a gaze shape that turns it itself).
  BlendshapeSet set = head.shapes;
  set.names = {"gaze"};
  set.deltas = MatrixXfR::Zero(1, 3 * set.neutral.num_vertices());
  for (int v : eyes[0].vertices) set.deltas(0, 3 * v) = 0.01f;
  WeightCurves c;
  c.names = {"gaze"};
  c.W = MatrixXfR::Constant(1, 1, 1.0f);
  c.times = {0.0};
  c.eye_rotation = Eigen::MatrixXd::Constant(1, 6, 0.2);
  WarningCollector w;
  const Animation a = evaluate_blendshapes(set, c);
  ASSERT_EQ(w.warnings().size(), 1u);
  EXPECT_NE(w.warnings()[0].find("gaze"), std::string::npos) << w.warnings()[0];
  c.eye_rotation.setZero();
  EXPECT_EQ(a.frames, evaluate_blendshapes(set, c).frames);
}

TEST(Blendshapes, UnsidedCurveDrivesBothSides) {
  TempDir dir;
  make_folder(dir);
  write_text(dir / "w.csv", "frame,Smile\n0,1\n");
  const Animation a = read_animation(dir.path(), dir / "w.csv");
  EXPECT_FLOAT_EQ(a.frame(0)(1, 2), 1.0f);
  EXPECT_FLOAT_EQ(a.frame(0)(0, 2), 2.0f);
}

TEST(Blendshapes, UnknownColumnsAreSkippedWithOneWarningOrRefusedWhenStrict) {
  TempDir dir;
  make_folder(dir);
  write_text(dir / "unknown.csv", "frame,frown,smile_L,TongueOut\n0,1,0.5,1\n");
  {
    WarningCollector w;
    const Animation a = read_animation(dir.path(), dir / "unknown.csv");
    EXPECT_FLOAT_EQ(a.frame(0)(1, 2), 0.5f);  // the known column still drives its shape
    ASSERT_EQ(w.warnings().size(), 1u);
    EXPECT_NE(w.warnings()[0].find("unknown.csv"), std::string::npos) << w.warnings()[0];
    EXPECT_NE(w.warnings()[0].find("2 columns"), std::string::npos) << w.warnings()[0];
    EXPECT_NE(w.warnings()[0].find("'frown', 'TongueOut'"), std::string::npos) << w.warnings()[0];
  }
  MeshReadOptions strict;
  strict.strict = true;
  EXPECT_THROW_MSG(read_animation(dir.path(), dir / "unknown.csv", nullptr, strict), ParseError, "unknown.csv:line 1",
                   "'frown', 'TongueOut'", "no shape of the blendshape set");
}

TEST(Blendshapes, MalformedCsv) {
  TempDir dir;
  make_folder(dir);
  EXPECT_THROW_MSG(parse_weights_csv("", "e.csv"), ParseError, "e.csv", "empty");
  EXPECT_THROW_MSG(parse_weights_csv("index,a\n0,1\n", "h.csv"), ParseError, "h.csv:line 1", "'frame'");
  EXPECT_THROW_MSG(parse_weights_csv("frame,a\n0,1\n1\n", "c.csv"), ParseError, "c.csv:line 3", "1 cells");
  EXPECT_THROW_MSG(parse_weights_csv("frame,a\n0,1\n1,x\n", "n.csv"), ParseError, "n.csv:line 3", "column 2", "'x'");
  EXPECT_THROW_MSG(parse_weights_csv("frame,a\n0,nan\n", "n.csv"), ParseError, "line 2", "not finite");
  EXPECT_THROW_MSG(parse_weights_csv("frame,a\n1,0\n1,1\n", "o.csv"), ParseError, "line 3", "does not increase");
  EXPECT_THROW_MSG(parse_weights_csv("frame,a,a\n0,1,1\n", "d.csv"), ParseError, "repeats");
  EXPECT_THROW_MSG(parse_weights_csv("Timecode,BlendShapeCount,A\n1:2,1,0\n", "t.csv"), ParseError, "line 2", "HH:MM:SS:FF");
}

TEST(Blendshapes, MismatchedShapesAreRejected) {
  TempDir dir;
  make_folder(dir);
  write_text(dir / "extra.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 1 3 2\n");
  EXPECT_THROW_MSG(read_blendshape_folder(dir.path()), ParseError, "extra.obj", "3 vertices", "has 4");
  write_text(dir / "extra.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_THROW_MSG(read_blendshape_folder(dir.path()), ParseError, "extra.obj", "1 faces");
  write_text(dir / "extra.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 0\n");
  EXPECT_THROW_MSG(read_blendshape_folder(dir.path()), ParseError, "extra.obj");
  write_text(dir / "extra.obj", "v 0 0 0\nv 1 0 0\nv 1 1 inf\nv 0 1 0\nf 1 2 3\nf 1 3 4\n");
  EXPECT_THROW_MSG(read_blendshape_folder(dir.path()), ParseError, "extra.obj:line 3", "not finite");
  write_text(dir / "other_neutral.obj", "v 0 0 0\n");
  EXPECT_THROW_MSG(read_blendshape_folder(dir.path()), Error, "exactly one neutral");
}

TEST(Blendshapes, IctFaceKitMatchesAnIndependentBlend) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/vertex_indices.json");
  const auto folder = data_path.parent_path();
  TempDir dir;
  // Random weights for every one of the 53 expressions over 4 frames.
  const BlendshapeSet set = read_blendshape_folder(folder);
  ASSERT_EQ(set.num_shapes(), 53);
  ASSERT_EQ(set.neutral.num_vertices(), 26719);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::string csv = "frame";
  for (const auto& n : set.names) csv += "," + n;
  csv += "\n";
  std::vector<std::vector<float>> w(4, std::vector<float>(53));
  for (int k = 0; k < 4; ++k) {
    csv += std::to_string(k);
    for (int s = 0; s < 53; ++s) {
      w[static_cast<size_t>(k)][static_cast<size_t>(s)] = static_cast<float>(static_cast<int>(u(rng) * 1000)) / 1000.0f;
      csv += fmt::format(",{}", w[static_cast<size_t>(k)][static_cast<size_t>(s)]);
    }
    csv += "\n";
  }
  write_text(dir / "w.csv", csv);
  const Animation a = read_animation(folder, dir / "w.csv");
  ASSERT_EQ(a.num_frames(), 4);

  // The independent blend: tinyobjloader reads every file, the sum is done in double.
  const auto load = [](const std::filesystem::path& p) {
    tinyobj::ObjReader r;
    tinyobj::ObjReaderConfig cfg;
    cfg.triangulate = false;
    EXPECT_TRUE(r.ParseFromFile(p.string(), cfg)) << r.Error();
    return r.GetAttrib().vertices;
  };
  const auto neutral = load(folder / "generic_neutral_mesh.obj");
  ASSERT_EQ(neutral.size(), 26719u * 3u);
  std::vector<std::vector<double>> expected(4, std::vector<double>(neutral.begin(), neutral.end()));
  for (int s = 0; s < 53; ++s) {
    const auto shape = load(folder / (set.names[static_cast<size_t>(s)] + ".obj"));
    ASSERT_EQ(shape.size(), neutral.size());
    for (int k = 0; k < 4; ++k)
      for (size_t i = 0; i < shape.size(); ++i)
        expected[static_cast<size_t>(k)][i] +=
            w[static_cast<size_t>(k)][static_cast<size_t>(s)] * (static_cast<double>(shape[i]) - static_cast<double>(neutral[i]));
  }
  double worst = 0;
  for (int k = 0; k < 4; ++k)
    for (size_t i = 0; i < neutral.size(); ++i)
      worst = std::max(worst, std::abs(expected[static_cast<size_t>(k)][i] - a.frames(k, static_cast<Eigen::Index>(i))));
  // Frames are float32 and the blend sums 53 float terms: allow 1e-6 of the 47.5 cm diagonal.
  EXPECT_LT(worst, 4.75e-5);
}

TEST(Blendshapes, ShapeFramesKeepTheirNamesAsObjFrames) {
  TempDir dir;
  make_folder(dir);
  const Animation a = read_animation(dir.path());
  const BlendshapeSet set = read_blendshape_folder(dir.path());
  write_animation(dir / "frames", a, &set.neutral);
  for (const char* f : {"frame_0000_jawOpen.obj", "frame_0001_smile_L.obj", "frame_0002_smile_R.obj"})
    EXPECT_TRUE(std::filesystem::exists(dir / "frames" / f)) << f;
}

TEST(Blendshapes, FolderWriteReadRoundTrip) {
  TempDir dir;
  make_folder(dir);
  const BlendshapeSet set = read_blendshape_folder(dir.path());
  write_blendshape_folder(dir / "copy", set);
  const BlendshapeSet back = read_blendshape_folder(dir / "copy");
  EXPECT_EQ(back.names, set.names);
  EXPECT_EQ(back.deltas, set.deltas);
  EXPECT_EQ(back.neutral.V, set.neutral.V);
  EXPECT_EQ(back.neutral.poly_vertices, set.neutral.poly_vertices);
}
