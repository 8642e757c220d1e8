#pragma once
/// \file The project's own JSON files (landmark maps, tracker calibrations): one reader of their
/// common head, so every such file fails the same way.

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string_view>
#include <vector>

namespace hanimface {

/// The document of `path`, an object whose "format" is `format` and whose "version" is `version`.
/// ParseError naming the file: not JSON (with the parser's place), another format (saying it is
/// not `what`), another version.
nlohmann::json read_json_document(const std::filesystem::path& path, std::string_view format, std::string_view what,
                                  int version = 1);

/// An integer field: std::runtime_error ("expected an integer") for anything else, a fraction or a
/// number outside int's range included, so that a reader's catch names the field.
int json_int(const nlohmann::json& j);
/// An array of such integers.
std::vector<int> json_ints(const nlohmann::json& j);

}  // namespace hanimface
