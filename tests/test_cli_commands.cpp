// CLI commands on the demo's outputs (one demo run for the suite): partition and its --coarsen,
// landmarks check / place / transfer, encode with every model kind, decode to an OBJ folder,
// export-x3d of a model with tracks, info and convert on glTF, and eval on real data (Jin, ICT).
// They run in the Release build; the sanitizer build skips them (their library code runs there in
// the unit tests).
#include "fuzz/samples.hpp"
#include "test_support.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/expression/model_io.hpp"
#include "hanimface/hanim/x3d_import.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/obj.hpp"
#include "hanimface/io/pc2.hpp"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>
#include <map>
#include <set>

using namespace hanimface;
using hanimface::test::CliRun;
using hanimface::test::run_cli;
using hanimface::test::TempDir;
using hanimface::test::write_text;
namespace fs = std::filesystem;

namespace {

class DemoCommands : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (HANIMFACE_SANITIZED) return;
    dir_ = new TempDir;
    demo_ = (dir_->path() / "demo").string();
    const CliRun r = run_cli("demo --out " + demo_);
    ASSERT_EQ(r.code, 0) << r.out;
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  void SetUp() override { HANIMFACE_SKIP_WHEN_SANITIZED("a demo run and several encodes take many minutes there"); }
  static std::string d(const std::string& file) { return demo_ + "/" + file; }
  static std::string out(const std::string& file) { return (dir_->path() / file).string(); }

  static TempDir* dir_;
  static std::string demo_;
};
TempDir* DemoCommands::dir_ = nullptr;
std::string DemoCommands::demo_;

double rms(const MatrixXfR& a, const MatrixXfR& b) {
  return std::sqrt((a - b).cast<double>().squaredNorm() / static_cast<double>(a.size()));
}

/// RMSE of a decode against the training frames, and of no motion (the rest repeated).
std::pair<double, double> decode_error(const std::string& decoded, const std::string& frames, const Mesh& head) {
  const Animation a = read_pc2(decoded, &head.V), f = read_pc2(frames, &head.V);
  MatrixXfR rest(f.frames.rows(), f.frames.cols());
  for (Eigen::Index k = 0; k < rest.rows(); ++k)
    for (int v = 0; v < head.num_vertices(); ++v) rest.block(k, 3 * v, 1, 3) = head.V.row(v).cast<float>();
  return {rms(a.frames, f.frames), rms(rest, f.frames)};
}

}  // namespace

TEST_F(DemoCommands, PartitionAndCoarsenToEveryLowerLevel) {
  CliRun r = run_cli(fmt::format("partition {} --points {} -o {} --png {}", d("head.obj"), d("points_loe3.json"), out("p3.json"),
                                 out("p3.png")));
  ASSERT_EQ(r.code, 0) << r.out;
  const RegionLabels l3 = read_labels_json(out("p3.json"));
  EXPECT_EQ(l3.num_regions(), 122);
  EXPECT_TRUE(fs::exists(out("p3.png")));
  const Mesh head = read_obj(d("head.obj"));
  check_labels(l3, head, out("p3.json"));
  for (int coarse : {1, 2}) {
    SCOPED_TRACE(coarse);
    r = run_cli(
        fmt::format("partition {} --points {} --coarsen {} -o {}", d("head.obj"), d("points_loe3.json"), coarse, out("c.json")));
    ASSERT_EQ(r.code, 0) << r.out;
    const RegionLabels c = read_labels_json(out("c.json"));
    EXPECT_EQ(c.loe, coarse);
    EXPECT_EQ(c.num_regions(), coarse == 1 ? 43 : 70);
    // Every fine region lies inside the coarse region that is its catalog ancestor at that level.
    for (int v = 0; v < head.num_vertices(); ++v) {
      if (l3.labels[v] < 0) {
        EXPECT_LT(c.labels[v], 0);
        continue;
      }
      const Region* fine = find_region(3, l3.region_names[static_cast<size_t>(l3.labels[v])]);
      ASSERT_NE(fine, nullptr);
      ASSERT_GE(c.labels[v], 0);
      const Region* coarse_region = find_region(coarse, c.region_names[static_cast<size_t>(c.labels[v])]);
      ASSERT_NE(coarse_region, nullptr);
      EXPECT_EQ(coarse_region->name, ancestor_at(*fine, coarse).name) << v;
    }
    for (size_t k = 0; k < c.feature_vertices.size(); ++k) {
      ASSERT_GE(c.feature_vertices[k], 0);
      EXPECT_EQ(c.labels[c.feature_vertices[k]], static_cast<int>(k));
    }
  }
  r = run_cli(fmt::format("partition {} --points {} --coarsen 3 -o {}", d("head.obj"), d("points_loe3.json"), out("x.json")));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("lower level"), std::string::npos) << r.out;
}

// `--basis` reaches clustered PCA: one vector per region and four cluster the head's motion
// differently, and four recover it better.
TEST_F(DemoCommands, ClusteredPcaFollowsTheBasisSizeAsked) {
  std::map<int, RegionLabels> labels;
  std::map<int, double> recovery;
  for (int k : {1, 4}) {
    const std::string file = out(fmt::format("cpca{}.json", k));
    const CliRun r = run_cli(fmt::format("partition {} --points {} --anim {} --method cpca --basis {} -o {}", d("head.obj"),
                                         d("points_loe3.json"), d("expressions"), k, file));
    ASSERT_EQ(r.code, 0) << r.out;
    labels[k] = read_labels_json(file);
    const auto at = r.out.find("PCA recovery RMSE with ");
    ASSERT_NE(at, std::string::npos) << r.out;
    int n = 0;
    double e = 0;
    ASSERT_EQ(std::sscanf(r.out.c_str() + at, "PCA recovery RMSE with %d vectors per region %lf", &n, &e), 2) << r.out;
    EXPECT_EQ(n, k);
    recovery[k] = e;
  }
  int differ = 0;
  for (Eigen::Index v = 0; v < labels[1].labels.size(); ++v) differ += labels[1].labels[v] != labels[4].labels[v];
  EXPECT_GT(differ, labels[1].labels.size() / 100) << differ << " vertices differ";
  EXPECT_LT(recovery[4], recovery[1]);
}

TEST_F(DemoCommands, LandmarksCheckPlaceAndTransfer) {
  CliRun r = run_cli(fmt::format("landmarks check {} {}", d("head.obj"), d("points_loe3.json")));
  EXPECT_EQ(r.code, 0) << r.out;
  // A point moved to a vertex of another region is an error.
  FeaturePoints p = read_points_json(d("points_loe3.json"));
  p.vertices[0] = p.vertices[1];
  write_points_json(out("bad_points.json"), p);
  r = run_cli(fmt::format("landmarks check {} {}", d("head.obj"), out("bad_points.json")));
  EXPECT_NE(r.code, 0) << r.out;
  r = run_cli(fmt::format("landmarks place procedural-head --preset procedural-head --loe 2 -o {}", out("placed.json")));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(read_points_json(out("placed.json")).size(), 70);
  // Onto the same face moved and scaled: every point lands on its own vertex.
  Mesh moved = read_obj(d("head.obj"));
  moved.V = (moved.V * 1.5).rowwise() + Eigen::RowVector3d(3, -2, 1);
  write_obj(out("moved.obj"), moved);
  r = run_cli(fmt::format("landmarks transfer --from {} --points {} --to {} -o {}", d("head.obj"), d("points_loe3.json"),
                          out("moved.obj"), out("moved_points.json")));
  ASSERT_EQ(r.code, 0) << r.out;
  const FeaturePoints src = read_points_json(d("points_loe3.json")), dst = read_points_json(out("moved_points.json"));
  ASSERT_EQ(dst.size(), src.size());
  EXPECT_EQ(dst.names, src.names);
  // Each point lands where the same vertex went: on the very vertex or a neighbour of it.
  const double diag = bounding_box(moved.V).diagonal();
  std::vector<double> miss;
  for (int i = 0; i < src.size(); ++i) {
    const Eigen::RowVector3d want = moved.V.row(src.vertices[static_cast<size_t>(i)]);
    miss.push_back((dst.positions.row(i) - want).norm() / diag);
  }
  std::sort(miss.begin(), miss.end());
  EXPECT_LT(miss[miss.size() / 2], 1e-3) << r.out;
  EXPECT_LT(miss.back(), 2e-2) << r.out;
}

TEST_F(DemoCommands, EncodeEveryModelKindAndDecodeToAnObjFolder) {
  const Mesh head = read_obj(d("head.obj"));
  for (const char* kind : {"--variant paper", "--region-weights matrices", ""}) {
    SCOPED_TRACE(kind);
    CliRun r = run_cli(fmt::format("encode --mesh {} --anim {} --labels {} --points {} {} -o {}", d("head.obj"),
                                   d("animation.pc2"), d("labels_loe3.json"), d("points_loe3.json"), kind, out("m.hfm")));
    ASSERT_EQ(r.code, 0) << r.out;
    r = run_cli(fmt::format("tracks {} --from-frames {} -o {}", out("m.hfm"), d("animation.pc2"), out("t.csv")));
    ASSERT_EQ(r.code, 0) << r.out;
    r = run_cli(fmt::format("decode {} --tracks {} -o {}", out("m.hfm"), out("t.csv"), out("a.pc2")));
    ASSERT_EQ(r.code, 0) << r.out;
    // Against the frames themselves: most of the motion is explained.
    const auto [err, still] = decode_error(out("a.pc2"), d("animation.pc2"), head);
    EXPECT_LT(err, 0.5 * still) << "decode RMSE " << err << ", no motion " << still;
    const FaceModel m = read_model(out("m.hfm"));
    const bool matrices =
        std::string(kind).find("matrices") != std::string::npos || std::string(kind).find("paper") != std::string::npos;
    for (const RegionBlock& b : m.blocks) EXPECT_EQ(b.isotropic, !matrices);
  }
  // The same decode as a folder of OBJ frames over the head's polygons.
  CliRun r = run_cli(fmt::format("decode {} --tracks {} -o {}", out("m.hfm"), out("t.csv"), out("frames")));
  ASSERT_EQ(r.code, 0) << r.out;
  const Animation a = read_pc2(out("a.pc2"), &head.V);
  int objs = 0;
  for (const auto& e : fs::directory_iterator(out("frames"))) objs += e.path().extension() == ".obj";
  EXPECT_EQ(objs, a.num_frames());
  const Mesh f7 = read_obj(out("frames") + "/frame_0007.obj");
  EXPECT_EQ(f7.poly_vertices, head.poly_vertices);
  for (int v = 0; v < head.num_vertices(); ++v)
    for (int c = 0; c < 3; ++c) ASSERT_EQ(static_cast<float>(f7.V(v, c)), a.frames(7, 3 * v + c)) << v;
}

TEST_F(DemoCommands, ExportX3dOfAModelWithTracksPlaysTheDecode) {
  CliRun r = run_cli(fmt::format("export-x3d --mesh {} --labels {} --points {} --model {} --tracks {} -o {}", d("head.obj"),
                                 d("labels_loe3.json"), d("points_loe3.json"), d("model_loe3.hfm"), d("tracks_loe3.csv"),
                                 out("model.x3d")));
  ASSERT_EQ(r.code, 0) << r.out;
  const X3dImport x = import_x3d(out("model.x3d"));
  const FaceModel m = read_model(d("model_loe3.hfm"));
  EXPECT_EQ(x.expressions.num_shapes(), 3 * m.num_features() + static_cast<int>(m.correction.modes.size()));
  EXPECT_FALSE(m.correction.modes.empty());  // the demo model carries the in-span correction
  ASSERT_TRUE(x.curves.has_value());
  // The displacers at the curves' weights are the decode of the tracks.
  r = run_cli(fmt::format("decode {} --tracks {} -o {}", d("model_loe3.hfm"), d("tracks_loe3.csv"), out("ref.pc2")));
  ASSERT_EQ(r.code, 0) << r.out;
  const Mesh head = read_obj(d("head.obj"));
  const Animation ref = read_pc2(out("ref.pc2"), &head.V);
  const Animation played = evaluate_blendshapes(x.expressions, *x.curves);
  ASSERT_EQ(played.num_frames(), ref.num_frames());
  const double diag = bounding_box(head.V).diagonal();
  EXPECT_LT((played.frames - ref.frames).cwiseAbs().maxCoeff(), 1e-4 * diag);
}

TEST_F(DemoCommands, PointsWithRegionsTheMeshLacksGoThroughEveryCommand) {
  // The head's LOE 3 points without teeth, tongue and mouth lining (a face mask, a scanned face).
  nlohmann::json p = nlohmann::json::parse(read_file_bytes(d("points_loe3.json")));
  nlohmann::json kept = nlohmann::json::array();
  int dropped = 0;
  for (const auto& q : p["points"]) {
    const std::string name = q["region"];
    const bool absent = name.find("teeth") != std::string::npos || name.find("ongue") != std::string::npos ||
                        name.find("mucosa") != std::string::npos;
    if (absent) ++dropped;
    else kept.push_back(q);
  }
  ASSERT_GT(dropped, 10);
  p["points"] = kept;
  write_text(out("absent.json"), p.dump(1));
  CliRun r = run_cli(fmt::format("landmarks check {} {}", d("head.obj"), out("absent.json")));
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("has no point (left out)"), std::string::npos) << r.out;
  r = run_cli(fmt::format("partition {} --points {} -o {}", d("head.obj"), out("absent.json"), out("absent_labels.json")));
  ASSERT_EQ(r.code, 0) << r.out;
  const RegionLabels labels = read_labels_json(out("absent_labels.json"));
  EXPECT_EQ(labels.region_names.size(), kept.size());
  r = run_cli(fmt::format("encode --mesh {} --anim {} --labels {} --points {} -o {}", d("head.obj"), d("expressions"),
                          out("absent_labels.json"), out("absent.json"), out("absent.hfm")));
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli(fmt::format("tracks {} --from-frames {} -o {}", out("absent.hfm"), d("animation.pc2"), out("absent.csv")));
  ASSERT_EQ(r.code, 0) << r.out;
  r = run_cli(fmt::format("decode {} --tracks {} -o {}", out("absent.hfm"), out("absent.csv"), out("absent.pc2")));
  ASSERT_EQ(r.code, 0) << r.out;
  const Mesh head = read_obj(d("head.obj"));
  const auto [err, still] = decode_error(out("absent.pc2"), d("animation.pc2"), head);
  EXPECT_LT(err, 0.5 * still) << "decode RMSE " << err << ", no motion " << still;
  r = run_cli(fmt::format("export-x3d --mesh {} --labels {} --points {} --model {} --tracks {} -o {}", d("head.obj"),
                          out("absent_labels.json"), out("absent.json"), out("absent.hfm"), out("absent.csv"),
                          out("absent.x3d")));
  ASSERT_EQ(r.code, 0) << r.out;
  const X3dImport x = import_x3d(out("absent.x3d"));
  EXPECT_EQ(x.sites.size(), kept.size());
  r = run_cli(fmt::format("eval --anim {} --points {} --split combos -o {}", d("expressions"), out("absent.json"),
                          out("absent_eval.json")));
  ASSERT_EQ(r.code, 0) << r.out;
}

// The demo's shapes onto the demo's head (its own points): the folder holds the target's neutral
// and one OBJ per source shape in its vertex order, and nearly reproduces the shapes; bad inputs
// are refused with the file named.
TEST_F(DemoCommands, RetargetWritesAFolderAndAGlbAndRefusesBadInput) {
  CliRun r = run_cli(fmt::format("retarget --from {} --to {} --points {} -o {}", d("expressions"), d("head.obj"),
                                 d("points_loe3.json"), out("rt")));
  ASSERT_EQ(r.code, 0) << r.out;
  ASSERT_TRUE(fs::exists(out("rt") + "/neutral.obj"));
  const Mesh head = read_obj(d("head.obj"));
  const Mesh neutral = read_obj(out("rt") + "/neutral.obj");
  EXPECT_EQ(neutral.num_vertices(), head.num_vertices());
  int shapes = 0;
  for (const auto& e : fs::directory_iterator(d("expressions")))
    if (e.path().extension() == ".obj" && e.path().filename().string().find("eutral") == std::string::npos) {
      ++shapes;
      EXPECT_TRUE(fs::exists(out("rt") + "/" + e.path().filename().string())) << e.path();
    }
  ASSERT_GT(shapes, 5);
  // Onto itself the surface method returns each shape (smoothed a little): jawOpen within 10%.
  const Mesh own = read_obj(d("expressions") + "/jawOpen.obj"), carried = read_obj(out("rt") + "/jawOpen.obj");
  const double motion = (own.V - head.V).norm(), error = (carried.V - own.V).norm();
  EXPECT_LT(error, 0.1 * motion) << error << " of " << motion;

  r = run_cli(fmt::format("retarget --from {} --to {} --points {} -o {}", d("expressions"), d("head.obj"), d("points_loe3.json"),
                          out("rt.glb")));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_GT(fs::file_size(out("rt.glb")), 1000u);

  r = run_cli(fmt::format("retarget --from {} --to {} -o {}", d("head.obj"), d("head.obj"), out("none")));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("no expression shapes"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out("none")));
  r = run_cli(fmt::format("retarget --from {} --to {} -o {}", d("expressions"), out("absent.obj"), out("none")));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("absent.obj"), std::string::npos) << r.out;
  r = run_cli(fmt::format("retarget --from {} --to {} --method warp -o {}", d("expressions"), d("head.obj"), out("none")));
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.out.find("surface, deformation-transfer"), std::string::npos) << r.out;

  r = run_cli(fmt::format("retarget-eval --from {} --to {} -o {}", d("expressions"), d("expressions"), out("rte")));
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_TRUE(fs::exists(out("rte") + "/retarget.md"));
  const nlohmann::json j = nlohmann::json::parse(std::ifstream(out("rte") + "/retarget.json"));
  EXPECT_GT(j.dump().size(), 100u);
}

TEST_F(DemoCommands, InfoAndConvertOnGltf) {
  write_text(out("quad.gltf"), fuzz::sample_gltf());
  write_text(out("quad.glb"), fuzz::sample_glb());
  for (const char* f : {"quad.gltf", "quad.glb"}) {
    SCOPED_TRACE(f);
    CliRun r = run_cli("info " + out(f));
    ASSERT_EQ(r.code, 0) << r.out;
    EXPECT_NE(r.out.find("vertices:   4"), std::string::npos) << r.out;
    r = run_cli(fmt::format("convert {} {}", out(f), out("quad.obj")));
    ASSERT_EQ(r.code, 0) << r.out;
    const Mesh m = read_obj(out("quad.obj"));
    EXPECT_EQ(m.num_vertices(), 4);
    EXPECT_EQ(m.num_triangles(), 2);
    EXPECT_EQ(m.V(3, 2), 0.25);
    r = run_cli(fmt::format("convert {} {}", out(f), out("quad.pc2")));
    ASSERT_EQ(r.code, 0) << r.out;
    const Animation a = read_pc2(out("quad.pc2"));
    ASSERT_EQ(a.num_frames(), 3);  // the weights animation's keys
    // key 1: jawOpen 1 moves vertex 2 up by 1 and vertex 3 by +0.5 x; smile 0.5 moves vertex 1 by -0.5 x
    EXPECT_FLOAT_EQ(a.frames(1, 3 * 2 + 2), 1.0f);
    EXPECT_FLOAT_EQ(a.frames(1, 3 * 1 + 0), 0.5f);
  }
}

// The codec on real data, in the same run as the eval's baselines: ICT-FaceKit and the Jin action
// units, at the levels docs/eval.md documents. Unseen combinations of the trained shapes: the
// in-span correction keeps the codec at or below global ridge. Shapes left out of training
// (leave-out:mouth, LOE 3): below half of RBF, the best baseline there. Each bar fails when the
// decoder skips its correction (scripts/mutants.txt, decode-no-correction).
TEST(RealData, EvalOnIctFaceKitAndJin) {
  HANIMFACE_SKIP_WHEN_SANITIZED("three evaluations on real data take many minutes there");
  HANIMFACE_REQUIRE_DATA("ict-facekit/FaceXModel");
  TempDir dir;
  const fs::path landmarks = fs::path(HANIMFACE_SOURCE_DIR) / "data" / "landmarks";
  const auto eval = [&](const std::string& anim, const std::string& points, const std::string& split, const std::string& name) {
    const CliRun r = run_cli(fmt::format("eval --anim {} --points {} --split {} -o {}", anim, (landmarks / points).string(),
                                         split, (dir / name).string()));
    EXPECT_EQ(r.code, 0) << r.out;
    std::ifstream in(dir / name);
    const nlohmann::json j = nlohmann::json::parse(in);
    std::map<std::string, double> moving;
    for (const auto& row : j["rows"]) {
      EXPECT_FALSE(row.contains("failure")) << row.dump();
      if (row.contains("moving_rmse")) moving[row["method"].get<std::string>()] = row["moving_rmse"].get<double>();
    }
    for (const char* row : {"no motion", "ridge", "rbf-biharmonic", "region codec (paper)", "region codec (improved)",
                            "region codec (improved, 3x3)"})
      EXPECT_TRUE(moving.count(row)) << name << ": row missing: " << row;
    return moving;
  };
  const std::string improved = "region codec (improved)";
  const std::string improved3 = "region codec (improved, 3x3)";  // its decode has the other layout
  auto ict = eval(data_path.string(), "ict-facekit-loe1.json", "combos", "ict.json");
  // Measured with this command (Release): no motion 0.389 cm, ridge 0.00669, RBF 0.197, paper 0.164,
  // improved 0.00385, its 3x3 variant 0.00359.
  EXPECT_LE(ict[improved], ict["ridge"]);
  EXPECT_LE(ict[improved3], ict["ridge"]);
  EXPECT_LT(ict["region codec (paper)"], ict["no motion"]);
  ict = eval(data_path.string(), "ict-facekit-loe3.json", "leave-out:mouth", "ict-leave-out.json");
  // Measured: no motion 0.477, ridge 0.439, RBF 0.209, paper 0.140, improved 0.0954 (0.456x RBF).
  EXPECT_LT(ict[improved], 0.48 * std::min(ict["ridge"], ict["rbf-biharmonic"]));
  EXPECT_LT(ict["region codec (paper)"], ict["rbf-biharmonic"]);
  const fs::path jin = test::shared_data() / "web3d-jin-loe1";
  if (!fs::exists(jin)) GTEST_SKIP() << "real data not found: web3d-jin-loe1";
  auto j = eval(jin.string(), "jin-loe1.json", "combos", "jin.json");
  // Measured: no motion 0.280, ridge 0.02849, improved 0.02858 (ridge is exact on Jin's linear
  // action units up to its regularisation; the codec matches it).
  EXPECT_LE(j[improved], 1.01 * j["ridge"]);
  EXPECT_LT(j[improved], 0.5 * j["no motion"]);
}
