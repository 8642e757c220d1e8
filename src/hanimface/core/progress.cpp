#include "hanimface/core/progress.hpp"

#include <fmt/format.h>

#include <unistd.h>
#include <algorithm>
#include <cstdio>

namespace hanimface {

Progress::Progress(std::string label, std::int64_t total, bool enabled)
    : label_(std::move(label)),
      total_(std::max<std::int64_t>(total, 1)),
      active_(enabled && ::isatty(2) != 0),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {}

Progress::~Progress() {
  if (active_ && !finished_) std::fputs("\n", stderr);
}

void Progress::tick(std::int64_t steps) {
  count_ = std::min(total_, count_ + steps);
  if (!active_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_ < std::chrono::milliseconds(100) && count_ < total_) return;
  last_ = now;
  draw(false);
}

void Progress::done() {
  if (!active_ || finished_) return;
  count_ = total_;
  draw(true);
  finished_ = true;
}

void Progress::draw(bool final) {
  constexpr int width = 30;
  const double frac = static_cast<double>(count_) / static_cast<double>(total_);
  const int filled = static_cast<int>(frac * width);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  std::string bar(static_cast<size_t>(filled), '#');
  bar.resize(width, '.');
  fmt::print(stderr, "\r{} [{}] {:3.0f}% {}/{} {:.1f}s{}", label_, bar, frac * 100.0, count_, total_, secs, final ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace hanimface
