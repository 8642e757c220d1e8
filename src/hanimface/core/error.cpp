#include "hanimface/core/error.hpp"

#include <fmt/format.h>

namespace hanimface {

ParseError::ParseError(const std::filesystem::path& file, const std::string& where, const std::string& what)
    : Error(where.empty() ? fmt::format("{}: {}", file.string(), what)
                          : fmt::format("{}:{}: {}", file.string(), where, what)),
      file_(file) {}

std::string at_line(std::int64_t line) { return fmt::format("line {}", line); }
std::string at_byte(std::int64_t offset) { return fmt::format("byte {}", offset); }

}  // namespace hanimface
