#include "hanimface/io/file.hpp"
#include "hanimface/io/pc2.hpp"
#include "test_support.hpp"

#include <cstring>

using namespace hanimface;
using hanimface::test::TempDir;

namespace {
Animation small_animation() {
  Animation a;
  a.rest = Eigen::MatrixXd::Random(5, 3);
  a.frames = MatrixXfR::Random(4, 15);
  a.start_frame = 10;
  a.frame_step = 0.5;
  return a;
}
}  // namespace

TEST(Pc2, WriteReadIsExact) {
  TempDir dir;
  const Animation a = small_animation();
  write_pc2(dir / "a.pc2", a);
  EXPECT_EQ(std::filesystem::file_size(dir / "a.pc2"), 32u + 4u * 15u * 4u);
  const Animation r = read_pc2(dir / "a.pc2", &a.rest);
  EXPECT_EQ(r.frames, a.frames);
  EXPECT_EQ(r.rest, a.rest);
  EXPECT_EQ(r.start_frame, 10.0);
  EXPECT_EQ(r.frame_step, 0.5);
  // Without a mesh the first sample is the rest pose.
  const Animation s = read_pc2(dir / "a.pc2");
  EXPECT_EQ(s.rest, a.frame(0).cast<double>());
}

TEST(Pc2, HeaderLayoutIsTheBlenderOne) {
  TempDir dir;
  write_pc2(dir / "a.pc2", small_animation());
  const std::string b = read_file_bytes(dir / "a.pc2");
  EXPECT_EQ(std::memcmp(b.data(), "POINTCACHE2\0", 12), 0);
  std::int32_t version, points, samples;
  float start, rate;
  std::memcpy(&version, b.data() + 12, 4);
  std::memcpy(&points, b.data() + 16, 4);
  std::memcpy(&start, b.data() + 20, 4);
  std::memcpy(&rate, b.data() + 24, 4);
  std::memcpy(&samples, b.data() + 28, 4);
  EXPECT_EQ(version, 1);
  EXPECT_EQ(points, 5);
  EXPECT_EQ(start, 10.0f);
  EXPECT_EQ(rate, 0.5f);
  EXPECT_EQ(samples, 4);
}

TEST(Pc2, RejectsEveryTruncationAndTrailingBytes) {
  TempDir dir;
  write_pc2(dir / "a.pc2", small_animation());
  const std::string b = read_file_bytes(dir / "a.pc2");
  for (size_t n = 0; n < b.size(); ++n) EXPECT_THROW(parse_pc2(std::string_view(b.data(), n), "t.pc2"), ParseError) << n;
  EXPECT_THROW_MSG(parse_pc2(b + "x", "t.pc2"), ParseError, "t.pc2:byte 272", "unexpected bytes");
}

TEST(Pc2, RejectsBadHeadersAndValues) {
  TempDir dir;
  write_pc2(dir / "a.pc2", small_animation());
  const std::string good = read_file_bytes(dir / "a.pc2");
  std::string b = good;
  b[0] = 'X';
  EXPECT_THROW_MSG(parse_pc2(b, "m.pc2"), ParseError, "m.pc2:byte 0", "POINTCACHE2");
  b = good;
  const std::int32_t v2 = 2;
  std::memcpy(b.data() + 12, &v2, 4);
  EXPECT_THROW_MSG(parse_pc2(b, "m.pc2"), ParseError, "byte 12", "version 2");
  b = good;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(b.data() + 32 + 4 * 7, &nan, 4);
  EXPECT_THROW_MSG(parse_pc2(b, "m.pc2"), ParseError, "byte 60", "non-finite");
  b = good;
  const std::int32_t neg = -3;
  std::memcpy(b.data() + 28, &neg, 4);
  EXPECT_THROW_MSG(parse_pc2(b, "m.pc2"), ParseError, "byte 28");
  const Eigen::MatrixXd wrong = Eigen::MatrixXd::Zero(6, 3);
  EXPECT_THROW_MSG(parse_pc2(good, "m.pc2", &wrong), Error, "5 points", "6 vertices");
}

TEST(Pc2, FailedWriteLeavesNoFile) {
  TempDir dir;
  Animation a = small_animation();
  a.frames.resize(4, 14);  // inconsistent with 5 rest vertices
  EXPECT_THROW(write_pc2(dir / "bad.pc2", a), Error);
  EXPECT_TRUE(std::filesystem::is_empty(dir.path()));
}
