#pragma once
/// \file Warnings about input the library repaired or skipped (an unknown CSV column, a dropped
/// X3D node). Readers report them here instead of printing, so that the CLI prints each one line
/// on stderr and tests can collect them.

#include <functional>
#include <string>
#include <vector>

namespace hanimface {

/// Receives each warning, already naming the file and the place.
using WarningHandler = std::function<void(const std::string&)>;

/// Report a warning to the current handler (default: "hanimface: warning: <text>" on stderr, each
/// distinct text once per process). Thread-safe.
void warn(const std::string& text);

/// Install `handler` (empty: back to the default) and return the previous one.
WarningHandler set_warning_handler(WarningHandler handler);

/// Collects the warnings reported while it lives (and prints none); restores the previous
/// handler when destroyed.
class WarningCollector {
 public:
  WarningCollector();
  ~WarningCollector();
  WarningCollector(const WarningCollector&) = delete;
  WarningCollector& operator=(const WarningCollector&) = delete;
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  std::vector<std::string> warnings_;
  WarningHandler previous_;
};

}  // namespace hanimface
