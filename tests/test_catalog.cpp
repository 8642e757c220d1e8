// The anatomical region catalog: the published LOE 1 names, the nesting LOE 1 <- LOE 2 <- LOE 3,
// mirrors, H-Anim names, lookups, and the load-time validation of broken catalogs.
#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/embedded.hpp"
#include "test_support.hpp"

#include <nlohmann/json.hpp>

#include <sys/wait.h>
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

using namespace hanimface;

namespace {

// The 43 Transform DEF names of the Web3D LOE 1 Jin files, in file order (copied from
// shared/reference/loe1-regions-and-hanim-names.txt, section A), so that this test proves the
// LOE 1 names even without shared/.
const char* const kPublishedLoe1[43] = {"Lower_teeth",
                                        "Tongue",
                                        "Upper_teeth",
                                        "Mid_upper_vermillion_lip",
                                        "Neck",
                                        "Occipital_scalp",
                                        "Left_ear",
                                        "Mid_forehead",
                                        "Left_forehead",
                                        "Glabella",
                                        "Chin",
                                        "Left_lower_vermillion_lip",
                                        "Center_lower_vermillion_lip",
                                        "Left_eyebrow",
                                        "Left_bulbar_conjunctiva",
                                        "Left_temple",
                                        "Mid_nasal_dorsum",
                                        "Nasal_tip",
                                        "Left_nostril",
                                        "Left_dorsum",
                                        "Left_nasolabial_cheek",
                                        "Left_cheek",
                                        "Left_upper_vermillion_lip",
                                        "Left_upper_cutaneous_lip",
                                        "Philtrum",
                                        "Right_forehead",
                                        "Right_eyebrow",
                                        "Left_upper_eyelid",
                                        "Left_lower_eyelid",
                                        "Left_pupil",
                                        "Right_ear",
                                        "Right_cheek",
                                        "Right_dorsum",
                                        "Right_bulbar_conjunctiva",
                                        "Right_lower_eyelid",
                                        "Right_nasolabial_cheek",
                                        "Right_nostril",
                                        "Right_pupil",
                                        "Right_temple",
                                        "Right_upper_cutaneous_lip",
                                        "Right_upper_eyelid",
                                        "Right_upper_vermillion_lip",
                                        "Right_lower_vermillion_lip"};

std::filesystem::path shared_reference(const std::string& name) {
  return std::filesystem::path(HANIMFACE_SOURCE_DIR) / ".." / "shared" / "reference" / name;
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string embedded_catalog() {
  const auto bytes = embedded_file("regions.json");
  return bytes ? std::string(*bytes) : std::string();
}

/// The embedded catalog JSON changed by `edit`, then parsed: the message of the error it throws
/// (empty when it parses).
std::string parse_error_after(const std::function<void(nlohmann::json&)>& edit) {
  nlohmann::json doc = nlohmann::json::parse(embedded_catalog());
  edit(doc);
  try {
    parse_region_catalog(doc.dump(), "edited.json");
  } catch (const ParseError& e) {
    return e.what();
  }
  return {};
}

nlohmann::json& region_named(nlohmann::json& doc, int loe, const std::string& name) {
  for (auto& r : doc["regions"])
    if (r["loe"] == loe && r["name"] == name) return r;
  throw std::runtime_error("test setup: no region " + name);
}

}  // namespace

TEST(Catalog, CountsAre43And70And122) {
  EXPECT_EQ(regions_at_loe(1).size(), 43u);
  EXPECT_EQ(regions_at_loe(2).size(), 70u);
  EXPECT_EQ(regions_at_loe(3).size(), 122u);
  for (int loe = 1; loe <= 3; ++loe)
    for (size_t i = 0; i < regions_at_loe(loe).size(); ++i) {
      EXPECT_EQ(regions_at_loe(loe)[i].loe, loe);
      EXPECT_EQ(regions_at_loe(loe)[i].index, static_cast<int>(i));
    }
  EXPECT_THROW(regions_at_loe(0), Error);
  EXPECT_THROW(regions_at_loe(4), Error);
  EXPECT_THROW(find_region(4, "Chin"), Error);
}

TEST(Catalog, Loe1IsThePublished43InFileOrder) {
  const auto& loe1 = regions_at_loe(1);
  ASSERT_EQ(loe1.size(), 43u);
  for (size_t i = 0; i < 43; ++i) {
    EXPECT_EQ(loe1[i].name, kPublishedLoe1[i]) << "LOE 1 region " << i;
    // The Web3D HAnimSegment name is the lower-case DEF name (left_upper_eyelid).
    std::string low = kPublishedLoe1[i];
    std::transform(low.begin(), low.end(), low.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    EXPECT_EQ(loe1[i].hanim_name, low);
    EXPECT_EQ(loe1[i].source, "web3d-loe1");
    EXPECT_TRUE(loe1[i].parent.empty());
  }
  for (int loe = 2; loe <= 3; ++loe)
    for (const Region& r : regions_at_loe(loe)) EXPECT_EQ(r.source, "hanimface") << r.name;
}

TEST(Catalog, Loe1MatchesTheSharedReferenceFile) {
  const auto path = shared_reference("loe1-regions-and-hanim-names.txt");
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << "reference not found: " << path.string() << " (the in-test list still checks LOE 1)";
  // Section A: the rows after the "# idx<TAB>name<TAB>area" header, up to the next comment line.
  std::istringstream in(read_text(path));
  std::vector<std::string> names;
  std::string line;
  bool in_table = false;
  while (std::getline(in, line)) {
    if (!in_table) {
      in_table = line.rfind("# idx\tname", 0) == 0;
      continue;
    }
    if (line.empty() || line[0] == '#') break;
    std::istringstream row(line);
    std::string idx, name;
    std::getline(row, idx, '\t');
    std::getline(row, name, '\t');
    EXPECT_EQ(std::stoi(idx), static_cast<int>(names.size()) + 1);
    names.push_back(name);
  }
  ASSERT_EQ(names.size(), 43u) << "could not read section A of " << path.string();
  for (size_t i = 0; i < names.size(); ++i) EXPECT_EQ(regions_at_loe(1)[i].name, names[i]);
}

TEST(Catalog, EveryRefinedRegionHasOneParentOneLevelDown) {
  for (int loe = 2; loe <= 3; ++loe)
    for (const Region& r : regions_at_loe(loe)) {
      const Region* p = find_region(loe - 1, r.parent);
      ASSERT_NE(p, nullptr) << r.name << " (LOE " << loe << "): parent " << r.parent;
      EXPECT_EQ(p->name, r.parent);
      EXPECT_EQ(parent_of(r), p);
      EXPECT_EQ(p->area, r.area) << r.name;
      const auto kids = children_of(*p);
      EXPECT_EQ(std::count(kids.begin(), kids.end(), &r), 1) << r.name;
    }
  for (const Region& r : regions_at_loe(1)) EXPECT_EQ(parent_of(r), nullptr);
}

TEST(Catalog, EveryRegionHasAChildAtTheNextLevelAndLevelsPartitionEachOther) {
  for (int loe = 1; loe <= 2; ++loe) {
    size_t total = 0;
    for (const Region& r : regions_at_loe(loe)) {
      const auto kids = children_of(r);
      EXPECT_FALSE(kids.empty()) << r.name << " (LOE " << loe << ") has no child at LOE " << loe + 1;
      total += kids.size();
      // Children are contiguous in their level's order.
      for (size_t k = 1; k < kids.size(); ++k) EXPECT_EQ(kids[k]->index, kids[k - 1]->index + 1) << r.name;
    }
    EXPECT_EQ(total, regions_at_loe(loe + 1).size());
  }
  for (const Region& r : regions_at_loe(3)) EXPECT_TRUE(children_of(r).empty());
  // LOE 3 is LOE 2 in order with every region replaced by its children.
  std::vector<std::string> expanded;
  for (const Region& r : regions_at_loe(2))
    for (const Region* c : children_of(r)) expanded.push_back(c->name);
  std::vector<std::string> loe3;
  for (const Region& r : regions_at_loe(3)) loe3.push_back(r.name);
  EXPECT_EQ(expanded, loe3);
}

TEST(Catalog, MirrorPairsAreSymmetricWithMirroredParents) {
  for (int loe = 1; loe <= 3; ++loe) {
    int left = 0, right = 0;
    for (const Region& r : regions_at_loe(loe)) {
      if (r.side == Side::Mid) {
        EXPECT_TRUE(r.mirror.empty()) << r.name;
        EXPECT_EQ(mirror_of(r), nullptr);
        EXPECT_TRUE(r.name.rfind("Left_", 0) != 0 && r.name.rfind("Right_", 0) != 0) << r.name;
        continue;
      }
      (r.side == Side::Left ? left : right)++;
      const Region* m = mirror_of(r);
      ASSERT_NE(m, nullptr) << r.name;
      EXPECT_EQ(m->loe, r.loe);
      EXPECT_EQ(m->mirror, r.name);
      EXPECT_EQ(mirror_of(*m), &r);
      EXPECT_EQ(m->area, r.area);
      EXPECT_EQ(m->side, r.side == Side::Left ? Side::Right : Side::Left);
      const std::string stem = r.name.substr(r.side == Side::Left ? 5 : 6);
      EXPECT_EQ(m->name, (r.side == Side::Left ? "Right_" : "Left_") + stem);
      if (loe > 1) {
        const Region* p = parent_of(r);
        const Region* mp = parent_of(*m);
        EXPECT_EQ(mp, p->side == Side::Mid ? p : mirror_of(*p)) << r.name;
      }
      // Features follow the side: l_ on the left, r_ on the right, or the same mid name.
      if (!r.hanim_feature.empty() && (r.hanim_feature.rfind("l_", 0) == 0 || r.hanim_feature.rfind("r_", 0) == 0)) {
        EXPECT_EQ(r.hanim_feature[0], r.side == Side::Left ? 'l' : 'r') << r.name;
        EXPECT_EQ(m->hanim_feature.substr(1), r.hanim_feature.substr(1)) << r.name;
      } else {
        EXPECT_EQ(m->hanim_feature, r.hanim_feature) << r.name;
      }
    }
    EXPECT_EQ(left, right) << "LOE " << loe;
  }
}

TEST(Catalog, HanimFeaturesAreH_Anim2Names) {
  const auto path = shared_reference("hanim2-names.json");
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "reference not found: " << path.string();
  const auto names = nlohmann::json::parse(read_text(path));
  std::set<std::string> known;
  for (const char* list : {"hanimJointNameValues", "hanimSegmentNameValues", "hanimFeaturePointNameValues"}) {
    ASSERT_TRUE(names.contains(list)) << list;
    for (const auto& e : names[list]) known.insert(e["name"].get<std::string>());
  }
  ASSERT_GT(known.size(), 300u);
  int with_feature = 0;
  for (int loe = 1; loe <= 3; ++loe)
    for (const Region& r : regions_at_loe(loe)) {
      if (r.hanim_feature.empty()) continue;
      ++with_feature;
      EXPECT_TRUE(known.count(r.hanim_feature))
          << r.name << " (LOE " << loe << "): " << r.hanim_feature << " is not an H-Anim 2.0 name";
    }
  EXPECT_GT(with_feature, 60);
  // The landmarks the method relies on are attached where they belong.
  EXPECT_EQ(find_region(1, "Glabella")->hanim_feature, "glabella");
  EXPECT_EQ(find_region(1, "Mid_nasal_dorsum")->hanim_feature, "sellion");
  EXPECT_EQ(find_region(1, "Left_ear")->hanim_feature, "l_tragion");
  EXPECT_EQ(find_region(3, "Right_tragus")->hanim_feature, "r_tragion");
  EXPECT_EQ(find_region(1, "Chin")->hanim_feature, "menton");
  EXPECT_EQ(find_region(3, "Left_lateral_canthus")->hanim_feature, "l_ectocanthus");
}

TEST(Catalog, FindRegionAcceptsBothSpellingsCaseInsensitively) {
  const Region* a = find_region(1, "Left_upper_eyelid");
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(find_region(1, "left_upper_eyelid"), a);
  EXPECT_EQ(find_region(1, "LEFT_UPPER_EYELID"), a);
  EXPECT_EQ(a->hanim_name, "left_upper_eyelid");
  EXPECT_EQ(a->side, Side::Left);
  EXPECT_EQ(a->mirror, "Right_upper_eyelid");
  EXPECT_EQ(a->area, "eye");
  EXPECT_EQ(find_region(3, "left_oral_commissure"), find_region(3, "Left_oral_commissure"));
  EXPECT_NE(find_region(3, "Left_oral_commissure"), nullptr);
  EXPECT_EQ(find_region(1, "Left_oral_commissure"), nullptr);  // a name of LOE 3 only
  EXPECT_EQ(find_region(2, "no_such_region"), nullptr);
  EXPECT_EQ(find_region(2, ""), nullptr);
  EXPECT_EQ(to_string(Side::Left), "left");
  EXPECT_EQ(to_string(Side::Right), "right");
  EXPECT_EQ(to_string(Side::Mid), "mid");
}

TEST(Catalog, AncestorAtWalksDownTheLevels) {
  const Region& commissure = *find_region(3, "Right_oral_commissure");
  EXPECT_EQ(ancestor_at(commissure, 3).name, "Right_oral_commissure");
  EXPECT_EQ(&ancestor_at(commissure, 3), &commissure);
  EXPECT_EQ(ancestor_at(commissure, 2).name, "Right_upper_lateral_vermillion_lip");
  EXPECT_EQ(ancestor_at(commissure, 1).name, "Right_upper_vermillion_lip");
  EXPECT_EQ(ancestor_at(*find_region(3, "Left_modiolus"), 2).name, "Left_buccal_cheek");
  EXPECT_EQ(ancestor_at(*find_region(3, "Left_modiolus"), 1).name, "Left_cheek");
  EXPECT_EQ(ancestor_at(*find_region(3, "Left_auricle"), 1).name, "Left_ear");
  EXPECT_EQ(ancestor_at(*find_region(3, "Right_upper_posterior_teeth"), 1).name, "Upper_teeth");
  EXPECT_EQ(ancestor_at(*find_region(3, "Left_posterior_buccal_mucosa"), 2).name, "Left_buccal_cheek");
  EXPECT_EQ(ancestor_at(*find_region(3, "Mid_upper_labial_mucosa"), 2).name, "Mid_upper_vermillion_lip");
  EXPECT_EQ(ancestor_at(*find_region(3, "Frontal_scalp"), 1).name, "Occipital_scalp");
  EXPECT_EQ(ancestor_at(*find_region(2, "Nasal_root"), 1).name, "Glabella");
  // A caller's copy of a region is found in the catalog.
  const Region copy = commissure;
  EXPECT_EQ(&ancestor_at(copy, 1), find_region(1, "Right_upper_vermillion_lip"));
  // No single descendant exists, and regions outside the catalog are refused.
  EXPECT_THROW(ancestor_at(*find_region(1, "Chin"), 2), Error);
  EXPECT_THROW(ancestor_at(commissure, 0), Error);
  Region stranger = commissure;
  stranger.name = "Right_oral_commissure_x";
  EXPECT_THROW(ancestor_at(stranger, 1), Error);
  // Every LOE 3 region lands on the LOE 1 region its LOE 2 ancestor lands on.
  for (const Region& r : regions_at_loe(3)) EXPECT_EQ(&ancestor_at(ancestor_at(r, 2), 1), &ancestor_at(r, 1)) << r.name;
}

TEST(Catalog, CoarseningMapsComposeAndDescendantsPartition) {
  const auto m31 = coarsening_map(3, 1), m32 = coarsening_map(3, 2), m21 = coarsening_map(2, 1);
  ASSERT_EQ(m31.size(), 122u);
  ASSERT_EQ(m21.size(), 70u);
  for (size_t i = 0; i < m31.size(); ++i) EXPECT_EQ(m31[i], m21[static_cast<size_t>(m32[i])]);
  const auto identity = coarsening_map(2, 2);
  for (size_t i = 0; i < identity.size(); ++i) EXPECT_EQ(identity[i], static_cast<int>(i));
  EXPECT_THROW(coarsening_map(1, 3), Error);
  // The descendants of the LOE 1 regions cover each finer level exactly once.
  for (int loe = 2; loe <= 3; ++loe) {
    std::vector<int> seen(regions_at_loe(loe).size(), 0);
    for (const Region& r : regions_at_loe(1))
      for (const Region* d : descendants_at(r, loe)) {
        ++seen[static_cast<size_t>(d->index)];
        EXPECT_EQ(&ancestor_at(*d, 1), &r);
      }
    for (size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i], 1) << regions_at_loe(loe)[i].name;
  }
  // The ear takes no part in expression: two regions (the auricle, and the tragus before the cheek).
  EXPECT_EQ(descendants_at(*find_region(1, "Left_ear"), 3).size(), 2u);
  EXPECT_EQ(descendants_at(*find_region(1, "Left_cheek"), 2).size(), 6u);
  EXPECT_EQ(descendants_at(*find_region(2, "Neck"), 2).size(), 1u);
  EXPECT_THROW(descendants_at(*find_region(2, "Neck"), 1), Error);
}

TEST(Catalog, Loe3CoversTheWholeHead) {
  // The parts the method's LOE 3 names: head (scalp), ears, teeth, tongue, neck, besides the face.
  for (const char* side : {"Left", "Right"}) {
    for (const char* part : {"auricle", "tragus", "upper_posterior_teeth", "lower_posterior_teeth", "upper_labial_mucosa",
                             "lower_labial_mucosa", "anterior_buccal_mucosa", "posterior_buccal_mucosa", "submandibular", "jowl"})
      EXPECT_NE(find_region(3, std::string(side) + "_" + part), nullptr) << side << " " << part;
    EXPECT_NE(find_region(3, std::string(side) + "_temporal_scalp"), nullptr);
    EXPECT_NE(find_region(3, std::string(side) + "_tongue_border"), nullptr);
  }
  for (const char* name : {"Upper_anterior_teeth", "Lower_anterior_teeth", "Mid_upper_labial_mucosa",
                           "Center_lower_labial_mucosa", "Frontal_scalp", "Parietal_scalp", "Occipital_scalp", "Tongue_tip",
                           "Tongue_dorsum", "Anterior_neck", "Posterior_neck", "Submental", "Mentolabial_sulcus", "Columella"})
    EXPECT_NE(find_region(3, name), nullptr) << name;
  std::map<std::string, int> per_area;
  for (const Region& r : regions_at_loe(3)) ++per_area[r.area];
  for (const char* area :
       {"eye", "eyebrow", "forehead", "temple", "nose", "cheek", "mouth", "chin", "teeth", "tongue", "ear", "scalp", "neck"})
    EXPECT_GT(per_area[area], 0) << area;
  // LOE 2 adds forehead and cheek detail.
  EXPECT_GT(descendants_at(*find_region(1, "Left_forehead"), 2).size(), 1u);
  EXPECT_GT(descendants_at(*find_region(1, "Left_cheek"), 2).size(), 1u);
}

TEST(Catalog, EmbeddedCatalogParsesAndEditsAreRejected) {
  const std::string text = embedded_catalog();
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(parse_region_catalog(text).size(), 43u + 70u + 122u);
  EXPECT_EQ(parse_error_after([](nlohmann::json&) {}), "");

  auto expect = [](const std::string& message, const std::string& part) {
    EXPECT_NE(message.find(part), std::string::npos) << "message: \"" << message << "\", expected to contain \"" << part << "\"";
    EXPECT_NE(message.find("edited.json"), std::string::npos) << message;
  };
  // Counts.
  expect(parse_error_after([](nlohmann::json& d) { d["regions"].erase(d["regions"].size() - 1); }),
         "LOE 3 has 121 regions, expected 122");
  // A parent that does not exist one level down.
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 3, "Left_modiolus")["parent"] = "Left_cheek"; }),
         "parent \"Left_cheek\" is not a region of LOE 2");
  // A region that nothing refines: the only child of Left_temple (LOE 2) moves to Right_temple.
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 3, "Left_temple")["parent"] = "Right_temple"; }),
         "no region of LOE 3 refines it");
  // Area not inherited.
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 2, "Nasal_root")["area"] = "nose"; }),
         "differs from the parent's");
  // Mirrors: one-sided, and parents not mirrored.
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 2, "Left_malar_cheek")["mirror"] = "Right_buccal_cheek"; }),
         "names \"Left_buccal_cheek\" as its mirror");
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 3, "Left_modiolus")["parent"] = "Left_mandibular_cheek"; }),
         "the mirror of this region's parent");
  // Duplicate names, also in the other spelling (case-insensitive).
  expect(parse_error_after([](nlohmann::json& d) {
           auto& r = region_named(d, 3, "Columella");
           r["name"] = "NASAL_TIP";
           r["hanim_name"] = "nasal_tip";
         }),
         "is used twice at LOE 3");
  // Field rules.
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 1, "Chin")["hanim_name"] = "chin_"; }),
         "expected the lower-case name");
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 1, "Chin")["side"] = "left"; }), "but the name says mid");
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 1, "Chin")["source"] = "hanimface"; }),
         "expected \"web3d-loe1\"");
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 1, "Chin").erase("area"); }), "field \"area\" is missing");
  expect(parse_error_after([](nlohmann::json& d) { region_named(d, 1, "Chin")["loe"] = 4; }), "\"loe\" is 4");
  expect(parse_error_after([](nlohmann::json& d) { d["version"] = 1; }), "\"version\" must be 2");
  // Not JSON at all, and a truncated file.
  EXPECT_THROW(parse_region_catalog("{\"format\": ", "cut.json"), ParseError);
  EXPECT_THROW(parse_region_catalog(text.substr(0, text.size() / 2), "half.json"), ParseError);
  try {
    parse_region_catalog("[1, 2", "cut.json");
    ADD_FAILURE() << "no error";
  } catch (const ParseError& e) {
    EXPECT_NE(std::string(e.what()).find("cut.json:byte"), std::string::npos) << e.what();
  }
}

TEST(Catalog, CliListPrintsTheTreeDownToTheRequestedLevel) {
  auto run = [](const std::string& args, int* code) {
    const std::string cmd = std::string(HANIMFACE_CLI) + " " + args + " 2>&1";
    std::string out;
    FILE* pipe = ::popen(cmd.c_str(), "r");
    if (!pipe) return out;
    char buf[4096];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, pipe)) > 0) out.append(buf, n);
    const int status = ::pclose(pipe);
    *code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return out;
  };
  auto region_lines = [](const std::string& out) {
    std::vector<std::string> lines;
    std::istringstream in(out);
    std::string line;
    while (std::getline(in, line))
      if (!line.empty() && line[0] != '#') lines.push_back(line);
    return lines;
  };
  int code = -1;
  const std::string all = run("landmarks list", &code);
  ASSERT_EQ(code, 0) << all;
  const auto lines = region_lines(all);
  ASSERT_EQ(lines.size(), 43u + 70u + 122u) << all;
  // Indentation shows the level: LOE 2 children two spaces in, LOE 3 four.
  EXPECT_NE(all.find("\nLeft_cheek "), std::string::npos) << all;
  EXPECT_NE(all.find("\n  Left_buccal_cheek "), std::string::npos) << all;
  EXPECT_NE(all.find("\n    Left_modiolus "), std::string::npos) << all;
  const auto canthus =
      std::find_if(lines.begin(), lines.end(), [](const std::string& l) { return l.find("    Left_lateral_canthus ") == 0; });
  ASSERT_NE(canthus, lines.end());
  EXPECT_NE(canthus->find("left"), std::string::npos);
  EXPECT_NE(canthus->find("eye"), std::string::npos);
  EXPECT_NE(canthus->find("left_lateral_canthus"), std::string::npos);
  EXPECT_NE(canthus->find("l_ectocanthus"), std::string::npos);

  const std::string two = run("landmarks list --loe 2", &code);
  ASSERT_EQ(code, 0) << two;
  EXPECT_EQ(region_lines(two).size(), 43u + 70u);
  EXPECT_EQ(two.find("Left_modiolus"), std::string::npos);
  EXPECT_EQ(region_lines(run("landmarks list --loe 1", &code)).size(), 43u);

  const std::string bad = run("landmarks list --loe 4", &code);
  EXPECT_NE(code, 0);
  EXPECT_NE(bad.find("hanimface: error: landmarks list: --loe 4"), std::string::npos) << bad;
  run("landmarks", &code);
  EXPECT_NE(code, 0);  // a sub-subcommand is required
}
