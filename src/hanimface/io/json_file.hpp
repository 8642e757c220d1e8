#pragma once
/// \file The project's own JSON files (landmark maps, tracker calibrations): one reader of their
/// common head, so every such file fails the same way.

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string_view>

namespace hanimface {

/// The document of `path`, an object whose "format" is `format` and whose "version" is `version`.
/// ParseError naming the file: not JSON (with the parser's place), another format (saying it is
/// not `what`), another version.
nlohmann::json read_json_document(const std::filesystem::path& path, std::string_view format, std::string_view what,
                                  int version = 1);

}  // namespace hanimface
