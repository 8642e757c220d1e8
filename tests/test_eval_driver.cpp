#include "hanimface/eval/evaluate.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/partition/partition.hpp"
#include "hanimface/procedural/head.hpp"

#include "test_support.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <fstream>

using namespace hanimface;

namespace {

/// A small procedural head with its anthropometric landmarks as feature points and an expansion
/// partition: enough for every baseline, fast under the sanitizers.
struct SmallHead {
  ProceduralHead head;
  std::vector<int> features;
  std::vector<std::string> names;
  Eigen::VectorXi labels;
  SmallHead() {
    HeadOptions o;
    o.resolution = 32;
    head = make_procedural_head(o);
    for (const auto& [name, v] : head.landmarks) {
      if (std::find(features.begin(), features.end(), v) != features.end()) continue;
      features.push_back(v);
      names.push_back(name);
    }
    PartitionOptions po;
    po.progress = false;
    labels = partition_mesh(head.shapes.neutral, features, nullptr, po).labels;
  }
  EvalInput input() const {
    return EvalInput{head.shapes.neutral, features, names, labels, static_cast<int>(features.size()), 0, {}};
  }
};

const SmallHead& small_head() {
  static const SmallHead h;
  return h;
}

/// Feature-driven but reads every vertex: must be caught by the NaN mask.
class Cheat final : public EvalMethod {
 public:
  std::string name() const override { return "cheat"; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput&, const MatrixXfR&) override {}
  MatrixXfR reconstruct(const MatrixXfR& test) override { return test; }
  std::size_t model_bytes() const override { return 0; }
  double stream_bytes_per_frame() const override { return 0; }
};

/// A row that fails to fit.
class Broken final : public EvalMethod {
 public:
  std::string name() const override { return "broken"; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput&, const MatrixXfR&) override { throw Error("broken on purpose"); }
  MatrixXfR reconstruct(const MatrixXfR& test) override { return test; }
  std::size_t model_bytes() const override { return 0; }
  double stream_bytes_per_frame() const override { return 0; }
};

/// A feature-driven row of a known size, to take a budget from.
class Sized final : public EvalMethod {
 public:
  std::string name() const override { return "sized"; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput& in, const MatrixXfR&) override { rest_ = in.mesh.V; }
  MatrixXfR reconstruct(const MatrixXfR& test) override {
    MatrixXfR out(test.rows(), test.cols());
    for (Eigen::Index f = 0; f < test.rows(); ++f)
      for (Eigen::Index v = 0; v < rest_.rows(); ++v)
        for (int d = 0; d < 3; ++d) out(f, 3 * v + d) = static_cast<float>(rest_(v, d));
    return out;
  }
  std::size_t model_bytes() const override { return 4'000'000; }
  double stream_bytes_per_frame() const override { return 1000; }

 private:
  Eigen::MatrixXd rest_;
};

const MethodResult& row(const EvalReport& r, const std::string& name) {
  for (const auto& m : r.rows)
    if (m.name == name) return m;
  throw std::runtime_error("no row " + name);
}

}  // namespace

TEST(EvalDriver, BaselinesOnUnseenCombinations) {
  const SmallHead& h = small_head();
  ComboOptions co;
  co.test_frames = 12;
  co.train_mixes = 30;
  const Split sp = combination_split(h.head.shapes, co);
  auto methods = baseline_methods();
  EvalOptions eo;
  eo.dataset = "small head";
  eo.split = sp.name;
  const EvalReport r = evaluate(h.input(), sp.train, sp.test, methods, eo);
  std::vector<std::string> names;
  for (const auto& m : r.rows) {
    names.push_back(m.name);
    EXPECT_TRUE(m.failure.empty()) << m.name << ": " << m.failure;
  }
  EXPECT_EQ(names, (std::vector<std::string>{"no motion", "ridge", "ridge+rbf-prior", "rbf-biharmonic", "surface-biharmonic",
                                             "raw float32", "pca", "cpca"}));
  EXPECT_EQ(row(r, "raw float32").error.rmse, 0.0);
  EXPECT_DOUBLE_EQ(row(r, "raw float32").size.total_bpvf, 96.0);

  // No motion: the error is the test frames' displacement itself.
  const MatrixXfR D = frame_displacements(sp.test, h.head.shapes.neutral.V);
  const double rms_disp = std::sqrt(D.cast<double>().squaredNorm() / (D.rows() * (D.cols() / 3)));
  EXPECT_NEAR(row(r, "no motion").error.rmse, rms_disp, 1e-6 * rms_disp);
  double den = 0;
  for (Eigen::Index f = 0; f < sp.test.rows(); ++f) {
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>> P(sp.test.row(f).data(), sp.test.cols() / 3, 3);
    den += (P.cast<double>().rowwise() - P.cast<double>().colwise().mean()).squaredNorm();
  }
  EXPECT_NEAR(row(r, "no motion").error.kg, 100 * D.cast<double>().norm() / std::sqrt(den), 1e-6);
  EXPECT_EQ(row(r, "no motion").size.total_bytes, 0.0);

  // The shapes are linear and all seen; the landmarks see some shapes only faintly, so the
  // regularised fit is good, not exact.
  EXPECT_LT(row(r, "ridge").error.rmse, 0.2 * row(r, "no motion").error.rmse);
  EXPECT_LT(row(r, "rbf-biharmonic").error.rmse, row(r, "no motion").error.rmse);
  // RBF interpolates at the feature vertices.
  for (int v : h.features) EXPECT_LT(row(r, "rbf-biharmonic").vertex_rms[v], 1e-4);
  // So does the surface interpolation (over the whole head it is no better than no motion: its
  // weights overshoot between close feature points; docs/eval.md).
  for (int v : h.features) EXPECT_LT(row(r, "surface-biharmonic").vertex_rms[v], 1e-4);
  // Compression rows at equal stream: 3 floats per feature point.
  EXPECT_LE(row(r, "pca").size.stream_bytes_per_frame, r.budget.stream_bytes_per_frame);
  EXPECT_LE(row(r, "cpca").size.stream_bytes_per_frame, r.budget.stream_bytes_per_frame);
  EXPECT_LT(row(r, "pca").error.rmse, 1e-3 * row(r, "no motion").error.rmse);  // 11 shapes, k >= rank
  EXPECT_GT(r.moving_vertices, 0);

  const nlohmann::json j = report_json(r);
  EXPECT_EQ(j["rows"].size(), 8u);
  EXPECT_EQ(j["rows"][0]["method"], "no motion");
  EXPECT_EQ(j["rows"][5]["regime"], "compression");
  EXPECT_EQ(j["rows"][1]["region_rmse"].size(), h.features.size());
  const std::string md = report_markdown(r);
  EXPECT_NE(md.find("| rbf-biharmonic | feature |"), std::string::npos) << md;
  EXPECT_NE(md.find("small head, split combos"), std::string::npos);
}

TEST(EvalDriver, FeatureRowsSeeOnlyTheFeatureVertices) {
  const SmallHead& h = small_head();
  ComboOptions co;
  co.test_frames = 3;
  co.train_mixes = 3;
  const Split sp = combination_split(h.head.shapes, co);
  std::vector<std::unique_ptr<EvalMethod>> methods;
  methods.push_back(std::make_unique<Cheat>());
  methods.push_back(std::make_unique<Broken>());
  const EvalReport r = evaluate(h.input(), sp.train, sp.test, methods);
  EXPECT_TRUE(std::isinf(row(r, "cheat").error.rmse));
  EXPECT_EQ(row(r, "broken").failure, "broken on purpose");
  EXPECT_EQ(report_json(r)["rows"][1]["failure"], "broken on purpose");
}

TEST(EvalDriver, CompressionRowsMeetTheBudgetOfARow) {
  const SmallHead& h = small_head();
  ComboOptions co;
  co.test_frames = 10;
  co.train_mixes = 20;
  const Split sp = leave_out_split(h.head.shapes, "mouth", co);
  std::vector<std::unique_ptr<EvalMethod>> methods;
  methods.push_back(std::make_unique<Sized>());
  BaselineOptions bo;
  bo.cpca_sattler = false;
  for (auto& m : baseline_methods(bo))
    if (!m->feature_driven()) methods.push_back(std::move(m));
  EvalOptions eo;
  eo.budget_like = "sized";
  const EvalReport r = evaluate(h.input(), sp.train, sp.test, methods, eo);
  EXPECT_DOUBLE_EQ(r.budget.total_bytes, 4'000'000 + 10 * 1000);
  for (const char* n : {"pca", "cpca"}) {
    ASSERT_TRUE(row(r, n).failure.empty()) << row(r, n).failure;
    EXPECT_LE(row(r, n).size.total_bytes, r.budget.total_bytes) << n;
    EXPECT_GT(row(r, n).size.stream_bytes_per_frame, 0) << n;
  }
  eo.budget_like = "nothing";
  EXPECT_THROW_MSG(evaluate(h.input(), sp.train, sp.test, methods, eo), Error, "no feature-driven row named 'nothing'", "sized");
}

TEST(EvalDriver, RejectsMismatchedFrames) {
  const SmallHead& h = small_head();
  auto methods = baseline_methods();
  const MatrixXfR bad = MatrixXfR::Zero(2, 9);
  EXPECT_THROW_MSG(evaluate(h.input(), bad, bad, methods), Error, "9 columns");
}

TEST(EvalDriver, HeatmapsAreWritten) {
  const SmallHead& h = small_head();
  ComboOptions co;
  co.test_frames = 4;
  co.train_mixes = 4;
  const Split sp = combination_split(h.head.shapes, co);
  std::vector<std::unique_ptr<EvalMethod>> methods;
  methods.push_back(std::move(baseline_methods().front()));
  const EvalReport r = evaluate(h.input(), sp.train, sp.test, methods);
  test::TempDir dir;
  const auto files = write_error_heatmaps(dir.path(), "x-", h.head.shapes.neutral, r, r.rows[0], h.labels);
  ASSERT_EQ(files.size(), 2u);
  for (const auto& f : files) EXPECT_GT(std::filesystem::file_size(f), 1000u) << f;
  EXPECT_EQ(files[0].filename(), "x-no-motion-regions.png");
}

TEST(EvalCli, LeaveMouthOutOnABlendshapeFolder) {
  const SmallHead& h = small_head();
  test::TempDir dir;
  write_blendshape_folder(dir / "shapes", h.head.shapes);
  FeaturePoints p;
  p.names = h.names;
  p.vertices = h.features;
  p.positions.resize(static_cast<Eigen::Index>(h.features.size()), 3);
  for (size_t i = 0; i < h.features.size(); ++i)
    p.positions.row(static_cast<Eigen::Index>(i)) = h.head.shapes.neutral.V.row(h.features[i]);
  write_points_json(dir / "points.json", p);
  const std::string base = fmt::format("eval --anim {} --points {} ", (dir / "shapes").string(), (dir / "points.json").string());
  const auto ok = test::run_cli(base + fmt::format("--split leave-out:mouth --test-frames 6 --train-mixes 10 --cpca-labels "
                                                   "-o {} --md {} --heatmap {} --heatmap-rows rbf-biharmonic",
                                                   (dir / "r.json").string(), (dir / "t.md").string(), (dir / "hm").string()));
  ASSERT_EQ(ok.code, 0) << ok.out;
  std::ifstream in(dir / "r.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["split"], "leave-out:mouth");
  ASSERT_EQ(j["rows"].size(), 11u);  // 8 baselines + the codec's three rows (paper, improved, improved with 3x3)
  EXPECT_EQ(j["test_frames"], 6);
  for (const auto& row : j["rows"]) EXPECT_FALSE(row.contains("failure")) << row.dump();
  EXPECT_TRUE(std::filesystem::exists(dir / "t.md"));
  EXPECT_TRUE(std::filesystem::exists(dir / "hm" / "shapes-leave-out-mouth-rbf-biharmonic-vertices.png")) << ok.out;

  const auto bad_split = test::run_cli(base + fmt::format("--split sideways -o {}", (dir / "x.json").string()));
  EXPECT_EQ(bad_split.code, 1);
  EXPECT_NE(bad_split.out.find("expected combos, leave-out:GROUP or temporal"), std::string::npos) << bad_split.out;
  const auto bad_group = test::run_cli(base + fmt::format("--split leave-out:ears -o {}", (dir / "x.json").string()));
  EXPECT_EQ(bad_group.code, 1);
  EXPECT_NE(bad_group.out.find("no shape of group 'ears'"), std::string::npos) << bad_group.out;
  EXPECT_FALSE(std::filesystem::exists(dir / "x.json"));
  const auto bad_rows = test::run_cli(base + fmt::format("--split combos --test-frames 2 --train-mixes 2 --cpca-labels -o {} "
                                                         "--heatmap {} --heatmap-rows nope",
                                                         (dir / "y.json").string(), (dir / "hm2").string()));
  EXPECT_FALSE(std::filesystem::exists(dir / "y.json"));
  EXPECT_EQ(bad_rows.code, 1);
  EXPECT_NE(bad_rows.out.find("no row named 'nope'"), std::string::npos) << bad_rows.out;
}

TEST(EvalCli, LabelsMustBeTheFeaturePoints) {
  const SmallHead& h = small_head();
  test::TempDir dir;
  write_blendshape_folder(dir / "shapes", h.head.shapes);
  FeaturePoints p;
  p.names = h.names;
  p.vertices = h.features;
  p.positions.resize(static_cast<Eigen::Index>(h.features.size()), 3);
  for (size_t i = 0; i < h.features.size(); ++i)
    p.positions.row(static_cast<Eigen::Index>(i)) = h.head.shapes.neutral.V.row(h.features[i]);
  write_points_json(dir / "points.json", p);
  write_labels_json(dir / "labels.json", h.head.shapes.neutral, h.labels, h.names, h.features, 0, "expand");
  std::vector<std::string> swapped = h.names;
  std::swap(swapped[0], swapped[1]);
  write_labels_json(dir / "swapped.json", h.head.shapes.neutral, h.labels, swapped, h.features, 0, "expand");
  const std::string base = fmt::format(
      "eval --anim {} --points {} --split combos --test-frames 3 --train-mixes 3 "
      "--cpca-labels -o {} --labels ",
      (dir / "shapes").string(), (dir / "points.json").string(), (dir / "r.json").string());
  const auto ok = test::run_cli(base + (dir / "labels.json").string());
  ASSERT_EQ(ok.code, 0) << ok.out;
  const auto bad = test::run_cli(base + (dir / "swapped.json").string());
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.out.find("region 0 is '" + swapped[0] + "'"), std::string::npos) << bad.out;
}

TEST(EvalCli, TemporalSplitOfAWeightedSequence) {
  const SmallHead& h = small_head();
  test::TempDir dir;
  write_blendshape_folder(dir / "shapes", h.head.shapes);
  write_weights_csv(dir / "w.csv", procedural_head_curves(h.head, 40));
  FeaturePoints p;
  p.names = h.names;
  p.vertices = h.features;
  p.positions.resize(static_cast<Eigen::Index>(h.features.size()), 3);
  for (size_t i = 0; i < h.features.size(); ++i)
    p.positions.row(static_cast<Eigen::Index>(i)) = h.head.shapes.neutral.V.row(h.features[i]);
  write_points_json(dir / "points.json", p);
  const auto r = test::run_cli(fmt::format(
      "eval --anim {} --weights {} --points {} --split temporal --train-fraction 0.75 "
      "--cpca-labels -o {}",
      (dir / "shapes").string(), (dir / "w.csv").string(), (dir / "points.json").string(), (dir / "r.json").string()));
  ASSERT_EQ(r.code, 0) << r.out;
  std::ifstream in(dir / "r.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["split"], "temporal");
  EXPECT_EQ(j["train_frames"], 30);
  EXPECT_EQ(j["test_frames"], 10);
}
