#include "hanimface/eval/metrics.hpp"

#include "test_support.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace hanimface;

namespace {

// Four vertices on the axes; frame 1 moves vertex 0 by (0.5, 0, 0); the approximation misses
// vertex 0 in frame 0 by (0.3, 0.4, 0), an error of exactly 0.5.
struct Case {
  Eigen::MatrixXd rest{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  MatrixXfR truth, approx;
  Case() {
    truth.resize(2, 12);
    for (int f = 0; f < 2; ++f)
      for (int v = 0; v < 4; ++v)
        for (int d = 0; d < 3; ++d) truth(f, 3 * v + d) = static_cast<float>(rest(v, d));
    truth(1, 0) += 0.5f;
    approx = truth;
    approx(0, 0) += 0.3f;
    approx(0, 1) += 0.4f;
  }
};

}  // namespace

TEST(EvalMetrics, ErrorsOfAKnownCase) {
  const Case c;
  const ErrorMetrics m = compare_frames(c.truth, c.approx, c.rest);
  EXPECT_NEAR(m.diagonal, std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(m.rmse, std::sqrt(0.25 / 8), 1e-7);
  EXPECT_NEAR(m.max_error, 0.5, 1e-7);
  EXPECT_NEAR(m.rmse_pct, 100 * std::sqrt(0.25 / 8) / std::sqrt(3.0), 1e-5);
  EXPECT_NEAR(m.max_pct, 100 * 0.5 / std::sqrt(3.0), 1e-5);
  EXPECT_EQ(m.moving_vertices, 1);
  EXPECT_NEAR(m.moving_threshold, 1e-4 * std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(m.moving_rmse, std::sqrt(0.25 / 2), 1e-7);
  EXPECT_NEAR(m.moving_max, 0.5, 1e-7);
  // ||A - E(A)||_F^2: frame 0 (the rest) 3 - 4 |(1/4,1/4,1/4)|^2 = 2.25; frame 1 3.25 - 4 |(3/8,1/4,1/4)|^2 = 2.1875.
  EXPECT_NEAR(m.kg, 100 * std::sqrt(0.25 / 4.4375), 1e-5);
  EXPECT_NEAR(kg_error(c.truth, c.approx), m.kg, 1e-12);
}

TEST(EvalMetrics, ExactApproximationHasNoError) {
  const Case c;
  const ErrorMetrics m = compare_frames(c.truth, c.truth, c.rest);
  EXPECT_EQ(m.rmse, 0.0);
  EXPECT_EQ(m.max_error, 0.0);
  EXPECT_EQ(m.kg, 0.0);
}

TEST(EvalMetrics, MovingThresholdIsRelativeToTheDiagonal) {
  const Case c;
  MetricsOptions o;
  o.moving_threshold = 0.5 / std::sqrt(3.0) * 1.01;  // just above vertex 0's motion
  EXPECT_EQ(compare_frames(c.truth, c.approx, c.rest, o).moving_vertices, 0);
  o.moving_threshold = 0.5 / std::sqrt(3.0) * 0.99;
  EXPECT_EQ(compare_frames(c.truth, c.approx, c.rest, o).moving_vertices, 1);
}

TEST(EvalMetrics, NonFiniteApproximationGivesInfiniteError) {
  Case c;
  c.approx(1, 5) = std::nanf("");
  const ErrorMetrics m = compare_frames(c.truth, c.approx, c.rest);
  EXPECT_TRUE(std::isinf(m.rmse));
  EXPECT_TRUE(std::isinf(m.kg));
}

TEST(EvalMetrics, PerVertexAndPerRegion) {
  const Case c;
  const Eigen::VectorXd rms = vertex_rms_error(c.truth, c.approx);
  ASSERT_EQ(rms.size(), 4);
  EXPECT_NEAR(rms[0], std::sqrt(0.25 / 2), 1e-7);
  EXPECT_EQ(rms[1], 0.0);
  const Eigen::VectorXi labels{{0, 0, 1, -1}};
  const Eigen::VectorXd r = region_rmse(c.truth, c.approx, labels, 3);
  ASSERT_EQ(r.size(), 3);
  EXPECT_NEAR(r[0], std::sqrt(0.25 / 4), 1e-7);  // 2 vertices x 2 frames, one error of 0.5
  EXPECT_EQ(r[1], 0.0);
  EXPECT_EQ(r[2], 0.0);  // empty region
  EXPECT_THROW_MSG(region_rmse(c.truth, c.approx, Eigen::VectorXi{{0, 0, 3, -1}}, 3), Error, "label 3", "vertex 2");
  EXPECT_THROW_MSG(region_rmse(c.truth, c.approx, Eigen::VectorXi{{0, 0}}, 3), Error, "2 labels", "4 vertices");
}

TEST(EvalMetrics, MismatchedShapesAreErrors) {
  const Case c;
  const MatrixXfR short_approx = c.approx.topRows(1);
  EXPECT_THROW_MSG(compare_frames(c.truth, short_approx, c.rest), Error, "2 by 12", "1 by 12");
  EXPECT_THROW_MSG(compare_frames(c.truth, c.approx, c.rest.topRows(3)), Error, "rest is 3 by 3");
}

TEST(EvalMetrics, Sizes) {
  // Raw float32 frames: 12 bytes per vertex per frame = 96 bits.
  const SizeMetrics raw = size_metrics(0, 12.0 * 100, 100, 7);
  EXPECT_DOUBLE_EQ(raw.stream_bpvf, 96.0);
  EXPECT_DOUBLE_EQ(raw.total_bpvf, 96.0);
  const SizeMetrics s = size_metrics(1000, 40, 10, 5);
  EXPECT_DOUBLE_EQ(s.total_bytes, 1200);
  EXPECT_DOUBLE_EQ(s.stream_bpvf, 32);
  EXPECT_DOUBLE_EQ(s.total_bpvf, 8.0 * 1200 / 50);
  EXPECT_THROW_MSG(size_metrics(1, 1, 0, 5), Error, "0 vertices");
  EXPECT_THROW_MSG(size_metrics(-1, 1, 3, 5), Error, "negative");
}
