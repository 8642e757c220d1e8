// How far a retarget could go on a pair of rigs: for every target shape matched by name, the
// surface method's error beside two oracles that read the target's own shape (docs/retarget.md):
//   - gain: the surface method's result scaled by the one factor per shape that fits the target's
//     shape best (what separates the two artists' amplitudes);
//   - nearest: every moving target vertex takes, among the source vertices whose warped position
//     lies within RADIUS (a share of the face size) of it, the one whose carried motion is closest
//     to the truth; no method that carries a nearby source vertex's motion can do better.
// Errors are the RMSE over the target shape's moving vertices as a fraction of its motion ("no
// motion" = 1), means over the shapes.
//
//   retarget_bounds SOURCE TARGET [--source-points P.json] [--target-points P.json] [--radius 0.2]

#include "hanimface/eval/retarget_eval.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/landmarks/placement.hpp"
#include "hanimface/landmarks/transfer.hpp"
#include "hanimface/retarget/retarget.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

using namespace hanimface;

namespace {

FeaturePoints points_or_preset(const Mesh& mesh, const std::string& file) {
  if (!file.empty()) return read_points_json(file);
  if (const auto preset = detect_placement_preset(mesh)) return place_feature_points(mesh, *preset, 3);
  return {};
}

Eigen::MatrixXd shape_delta(const BlendshapeSet& set, const std::vector<std::string>& names) {
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(set.neutral.num_vertices(), 3);
  for (const std::string& n : names) {
    const auto at = std::find(set.names.begin(), set.names.end(), n) - set.names.begin();
    for (Eigen::Index v = 0; v < d.rows(); ++v)
      for (int c = 0; c < 3; ++c) d(v, c) += set.deltas(at, 3 * v + c);
  }
  return d;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::vector<std::string> pos;
    std::string source_points, target_points;
    double radius = 0.2;
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "--source-points" && i + 1 < argc) source_points = argv[++i];
      else if (a == "--target-points" && i + 1 < argc) target_points = argv[++i];
      else if (a == "--radius" && i + 1 < argc) radius = std::stod(argv[++i]);
      else pos.push_back(a);
    }
    if (pos.size() != 2) {
      std::fprintf(stderr, "usage: retarget_bounds SOURCE TARGET [--source-points P] [--target-points P] [--radius R]\n");
      return 2;
    }
    const BlendshapeSet source = read_shapes(pos[0]), target = read_shapes(pos[1]);
    // A face without points (and not a shipped preset) gets the other's, transferred.
    FeaturePoints sp = points_or_preset(source.neutral, source_points);
    FeaturePoints tp = points_or_preset(target.neutral, target_points);
    if (sp.names.empty() && tp.names.empty()) throw std::runtime_error("give --source-points or --target-points");
    if (tp.names.empty()) tp = transfer_points(source.neutral, sp, target.neutral, std::nullopt, {}).points;
    if (sp.names.empty()) sp = transfer_points(target.neutral, tp, source.neutral, std::nullopt, {}).points;

    const Retargeter rt(source.neutral, sp, target.neutral, tp);
    const Correspondence& c = rt.correspondence();
    const Eigen::Index nt = target.neutral.num_vertices(), ns = source.neutral.num_vertices();
    const double r = radius * c.face_size;
    // Source vertices near each target vertex, once.
    std::vector<std::vector<int>> near(static_cast<size_t>(nt));
    for (Eigen::Index v = 0; v < nt; ++v)
      for (Eigen::Index u = 0; u < ns; ++u)
        if ((c.fitted_source.row(u) - target.neutral.V.row(v)).squaredNorm() < r * r) near[v].push_back(static_cast<int>(u));
    const double diag = bounding_box(target.neutral.V).diagonal();
    const Eigen::Matrix3d A = c.scale * c.rotation;

    fmt::print(
        "{} -> {}: radius {:.3g} of the face size ({:.4g} target units); per shape: surface, gain oracle (gain), "
        "nearest oracle\n",
        pos[0], pos[1], radius, r);
    double sum_surface = 0, sum_gain = 0, sum_nearest = 0;
    int shapes = 0;
    for (const ShapeMatch& m : match_shapes_by_name(source, target)) {
      if (m.side != 0) continue;
      const Eigen::MatrixXd truth = shape_delta(target, {m.target});
      const Eigen::MatrixXd sd = shape_delta(source, m.sources);
      const Eigen::MatrixXd carried = rt.carry(sd);
      double motion = 0, err = 0, cc = 0, ct = 0, best = 0;
      int moving = 0;
      std::vector<Eigen::Index> mov;
      for (Eigen::Index v = 0; v < nt; ++v)
        if (truth.row(v).norm() > 1e-4 * diag) mov.push_back(v);
      if (mov.empty()) continue;
      for (Eigen::Index v : mov) {
        ++moving;
        motion += truth.row(v).squaredNorm();
        err += (carried.row(v) - truth.row(v)).squaredNorm();
        cc += carried.row(v).squaredNorm();
        ct += carried.row(v).dot(truth.row(v));
        double b = truth.row(v).squaredNorm();
        for (int u : near[static_cast<size_t>(v)])
          b = std::min(b, (A * sd.row(u).transpose() - truth.row(v).transpose()).squaredNorm());
        best += b;
      }
      const double g = cc > 0 ? ct / cc : 0.0;
      double gain_err = 0;
      for (Eigen::Index v : mov) gain_err += (g * carried.row(v) - truth.row(v)).squaredNorm();
      const double s = std::sqrt(err / motion), sg = std::sqrt(gain_err / motion), sn = std::sqrt(best / motion);
      fmt::print("  {:<22} {:>6} moving  {:.3f}  {:.3f} (x{:.2f})  {:.3f}\n", m.target, moving, s, sg, g, sn);
      sum_surface += s;
      sum_gain += sg;
      sum_nearest += sn;
      ++shapes;
    }
    if (shapes == 0) throw std::runtime_error("no shape of the target matches one of the source by name");
    fmt::print("mean over {} shapes: surface {:.3f}, gain oracle {:.3f}, nearest oracle {:.3f}\n", shapes, sum_surface / shapes,
               sum_gain / shapes, sum_nearest / shapes);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "retarget_bounds: %s\n", e.what());
    return 1;
  }
  return 0;
}
