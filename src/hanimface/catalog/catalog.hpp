#pragma once
/// \file The anatomical region catalog: LOE 1 (43 regions, the Web3D LOE 1 HAnim facial models),
/// LOE 2 (70) and LOE 3 (122), each region refining exactly one region of the level below.
/// The data lives in data/embedded/regions.json and is compiled into the library.
///
/// LOE 1 names are the published ones (Transform DEF names of the Web3D LOE 1 Jin files, with their
/// lower-case HAnimSegment names); LOE 2 and LOE 3 are this project's proposal (docs/regions.md).
/// Every region of LOE 2 and 3 has exactly one parent one level down and every region of LOE 1 and 2
/// has at least one child, so a partition at a fine level coarsens exactly to the coarser ones.
/// The catalog is parsed and validated once, on first use; a broken catalog throws hanimface::Error.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hanimface {

/// Version of the embedded catalog (data/embedded/regions.json); docs/regions.md describes the
/// current one.
inline constexpr int kCatalogVersion = 2;

enum class Side { Left, Right, Mid };

/// Number of regions per level: index 0 is LOE 1.
inline constexpr int kRegionsPerLoe[3] = {43, 70, 122};
inline constexpr int kMaxLoe = 3;

struct Region {
  std::string name;        ///< catalog name: the LOE 1 original spelling (`Left_upper_eyelid`) or our term
  std::string hanim_name;  ///< HAnim segment-style name, lower case (`left_upper_eyelid`)
  int loe = 1;             ///< 1, 2 or 3
  int index = 0;           ///< position within its level, 0-based, catalog order
  std::string parent;      ///< name of the region one level down (empty at LOE 1)
  Side side = Side::Mid;
  std::string mirror;         ///< name of the mirror partner at the same level (empty for Mid)
  std::string area;           ///< eye, nose, mouth, forehead, cheek, ear, scalp, neck, teeth, tongue, ...
  std::string hanim_feature;  ///< related H-Anim 2.0 feature point, joint or segment name, or empty
  std::string source;         ///< "web3d-loe1" for the published 43, "hanimface" for our refinements
  std::string description;    ///< surface anatomy of the region and how it moves in expressions
};

/// All regions of a level in catalog order (loe 1, 2 or 3; Error otherwise).
const std::vector<Region>& regions_at_loe(int loe);

/// A region of a level by either spelling (`Left_upper_eyelid` or `left_upper_eyelid`,
/// case-insensitive), or nullptr. Error when `loe` is not 1, 2 or 3.
const Region* find_region(int loe, std::string_view name);

/// The LOE 1 ancestor of a region of any level (itself at LOE 1); and the ancestor at `loe`.
/// `ancestor_at(r, r.loe)` is `r` itself (the catalog's copy). Error when `loe` is finer than
/// `region.loe` or below 1, or when `region` is not in the catalog.
const Region& ancestor_at(const Region& region, int loe);

/// The region one level down (nullptr at LOE 1).
const Region* parent_of(const Region& region);

/// The regions one level up that refine `region`, in catalog order (empty at LOE 3, at least one
/// otherwise).
std::vector<const Region*> children_of(const Region& region);

/// The regions of level `loe` (>= region.loe) that merge into `region`, in catalog order
/// (just `region` when `loe == region.loe`).
std::vector<const Region*> descendants_at(const Region& region, int loe);

/// The mirror partner at the same level (nullptr for Mid regions).
const Region* mirror_of(const Region& region);

/// For each region of `fine_loe` (in catalog order) the index of its ancestor at `coarse_loe`
/// (coarse_loe <= fine_loe): turns a region labelling at a fine level into one at a coarse level.
std::vector<int> coarsening_map(int fine_loe, int coarse_loe);

/// "left", "right" or "mid".
std::string_view to_string(Side side);

/// Parses and validates a catalog in the regions.json format (what the library does once with the
/// embedded file; exposed so that the rules can be tested): counts 43/70/122, names unique per level
/// in both spellings, parents and children, mirrors, areas, sources. Returns the regions of LOE 1,
/// then 2, then 3, each level in file order. Throws ParseError naming `source_name` and the region.
std::vector<Region> parse_region_catalog(std::string_view json_text, const std::string& source_name = "regions.json");

}  // namespace hanimface
