#include "hanimface/landmarks/placement.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/landmarks/feature_points.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"

#include <Eigen/Geometry>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <optional>
#include <set>

namespace hanimface {

PlacementPreset parse_placement_preset(const std::string& name) {
  if (name == "ict-facekit") return PlacementPreset::IctFaceKit;
  if (name == "procedural-head") return PlacementPreset::ProceduralHead;
  throw Error(fmt::format("unknown placement preset '{}' (expected ict-facekit or procedural-head)", name));
}

std::string preset_name(PlacementPreset preset) {
  return preset == PlacementPreset::IctFaceKit ? "ict-facekit" : "procedural-head";
}

namespace {

using Vec3 = Eigen::Vector3d;
constexpr double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------------------------------------------
// What the recipes read: named anchor points (with their vertex when they are one) and named vertex
// sets. Paired names end in _l (subject's left, +X) or _r.

struct Anchor {
  Vec3 p = Vec3::Zero();
  int vertex = -1;
};

struct Model {
  const Mesh* mesh = nullptr;
  std::map<std::string, Anchor> anchors;
  std::map<std::string, std::vector<int>> sets;
  Vec3 head_centre = Vec3::Zero();  // origin of the radial casts
  double unit = 1.0;                // face unit: exocanthion distance / 9 (about 1 cm on an adult)

  Vec3 pos(int v) const { return mesh->V.row(v).transpose(); }
  void at(const std::string& name, int v) {
    if (v < 0 || v >= mesh->num_vertices())
      throw Error(fmt::format("feature placement: anchor '{}' not found on the mesh", name));
    anchors[name] = {pos(v), v};
  }
  void point(const std::string& name, const Vec3& p) { anchors[name] = {p, -1}; }
  const Anchor& anchor(const std::string& name) const {
    auto it = anchors.find(name);
    if (it == anchors.end()) throw Error(fmt::format("feature placement: no anchor '{}'", name));
    return it->second;
  }
  /// Anchors of the tooth groups' biting surfaces ("occ:<set>"), once the teeth sets are in.
  void add_occlusal_anchors();
  const std::vector<int>& set(const std::string& name) const {
    auto it = sets.find(name);
    if (it == sets.end() || it->second.empty()) throw Error(fmt::format("feature placement: no vertex set '{}'", name));
    return it->second;
  }
};

// How a recipe turns its target into a vertex of its set.
enum class Op {
  Vertex,    // the anchor's own vertex (it must be in the set)
  Nearest,   // the set vertex nearest to the target
  Front,     // the outermost set vertex on the line through the target along +Z (seen from the front)
  Lateral,   // ... along the region's side (+X for the left, -X for the right)
  Radial,    // ... along the ray from the head centre through the target
  Down,      // ... along -Y (seen from below)
  Back,      // ... along -Z
  Up,        // ... along +Y
  Extreme,   // the set vertex furthest in the direction `offset` (side-adjusted)
  Occlusal,  // tooth groups: the set vertex nearest to its centroid moved to the biting extreme
};

// One line of the table. Target = a + t (b - a) + unit * (side * offset.x, offset.y, offset.z):
// offset x is lateral (away from the midline), y up, z forward, in face units.
struct Recipe {
  const char* region;
  const char* set;
  Op op;
  const char* a = nullptr;
  const char* b = nullptr;
  double t = 0.0;
  Vec3 offset = Vec3::Zero();
};

// clang-format off
// The LOE 3 recipes, left and midline regions (the right ones are mirrored). Anchor names:
// vertex_top, trichion, glabella, sellion, pronasale, subnasale, labiale_superius, stomion,
// labiale_inferius, pogonion, menton, throat, neck_front, neck_back, neck_centre, occiput, and per side
// endocanthion, exocanthion, palpebrale_superius/inferius, brow_head/peak/tail, alare, subalare,
// cheilion, gonion, tragion, pupil, ear_top, ear_back, concha, tongue_tip, tongue_back.
const Recipe kRecipes[] = {
  // forehead
  {"Mid_forehead",                       "skin", Op::Front,   "glabella", "trichion", 0.5},
  {"Glabella",                           "skin", Op::Front,   "glabella"},
  {"Nasal_root",                         "skin", Op::Front,   "sellion", "glabella", 0.2},
  {"Left_medial_forehead",               "skin", Op::Front,   "brow_head_l", "brow_peak_l", 0.5, {0, 3.0, 0}},
  {"Left_medial_superciliary_forehead",  "skin", Op::Front,   "brow_head_l", "brow_peak_l", 0.3, {0, 1.1, 0}},
  {"Left_lateral_forehead",              "skin", Op::Radial,  "brow_tail_l", nullptr, 0, {-0.3, 2.6, 0}},
  {"Left_lateral_superciliary_forehead", "skin", Op::Radial,  "brow_peak_l", "brow_tail_l", 0.6, {0, 1.1, 0}},
  // eyebrows
  {"Left_medial_eyebrow",                "skin", Op::Front,   "brow_head_l", "brow_peak_l", 0.45},
  {"Left_lateral_eyebrow",               "skin", Op::Radial,  "brow_peak_l", "brow_tail_l", 0.65},
  // eyelids, eyeball
  {"Left_upper_pretarsal_eyelid",        "skin", Op::Nearest, "palpebrale_superius_l"},
  {"Left_medial_canthus",                "skin", Op::Vertex,  "endocanthion_l"},
  {"Left_lateral_canthus",               "skin", Op::Vertex,  "exocanthion_l"},
  {"Left_upper_preseptal_eyelid",        "skin", Op::Front,   "palpebrale_superius_l", "brow_peak_l", 0.45},
  {"Left_lower_pretarsal_eyelid",        "skin", Op::Front,   "palpebrale_inferius_l", nullptr, 0, {0, -0.3, 0}},
  {"Left_lower_preseptal_eyelid",        "skin", Op::Front,   "palpebrale_inferius_l", nullptr, 0, {0, -1.0, 0}},
  {"Left_bulbar_conjunctiva",            "sclera_l", Op::Front, "pupil_l", "exocanthion_l", 0.6},
  {"Left_pupil",                         "iris_l", Op::Vertex, "pupil_l"},
  {"Left_temple",                        "skin", Op::Radial,  "brow_tail_l", "tragion_l", 0.4, {0, 0.3, 0}},
  // nose
  {"Bony_nasal_dorsum",                  "skin", Op::Front,   "sellion", "pronasale", 0.3},
  {"Cartilaginous_nasal_dorsum",         "skin", Op::Front,   "sellion", "pronasale", 0.72},
  {"Left_bony_nasal_sidewall",           "skin", Op::Front,   "sellion", "pronasale", 0.3, {0.75, 0, 0}},
  {"Left_cartilaginous_nasal_sidewall",  "skin", Op::Front,   "pronasale", "alare_l", 0.55, {0, 0.6, 0}},
  {"Nasal_tip",                          "skin", Op::Vertex,  "pronasale"},
  {"Columella",                          "skin", Op::Front,   "pronasale", "subnasale", 0.6},
  {"Left_ala",                           "skin", Op::Vertex,  "alare_l"},
  {"Left_nostril_sill",                  "skin", Op::Front,   "subalare_l", "subnasale", 0.35, {0, -0.1, 0}},
  // cheeks
  {"Left_upper_nasolabial_cheek",        "skin", Op::Front,   "alare_l", nullptr, 0, {0.7, -0.1, 0}},
  {"Left_lower_nasolabial_cheek",        "skin", Op::Front,   "alare_l", "cheilion_l", 0.6, {0.8, 0, 0}},
  {"Left_infraorbital_cheek",            "skin", Op::Front,   "palpebrale_inferius_l", nullptr, 0, {0.1, -1.9, 0}},
  {"Left_nasojugal_cheek",               "skin", Op::Front,   "endocanthion_l", "alare_l", 0.3, {0.15, 0, 0}},
  {"Left_lateral_orbital_cheek",         "skin", Op::Radial,  "exocanthion_l", nullptr, 0, {0.9, -0.2, 0}},
  {"Left_malar_cheek",                   "skin", Op::Radial,  "exocanthion_l", "alare_l", 0.5, {0.9, 0, 0}},
  {"Left_buccal_cheek",                  "skin", Op::Radial,  "cheilion_l", "gonion_l", 0.45, {0, 0.9, 0}},
  {"Left_modiolus",                      "skin", Op::Radial,  "cheilion_l", nullptr, 0, {0.9, 0.1, 0}},
  {"Left_mandibular_cheek",              "skin", Op::Radial,  "gonion_l", "pogonion", 0.3, {0, 0.7, 0}},
  {"Left_labiomandibular_cheek",         "skin", Op::Front,   "cheilion_l", nullptr, 0, {-0.1, -1.4, 0}},
  {"Left_preauricular_cheek",            "skin", Op::Lateral, "tragion_l", nullptr, 0, {0, 0, 1.4}},
  // mouth
  {"Philtrum",                           "skin", Op::Front,   "subnasale", "labiale_superius", 0.5},
  {"Left_upper_cutaneous_lip",           "skin", Op::Front,   "subalare_l", "cheilion_l", 0.3, {-0.1, 0, 0}},
  {"Mid_upper_vermillion_lip",           "skin", Op::Front,   "labiale_superius", "stomion", 0.45},
  {"Left_upper_medial_vermillion_lip",   "skin", Op::Front,   "upper_lip_mid", "cheilion_l", 0.3},
  {"Left_upper_lateral_vermillion_lip",  "skin", Op::Front,   "upper_lip_mid", "cheilion_l", 0.68, {0, 0.1, 0}},
  {"Left_oral_commissure",               "skin", Op::Vertex,  "cheilion_l"},
  {"Center_lower_vermillion_lip",        "skin", Op::Front,   "labiale_inferius", "stomion", 0.4},
  {"Left_lower_medial_vermillion_lip",   "skin", Op::Front,   "lower_lip_mid", "cheilion_l", 0.3},
  {"Left_lower_lateral_vermillion_lip",  "skin", Op::Front,   "lower_lip_mid", "cheilion_l", 0.68, {0, -0.1, 0}},
  // chin
  {"Mentolabial_sulcus",                 "skin", Op::Front,   "labiale_inferius", "pogonion", 0.45},
  {"Mental_protuberance",                "skin", Op::Vertex,  "pogonion"},
  {"Submental",                          "skin", Op::Nearest, "menton", "throat", 0.5},
  // teeth: the incisors and the molars of each arch, each point on the biting edge/surface of its
  // group (the anterior teeth are the incisors and canines, the posterior the premolars and molars)
  {"Upper_anterior_teeth",               "upper_incisors",    Op::Occlusal},
  {"Left_upper_posterior_teeth",         "upper_molars_l",    Op::Occlusal},
  {"Lower_anterior_teeth",               "lower_incisors",    Op::Occlusal},
  {"Left_lower_posterior_teeth",         "lower_molars_l",    Op::Occlusal},
  // tongue
  {"Tongue_tip",                         "tongue", Op::Vertex,  "tongue_tip"},
  {"Tongue_dorsum",                      "tongue", Op::Up,      "tongue_tip", "tongue_back", 0.4},
  {"Left_tongue_border",                 "tongue", Op::Lateral, "tongue_tip", "tongue_back", 0.4},
  // ear
  {"Left_auricle",                       "ear_l", Op::Lateral, "concha_l"},
  {"Left_tragus",                        "skin",  Op::Lateral, "tragion_l"},
  // scalp
  {"Frontal_scalp",                      "skin", Op::Radial,  "trichion", "vertex_top", 0.45},
  {"Parietal_scalp",                     "skin", Op::Radial,  "vertex_top", "occiput", 0.25},
  {"Left_temporal_scalp",                "skin", Op::Radial,  "ear_top_l", nullptr, 0, {0, 2.5, 0.5}},
  {"Occipital_scalp",                    "skin", Op::Radial,  "occiput"},
  // neck
  {"Anterior_neck",                      "skin", Op::Front,   "neck_front"},
  {"Left_lateral_neck",                  "skin", Op::Lateral, "neck_centre"},
  {"Posterior_neck",                     "skin", Op::Back,    "neck_back"},
  // The mouth's lining, halfway between a tooth group's biting surface ("occ:") and the point of
  // the lip before it ("@": a region placed above), or 0.6 units outward of the teeth for the cheek.
  {"Mid_upper_labial_mucosa",            "mouth_lining", Op::Nearest, "occ:upper_incisors", "@Mid_upper_vermillion_lip", 0.5},
  {"Left_upper_labial_mucosa",           "mouth_lining", Op::Nearest, "occ:upper_canine_l", "@Left_upper_medial_vermillion_lip", 0.5},
  {"Center_lower_labial_mucosa",         "mouth_lining", Op::Nearest, "occ:lower_incisors", "@Center_lower_vermillion_lip", 0.5},
  {"Left_lower_labial_mucosa",           "mouth_lining", Op::Nearest, "occ:lower_canine_l", "@Left_lower_medial_vermillion_lip", 0.5},
  {"Left_anterior_buccal_mucosa",        "mouth_lining", Op::Nearest, "occ:lower_premolars_l", "occ:upper_premolars_l", 0.5, {0.6, 0, 0}},
  {"Left_posterior_buccal_mucosa",       "mouth_lining", Op::Nearest, "occ:lower_molars_l", "occ:upper_molars_l", 0.5, {0.6, 0, 0}},
  // Skin between the jaw's regions: halfway between their points.
  {"Left_submandibular",                 "skin", Op::Nearest, "@Submental", "@Left_mandibular_cheek", 0.5},
  {"Left_jowl",                          "skin", Op::Nearest, "@Left_buccal_cheek", "@Left_mandibular_cheek", 0.5},
};
// clang-format on

std::string mirror_name(const std::string& name) {
  if (name.rfind("@Left_", 0) == 0) return "@Right_" + name.substr(6);
  if (name.size() > 2 && name.compare(name.size() - 2, 2, "_l") == 0) return name.substr(0, name.size() - 2) + "_r";
  return name;
}

// A tooth group's centroid moved to its biting extreme: upper teeth bite downward, lower upward.
Vec3 occlusal_target(const Model& m, const std::string& set_name) {
  const auto& set = m.set(set_name);
  Vec3 c = Vec3::Zero();
  double lo = kInf, hi = -kInf;
  for (int v : set) {
    c += m.pos(v);
    lo = std::min(lo, m.pos(v).y());
    hi = std::max(hi, m.pos(v).y());
  }
  c /= static_cast<double>(set.size());
  c.y() = set_name.rfind("upper", 0) == 0 ? lo : hi;
  return c;
}

// Ranked candidates of a recipe (best first), so that a vertex already taken can yield to the next.
std::vector<int> candidates(const Model& m, const Recipe& r, double side, bool mirrored) {
  auto name = [&](const char* n) { return mirrored ? mirror_name(n) : std::string(n); };
  const std::vector<int>& set = m.set(name(r.set));
  const Vec3 off(side * r.offset.x(), r.offset.y(), r.offset.z());
  Vec3 target = Vec3::Zero();
  if (r.a) {
    target = m.anchor(name(r.a)).p;
    if (r.b) target += r.t * (m.anchor(name(r.b)).p - target);
    target += m.unit * off;
  }
  std::vector<std::pair<double, int>> scored;
  auto ranked = [&] {
    std::stable_sort(scored.begin(), scored.end());
    std::vector<int> out;
    for (auto& [s, v] : scored) out.push_back(v);
    return out;
  };
  switch (r.op) {
    case Op::Vertex: {
      const int v = m.anchor(name(r.a)).vertex;
      if (v < 0 || std::find(set.begin(), set.end(), v) == set.end())
        throw Error(fmt::format("feature placement: anchor '{}' is not a vertex of set '{}'", name(r.a), name(r.set)));
      scored.push_back({0.0, v});
      // then its neighbours in space, should it be taken
      for (int w : set)
        if (w != v) scored.push_back({(m.pos(w) - m.pos(v)).norm() + 1e-9, w});
      return ranked();
    }
    case Op::Nearest:
      for (int v : set) scored.push_back({(m.pos(v) - target).squaredNorm(), v});
      return ranked();
    case Op::Extreme:
      for (int v : set) scored.push_back({-m.pos(v).dot(off), v});
      return ranked();
    case Op::Occlusal: {
      const Vec3 c = occlusal_target(m, name(r.set));
      for (int v : set) scored.push_back({(m.pos(v) - c).squaredNorm(), v});
      return ranked();
    }
    default:
      break;
  }
  // Casts: the outermost vertices near a line through the target.
  Vec3 origin = target, dir;
  switch (r.op) {
    case Op::Front:
      dir = Vec3::UnitZ();
      break;
    case Op::Back:
      dir = -Vec3::UnitZ();
      break;
    case Op::Up:
      dir = Vec3::UnitY();
      break;
    case Op::Down:
      dir = -Vec3::UnitY();
      break;
    case Op::Lateral:
      dir = side * Vec3::UnitX();
      break;
    default:  // Radial
      origin = m.head_centre;
      dir = (target - m.head_centre).normalized();
      break;
  }
  // Up/Down casts (the tongue) start narrow: the dorsum has a median groove, its ridges stand higher.
  const double r0 = (r.op == Op::Up || r.op == Op::Down) ? 0.2 : 0.8;
  for (double radius = r0 * m.unit; scored.empty() && radius < 8.0 * m.unit; radius *= 2.0) {
    for (int v : set) {
      const Vec3 d = m.pos(v) - origin;
      const double along = d.dot(dir);
      const double perp = (d - along * dir).norm();
      if (perp > radius || (r.op == Op::Radial && along <= 0.0)) continue;
      scored.push_back({-along + 4.0 * perp, v});
    }
  }
  if (scored.empty())
    for (int v : set) scored.push_back({(m.pos(v) - target).squaredNorm(), v});
  return ranked();
}

void Model::add_occlusal_anchors() {
  std::vector<std::string> teeth;
  for (const auto& [name, verts] : sets)
    if ((name.rfind("upper_", 0) == 0 || name.rfind("lower_", 0) == 0) && !verts.empty()) teeth.push_back(name);
  for (const auto& name : teeth) {
    const Vec3 c = occlusal_target(*this, name);
    int best = -1;
    double bd = kInf;
    for (int v : set(name))
      if ((pos(v) - c).squaredNorm() < bd) bd = (pos(v) - c).squaredNorm(), best = v;
    at("occ:" + name, best);
  }
}

std::vector<int> run_recipes(Model m) {
  m.add_occlusal_anchors();
  const auto& regions = regions_at_loe(3);
  std::vector<int> out(regions.size(), -1);
  std::set<int> used;
  auto place = [&](const Recipe& r, const std::string& region, double side, bool mirrored) {
    const Region* reg = find_region(3, region);
    if (!reg) throw Error(fmt::format("feature placement: the recipe table names '{}', not a region of LOE 3", region));
    if (out[static_cast<size_t>(reg->index)] >= 0)
      throw Error(fmt::format("feature placement: two recipes for region '{}'", region));
    for (int v : candidates(m, r, side, mirrored))
      if (used.insert(v).second) {
        out[static_cast<size_t>(reg->index)] = v;
        m.at("@" + region, v);  // later recipes may start from this region's point
        return;
      }
    throw Error(fmt::format("feature placement: no free vertex for region '{}'", region));
  };
  for (const Recipe& r : kRecipes) {
    const Region* reg = find_region(3, r.region);
    if (!reg) throw Error(fmt::format("feature placement: the recipe table names '{}', not a region of LOE 3", r.region));
    place(r, reg->name, 1.0, false);
    if (reg->side == Side::Left) {
      const Region* mir = mirror_of(*reg);
      if (!mir) throw Error(fmt::format("feature placement: region '{}' has no mirror", reg->name));
      place(r, mir->name, -1.0, true);
    }
  }
  for (size_t i = 0; i < regions.size(); ++i)
    if (out[i] < 0) throw Error(fmt::format("feature placement: no recipe for region '{}'", regions[i].name));
  return out;
}

std::vector<int> range(int first, int last) {  // inclusive, as the ICT README writes them
  std::vector<int> v(static_cast<size_t>(last - first + 1));
  std::iota(v.begin(), v.end(), first);
  return v;
}

std::vector<int> join(std::initializer_list<std::vector<int>> parts) {
  std::vector<int> out;
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

// The vertex of `set` that is outermost along `dir` near the line through `p` (as a cast recipe).
int cast(const Model& m, const std::vector<int>& set, const Vec3& p, const Vec3& dir) {
  int best = -1;
  double bs = kInf;
  for (double radius = 0.8 * m.unit; best < 0 && radius < 16.0 * m.unit; radius *= 2.0)
    for (int v : set) {
      const Vec3 d = m.pos(v) - p;
      const double along = d.dot(dir), perp = (d - along * dir).norm();
      if (perp > radius) continue;
      const double s = -along + 4.0 * perp;
      if (s < bs) bs = s, best = v;
    }
  return best;
}

int extreme(const Model& m, const std::vector<int>& set, const Vec3& dir) {
  int best = -1;
  double bs = -kInf;
  for (int v : set)
    if (m.pos(v).dot(dir) > bs) bs = m.pos(v).dot(dir), best = v;
  return best;
}

int nearest(const Model& m, const std::vector<int>& set, const Vec3& p) {
  int best = -1;
  double bd = kInf;
  for (int v : set)
    if ((m.pos(v) - p).squaredNorm() < bd) bd = (m.pos(v) - p).squaredNorm(), best = v;
  return best;
}

// Anchors every mesh derives the same way once its landmarks and sets are in: the lip middles,
// tongue ends, hairline, occiput, ear points from the ear sets, head centre.
void derive_common(Model& m, double neck_y) {
  const auto& skin = m.set("skin");
  auto A = [&](const char* n) { return m.anchor(n).p; };
  m.point("upper_lip_mid", A("labiale_superius") + 0.45 * (A("stomion") - A("labiale_superius")));
  m.point("lower_lip_mid", A("labiale_inferius") + 0.4 * (A("stomion") - A("labiale_inferius")));
  // Hairline: facial thirds, trichion-glabella = 0.85 glabella-subnasale.
  const Vec3 g = A("glabella");
  m.at("trichion", cast(m, skin, Vec3(0, g.y() + 0.85 * (g.y() - A("subnasale").y()), g.z()), Vec3::UnitZ()));
  // Ears: top, back and concha from each ear set; head centre between the tragions, raised.
  for (const char* s : {"_l", "_r"}) {
    const std::string sf(s);
    const auto& ear = m.set("ear" + sf);
    const double side = sf == "_l" ? 1.0 : -1.0;
    const int top = extreme(m, ear, Vec3::UnitY());
    const int bottom = extreme(m, ear, -Vec3::UnitY());
    const int back = extreme(m, ear, -Vec3::UnitZ());
    m.at("ear_top" + sf, top);
    m.at("ear_back" + sf, back);
    m.point("concha" + sf, m.pos(top) + 0.6 * (m.pos(bottom) - m.pos(top)) + Vec3(0, 0, 0.15 * m.unit));
    (void)side;
  }
  m.head_centre = 0.5 * (A("tragion_l") + A("tragion_r")) + Vec3(0, 2.0 * m.unit, 0);
  m.head_centre.x() = 0.0;
  m.at("vertex_top", cast(m, skin, m.head_centre, Vec3::UnitY()));
  m.point("occiput", m.head_centre + Vec3(0, 1.0 * m.unit, -10.0 * m.unit));
  // Neck: a horizontal section at neck_y; centre halfway between its front and back.
  const int front = cast(m, skin, Vec3(0, neck_y, 0), Vec3::UnitZ());
  const int back = cast(m, skin, Vec3(0, neck_y, 0), -Vec3::UnitZ());
  const Vec3 c(0, neck_y, 0.5 * (m.pos(front).z() + m.pos(back).z()));
  m.point("neck_centre", c);
  m.point("neck_front", Vec3(0, neck_y, c.z()));
  m.at("throat", front);
  m.point("neck_back", Vec3(0, neck_y + 1.0 * m.unit, c.z()));
}

// Teeth groups, left/right by the sign of x, from tooth vertex lists ordered from the midline
// (index 0 = central incisor ... 5+ = molars). `teeth[side][k]`.
void add_teeth(Model& m, const std::string& arch, const std::vector<std::vector<int>> (&teeth)[2]) {
  std::vector<int> incisors;
  for (int s = 0; s < 2; ++s) {
    const std::string sf = s == 0 ? "_l" : "_r";
    const auto& t = teeth[s];
    incisors = join({incisors, t[0], t[1]});
    m.sets[arch + "_canine" + sf] = t[2];
    m.sets[arch + "_premolars" + sf] = join({t[3], t[4]});
    std::vector<int> molars;
    for (size_t k = 5; k < t.size(); ++k) molars = join({molars, t[k]});
    m.sets[arch + "_molars" + sf] = molars;
  }
  m.sets[arch + "_incisors"] = incisors;
}

void add_tongue_ends(Model& m) {
  const auto& tongue = m.set("tongue");
  m.at("tongue_tip", extreme(m, tongue, Vec3::UnitZ()));
  Vec3 back = m.pos(extreme(m, tongue, -Vec3::UnitZ()));
  back.x() = m.anchor("tongue_tip").p.x();  // the midline through the tip
  m.point("tongue_back", back);
}

// Ear set: skin vertices of one side within `depth` of the outermost skin x in the ear band
// (y in [y_lo, y_hi], z below z_hi), i.e. the auricle standing off the side of the head.
std::vector<int> ear_set(const Model& m, double side, double y_lo, double y_hi, double z_hi, double depth) {
  const auto& skin = m.set("skin");
  double xmax = 0.0;
  auto in_band = [&](int v) {
    const Vec3 p = m.pos(v);
    return side * p.x() > 0 && p.y() >= y_lo && p.y() <= y_hi && p.z() <= z_hi;
  };
  for (int v : skin)
    if (in_band(v)) xmax = std::max(xmax, side * m.pos(v).x());
  std::vector<int> out;
  for (int v : skin)
    if (in_band(v) && side * m.pos(v).x() >= xmax - depth) out.push_back(v);
  return out;
}

// ---------------------------------------------------------------------------------------------------
// ICT-FaceKit. Facts from ICT-FaceKit's README (../shared/data/ict-facekit/README.md), 0-based
// inclusive vertex ranges: Face [0:9408], Head and Neck [9409:11247], Gums and tongue
// [14062:17038], Eyeball left [21451:23020] = Sclera left [21451:22220] + Iris left
// [22221:23020], Eyeball right [23021:24590] = Sclera right [23021:23790] + Iris right
// [23791:24590], and the 32 teeth (table "Teeth Details", ranges below). Multi-PIE 68 landmark
// vertices (README "Facial Landmarks", = vertex_indices.json idx_to_landmark_verts), and the left
// extended jawline. Subject's left is +X in ICT-FaceKit too (Multi-PIE 0-7 lie at -X).

constexpr int kIctVertices = 26719;
constexpr int kIctLandmarks[68] = {1225, 1888, 1052, 367,  1719, 1722, 2199, 1447, 966,  3661, 4390, 3927, 3924, 2608,
                                   3272, 4088, 3443, 268,  493,  1914, 2044, 1401, 3615, 4240, 4114, 2734, 2509, 978,
                                   4527, 4942, 4857, 1140, 2075, 1147, 4269, 3360, 1507, 1542, 1537, 1528, 1518, 1511,
                                   3742, 3751, 3756, 3721, 3725, 3732, 5708, 5695, 2081, 0,    4275, 6200, 6213, 6346,
                                   6461, 5518, 5957, 5841, 5702, 5711, 5533, 6216, 6207, 6470, 5517, 5966};
constexpr int kIctLeftExtendedJawline[17] = {3041, 3661, 3042, 4390, 3880, 3022, 3085, 2484, 4102,
                                             4036, 3061, 2253, 3466, 3490, 3493, 3496, 3498};
constexpr int kIctRightExtendedJawline[17] = {1280, 1278, 1275, 1272, 1248, 12,  820,  1834, 1902,
                                              243,  844,  781,  1673, 2199, 801, 1447, 800};
// Teeth Details, #0..#31: upper left 3rd molar .. upper left central incisor, upper right central
// incisor .. upper right 3rd molar, then the lower arch in the same order.
constexpr int kIctTeeth[32][2] = {{17039, 17229}, {17230, 17415}, {17416, 17606}, {17607, 17729}, {17730, 17894}, {17895, 17990},
                                  {17991, 18066}, {18067, 18142}, {18143, 18218}, {18219, 18294}, {18295, 18390}, {18391, 18555},
                                  {18556, 18678}, {18679, 18869}, {18870, 19055}, {19056, 19246}, {19247, 19425}, {19426, 19601},
                                  {19602, 19813}, {19814, 19951}, {19952, 20078}, {20079, 20168}, {20169, 20262}, {20263, 20348},
                                  {20349, 20434}, {20435, 20528}, {20529, 20618}, {20619, 20745}, {20746, 20883}, {20884, 21095},
                                  {21096, 21271}, {21272, 21450}};

// The vertices of the UV chart (texture island) of the polygons within [first, last] that holds
// `seed`: ICT's "Gums and tongue" part is one connected surface whose tongue is its own chart.
std::vector<int> uv_chart(const Mesh& mesh, int first, int last, int seed) {
  if (mesh.poly_uv.size() != mesh.poly_vertices.size() || mesh.UV.rows() == 0)
    throw Error("ict-facekit placement: the mesh has no UVs (the tongue is found by its texture chart)");
  std::vector<int> parent(static_cast<size_t>(mesh.UV.rows()));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[static_cast<size_t>(x)] != x)
      x = parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
    return x;
  };
  std::vector<int> polys;
  for (int p = 0; p < mesh.num_polygons(); ++p) {
    auto pv = mesh.polygon(p);
    if (!std::all_of(pv.begin(), pv.end(), [&](int v) { return v >= first && v <= last; })) continue;
    polys.push_back(p);
    const int o = mesh.poly_offsets[static_cast<size_t>(p)];
    for (size_t k = 1; k < pv.size(); ++k)
      parent[static_cast<size_t>(find(mesh.poly_uv[static_cast<size_t>(o) + k]))] = find(mesh.poly_uv[static_cast<size_t>(o)]);
  }
  int chart = -1;
  for (int p : polys) {
    auto pv = mesh.polygon(p);
    for (size_t k = 0; k < pv.size() && chart < 0; ++k)
      if (pv[k] == seed) chart = find(mesh.poly_uv[static_cast<size_t>(mesh.poly_offsets[static_cast<size_t>(p)]) + k]);
  }
  std::set<int> out;
  for (int p : polys)
    if (find(mesh.poly_uv[static_cast<size_t>(mesh.poly_offsets[static_cast<size_t>(p)])]) == chart)
      for (int v : mesh.polygon(p)) out.insert(v);
  return {out.begin(), out.end()};
}

// The jawline vertex where the jaw line turns most sharply: the angle of the mandible.
int sharpest_turn(const Model& m, const int (&line)[17]) {
  int best = line[8];
  double best_angle = -1.0;
  for (int i = 2; i + 2 < 17; ++i) {
    const Vec3 a = (m.pos(line[i]) - m.pos(line[i - 2])).normalized();
    const Vec3 b = (m.pos(line[i + 2]) - m.pos(line[i])).normalized();
    const double angle = std::acos(std::clamp(a.dot(b), -1.0, 1.0));
    if (angle > best_angle) best_angle = angle, best = line[i];
  }
  return best;
}

Model ict_model(const Mesh& mesh) {
  if (mesh.num_vertices() != kIctVertices)
    throw Error(fmt::format("ict-facekit placement: the mesh has {} vertices, the ICT-FaceKit topology {}", mesh.num_vertices(),
                            kIctVertices));
  Model m;
  m.mesh = &mesh;
  auto L = [&](int i) { return m.pos(kIctLandmarks[i]); };
  auto mid = [&](int i, int j) { return Vec3(0.5 * (L(i) + L(j))); };
  m.unit = (L(45) - L(36)).norm() / 9.0;
  m.sets["skin"] = join({range(0, 9408), range(9409, 11247)});
  m.sets["mouth_lining"] = range(11248, 13293);  // README: Mouth socket [11248:13293]
  m.sets["sclera_l"] = range(21451, 22220);
  m.sets["iris_l"] = range(22221, 23020);
  m.sets["sclera_r"] = range(23021, 23790);
  m.sets["iris_r"] = range(23791, 24590);
  const auto& skin = m.sets["skin"];
  // Multi-PIE: 8 chin, 21/22 brow heads, 27 nasal bridge top, 30 tip, 31-35 nostril base,
  // 36-41 right eye, 42-47 left eye, 48-59 outer lips (54 = left corner), 60-67 inner lips.
  m.at("sellion", kIctLandmarks[27]);
  m.at("pronasale", kIctLandmarks[30]);
  m.at("subnasale", kIctLandmarks[33]);
  m.at("labiale_superius", kIctLandmarks[51]);
  m.at("labiale_inferius", kIctLandmarks[57]);
  m.point("stomion", mid(62, 66));
  m.at("glabella", cast(m, skin, mid(21, 22), Vec3::UnitZ()));
  {  // pogonion: the most forward midline skin point between the lower lip and the chin (landmark 8)
    std::vector<int> chin;
    for (int v : skin)
      if (std::abs(m.pos(v).x()) < 0.3 * m.unit && m.pos(v).y() < L(57).y() - 1.2 * m.unit && m.pos(v).y() > L(8).y())
        chin.push_back(v);
    m.at("pogonion", extreme(m, chin, Vec3::UnitZ()));
  }
  {  // menton: the lowest midline point of the chin, behind landmark 8
    std::vector<int> chin;
    for (int v : skin)
      if (std::abs(m.pos(v).x()) < 0.3 * m.unit && m.pos(v).z() > L(8).z() - 3.0 * m.unit &&
          m.pos(v).y() > L(8).y() - 3.0 * m.unit)
        chin.push_back(v);
    m.at("menton", extreme(m, chin, -Vec3::UnitY()));
  }
  struct SideLm {
    const char* sf;
    int endo, exo, sup0, sup1, inf0, inf1, brow_head, brow_peak, brow_tail, nostril, corner;
    const int (&jaw)[17];
  };
  const SideLm sides[2] = {{"_l", 42, 45, 43, 44, 46, 47, 22, 24, 26, 35, 54, kIctLeftExtendedJawline},
                           {"_r", 39, 36, 38, 37, 40, 41, 21, 19, 17, 31, 48, kIctRightExtendedJawline}};
  for (const SideLm& s : sides) {
    const std::string sf = s.sf;
    const double side = sf == "_l" ? 1.0 : -1.0;
    m.at("endocanthion" + sf, kIctLandmarks[s.endo]);
    m.at("exocanthion" + sf, kIctLandmarks[s.exo]);
    m.point("palpebrale_superius" + sf, mid(s.sup0, s.sup1));
    m.point("palpebrale_inferius" + sf, mid(s.inf0, s.inf1));
    m.point("brow_head" + sf, L(s.brow_head));
    m.point("brow_peak" + sf, L(s.brow_peak));
    m.point("brow_tail" + sf, L(s.brow_tail));
    m.at("subalare" + sf, kIctLandmarks[s.nostril]);
    m.at("cheilion" + sf, kIctLandmarks[s.corner]);
    // alare: the widest point of the alar wing, above and beside the nostril base
    m.at("alare" + sf, cast(m, skin, L(s.nostril) + m.unit * Vec3(0, 0.45, 0), side * Vec3::UnitX()));
    m.at("gonion" + sf, sharpest_turn(m, s.jaw));
    const std::string iris = "iris" + sf;
    m.at("pupil" + sf, extreme(m, m.sets[iris], Vec3::UnitZ()));
    // the auricle: between nostril and upper-lid level, behind the top of the jaw contour
    m.sets["ear" + sf] = ear_set(m, side, L(33).y() - 1.0 * m.unit, L(s.exo).y() + 1.0 * m.unit,
                                 m.pos(s.jaw[16]).z() - 1.5 * m.unit, 1.2 * m.unit);
  }
  for (const char* sf : {"_l", "_r"}) {
    const std::string s(sf);
    const double side = s == "_l" ? 1.0 : -1.0;
    // tragion: the notch above the tragus, in front of the concha
    const auto& ear = m.sets["ear" + s];
    const Vec3 top = m.pos(extreme(m, ear, Vec3::UnitY())), bottom = m.pos(extreme(m, ear, -Vec3::UnitY()));
    const Vec3 concha = top + 0.6 * (bottom - top);
    m.at("tragion" + s, cast(m, skin, concha + m.unit * Vec3(0, 0.3, 0.9), side * Vec3::UnitX()));
  }
  // teeth, ordered from the midline outward per side
  std::vector<std::vector<int>> upper[2], lower[2];
  for (int k = 0; k < 8; ++k) {
    upper[0].push_back(range(kIctTeeth[7 - k][0], kIctTeeth[7 - k][1]));    // left: #7 .. #0
    upper[1].push_back(range(kIctTeeth[8 + k][0], kIctTeeth[8 + k][1]));    // right: #8 .. #15
    lower[0].push_back(range(kIctTeeth[23 - k][0], kIctTeeth[23 - k][1]));  // left: #23 .. #16
    lower[1].push_back(range(kIctTeeth[24 + k][0], kIctTeeth[24 + k][1]));  // right: #24 .. #31
  }
  add_teeth(m, "upper", upper);
  add_teeth(m, "lower", lower);
  {  // tongue: the UV chart of "Gums and tongue" at the stomion's height, 1 unit behind the lower incisors
    Vec3 c = Vec3::Zero();
    for (int v : m.sets["lower_incisors"]) c += m.pos(v);
    c /= static_cast<double>(m.sets["lower_incisors"].size());
    const Vec3 target(0, m.anchor("stomion").p.y(), c.z() - 1.0 * m.unit);
    m.sets["tongue"] = uv_chart(mesh, 14062, 17038, nearest(m, range(14062, 17038), target));
  }
  add_tongue_ends(m);
  derive_common(m, m.anchor("menton").p.y() - 3.5 * m.unit);
  return m;
}

// ---------------------------------------------------------------------------------------------------
// Procedural head: its named landmarks (head.hpp) and parts.

Model procedural_model(const ProceduralHead& head) {
  const Mesh& mesh = head.shapes.neutral;
  Model m;
  m.mesh = &mesh;
  auto part = [&](const char* name) {
    const HeadPart* p = head.part(name);
    if (!p) throw Error(fmt::format("procedural-head placement: the head has no part '{}'", name));
    return range(p->first_vertex, p->first_vertex + p->vertex_count - 1);
  };
  auto lm = [&](const std::string& name) {
    const int v = head.landmark(name);
    if (v < 0) throw Error(fmt::format("procedural-head placement: the head has no landmark '{}'", name));
    return v;
  };
  m.sets["skin"] = part("skin");
  {  // the mouth's lining: the polygons of material mouth_inner (head.cpp's cavity behind the lips)
    std::set<int> lining;
    if (static_cast<int>(mesh.poly_part.size()) == mesh.num_polygons())
      for (int p = 0; p < mesh.num_polygons(); ++p)
        if (mesh.parts[static_cast<size_t>(mesh.poly_part[static_cast<size_t>(p)])].material == "mouth_inner")
          for (int v : mesh.polygon(p)) lining.insert(v);
    m.sets["mouth_lining"] = {lining.begin(), lining.end()};
  }
  const auto& skin = m.sets["skin"];
  m.unit = (m.pos(lm("l_exocanthion")) - m.pos(lm("r_exocanthion"))).norm() / 9.0;
  for (const char* n :
       {"sellion", "pronasale", "subnasale", "labiale_superius", "stomion", "labiale_inferius", "pogonion", "menton", "glabella"})
    m.at(n, lm(n));
  for (const char* sf : {"_l", "_r"}) {
    const std::string s(sf), pre = s == "_l" ? "l_" : "r_";
    const double side = s == "_l" ? 1.0 : -1.0;
    for (const char* n : {"endocanthion", "exocanthion", "cheilion", "alare", "gonion", "tragion"}) m.at(n + s, lm(pre + n));
    m.point("palpebrale_superius" + s, m.pos(lm(pre + "palpebrale_superius")));
    m.point("palpebrale_inferius" + s, m.pos(lm(pre + "palpebrale_inferius")));
    // Brows: head.cpp colours them along y = 2.45 + 0.35 sin(pi (|x| - 1.2) / 3.6), |x| in 1.2..4.8.
    auto brow = [&](double x) {
      return Vec3(side * x, 2.45 + 0.35 * std::sin(M_PI * std::clamp((x - 1.2) / 3.6, 0.0, 1.0)), 8.0);
    };
    m.point("brow_head" + s, brow(1.45));
    m.point("brow_peak" + s, brow(3.0));
    m.point("brow_tail" + s, brow(4.55));
    // subalare: the alar base on the lip, below and inside the alare
    m.at("subalare" + s, cast(m, skin, m.pos(lm(pre + "alare")) + m.unit * Vec3(-side * 0.45, -0.45, 0), Vec3::UnitZ()));
    // eyeball: iris within 0.5 rad of the front pole about the eyeball centre (as head.cpp colours it)
    const auto ball = part(s == "_l" ? "eyeball_left" : "eyeball_right");
    Vec3 c = Vec3::Zero();
    for (int v : ball) c += m.pos(v);
    c /= static_cast<double>(ball.size());
    const int front = lm(pre + "eyeball_front");
    const Vec3 axis = (m.pos(front) - c).normalized();
    std::vector<int> iris, sclera;
    for (int v : ball) ((m.pos(v) - c).normalized().dot(axis) > std::cos(0.5) ? iris : sclera).push_back(v);
    m.sets["iris" + s] = iris;
    m.sets["sclera" + s] = sclera;
    m.at("pupil" + s, front);
    // the auricle around the tragion
    const Vec3 tr = m.pos(lm(pre + "tragion"));
    m.sets["ear" + s] = ear_set(m, side, tr.y() - 3.5, tr.y() + 3.5, tr.z() + 0.3, 1.0 * m.unit);
  }
  // teeth: each tooth is a connected component of its arch; per side, ordered by distance along
  // the arch from the midline front (largest z first).
  const Adjacency adj = vertex_adjacency(mesh);
  const Components comps = connected_components(adj);
  for (const char* arch : {"upper", "lower"}) {
    std::map<int, std::vector<int>> by_comp;
    for (int v : part(std::string(arch) == "upper" ? "teeth_upper" : "teeth_lower")) by_comp[comps.label[v]].push_back(v);
    std::vector<std::vector<int>> teeth[2];
    std::vector<std::pair<double, std::vector<int>>> sorted[2];
    for (auto& [c, verts] : by_comp) {
      Vec3 centre = Vec3::Zero();
      for (int v : verts) centre += m.pos(v);
      centre /= static_cast<double>(verts.size());
      sorted[centre.x() > 0 ? 0 : 1].push_back({-centre.z(), verts});
    }
    for (int s = 0; s < 2; ++s) {
      std::sort(sorted[s].begin(), sorted[s].end());
      for (auto& [z, verts] : sorted[s]) teeth[s].push_back(verts);
      if (teeth[s].size() < 6)
        throw Error(
            fmt::format("procedural-head placement: {} teeth on one side of the {} arch (6 expected)", teeth[s].size(), arch));
    }
    add_teeth(m, arch, teeth);
  }
  m.sets["tongue"] = part("tongue");
  add_tongue_ends(m);
  double bottom = kInf;
  for (int v : skin) bottom = std::min(bottom, m.pos(v).y());
  derive_common(m, 0.5 * (m.anchor("menton").p.y() + bottom));
  return m;
}

}  // namespace

std::vector<int> place_ict_facekit_loe3(const Mesh& mesh) { return run_recipes(ict_model(mesh)); }

std::vector<int> place_procedural_head_loe3(const ProceduralHead& head) { return run_recipes(procedural_model(head)); }

std::vector<int> points_from_labels(const Mesh& mesh, const Eigen::VectorXi& labels, int num_regions) {
  const int n = mesh.num_vertices();
  if (labels.size() != n) throw Error(fmt::format("points_from_labels: {} labels for {} vertices", labels.size(), n));
  for (int v = 0; v < n; ++v)
    if (labels[v] < -1 || labels[v] >= num_regions)
      throw Error(
          fmt::format("points_from_labels: vertex {} has label {} (regions 0..{}, -1 = none)", v, labels[v], num_regions - 1));
  Eigen::VectorXd area = Eigen::VectorXd::Zero(n);
  for (int f = 0; f < mesh.num_triangles(); ++f) {
    const Vec3 a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    const double third = (b - a).cross(c - a).norm() / 6.0;
    for (int k = 0; k < 3; ++k) area[mesh.F(f, k)] += third;
  }
  const size_t R = static_cast<size_t>(std::max(num_regions, 0));
  std::vector<Vec3> weighted(R, Vec3::Zero()), plain(R, Vec3::Zero());
  std::vector<double> wsum(R, 0.0);
  std::vector<int> count(R, 0);
  for (int v = 0; v < n; ++v) {
    if (labels[v] < 0) continue;
    const size_t r = static_cast<size_t>(labels[v]);
    weighted[r] += area[v] * mesh.V.row(v).transpose();
    wsum[r] += area[v];
    plain[r] += mesh.V.row(v).transpose();
    ++count[r];
  }
  std::vector<Vec3> centroid(R);
  for (size_t r = 0; r < R; ++r) {
    if (count[r] == 0) throw Error(fmt::format("points_from_labels: region {} has no vertex", r));
    centroid[r] = wsum[r] > 0.0 ? Vec3(weighted[r] / wsum[r]) : Vec3(plain[r] / count[r]);
  }
  std::vector<int> best(R, -1);
  std::vector<double> bd(R, kInf);
  for (int v = 0; v < n; ++v) {
    if (labels[v] < 0) continue;
    const size_t r = static_cast<size_t>(labels[v]);
    const double d = (mesh.V.row(v).transpose() - centroid[r]).squaredNorm();
    // A later vertex must be nearer by more than rounding: on a mirror-symmetric mesh a centroid on
    // the midline is equally far from a left and a right vertex, and which one wins must not
    // depend on the compiler's floating-point contraction.
    if (d < bd[r] * (1.0 - 1e-9)) bd[r] = d, best[r] = v;
  }
  return best;
}

std::vector<int> coarsen_feature_vertices(const Mesh& mesh, const std::vector<int>& loe3, int loe,
                                          const std::vector<bool>& eligible) {
  if (loe < 1 || loe > 3) throw Error(fmt::format("level of expression {} (expected 1, 2 or 3)", loe));
  if (loe3.size() != regions_at_loe(3).size())
    throw Error(fmt::format("{} LOE 3 feature vertices, {} expected", loe3.size(), regions_at_loe(3).size()));
  if (loe == 3) return loe3;
  PartitionOptions opt;
  opt.method = PartitionMethod::Expand;
  opt.orphans = OrphanRule::NearestFeature;
  opt.progress = false;
  // Points on vertices that may not carry a coarse point (the mouth's lining of ICT-FaceKit) do
  // not seed the partition either: their regions would take lip and cheek skin that a coarse
  // region's centroid should keep.
  std::vector<int> seeds, seed_region;
  for (size_t r = 0; r < loe3.size(); ++r)
    if (eligible.empty() || eligible[static_cast<size_t>(loe3[r])]) {
      seeds.push_back(loe3[r]);
      seed_region.push_back(static_cast<int>(r));
    }
  const Partition part = partition_mesh(mesh, seeds, nullptr, opt);
  const std::vector<int> map = coarsening_map(3, loe);
  Eigen::VectorXi coarse(part.labels.size());
  for (Eigen::Index v = 0; v < part.labels.size(); ++v)
    coarse[v] = part.labels[v] < 0 || (!eligible.empty() && !eligible[static_cast<size_t>(v)])
                    ? -1
                    : map[static_cast<size_t>(seed_region[static_cast<size_t>(part.labels[v])])];
  return points_from_labels(mesh, coarse, static_cast<int>(regions_at_loe(loe).size()));
}

std::optional<PlacementPreset> detect_placement_preset(const Mesh& mesh) {
  if (mesh.num_vertices() == 26719 && mesh.UV.rows() > 0) return PlacementPreset::IctFaceKit;
  const Mesh& head = make_procedural_head().shapes.neutral;
  if (mesh.num_vertices() == head.num_vertices() && position_hash(mesh.V) == position_hash(head.V))
    return PlacementPreset::ProceduralHead;
  return std::nullopt;
}

FeaturePoints place_feature_points(const Mesh& mesh, PlacementPreset preset, int loe) {
  if (loe < 1 || loe > 3) throw Error(fmt::format("level of expression {} (expected 1, 2 or 3)", loe));
  std::vector<int> loe3;
  std::vector<bool> eligible;
  if (preset == PlacementPreset::IctFaceKit) {
    loe3 = place_ict_facekit_loe3(mesh);
    // README ranges: Face, Head and Neck [0:11247]; Gums and tongue [14062:17038]; Teeth and the
    // eyeballs [17039:24590]. Not the sockets, lacrimal fluid, eye blend/occlusion or lashes.
    eligible.assign(static_cast<size_t>(mesh.num_vertices()), false);
    for (int v = 0; v < mesh.num_vertices(); ++v) eligible[static_cast<size_t>(v)] = v <= 11247 || (v >= 14062 && v <= 24590);
  } else {
    const ProceduralHead head = make_procedural_head();
    const Mesh& ref = head.shapes.neutral;
    if (ref.num_vertices() != mesh.num_vertices() || position_hash(ref.V) != position_hash(mesh.V))
      throw Error(
          fmt::format("procedural-head placement: the mesh ({} vertices, hash {}) is not the default procedural head "
                      "({} vertices, hash {})",
                      mesh.num_vertices(), position_hash_hex(mesh.V), ref.num_vertices(), position_hash_hex(ref.V)));
    loe3 = place_procedural_head_loe3(head);
  }
  return make_feature_points(mesh, loe, coarsen_feature_vertices(mesh, loe3, loe, eligible));
}

FeaturePoints feature_points_from_labels(const Mesh& mesh, const RegionLabels& labels, int loe) {
  const auto& regions = regions_at_loe(loe);
  if (labels.labels.size() != mesh.num_vertices())
    throw Error(fmt::format("{} labels for a mesh of {} vertices", labels.labels.size(), mesh.num_vertices()));
  std::vector<int> to_catalog(static_cast<size_t>(labels.num_regions()), -1);
  std::vector<int> seen(regions.size(), -1);
  for (int i = 0; i < labels.num_regions(); ++i) {
    const std::string& name = labels.region_names[static_cast<size_t>(i)];
    const Region* r = find_region(loe, name);
    if (!r) throw Error(fmt::format("labels region {} '{}' is not a region of LOE {}", i, name, loe));
    if (seen[static_cast<size_t>(r->index)] >= 0)
      throw Error(fmt::format("labels regions {} and {} are both '{}'", seen[static_cast<size_t>(r->index)], i, r->name));
    seen[static_cast<size_t>(r->index)] = i;
    to_catalog[static_cast<size_t>(i)] = r->index;
  }
  for (size_t r = 0; r < regions.size(); ++r)
    if (seen[r] < 0) throw Error(fmt::format("region '{}' of LOE {} is not in the labels", regions[r].name, loe));
  Eigen::VectorXi mapped(labels.labels.size());
  for (Eigen::Index v = 0; v < labels.labels.size(); ++v) {
    const int l = labels.labels[v];
    if (l < -1 || l >= labels.num_regions())
      throw Error(fmt::format("vertex {} has label {} (0..{}, -1)", v, l, labels.num_regions() - 1));
    mapped[v] = l < 0 ? -1 : to_catalog[static_cast<size_t>(l)];
  }
  std::vector<int> pts;
  try {
    pts = points_from_labels(mesh, mapped, static_cast<int>(regions.size()));
  } catch (const Error& e) {
    throw Error(fmt::format("{} (LOE {} catalog order)", e.what(), loe));
  }
  return make_feature_points(mesh, loe, pts);
}

}  // namespace hanimface
