#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/formats.hpp"
#include "hanimface/io/obj.hpp"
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
  // ARKit names: SmileLeft style and an unsided JawOpen; head rotation columns are skipped.
  const std::string csv =
      "Timecode,BlendShapeCount,Smile_Left,JawOpen,HeadYaw\n"
      "10:00:00:58.100,2,0.1,0.2,0.5\n"
      "10:00:00:59.100,2,0.3,0.4,0.5\n"
      "10:00:01:00.100,2,0.5,0.6,0.5\n";
  write_text(dir / "llf.csv", csv);
  const WeightCurves raw = read_weights_csv(dir / "llf.csv");
  EXPECT_EQ(raw.names, (std::vector<std::string>{"Smile_Left", "JawOpen"}));
  EXPECT_DOUBLE_EQ(raw.fps, 60.0);
  EXPECT_NEAR(raw.times[2], 2.0 / 60.0, 1e-9);
  const Animation a = read_animation(dir.path(), dir / "llf.csv");
  EXPECT_FLOAT_EQ(a.frame(2)(1, 2), 0.5f);
  EXPECT_FLOAT_EQ(a.frame(2)(3, 2), -0.6f);
}

TEST(Blendshapes, UnsidedCurveDrivesBothSides) {
  TempDir dir;
  make_folder(dir);
  write_text(dir / "w.csv", "frame,Smile\n0,1\n");
  const Animation a = read_animation(dir.path(), dir / "w.csv");
  EXPECT_FLOAT_EQ(a.frame(0)(1, 2), 1.0f);
  EXPECT_FLOAT_EQ(a.frame(0)(0, 2), 2.0f);
}

TEST(Blendshapes, MalformedCsv) {
  TempDir dir;
  make_folder(dir);
  write_text(dir / "unknown.csv", "frame,frown\n0,1\n");
  EXPECT_THROW_MSG(read_animation(dir.path(), dir / "unknown.csv"), ParseError, "unknown.csv", "'frown'");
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
        expected[static_cast<size_t>(k)][i] += w[static_cast<size_t>(k)][static_cast<size_t>(s)] *
                                               (static_cast<double>(shape[i]) - static_cast<double>(neutral[i]));
  }
  double worst = 0;
  for (int k = 0; k < 4; ++k)
    for (size_t i = 0; i < neutral.size(); ++i)
      worst = std::max(worst, std::abs(expected[static_cast<size_t>(k)][i] - a.frames(k, static_cast<Eigen::Index>(i))));
  // Frames are float32 and the blend sums 53 float terms: allow 1e-6 of the 47.5 cm diagonal.
  EXPECT_LT(worst, 4.75e-5);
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
