#include "hanimface/retarget/contact.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/mesh/topology.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <map>

namespace hanimface {

std::optional<FaceAxes> face_axes(const FeaturePoints& p) {
  std::map<std::string, Eigen::Vector3d> at;
  for (int i = 0; i < p.size(); ++i) at[p.names[static_cast<size_t>(i)]] = p.positions.row(i).transpose();
  FaceAxes a;
  a.left.setZero();
  for (const auto& [name, x] : at)
    if (name.starts_with("Left_"))
      if (const auto r = at.find("Right_" + name.substr(5)); r != at.end()) a.left += x - r->second;
  Eigen::Vector3d top = Eigen::Vector3d::Zero(), chin = Eigen::Vector3d::Zero();
  int nt = 0, nc = 0;
  for (const auto& [name, x] : at)
    for (int loe = 1; loe <= kMaxLoe; ++loe)
      if (const Region* r = find_region(loe, name)) {
        const std::string& base = ancestor_at(*r, 1).name;
        if (base == "Chin") chin += x, ++nc;
        if (base.find("forehead") != std::string::npos || base == "Glabella" || base.find("eyebrow") != std::string::npos)
          top += x, ++nt;
        break;
      }
  if (a.left.norm() == 0 || nt == 0 || nc == 0) return std::nullopt;
  a.left.normalize();
  a.up = top / nt - chin / nc;
  a.up -= a.up.dot(a.left) * a.left;
  if (a.up.norm() == 0) return std::nullopt;
  a.up.normalize();
  return a;
}

const char* opening_name(Opening o) {
  switch (o) {
    case Opening::LeftEye:
      return "left eye";
    case Opening::RightEye:
      return "right eye";
    case Opening::Mouth:
      return "mouth";
  }
  return "?";
}

std::optional<Opening> closed_by(const std::string& name) {
  std::string l;
  for (char ch : name)
    if (ch != '_' && ch != ' ' && ch != '-') l += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  if (l == "eyeblinkl" || l == "eyeblinkleft") return Opening::LeftEye;
  if (l == "eyeblinkr" || l == "eyeblinkright") return Opening::RightEye;
  if (l == "mouthclose") return Opening::Mouth;
  return std::nullopt;
}

double OpeningGap::gap(const Eigen::MatrixXd& V, const Eigen::MatrixXd* d1, const Eigen::MatrixXd* d2) const {
  Eigen::Vector3d pu = V.row(upper).transpose(), pl = V.row(lower).transpose();
  for (const auto* d : {d1, d2})
    if (d) pu += d->row(upper).transpose(), pl += d->row(lower).transpose();
  return (pu - pl).dot(up);
}

std::optional<OpeningGap> find_opening(const Mesh& mesh, const FeaturePoints& points, const Eigen::VectorXi& region, Opening o) {
  const auto axes = face_axes(points);
  if (!axes) return std::nullopt;
  std::vector<std::string> uppers, lowers;
  if (o == Opening::Mouth) {
    uppers = {"Mid_upper_vermillion_lip", "Left_upper_vermillion_lip", "Right_upper_vermillion_lip"};
    lowers = {"Center_lower_vermillion_lip", "Left_lower_vermillion_lip", "Right_lower_vermillion_lip"};
  } else {
    const std::string side = o == Opening::LeftEye ? "Left" : "Right";
    uppers = {side + "_upper_eyelid"};
    lowers = {side + "_lower_eyelid"};
  }
  // Per point, the LOE 1 region it descends from.
  std::vector<int> kind(static_cast<size_t>(points.size()), 0);  // +1 upper, -1 lower
  for (int i = 0; i < points.size(); ++i)
    for (int loe = 1; loe <= kMaxLoe; ++loe)
      if (const Region* r = find_region(loe, points.names[static_cast<size_t>(i)])) {
        const std::string& base = ancestor_at(*r, 1).name;
        if (std::find(uppers.begin(), uppers.end(), base) != uppers.end()) kind[static_cast<size_t>(i)] = 1;
        if (std::find(lowers.begin(), lowers.end(), base) != lowers.end()) kind[static_cast<size_t>(i)] = -1;
        break;
      }
  OpeningGap g;
  g.up = axes->up;
  for (int v = 0; v < mesh.num_vertices() && v < region.size(); ++v) {
    if (region[v] < 0) continue;
    const int k = kind[static_cast<size_t>(region[v])];
    if (k == 1) g.upper_part.push_back(v);
    if (k == -1) g.lower_part.push_back(v);
  }
  if (g.upper_part.empty() || g.lower_part.empty()) return std::nullopt;
  // Lashes and the shells over an eye (ICT-FaceKit's) lie in the lids' regions but are parts of
  // their own: only the part of the mesh that holds most of the lids is the lids.
  const Components comps = connected_components(vertex_adjacency(mesh));
  std::map<int, int> votes;
  for (const auto* part : {&g.upper_part, &g.lower_part})
    for (int v : *part) ++votes[comps.label[static_cast<size_t>(v)]];
  const int main_part = std::max_element(votes.begin(), votes.end(), [](auto& a, auto& b) { return a.second < b.second; })->first;
  for (auto* part : {&g.upper_part, &g.lower_part})
    part->erase(
        std::remove_if(part->begin(), part->end(), [&](int v) { return comps.label[static_cast<size_t>(v)] != main_part; }),
        part->end());
  if (g.upper_part.empty() || g.lower_part.empty()) return std::nullopt;
  // The middle of the opening, and a column a fifth of its width wide through it.
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto* part : {&g.upper_part, &g.lower_part})
    for (int v : *part) {
      c += mesh.V.row(v).transpose();
      lo = std::min(lo, mesh.V.row(v).dot(axes->left));
      hi = std::max(hi, mesh.V.row(v).dot(axes->left));
    }
  c /= static_cast<double>(g.upper_part.size() + g.lower_part.size());
  g.width = hi - lo;
  // Only the outside of the lids counts: what lies more than a quarter of the opening behind the
  // lid's frontmost point in the column is the inside of the socket or the mouth (ICT-FaceKit's
  // eyelid regions grow into its eye sockets).
  const Eigen::Vector3d front = axes->left.cross(axes->up);
  auto pick = [&](const std::vector<int>& part, bool lowest) {
    std::vector<int> column;
    double frontmost = -std::numeric_limits<double>::infinity();
    for (int v : part) {
      const Eigen::Vector3d p = mesh.V.row(v).transpose() - c;
      if (std::abs(p.dot(axes->left)) > 0.1 * g.width) continue;
      column.push_back(v);
      frontmost = std::max(frontmost, p.dot(front));
    }
    int best = -1;
    double h = lowest ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
    for (int v : column) {
      const Eigen::Vector3d p = mesh.V.row(v).transpose() - c;
      if (p.dot(front) < frontmost - 0.25 * g.width) continue;
      const double y = p.dot(axes->up);
      if (lowest ? y < h : y > h) h = y, best = v;
    }
    return best;
  };
  g.upper = pick(g.upper_part, true);
  g.lower = pick(g.lower_part, false);
  if (g.upper < 0 || g.lower < 0) return std::nullopt;
  return g;
}

double closure(const Mesh& mesh, const OpeningGap& g, const Eigen::MatrixXd& delta, const Eigen::MatrixXd* base) {
  const double before = g.gap(mesh.V, base), after = g.gap(mesh.V, base, &delta);
  if (!(std::abs(before) > 1e-9 * bounding_box(mesh.V).diagonal())) return std::numeric_limits<double>::quiet_NaN();
  return 1.0 - after / before;
}

}  // namespace hanimface
