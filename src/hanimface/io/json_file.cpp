#include "hanimface/io/json_file.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <string>

namespace hanimface {

nlohmann::json read_json_document(const std::filesystem::path& path, std::string_view format, std::string_view what,
                                  int version) {
  const std::string text = read_file_bytes(path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw ParseError(path, "", json_error_message(e.what()));
  }
  if (!j.is_object() || j.value("format", std::string()) != format)
    throw ParseError(path, "", fmt::format("not a {} (expected \"format\": \"{}\")", what, format));
  if (j.value("version", 0) != version) throw ParseError(path, "version", fmt::format("expected version {}", version));
  return j;
}

}  // namespace hanimface
