#pragma once
/// \file Data files compiled into the library (everything in the repository's data/embedded/).

#include <optional>
#include <string_view>

namespace hanimface {

/// The bytes of data/embedded/<name> as built into the library, or nullopt.
std::optional<std::string_view> embedded_file(std::string_view name);

}  // namespace hanimface
