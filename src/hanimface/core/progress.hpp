#pragma once
/// \file A progress bar on stderr for long work, drawn only when stderr is a terminal.

#include <chrono>
#include <cstdint>
#include <string>

namespace hanimface {

class Progress {
 public:
  /// `total` steps of work described by `label`. Silent when stderr is not a terminal or when
  /// `enabled` is false.
  Progress(std::string label, std::int64_t total, bool enabled = true);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  /// Advance by `steps`; redraws at most every 100 ms.
  void tick(std::int64_t steps = 1);
  /// Draw the final state and end the line.
  void done();

 private:
  void draw(bool final);
  std::string label_;
  std::int64_t total_, count_ = 0;
  bool active_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace hanimface
