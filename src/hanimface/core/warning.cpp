#include "hanimface/core/warning.hpp"

#include <fmt/format.h>

#include <cstdio>
#include <mutex>
#include <set>

namespace hanimface {

namespace {

std::mutex& handler_mutex() {
  static std::mutex m;
  return m;
}

WarningHandler& current_handler() {
  static WarningHandler h;
  return h;
}

}  // namespace

void warn(const std::string& text) {
  // Held while the handler runs: warnings from parallel readers come out whole, one per line.
  std::lock_guard<std::mutex> lock(handler_mutex());
  if (current_handler()) {
    current_handler()(text);
    return;
  }
  // A command that reads one file twice (its mesh, then its animation) says a thing once.
  static std::set<std::string> printed;
  if (printed.insert(text).second) fmt::print(stderr, "hanimface: warning: {}\n", text);
}

WarningHandler set_warning_handler(WarningHandler handler) {
  std::lock_guard<std::mutex> lock(handler_mutex());
  WarningHandler previous = std::move(current_handler());
  current_handler() = std::move(handler);
  return previous;
}

WarningCollector::WarningCollector() : previous_(set_warning_handler([this](const std::string& w) { warnings_.push_back(w); })) {}

WarningCollector::~WarningCollector() { set_warning_handler(std::move(previous_)); }

}  // namespace hanimface
