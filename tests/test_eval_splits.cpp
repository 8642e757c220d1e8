#include "hanimface/eval/splits.hpp"

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <random>

using namespace hanimface;

namespace {

BlendshapeSet small_set(const std::vector<std::string>& names) {
  BlendshapeSet s;
  s.neutral.V = Eigen::MatrixXd{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  s.names = names;
  s.deltas = MatrixXfR::Zero(static_cast<int>(names.size()), 9);
  for (int i = 0; i < static_cast<int>(names.size()); ++i) s.deltas(i, i % 9) = float(i + 1);
  return s;
}

void expect_frames_blend(const BlendshapeSet& s, const MatrixXfR& W, const MatrixXfR& frames) {
  ASSERT_EQ(frames.rows(), W.rows());
  for (Eigen::Index f = 0; f < W.rows(); ++f)
    for (int v = 0; v < 3; ++v)
      for (int d = 0; d < 3; ++d) {
        const float expected = static_cast<float>(s.neutral.V(v, d)) + (W.row(f) * s.deltas.col(3 * v + d))(0, 0);
        EXPECT_NEAR(frames(f, 3 * v + d), expected, 1e-5);
      }
}

}  // namespace

TEST(EvalSplits, ExpressionGroups) {
  for (const char* n : {"jawOpen", "mouthSmile_L", "mouthPucker", "mouthRollLower", "jawLeft", "JawDrop", "LipCornerPuller",
                        "ChinRaiser", "Dimpler", "LipsPart", "LowerLipDepressor", "mouthDimple_R"})
    EXPECT_EQ(expression_group(n), "mouth") << n;
  for (const char* n : {"browInnerUp", "browRaise_L", "browDown_R", "InnerBrowRaiser", "BrowLowerer"})
    EXPECT_EQ(expression_group(n), "brow") << n;
  for (const char* n : {"eyeBlink_L", "eyeLookUp_R", "eyeSquint_L", "EyesClosed", "LidDroop", "Slit", "Wink", "Squint",
                        "UpperLidRaiser", "Blink"})
    EXPECT_EQ(expression_group(n), "eye") << n;
  for (const char* n : {"cheekPuff_L", "cheekSquint_R", "CheekRaiser", "NasolabialDeepener"})
    EXPECT_EQ(expression_group(n), "cheek") << n;
  for (const char* n : {"noseSneer_L", "NoseWrinkler"}) EXPECT_EQ(expression_group(n), "nose") << n;
  EXPECT_EQ(expression_group("PupilDilate_L"), "other");
}

TEST(EvalSplits, CombinationsAreSeededSparseMixes) {
  const BlendshapeSet s = small_set({"a", "b", "c", "d", "e", "f"});
  ComboOptions o;
  o.test_frames = 30;
  o.train_mixes = 20;
  const Split sp = combination_split(s, o);
  EXPECT_EQ(sp.name, "combos");
  ASSERT_EQ(sp.train.rows(), 26);
  ASSERT_EQ(sp.test.rows(), 30);
  EXPECT_TRUE(sp.train_weights.topRows(6).isIdentity());
  expect_frames_blend(s, sp.train_weights, sp.train);
  expect_frames_blend(s, sp.test_weights, sp.test);
  for (Eigen::Index f = 0; f < sp.test_weights.rows(); ++f) {
    const auto active = (sp.test_weights.row(f).array() != 0).count();
    EXPECT_GE(active, 2);
    EXPECT_LE(active, 4);
    EXPECT_GE(sp.test_weights.row(f).maxCoeff(), 0.2f);
    EXPECT_LE(sp.test_weights.row(f).maxCoeff(), 1.0f);
  }
  EXPECT_EQ(combination_split(s, o).test_weights, sp.test_weights);
  o.seed = 2;
  EXPECT_NE(combination_split(s, o).test_weights, sp.test_weights);
  EXPECT_THROW_MSG(combination_split(small_set({}), o), Error, "no shapes");
  o.test_frames = 0;
  EXPECT_THROW_MSG(combination_split(s, o), Error, "0 test frames", "at least 1 test frame");
  o.test_frames = 5;
  o.min_active = 3;
  o.max_active = 2;
  EXPECT_THROW_MSG(leave_out_split(s, "other", o), Error, "3..2 active shapes");
}

TEST(EvalSplits, LeaveOutTrainsWithoutTheGroup) {
  const BlendshapeSet s = small_set({"jawOpen", "mouthSmile_L", "browRaise_L", "eyeBlink_L", "cheekPuff_L"});
  const Split sp = leave_out_split(s, "mouth");
  EXPECT_EQ(sp.name, "leave-out:mouth");
  EXPECT_EQ(sp.train_weights.col(0).cwiseAbs().sum(), 0.0f);
  EXPECT_EQ(sp.train_weights.col(1).cwiseAbs().sum(), 0.0f);
  EXPECT_EQ(sp.test_weights.rightCols(3).cwiseAbs().sum(), 0.0f);
  for (Eigen::Index f = 0; f < sp.test_weights.rows(); ++f) EXPECT_GE((sp.test_weights.row(f).array() != 0).count(), 1);
  expect_frames_blend(s, sp.test_weights, sp.test);
  EXPECT_THROW_MSG(leave_out_split(s, "nose"), Error, "no shape of group 'nose'", "brow, cheek, eye, mouth");
  EXPECT_THROW_MSG(leave_out_split(small_set({"jawOpen"}), "mouth"), Error, "none is left to train on");
}

TEST(EvalSplits, Temporal) {
  Animation a;
  a.rest = Eigen::MatrixXd::Zero(2, 3);
  a.frames = MatrixXfR::Zero(10, 6);
  for (int f = 0; f < 10; ++f) a.frames(f, 0) = float(f);
  const Split sp = temporal_split(a, 0.7);
  ASSERT_EQ(sp.train.rows(), 7);
  ASSERT_EQ(sp.test.rows(), 3);
  EXPECT_EQ(sp.test(0, 0), 7.0f);
  EXPECT_THROW_MSG(temporal_split(a, 1.0), Error, "empty part");
}

TEST(EvalSplits, JinActionUnits) {
  HANIMFACE_REQUIRE_DATA("web3d-jin-loe1/JinJawDrop.x3d");
  const JinExpressions jin = load_jin_expressions(data_path.parent_path());
  EXPECT_EQ(jin.set.neutral.num_vertices(), 2667);
  EXPECT_EQ(jin.labels.size(), 2667);
  EXPECT_EQ(jin.set.num_shapes() + static_cast<int>(jin.skipped.size()), 30);
  // JinLipCornerPuller's mesh differs from the others' in 53 vertices (moved by 0.4-0.9): it
  // cannot share their neutral.
  ASSERT_EQ(jin.skipped.size(), 1u);
  EXPECT_NE(jin.skipped[0].find("JinLipCornerPuller.x3d: 53 of"), std::string::npos) << jin.skipped[0];
  EXPECT_EQ(jin.set.num_shapes(), 29);
  EXPECT_GE(jin.set.find("JawDrop"), 0);
  EXPECT_GE(jin.set.find("CheekPuffer"), 0);
  int mouth = 0;
  for (const auto& n : jin.set.names) mouth += expression_group(n) == "mouth";
  EXPECT_GE(mouth, 10);
  // JawDrop moves the 18 displaced vertices of docs/jin-import.md.
  const int jaw = jin.set.find("JawDrop");
  int moved = 0;
  for (int v = 0; v < 2667; ++v) moved += jin.set.deltas.row(jaw).segment(3 * v, 3).norm() > 0;
  EXPECT_EQ(moved, 18);
  const Split sp = leave_out_split(jin.set, "mouth");
  EXPECT_GT(sp.train.rows(), 0);
}
