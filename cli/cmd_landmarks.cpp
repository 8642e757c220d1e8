#include "commands.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

namespace hanimface::cli {

namespace {

constexpr int kIndent = 2;

/// Widest "indent + name" of the tree down to `max_loe`, for the column layout.
size_t name_column(int max_loe) {
  size_t width = 0;
  for (int loe = 1; loe <= max_loe; ++loe)
    for (const Region& r : regions_at_loe(loe)) width = std::max(width, static_cast<size_t>((loe - 1) * kIndent) + r.name.size());
  return width;
}

void print_tree(const Region& region, int max_loe, size_t width) {
  const std::string label = std::string(static_cast<size_t>((region.loe - 1) * kIndent), ' ') + region.name;
  fmt::print("{:<{}}  {:<5}  {:<8}  {:<36}  {}\n", label, width, to_string(region.side), region.area, region.hanim_name,
             region.hanim_feature.empty() ? "-" : region.hanim_feature);
  if (region.loe >= max_loe) return;
  for (const Region* child : children_of(region)) print_tree(*child, max_loe, width);
}

void add_list_command(CLI::App& landmarks) {
  auto* cmd = landmarks.add_subcommand(
      "list",
      "Print the region catalog as a tree: LOE 1 (43, Web3D) -> LOE 2 (70) -> LOE 3 (122), with side, area and H-Anim names");
  auto loe = std::make_shared<int>(3);
  cmd->add_option("--loe", *loe, "deepest level of expression to print (1, 2 or 3)")->capture_default_str();
  cmd->callback([=] {
    if (*loe < 1 || *loe > kMaxLoe) throw Error(fmt::format("landmarks list: --loe {} does not exist (1, 2 or 3)", *loe));
    std::string levels = fmt::format("LOE 1: {} regions (the Web3D LOE 1 HAnim facial models)", regions_at_loe(1).size());
    for (int l = 2; l <= *loe; ++l) levels += fmt::format(" > LOE {}: {}", l, regions_at_loe(l).size());
    if (*loe > 1) levels += " (hanimface's refinements), one indent per level";
    fmt::print("# {}\n", levels);
    const size_t width = std::max<size_t>(name_column(*loe), 6);
    fmt::print("{:<{}}  {:<5}  {:<8}  {:<36}  {}\n", "# name", width, "side", "area", "hanim_name",
               "H-Anim 2.0 feature/joint/segment");
    // LOE 1 grouped by area, in the order of LOE 2 (the LOE 1 catalog order is the file order of the
    // published models, which mixes areas).
    std::vector<const Region*> roots;
    for (const Region& r : regions_at_loe(1)) roots.push_back(&r);
    std::stable_sort(roots.begin(), roots.end(), [](const Region* a, const Region* b) {
      return children_of(*a).front()->index < children_of(*b).front()->index;
    });
    for (const Region* r : roots) print_tree(*r, *loe, width);
  });
}

}  // namespace

void add_landmarks_command(CLI::App& app) {
  auto* landmarks = app.add_subcommand("landmarks", "Anatomical facial regions and landmarks (levels of expression 1-3)");
  landmarks->require_subcommand(1);
  add_list_command(*landmarks);
  // Further sub-subcommands (check, transfer) are added here, one static add_*_command each.
}

}  // namespace hanimface::cli
