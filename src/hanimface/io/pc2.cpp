#include "hanimface/io/pc2.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <ostream>

namespace hanimface {

namespace fs = std::filesystem;

static_assert(std::endian::native == std::endian::little, "PC2 I/O assumes a little-endian host");

namespace {
constexpr char kMagic[12] = {'P', 'O', 'I', 'N', 'T', 'C', 'A', 'C', 'H', 'E', '2', '\0'};
constexpr size_t kHeader = 32;

template <class T>
T load(const char* p) {
  T x;
  std::memcpy(&x, p, sizeof(T));
  return x;
}
}  // namespace

Animation parse_pc2(std::string_view bytes, const fs::path& name, const Eigen::MatrixXd* rest) {
  if (bytes.size() < kHeader)
    throw ParseError(name, at_byte(static_cast<std::int64_t>(bytes.size())),
                     fmt::format("truncated PC2 header: {} of {} bytes", bytes.size(), kHeader));
  if (std::memcmp(bytes.data(), kMagic, 12) != 0)
    throw ParseError(name, at_byte(0), "not a PC2 file: expected the magic \"POINTCACHE2\\0\"");
  const auto version = load<std::int32_t>(bytes.data() + 12);
  if (version != 1) throw ParseError(name, at_byte(12), fmt::format("PC2 version {} is not supported (expected 1)", version));
  const auto points = load<std::int32_t>(bytes.data() + 16);
  const auto start = load<float>(bytes.data() + 20);
  const auto rate = load<float>(bytes.data() + 24);
  const auto samples = load<std::int32_t>(bytes.data() + 28);
  if (points <= 0) throw ParseError(name, at_byte(16), fmt::format("point count {} must be positive", points));
  if (samples < 0) throw ParseError(name, at_byte(28), fmt::format("sample count {} is negative", samples));
  if (!std::isfinite(start) || !std::isfinite(rate) || rate <= 0.0f)
    throw ParseError(name, at_byte(20),
                     fmt::format("start frame {} and sample rate {} must be finite, the rate positive", start, rate));
  // points x samples x 12 can exceed 64 bits (2^31 x 2^31 x 12): compare by division first.
  const std::uint64_t frame_bytes = static_cast<std::uint64_t>(points) * 12u;
  const std::uint64_t data_bytes = bytes.size() - kHeader;
  if (static_cast<std::uint64_t>(samples) > data_bytes / frame_bytes + 1)
    throw ParseError(name, at_byte(static_cast<std::int64_t>(bytes.size())),
                     fmt::format("truncated: {} points x {} samples need {} x {} bytes, the file has {}", points, samples,
                                 frame_bytes, samples, bytes.size()));
  const std::uint64_t expected = kHeader + frame_bytes * static_cast<std::uint64_t>(samples);
  if (bytes.size() < expected)
    throw ParseError(
        name, at_byte(static_cast<std::int64_t>(bytes.size())),
        fmt::format("truncated: {} points x {} samples need {} bytes, the file has {}", points, samples, expected, bytes.size()));
  if (bytes.size() > expected)
    throw ParseError(name, at_byte(static_cast<std::int64_t>(expected)),
                     fmt::format("{} unexpected bytes after the last sample", bytes.size() - expected));
  if (rest && rest->rows() != points)
    throw Error(
        fmt::format("{}: the point cache has {} points but the mesh has {} vertices", name.string(), points, rest->rows()));
  if (!rest && samples == 0) throw ParseError(name, at_byte(28), "no samples and no mesh given: the rest pose is unknown");

  Animation anim;
  anim.frames.resize(samples, static_cast<Eigen::Index>(points) * 3);
  if (anim.frames.size() > 0)
    std::memcpy(anim.frames.data(), bytes.data() + kHeader, static_cast<size_t>(anim.frames.size()) * sizeof(float));
  for (Eigen::Index i = 0; i < anim.frames.size(); ++i)
    if (!std::isfinite(anim.frames.data()[i]))
      throw ParseError(name, at_byte(static_cast<std::int64_t>(kHeader) + i * 4),
                       fmt::format("non-finite coordinate in sample {}, point {}", i / (points * 3), (i / 3) % points));
  anim.start_frame = start;
  anim.frame_step = rate;
  if (rest) {
    anim.rest = *rest;
  } else {
    anim.rest = anim.frame(0).cast<double>();
  }
  return anim;
}

Animation read_pc2(const fs::path& path, const Eigen::MatrixXd* rest) { return parse_pc2(read_file_bytes(path), path, rest); }

void write_pc2(const fs::path& path, const Animation& anim) {
  if (anim.frames.cols() != anim.rest.rows() * 3)
    throw Error(fmt::format("{}: frames have {} values per frame, expected 3 x {} vertices", path.string(), anim.frames.cols(),
                            anim.rest.rows()));
  write_file_atomic(path, [&](std::ostream& out) {
    char header[kHeader];
    std::memcpy(header, kMagic, 12);
    const std::int32_t version = 1, points = static_cast<std::int32_t>(anim.rest.rows()),
                       samples = static_cast<std::int32_t>(anim.frames.rows());
    const float start = static_cast<float>(anim.start_frame), rate = static_cast<float>(anim.frame_step);
    std::memcpy(header + 12, &version, 4);
    std::memcpy(header + 16, &points, 4);
    std::memcpy(header + 20, &start, 4);
    std::memcpy(header + 24, &rate, 4);
    std::memcpy(header + 28, &samples, 4);
    out.write(header, kHeader);
    out.write(reinterpret_cast<const char*>(anim.frames.data()),
              static_cast<std::streamsize>(anim.frames.size() * sizeof(float)));
  });
}

}  // namespace hanimface
