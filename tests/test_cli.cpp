// The CLI as a user runs it: exit codes, one-line errors, and the files it writes.
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/mesh/blendshapes.hpp"
#include "hanimface/procedural/head.hpp"
#include "test_support.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <map>

using namespace hanimface;
using hanimface::test::CliRun;
using hanimface::test::run_cli;
using hanimface::test::TempDir;
using hanimface::test::write_text;

namespace {

const char* kTwoQuads =
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 5 5 5\nv 6 5 5\nv 5 6 5\nf 1 2 3 4\nf 2 5 6 3\nf 7 8 9\n";

}  // namespace

TEST(Cli, InfoReportsCountsComponentsAndLoops) {
  TempDir dir;
  write_text(dir / "m.obj", kTwoQuads);
  const CliRun r = run_cli("info " + (dir / "m.obj").string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("vertices:   9"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("polygons:   3 (1 triangles, 2 quads)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("components: 2 (largest 6 vertices)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("boundary loops: 2"), std::string::npos) << r.out;
}

TEST(Cli, ConvertObjPlyObjIsExact) {
  TempDir dir;
  Mesh m = parse_obj(kTwoQuads, "m.obj");
  m.V(1, 0) = 1.0 / 3.0;
  write_obj(dir / "m.obj", m);
  for (const char* ply : {"m.ply", "m.ascii.ply"}) {
    ASSERT_EQ(run_cli("convert " + (dir / "m.obj").string() + " " + (dir / ply).string()).code, 0);
    ASSERT_EQ(run_cli("convert " + (dir / ply).string() + " " + (dir / "back.obj").string()).code, 0);
    const Mesh back = read_obj(dir / "back.obj");
    EXPECT_EQ(back.V, m.V) << ply;
    EXPECT_EQ(back.poly_offsets, m.poly_offsets) << ply;
    EXPECT_EQ(back.poly_vertices, m.poly_vertices) << ply;
  }
}

TEST(Cli, BlendshapeFolderToPointCache) {
  TempDir dir;
  const std::string faces = "f 1 2 3\n";
  write_text(dir / "shapes" / "neutral.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n" + faces);
  write_text(dir / "shapes" / "up.obj", "v 0 0 1\nv 1 0 0\nv 0 1 0\n" + faces);
  write_text(dir / "w.csv", "frame,up\n0,0\n1,0.5\n2,1\n");
  const CliRun r =
      run_cli("convert " + (dir / "shapes").string() + " " + (dir / "a.pc2").string() + " --weights " + (dir / "w.csv").string());
  ASSERT_EQ(r.code, 0) << r.out;
  const Animation a = read_pc2(dir / "a.pc2");
  ASSERT_EQ(a.num_frames(), 3);
  EXPECT_FLOAT_EQ(a.frame(1)(0, 2), 0.5f);
  const CliRun info = run_cli("info " + (dir / "a.pc2").string());
  EXPECT_NE(info.out.find("frames:     3"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("max 1 at frame 2"), std::string::npos) << info.out;
  // OBJ frames over the folder's own neutral polygons, named after their shapes.
  ASSERT_EQ(run_cli("convert " + (dir / "shapes").string() + " " + (dir / "frames").string()).code, 0);
  EXPECT_TRUE(std::filesystem::exists(dir / "frames" / "frame_0000_up.obj"));
  EXPECT_EQ(read_obj(dir / "frames" / "frame_0000_up.obj").V(0, 2), 1.0);
}

TEST(Cli, ErrorsAreOneLineAndNonZero) {
  TempDir dir;
  write_text(dir / "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
  const CliRun r = run_cli("info " + (dir / "bad.obj").string());
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  EXPECT_NE(r.out.find("bad.obj:line 4: vertex index 7 is out of range"), std::string::npos) << r.out;
  const CliRun missing = run_cli("convert " + (dir / "none.obj").string() + " " + (dir / "x.ply").string());
  EXPECT_NE(missing.code, 0);
  EXPECT_NE(missing.out.find("none.obj: no such file"), std::string::npos) << missing.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.ply"));
  const CliRun unknown = run_cli("convert " + (dir / "bad.obj").string() + " " + (dir / "x.stl").string());
  EXPECT_NE(unknown.code, 0);
  EXPECT_NE(run_cli("frobnicate").code, 0);
}

TEST(Cli, HelpEverywhere) {
  for (const char* cmd : {"", "info ", "convert ", "render ", "demo "}) {
    const CliRun r = run_cli(std::string(cmd) + "--help");
    EXPECT_EQ(r.code, 0) << cmd;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << cmd << r.out;
  }
}

TEST(Cli, IctInfoMatchesThePublishedCounts) {
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel/generic_neutral_mesh.obj");
  const CliRun r = run_cli("info " + data_path.string());
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("vertices:   26,719"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("polygons:   26,384 (548 triangles, 25,836 quads)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("components: 56 (largest 14,062 vertices)"), std::string::npos) << r.out;
}

TEST(Cli, DemoWritesThePipelineOutputs) {
  TempDir dir;
  const CliRun r = run_cli("demo --out " + (dir / "demo").string());
  ASSERT_EQ(r.code, 0) << r.out;
  for (const char* f :
       {"head.obj", "expressions/neutral.obj", "expressions/jawOpen.obj", "weights.csv", "animation.pc2", "points_loe3.json",
        "labels_loe3.json", "head_front.png", "head_left.png", "animation_frame.png", "partition_loe3.png", "model_loe3.hfm",
        "tracks_loe3.csv", "decoded.pc2", "codec_error_loe3.png", "eval_loe3.md", "eval_loe3.json"})
    EXPECT_TRUE(std::filesystem::exists(dir / "demo" / f)) << f;
  // The table has the codec and the baselines, every row fitted, the codec below no motion.
  {
    std::ifstream in(dir / "demo" / "eval_loe3.json");
    const nlohmann::json j = nlohmann::json::parse(in);
    std::map<std::string, double> moving;
    for (const auto& row : j["rows"]) {
      EXPECT_FALSE(row.contains("failure")) << row.dump();
      if (row.contains("moving_rmse")) moving[row["method"].get<std::string>()] = row["moving_rmse"].get<double>();
    }
    for (const char* m : {"no motion", "ridge", "rbf-biharmonic", "pca", "region codec (paper)", "region codec (improved)",
                          "region codec (improved, 3x3)"})
      EXPECT_TRUE(moving.count(m)) << m;
    EXPECT_LT(moving["region codec (improved)"], 0.5 * moving["no motion"]);
    EXPECT_LT(moving["region codec (improved, 3x3)"], 0.5 * moving["no motion"]);
    // The animation blends the trained shapes: inside the training span the in-span correction
    // keeps both improved variants at or below the global ridge (measured 1.26e-5 and 2.87e-5
    // against 1.47e-4 cm; without the correction they are near the paper variant's 0.18).
    EXPECT_LE(moving["region codec (improved)"], moving["ridge"]);
    EXPECT_LE(moving["region codec (improved, 3x3)"], moving["ridge"]);
  }
  // The retarget row: the shapes on another identity of the head, built coarser, come close to its
  // own shapes, the surface method closer than the points' RBF. Measured: 0.176 against 0.436
  // (deformation transfer 0.151).
  {
    EXPECT_TRUE(std::filesystem::exists(dir / "demo" / "retarget" / "shapes" / "jawOpen.obj"));
    EXPECT_TRUE(std::filesystem::exists(dir / "demo" / "retarget" / "retarget.md"));
    const auto at = r.out.find("retarget: the 11 shapes onto another identity of the head, built coarser");
    ASSERT_NE(at, std::string::npos) << r.out;
    double surface = 1, dt = 1, rbf = 1;
    ASSERT_EQ(std::sscanf(r.out.c_str() + r.out.find("surface ", at), "surface %lf, deformation transfer %lf, rbf %lf", &surface,
                          &dt, &rbf),
              3)
        << r.out;
    EXPECT_LT(surface, 0.3);
    EXPECT_LT(surface, 0.6 * rbf);
  }
  // What it wrote reads back: the animation over the head, the labels over its vertices.
  const Mesh head = read_obj(dir / "demo" / "head.obj");
  const Animation a = read_pc2(dir / "demo" / "animation.pc2", &head.V);
  EXPECT_EQ(a.num_frames(), 120);
  EXPECT_NE(r.out.find("partition at LOE 3 (122 regions)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("codec at LOE 3"), std::string::npos) << r.out;
}

TEST(Cli, EncodeTracksDecodeRoundTrip) {
  TempDir dir;
  const std::string d = (dir / "demo").string();
  // The demo's head, animation and LOE 3 points, written here rather than by a second run of the
  // whole demo (DemoWritesThePipelineOutputs runs that); expansion labels stand in for its hybrid.
  {
    std::filesystem::create_directories(d);
    const ProceduralHead head = make_procedural_head();
    write_obj(dir / "demo" / "head.obj", head.shapes.neutral);
    write_pc2(dir / "demo" / "animation.pc2", evaluate_blendshapes(head.shapes, procedural_head_curves(head)));
    const FeaturePoints points = place_feature_points(head.shapes.neutral, PlacementPreset::ProceduralHead, 3);
    write_points_json(dir / "demo" / "points_loe3.json", points);
    const RegionLabels L = test::expansion_labels(head.shapes.neutral, points);
    write_labels_json(dir / "demo" / "labels_loe3.json", head.shapes.neutral, L.labels, L.region_names, L.feature_vertices, 3,
                      L.method);
  }
  // Encode from the PC2 animation, take its tracks, decode them: the same as decoding the frames.
  CliRun r =
      run_cli(fmt::format("encode --mesh {0}/head.obj --anim {0}/animation.pc2 --labels {0}/labels_loe3.json "
                          "--points {0}/points_loe3.json -o {0}/m.hfm",
                          d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("training RMSE"), std::string::npos) << r.out;
  r = run_cli(fmt::format("tracks {0}/m.hfm --from-frames {0}/animation.pc2 -o {0}/t.csv", d));
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli(fmt::format("decode {0}/m.hfm --tracks {0}/t.csv -o {0}/a.pc2", d));
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli(fmt::format("decode {0}/m.hfm --from-frames {0}/animation.pc2 -o {0}/b.pc2", d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("RMSE against the frames"), std::string::npos) << r.out;
  const Mesh head = read_obj(dir / "demo" / "head.obj");
  const Animation a = read_pc2(dir / "demo" / "a.pc2", &head.V), b = read_pc2(dir / "demo" / "b.pc2", &head.V);
  ASSERT_EQ(a.num_frames(), 120);
  // the CSV holds shortest round-trip floats: the two decodes agree to float rounding
  EXPECT_LT((a.frames - b.frames).cwiseAbs().maxCoeff(), 1e-4);
  // and both reproduce the frames they were encoded from: most of the motion, far below no motion
  const Animation frames = read_pc2(dir / "demo" / "animation.pc2", &head.V);
  ASSERT_EQ(frames.frames.cols(), a.frames.cols());
  double err = 0.0, still = 0.0;
  for (int k = 0; k < a.num_frames(); ++k)
    for (int v = 0; v < head.num_vertices(); ++v)
      for (int c = 0; c < 3; ++c) {
        const double f = frames.frames(k, 3 * v + c);
        err += std::pow(a.frames(k, 3 * v + c) - f, 2);
        still += std::pow(head.V(v, c) - f, 2);
      }
  EXPECT_LT(err, 0.25 * still) << "decode RMSE " << std::sqrt(err / a.frames.size()) << ", no motion "
                               << std::sqrt(still / a.frames.size());
  r = run_cli(fmt::format("info {0}/m.hfm", d));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"feature_points\": 122"), std::string::npos) << r.out;

  // Bad input: a corrupt model, tracks for other regions, both track sources.
  std::string bytes = read_file_bytes(dir / "demo" / "m.hfm");
  bytes[bytes.size() / 2] ^= 0x20;
  write_text(dir / "bad.hfm", bytes);
  r = run_cli(fmt::format("decode {}/bad.hfm --tracks {}/t.csv -o {}/c.pc2", dir.path().string(), d, d));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("bad.hfm"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("checksum mismatch"), std::string::npos) << r.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "demo" / "c.pc2"));
  write_text(dir / "t2.csv", "frame,nose_x,nose_y,nose_z\n0,1,2,3\n");
  r = run_cli(fmt::format("decode {}/m.hfm --tracks {}/t2.csv -o {}/c.pc2", d, dir.path().string(), d));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("t2.csv"), std::string::npos) << r.out;
  r = run_cli(fmt::format("decode {0}/m.hfm --tracks {0}/t.csv --from-frames {0}/animation.pc2 -o {0}/c.pc2", d));
  EXPECT_NE(r.code, 0);
  r = run_cli(fmt::format(
      "encode --mesh {0}/head.obj --anim {0}/animation.pc2 --labels {0}/labels_loe3.json --variant x -o {0}/m2.hfm", d));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("paper or region"), std::string::npos) << r.out;
}

TEST(Cli, EveryCommandReadsX3dAndRefusesEmptyOrAbsurdMeshes) {
  TempDir dir;
  const std::string x3d = R"(<?xml version="1.0" encoding="UTF-8"?>
<X3D profile='Immersive' version='4.0'><Scene>
<HAnimHumanoid name='h'><HAnimJoint name='humanoid_root' containerField='skeleton'>
 <HAnimSegment name='Chin'><Shape><IndexedFaceSet coordIndex='0 1 2 3 -1'>
  <Coordinate point='0 0 0 1 0 0 1 1 0 0 1 0'/></IndexedFaceSet></Shape></HAnimSegment>
</HAnimJoint></HAnimHumanoid></Scene></X3D>
)";
  write_text(dir / "face.x3d", x3d);
  CliRun r = run_cli(fmt::format("info '{}'", (dir / "face.x3d").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("vertices:   4"), std::string::npos) << r.out;
  r = run_cli(fmt::format("render '{}' -o '{}'", (dir / "face.x3d").string(), (dir / "face.png").string()));
  EXPECT_EQ(r.code, 0) << r.out;
  r = run_cli(fmt::format("convert '{}' '{}'", (dir / "face.x3d").string(), (dir / "face.obj").string()));
  EXPECT_EQ(r.code, 0) << r.out;

  // Empty, point cloud, absurd: one line naming the file, no output written.
  write_text(dir / "empty.obj", "# nothing\n");
  write_text(dir / "cloud.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  write_text(dir / "far.obj", "v 0 0 0\nv 1e12 0 0\nv 0 1 0\nf 1 2 3\n");
  for (const auto& [file, what] :
       std::vector<std::pair<std::string, std::string>>{{"empty.obj", "no vertices"}, {"far.obj", "within ±1e9"}}) {
    for (const std::string& cmd :
         {std::string("info '{}'"), std::string("convert '{}' '{}.ply'"), std::string("render '{}' -o '{}.png'")}) {
      const std::string path = (dir / file).string();
      r = run_cli(fmt::vformat(cmd, fmt::make_format_args(path, path)));
      EXPECT_EQ(r.code, 1) << cmd << ": " << r.out;
      EXPECT_NE(r.out.find(file), std::string::npos) << r.out;
      EXPECT_NE(r.out.find(what), std::string::npos) << r.out;
    }
    EXPECT_FALSE(std::filesystem::exists(dir / (file + ".ply")));
    EXPECT_FALSE(std::filesystem::exists(dir / (file + ".png")));
  }
  // A point cloud has no surface to draw, but info and convert take it.
  r = run_cli(fmt::format("render '{}' -o '{}'", (dir / "cloud.obj").string(), (dir / "cloud.png").string()));
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("no polygons"), std::string::npos) << r.out;
  EXPECT_EQ(run_cli(fmt::format("info '{}'", (dir / "cloud.obj").string())).code, 0);
}

TEST(Cli, OptionValuesAreChecked) {
  TempDir dir;
  write_text(dir / "m.obj", kTwoQuads);
  const std::string m = (dir / "m.obj").string();
  for (const auto& [args, what] : std::vector<std::pair<std::string, std::string>>{
           {"import-x3d x.x3d -o out --weld-tolerance -1", "--weld-tolerance -1"},
           {"render " + m + " -o o.png --width 0", "--width 0"},
           {"partition " + m + " --points p.json -o l.json --basis 0", "--basis 0"},
           {"eval --anim a --points p.json -o r.json --test-frames 0", "--test-frames 0"},
           {"eval --anim a --points p.json -o r.json --train-fraction 1.5", "--train-fraction 1.5"},
           {"export-x3d --mesh " + m + " --labels l.json -o f.x3d --fps 0", "--fps 0"},
           {"landmarks transfer --from a --points p --to b -o o --min-confidence 2", "--min-confidence 2"},
           {"landmarks transfer --from a --points p --to b -o o --outer-reach -5", "--outer-reach -5"}}) {
    const CliRun r = run_cli(args);
    EXPECT_EQ(r.code, 1) << args << ": " << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << args << ": " << r.out;
  }
}
