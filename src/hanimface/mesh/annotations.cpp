#include "hanimface/mesh/annotations.hpp"

#include <fmt/format.h>

#include <cctype>
#include <charconv>
#include <cstdint>
#include <string_view>

namespace hanimface {

std::string position_hash_hex(const Eigen::MatrixXd& V) { return fmt::format("{:016x}", position_hash(V)); }

bool points_hash_matches(const FeaturePoints& points, const Mesh& mesh) {
  if (points.mesh_hash.empty()) return true;
  // Compare as numbers so that "0x" prefixes, upper case or dropped leading zeros still match.
  std::string_view hex = points.mesh_hash;
  while (!hex.empty() && std::isspace(static_cast<unsigned char>(hex.front()))) hex.remove_prefix(1);
  while (!hex.empty() && std::isspace(static_cast<unsigned char>(hex.back()))) hex.remove_suffix(1);
  if (hex.size() > 2 && hex[0] == '0' && (hex[1] == 'x' || hex[1] == 'X')) hex.remove_prefix(2);
  std::uint64_t recorded = 0;
  const auto [ptr, ec] = std::from_chars(hex.data(), hex.data() + hex.size(), recorded, 16);
  if (ec != std::errc() || ptr != hex.data() + hex.size()) return false;
  return recorded == position_hash(mesh.V);
}

}  // namespace hanimface
