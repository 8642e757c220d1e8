#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_import_internal.hpp"
#include "hanimface/mesh/mesh.hpp"

#include <fmt/format.h>
#include <Eigen/Geometry>
#include <pugixml.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace hanimface::x3d_internal {

// ---- expressions ----------------------------------------------------------------------------

namespace {

std::string strip(const std::string& name, std::initializer_list<std::string> owners) {
  for (const std::string& o : owners)
    if (!o.empty() && name.size() > o.size() + 1 && starts_with_ci(name, o + "_")) return name.substr(o.size() + 1);
  return name;
}

}  // namespace

struct PendingDisplacer {
  const DisplacerRef* ref;
  const Block* block;
  std::string name, interpolator;
};

struct DisplacerGroup {
  std::string name, interpolator;
  std::vector<std::pair<int, Eigen::Vector3d>> moves;  // unwelded vertex, displacement
};

struct DisplacerGroups {
  std::vector<DisplacerGroup> groups;
  std::map<std::pair<std::string, std::string>, size_t> group_of;
  std::vector<std::string> no_coordinates;  // displacers dropped for want of coordinates
};

void Importer::build_expressions() {
  std::vector<PendingDisplacer> pending = pending_displacers(weight_drivers());
  join_unrouted(pending);
  std::vector<DisplacerGroup> groups = group_displacers(pending);
  if (!result_.exact) name_generic_groups(groups);
  fill_deltas(groups);
}

// ROUTE targets: displacer DEF -> interpolator DEF.
std::map<std::string, std::string> Importer::weight_drivers() {
  std::map<std::string, std::string> driver;
  for (pugi::xpath_node xn : doc_.select_nodes("//ROUTE")) {
    const pugi::xml_node r = xn.node();
    const std::string to_field = r.attribute("toField").value();
    if (to_field != "weight" && to_field != "set_weight") continue;
    const std::string from = r.attribute("fromNode").value();
    const auto it = defs_.find(from);
    if (it == defs_.end() || std::strcmp(it->second.name(), "ScalarInterpolator") != 0) {
      warn_once("route:" + from, fmt::format("line {}: ROUTE to a displacer weight from '{}', which is not a DEF'd "
                                             "ScalarInterpolator: ignored",
                                             line_of(r), from));
      continue;
    }
    driver[r.attribute("toNode").value()] = from;
  }
  return driver;
}

// The displacers of every segment and of the skin, with the coordinates they index, their
// expression name (the owner's prefix stripped) and their driver.
std::vector<PendingDisplacer> Importer::pending_displacers(const std::map<std::string, std::string>& driver) {
  std::vector<PendingDisplacer> pending;
  auto collect = [&](const DisplacerRef& d, const Block* block, const std::string& region) {
    const pugi::xml_node n = d.node;
    const std::string def = n.attribute("DEF").value();
    std::string name = n.attribute("name").value();
    name = name.empty() ? strip(def, {d.owner, d.owner_alt, region}) : strip(name, {d.owner, d.owner_alt, region});
    if (name.empty()) name = "displacer";
    const auto dr = driver.find(def);
    pending.push_back({&d, block, name, dr == driver.end() ? std::string() : dr->second});
  };
  for (Seg& s : segs_) {
    const Block* block = nullptr;
    if (s.coord_field) {
      for (const Block& b : s.blocks)
        if (b.coord == s.coord_field) block = &b;
      // A segment without geometry whose coord is the humanoid's skin coordinates: its displacers
      // move the skin (H-Anim's skinned humanoids, JoeKick).
      if (!block && s.blocks.empty())
        for (const Block& b : skin_.blocks)
          if (b.coord == s.coord_field) block = &b;
      if (!block && !s.displacers.empty() && !s.blocks.empty())
        warn_once("coordfield:" + s.out.name,
                  fmt::format("line {}: segment '{}': its coord is not the Coordinate of its geometry; displacers index "
                              "the first geometry",
                              line_of(s.element), s.out.name));
    }
    if (!block && !s.blocks.empty()) block = &s.blocks.front();
    for (const DisplacerRef& d : s.displacers) collect(d, block, s.out.region);
  }
  if (!skin_displacers_.empty()) {
    const Block* block = nullptr;
    for (const Block& b : skin_.blocks)
      if (b.coord == skin_coord_) block = &b;
    if (!block && !skin_.blocks.empty()) block = &skin_.blocks.front();
    for (const DisplacerRef& d : skin_displacers_) collect(d, block, {});
  }
  return pending;
}

// A displacer left out of the ROUTEs while every routed displacer of its name has one driver
// (JinLipCornerPuller's left_upper_vermillion_lip001): it belongs to that driver's set.
void Importer::join_unrouted(std::vector<PendingDisplacer>& pending) {
  std::map<std::string, std::set<std::string>> drivers_of_name;
  for (const PendingDisplacer& p : pending)
    if (!p.interpolator.empty()) drivers_of_name[p.name].insert(p.interpolator);
  for (PendingDisplacer& p : pending) {
    if (!p.interpolator.empty()) continue;
    const auto it = drivers_of_name.find(p.name);
    if (it == drivers_of_name.end() || it->second.size() != 1) continue;
    p.interpolator = *it->second.begin();
    result_.warnings.push_back(fmt::format(
        "line {}: {} has no ROUTE to its weight while every other '{}' displacer is driven by '{}': joined to that set",
        line_of(p.ref->where), label(p.ref->node), p.name, p.interpolator));
  }
}

// The displacers grouped by name and driver; those without coordinates are dropped, listed in
// one warning.
std::vector<DisplacerGroup> Importer::group_displacers(const std::vector<PendingDisplacer>& pending) {
  DisplacerGroups out;
  std::vector<std::string>& no_coordinates = out.no_coordinates;
  for (const PendingDisplacer& p : pending) add_displacer(p, out);
  if (!no_coordinates.empty()) {
    std::string list;
    for (size_t i = 0; i < no_coordinates.size() && i < 8; ++i) list += (i ? ", " : "") + no_coordinates[i];
    if (no_coordinates.size() > 8) list += fmt::format(", ... ({} more)", no_coordinates.size() - 8);
    result_.warnings.push_back(fmt::format("{} displacer{} in segments without geometry dropped (nothing to displace): {}",
                                           no_coordinates.size(), no_coordinates.size() == 1 ? "" : "s", list));
  }
  return std::move(out.groups);
}

void Importer::add_displacer(const PendingDisplacer& p, DisplacerGroups& out) {
  const DisplacerRef& d = *p.ref;
  const Block* block = p.block;
  const pugi::xml_node n = d.node;
  const std::vector<int> index = ints(n, "coordIndex");
  const std::vector<Eigen::Vector3d> disp = vec3s(n, "displacements");
  if (index.size() != disp.size()) {
    const std::string what = fmt::format("{}: {} displacements for {} coordIndex values", label(n), disp.size(), index.size());
    if (options_.strict) fail(line_of(d.where), what);
    result_.warnings.push_back(fmt::format("line {}: {}: displacer dropped", line_of(d.where), what));
    return;
  }
  if (!block) {
    const std::string what =
        fmt::format("{}: no coordinates to displace (its segment has no geometry using its coord)", label(n));
    if (options_.strict && !index.empty()) fail(line_of(d.where), what);
    out.no_coordinates.push_back(fmt::format("{} (line {})", label(n), line_of(d.where)));
    return;
  }
  auto key = std::make_pair(p.name, p.interpolator);
  auto [it, fresh] = out.group_of.emplace(key, out.groups.size());
  if (fresh) out.groups.push_back({p.name, p.interpolator, {}});
  DisplacerGroup& g = out.groups[it->second];
  int out_of_range = 0;
  std::string first;
  for (size_t i = 0; i < index.size(); ++i) {
    if (index[i] < 0 || index[i] >= static_cast<int>(block->points.size())) {
      const std::string what = fmt::format("{} coordIndex: index {} out of range (the coordinates have {} points)", label(n),
                                           index[i], block->points.size());
      if (options_.strict) fail_at(n, "coordIndex", i, what);
      if (out_of_range++ == 0)
        first = fmt::format("line {}: {}", line_of_offset(token_offset(n, n.attribute("coordIndex"), i)), what);
      continue;
    }
    g.moves.emplace_back(block->first + index[i], block->linear * disp[i]);
    // Checked after the joints' transforms, which may scale a modest value out of range (the
    // deltas are stored as float: a joint scale of 1e61 made infinities of them). A face may sit
    // far from the origin, but no expression moves it by more than the bound mesh coordinates
    // are held to (io/formats.cpp).
    const Eigen::Vector3d& moved = g.moves.back().second;
    if (!moved.allFinite() || moved.cwiseAbs().maxCoeff() > 1e9)
      fail_at(n, "displacements", 3 * i,
              fmt::format("{} displacement {} is {} {} {} in scene coordinates (expected finite values within ±1e9)", label(n), i,
                          moved.x(), moved.y(), moved.z()));
  }
  if (out_of_range > 0)
    result_.warnings.push_back(
        fmt::format("{}: {} of its {} displacements dropped (indices past its coordinates)", first, out_of_range, index.size()));
}

// An exporter's generic displacer name says nothing: name the expression after its driver, or
// after the file when it holds one expression (the Jin files: JinJawDrop.x3d).
void Importer::name_generic_groups(std::vector<DisplacerGroup>& groups) const {
  const auto generic = [](const std::string& n) {
    const std::string l = lower(n);
    return l.empty() || l.find("interpolator") != std::string::npos || l == "displacer" || l == "morph";
  };
  std::vector<std::string> drivers;
  for (const DisplacerGroup& g : groups)
    if (generic(g.name) && !g.interpolator.empty()) drivers.push_back(g.interpolator);
  std::sort(drivers.begin(), drivers.end());
  drivers.erase(std::unique(drivers.begin(), drivers.end()), drivers.end());
  size_t shared = 0;  // length of the '_'-ended prefix every driver has
  if (drivers.size() >= 2) {
    size_t common = 0;
    while (common < drivers.front().size() && common < drivers.back().size() && drivers.front()[common] == drivers.back()[common])
      ++common;
    const size_t underscore = drivers.front().rfind('_', common == 0 ? 0 : common - 1);
    if (underscore != std::string::npos && underscore < common) shared = underscore + 1;
  }
  size_t generic_groups = 0;
  for (const DisplacerGroup& g : groups) generic_groups += generic(g.name);
  for (DisplacerGroup& g : groups) {
    if (!generic(g.name)) continue;
    if (drivers.size() >= 2 && !g.interpolator.empty()) g.name = g.interpolator.substr(shared);
    else if (generic_groups == 1 && groups.size() == 1) g.name = path_.stem().string();
    else if (!g.interpolator.empty()) g.name = g.interpolator;
  }
}

// One shape per group, with its displacements on the welded vertices.
void Importer::fill_deltas(const std::vector<DisplacerGroup>& groups) {
  // Names must be unique: a name driven by two interpolators gets the interpolator appended.
  std::map<std::string, int> name_count;
  for (const DisplacerGroup& g : groups) ++name_count[g.name];
  const int nw = result_.mesh.num_vertices();
  const double diagonal = bounding_box(result_.mesh.V).diagonal();
  BlendshapeSet& set = result_.expressions;
  set.neutral = result_.mesh;
  check_table(groups.size(), 3 * static_cast<size_t>(nw), "the displacers' expressions");
  set.deltas = MatrixXfR::Zero(static_cast<Eigen::Index>(groups.size()), 3 * static_cast<Eigen::Index>(nw));
  std::vector<Eigen::Vector3d> sum(static_cast<size_t>(nw));
  std::vector<Eigen::Vector3d> per_old(unwelded_.size(), Eigen::Vector3d::Zero());
  std::vector<char> listed(unwelded_.size(), 0), seen_new(static_cast<size_t>(nw), 0);
  std::vector<int> touched_old, touched_new;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    const DisplacerGroup& g = groups[gi];
    set.names.push_back(name_count[g.name] > 1 && !g.interpolator.empty() ? g.name + "@" + g.interpolator : g.name);
    shape_interpolator_.push_back(g.interpolator);
    // Only the vertices a displacer lists are visited (hundreds of sparse shapes stay cheap);
    // per_old and listed are all zero between groups.
    touched_old.clear();
    touched_new.clear();
    for (const auto& [old, d] : g.moves) {
      if (!listed[static_cast<size_t>(old)]) {
        listed[static_cast<size_t>(old)] = 1;
        touched_old.push_back(old);
        const int v = weld_.old_to_new[old];
        if (!seen_new[static_cast<size_t>(v)]) {
          seen_new[static_cast<size_t>(v)] = 1;
          touched_new.push_back(v);
        }
      }
      per_old[static_cast<size_t>(old)] += d;  // a vertex listed twice: the displacements add up
    }
    std::sort(touched_new.begin(), touched_new.end());
    // A welded vertex moves by the mean of its copies (unlisted copies do not move).
    int disagree = 0;
    double worst = 0.0;
    for (const int v : touched_new) {
      const int b = weld_.new_to_old_offsets[static_cast<size_t>(v)], e = weld_.new_to_old_offsets[static_cast<size_t>(v) + 1];
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      if (result_.exact) {
        // Copies joined by recorded index carry the same written numbers: take one as it is, so
        // that no averaging rounds them.
        for (int k = b; k < e; ++k)
          if (listed[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])]) {
            mean = per_old[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])];
            break;
          }
      } else {
        for (int k = b; k < e; ++k) mean += per_old[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])];
        mean /= (e - b);
      }
      double spread = 0.0;
      for (int k = b; k < e; ++k)
        spread = std::max(spread, (per_old[static_cast<size_t>(weld_.new_to_old[static_cast<size_t>(k)])] - mean).norm());
      if (spread > 1e-3 * diagonal) {
        ++disagree;
        worst = std::max(worst, spread);
      }
      for (int c = 0; c < 3; ++c) set.deltas(static_cast<Eigen::Index>(gi), 3 * v + c) = static_cast<float>(mean[c]);
    }
    for (const int old : touched_old) {
      per_old[static_cast<size_t>(old)].setZero();
      listed[static_cast<size_t>(old)] = 0;
    }
    for (const int v : touched_new) seen_new[static_cast<size_t>(v)] = 0;
    if (disagree > 0)
      result_.warnings.push_back(
          fmt::format("expression '{}': {} welded vertices whose copies have disagreeing displacements (up to {:.4g}, "
                      "{:.2g}% of the diagonal; a copy not listed by its displacer counts as 0): averaged",
                      set.names.back(), disagree, worst, 100.0 * worst / diagonal));
  }
}

void Importer::build_curves() {
  // interpolator DEF -> time sensor DEF
  std::map<std::string, std::string> clock;
  for (pugi::xpath_node xn : doc_.select_nodes("//ROUTE")) {
    const pugi::xml_node r = xn.node();
    const std::string to_field = r.attribute("toField").value();
    if (to_field != "set_fraction" && to_field != "fraction") continue;
    const auto it = defs_.find(r.attribute("fromNode").value());
    if (it == defs_.end() || std::strcmp(it->second.name(), "TimeSensor") != 0) continue;
    clock[r.attribute("toNode").value()] = it->first;
  }
  struct Curve {
    int shape;
    std::vector<double> key, value;
    double cycle;
  };
  std::vector<Curve> curves;
  std::vector<std::string> unclocked;
  for (size_t s = 0; s < shape_interpolator_.size(); ++s) {
    const std::string& interp = shape_interpolator_[s];
    if (interp.empty()) continue;
    const auto c = clock.find(interp);
    if (c == clock.end()) {
      if (std::find(unclocked.begin(), unclocked.end(), interp) == unclocked.end()) unclocked.push_back(interp);
      continue;
    }
    const pugi::xml_node in = defs_.at(interp), ts = defs_.at(c->second);
    Curve cv{static_cast<int>(s), doubles(in, "key"), doubles(in, "keyValue"), 1.0};
    if (cv.key.size() != cv.value.size())
      fail(line_of(in), fmt::format("{}: {} key values for {} keyValue values", label(in), cv.key.size(), cv.value.size()));
    if (cv.key.empty()) continue;
    for (size_t i = 1; i < cv.key.size(); ++i)
      if (cv.key[i] < cv.key[i - 1]) fail(line_of(in), fmt::format("{}: key is not non-decreasing", label(in)));
    if (ts.attribute("cycleInterval")) {
      const std::vector<double> ci = doubles(ts, "cycleInterval");
      if (ci.size() != 1 || ci[0] <= 0.0)
        fail(line_of(ts), fmt::format("{}: cycleInterval must be one positive number", label(ts)));
      cv.cycle = ci[0];
    }
    curves.push_back(std::move(cv));
  }
  if (!unclocked.empty()) {
    // A menu or a script starts these (MultiFacialAnimationMenu.x3d): nothing to sample.
    std::string list;
    for (size_t i = 0; i < unclocked.size() && i < 4; ++i) list += (i ? ", " : "") + unclocked[i];
    if (unclocked.size() > 4) list += fmt::format(", ... ({} more)", unclocked.size() - 4);
    result_.warnings.push_back(
        fmt::format("{} ScalarInterpolator{} drive{} displacers but no TimeSensor drives {}: no curve "
                    "for {}",
                    unclocked.size(), unclocked.size() == 1 ? "" : "s", unclocked.size() == 1 ? "s" : "",
                    unclocked.size() == 1 ? "it" : "them", list));
  }
  if (curves.empty()) return;
  std::vector<double> times;
  for (const Curve& c : curves)
    for (double k : c.key) {
      times.push_back(k * c.cycle);
      if (!std::isfinite(times.back())) fail(0, fmt::format("key {} times cycleInterval {} is not a finite time", k, c.cycle));
    }
  for (const Curve& c : curves)
    for (double v : c.value)
      if (std::abs(v) > std::numeric_limits<float>::max())
        fail(0, fmt::format("ScalarInterpolator keyValue {} is outside the float range of weights", v));
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end(), [](double a, double b) { return std::abs(a - b) < 1e-9; }), times.end());
  WeightCurves wc;
  wc.times = times;
  check_table(times.size(), curves.size(), "the weight curves");
  wc.W.resize(static_cast<Eigen::Index>(times.size()), static_cast<Eigen::Index>(curves.size()));
  for (size_t ci = 0; ci < curves.size(); ++ci) {
    const Curve& c = curves[ci];
    wc.names.push_back(result_.expressions.names[static_cast<size_t>(c.shape)]);
    for (size_t k = 0; k < times.size(); ++k) {
      const double f = times[k] / c.cycle;
      double w;
      const size_t near = static_cast<size_t>(std::lower_bound(c.key.begin(), c.key.end(), f - 1e-9) - c.key.begin());
      if (near < c.key.size() && std::abs(c.key[near] - f) <= 1e-9) w = c.value[near];  // a key time: its value as written
      else if (f <= c.key.front()) w = c.value.front();
      else if (f >= c.key.back()) w = c.value.back();
      else {
        const size_t j = static_cast<size_t>(std::upper_bound(c.key.begin(), c.key.end(), f) - c.key.begin());
        const double t = (f - c.key[j - 1]) / (c.key[j] - c.key[j - 1]);
        w = c.value[j - 1] + t * (c.value[j] - c.value[j - 1]);
      }
      wc.W(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(ci)) = static_cast<float>(w);
    }
  }
  // Uniform sampling gives the frame rate; otherwise keep the default.
  if (times.size() >= 2) {
    const double dt = (times.back() - times.front()) / static_cast<double>(times.size() - 1);
    bool uniform = dt > 0.0;
    for (size_t k = 1; k < times.size() && uniform; ++k) uniform = std::abs(times[k] - times[k - 1] - dt) < 1e-6 * dt + 1e-12;
    if (uniform && std::isnormal(1.0 / dt)) wc.fps = 1.0 / dt;
  }
  result_.curves = std::move(wc);
}

}  // namespace hanimface::x3d_internal
