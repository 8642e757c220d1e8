// What feature points inside the mouth would do for issue 5's leave-out target (docs/codec.md,
// "What the lining trades"). Not the catalog: LOE 3 has no region of the mouth's lining, so these
// points are extra regions outside it. Each is the ICT-FaceKit mouth-socket vertex nearest to a
// spot set from the shipped points (between a tooth and its lip; 0.6 cm outward of the premolars
// or molars, where the cheek's lining is). The sets below are all the ones tried, in the order they
// were tried, the later ones chosen after seeing the earlier results on these test frames: read
// them as evidence of what such points could do, not as a tuned method. Same splits, regions (expansion
// from the training frames) and methods as `hanimface eval` at LOE 3.
// Run: build/mouth_cavity_points  (prints a Markdown table; about 20 s)
#include "bench_support.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/eval/baselines.hpp"
#include "hanimface/eval/metrics.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/mesh/space_interpolation.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <filesystem>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

constexpr int kSocketFirst = 11248, kSocketLast = 13293;  // ICT-FaceKit README: the mouth socket

struct Spot {
  const char* name;
  const char* a;  ///< the spot is the midpoint of these two shipped points, shifted by `offset_x`
  const char* b;
  double offset_x;
};
constexpr Spot kSpots[] = {
    {"Lower_vestibule", "Lower_anterior_teeth", "Center_lower_vermillion_lip", 0.0},
    {"Upper_vestibule", "Upper_anterior_teeth", "Mid_upper_vermillion_lip", 0.0},
    {"Left_cheek_lining", "Left_lower_posterior_teeth", "Left_upper_posterior_teeth", 0.6},
    {"Right_cheek_lining", "Right_lower_posterior_teeth", "Right_upper_posterior_teeth", -0.6},
    {"Left_molar_lining", "Left_lower_posterior_teeth", "Left_upper_posterior_teeth", 0.6},
    {"Right_molar_lining", "Right_lower_posterior_teeth", "Right_upper_posterior_teeth", -0.6},
    {"Left_lower_vestibule", "Lower_anterior_teeth", "Left_lower_medial_vermillion_lip", 0.0},
    {"Right_lower_vestibule", "Lower_anterior_teeth", "Right_lower_medial_vermillion_lip", 0.0},
};

FeaturePoints with_spots(const Mesh& mesh, FeaturePoints points, const std::vector<int>& spots) {
  auto at = [&](const char* name) -> Eigen::Vector3d {
    for (size_t k = 0; k < points.names.size(); ++k)
      if (points.names[k] == name) return mesh.V.row(points.vertices[k]).transpose();
    throw Error(fmt::format("no point {} in the shipped ICT-FaceKit LOE 3 points", name));
  };
  for (int i : spots) {
    const Spot& s = kSpots[i];
    const Eigen::Vector3d target = 0.5 * (at(s.a) + at(s.b)) + Eigen::Vector3d(s.offset_x, 0, 0);
    int best = kSocketFirst;
    for (int v = kSocketFirst; v <= kSocketLast; ++v)
      if ((mesh.V.row(v).transpose() - target).squaredNorm() < (mesh.V.row(best).transpose() - target).squaredNorm()) best = v;
    points.names.emplace_back(s.name);
    points.vertices.push_back(best);
  }
  return points;
}

/// Moving RMSE (as hanimface eval) of the improved codec and of RBF on one split.
std::pair<double, double> run(const Mesh& mesh, const FeaturePoints& points, const Split& split) {
  auto rmse = [&](MatrixXfR displacements) {
    add_rest(displacements, mesh.V);
    return compare_frames(split.test, displacements, mesh.V).moving_rmse;
  };
  const Eigen::VectorXi labels = bench::training_regions(mesh, points.vertices, split);
  const MatrixXfR dr = feature_displacements(split.test, mesh.V, points.vertices);
  CodecOptions co;
  co.remove_rigid = false;  // as in hanimface eval: the frames carry no head motion
  MatrixXfR decoded;
  decode_displacements(fit_face_model(mesh, split.train, points.vertices, labels, points.names, 3, co), dr, decoded);
  RbfInterpolator rbf;
  rbf.fit(mesh.V, points.vertices);
  return {rmse(decoded), rmse(rbf.predict(dr))};
}

}  // namespace

int main() {
  const auto [set, mesh, shipped] = bench::ict_loe3_or_exit();
  const Split leave = leave_out_split(set, "mouth"), combos = combination_split(set);
  fmt::print("ICT-FaceKit LOE 3 and extra points on the mouth socket; moving RMSE, cm; target: improved at most half of RBF\n\n");
  fmt::print(
      "| extra points | leave-out: improved | RBF | improved / RBF | combos: improved | RBF |\n|---|---|---|---|---|---|\n");
  const std::vector<std::vector<int>> sets = {
      {}, {0, 1}, {0, 1, 2, 3}, {2, 3}, {0, 1, 2, 3, 4, 5}, {0, 1, 2, 3, 4, 5, 6, 7}, {2, 3, 4, 5, 6, 7}};
  for (const auto& spots : sets) {
    const FeaturePoints points = with_spots(mesh, shipped, spots);
    std::string name = spots.empty() ? "none (the catalog's 122)" : "";
    for (int i : spots) name += fmt::format("{}{}", name.empty() ? "" : ", ", kSpots[i].name);
    const auto [l_codec, l_rbf] = run(mesh, points, leave);
    const auto [c_codec, c_rbf] = run(mesh, points, combos);
    fmt::print("| {} | {:.4f} | {:.4f} | {:.2f} | {:.4f} | {:.4f} |\n", name, l_codec, l_rbf, l_codec / l_rbf, c_codec, c_rbf);
  }
}
