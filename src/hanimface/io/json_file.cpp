#include "hanimface/io/json_file.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/io/file.hpp"

#include <fmt/format.h>

#include <cstdint>
#include <limits>
#include <stdexcept>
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
  const auto f = j.is_object() ? j.find("format") : j.end();
  if (!j.is_object() || f == j.end() || !f->is_string() || f->get<std::string>() != format)
    throw ParseError(path, "", fmt::format("not a {} (expected \"format\": \"{}\")", what, format));
  // Read as an integer first: a huge or fractional "version" must not reach a narrowing conversion.
  const auto v = j.find("version");
  if (v == j.end() || !v->is_number_integer() || v->get<std::int64_t>() != version)
    throw ParseError(path, "version", fmt::format("expected version {}", version));
  return j;
}

int json_int(const nlohmann::json& j) {
  if (j.is_number_unsigned()) {
    const auto u = j.get<std::uint64_t>();
    if (u <= static_cast<std::uint64_t>(std::numeric_limits<int>::max())) return static_cast<int>(u);
  } else if (j.is_number_integer()) {
    const auto i = j.get<std::int64_t>();
    if (i >= std::numeric_limits<int>::min() && i <= std::numeric_limits<int>::max()) return static_cast<int>(i);
  }
  throw std::runtime_error(fmt::format("expected an integer, got {}", excerpt(j.dump(), 40)));
}

std::vector<int> json_ints(const nlohmann::json& j) {
  if (!j.is_array()) throw std::runtime_error("expected an array of integers");
  std::vector<int> out;
  out.reserve(j.size());
  for (const auto& e : j) out.push_back(json_int(e));
  return out;
}

}  // namespace hanimface
