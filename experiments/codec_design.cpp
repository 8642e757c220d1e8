// The measurements behind the codec's design choices (docs/codec.md): cage apex lift, the bounded
// fallback where mean value coordinates fold, isotropic weights against 3x3 matrices, on
// ICT-FaceKit at LOE 3 (expansion regions from data/landmarks/ict-facekit-loe3.json).
// Splits: unseen random blends of the 53 shapes (train on the shapes), and leave-mouth-out (train on
// the shapes not named mouth* or jaw*, test on those). RMSE in cm over the vertices that move
// (more than 1e-3 cm in some test frame). Run: build/codec_design (configured with -DHANIMFACE_BUILD_EXPERIMENTS=ON)  (prints a
// Markdown table)
#include "experiment_support.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/formats/formats.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <limits>
#include <random>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

MatrixXfR rows_of(const MatrixXfR& m, const std::vector<int>& rows) {
  MatrixXfR out(static_cast<Eigen::Index>(rows.size()), m.cols());
  for (size_t i = 0; i < rows.size(); ++i) out.row(static_cast<Eigen::Index>(i)) = m.row(rows[i]);
  return out;
}

double rmse_moving(const Mesh& mesh, const MatrixXfR& approx, const MatrixXfR& truth) {
  double e = 0.0;
  long count = 0;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    double moved = 0.0;
    for (int k = 0; k < truth.rows(); ++k)
      moved = std::max<double>(moved, (truth.block(k, 3 * v, 1, 3) - mesh.V.row(v).cast<float>()).norm());
    if (moved < 1e-3) continue;
    e += (approx.middleCols(3 * v, 3) - truth.middleCols(3 * v, 3)).squaredNorm();
    count += truth.rows();
  }
  return std::sqrt(e / static_cast<double>(std::max<long>(count, 1)));
}

}  // namespace

int main() {
  const fs::path folder = bench::ict_facekit_or_exit();
  const Mesh mesh = read_mesh(folder / "generic_neutral_mesh.obj");
  const Animation shapes = read_animation(folder, {}, &mesh);
  const FeaturePoints points = read_points_json(fs::path(HANIMFACE_SOURCE_DIR) / "data/landmarks/ict-facekit-loe3.json");
  PartitionOptions po;
  po.progress = false;
  const Partition part = partition_mesh(mesh, points.vertices, nullptr, po);
  const int nv = mesh.num_vertices(), S = shapes.num_frames();

  // 30 unseen blends of 4 random shapes with random weights in [0, 1].
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> U(0.0f, 1.0f);
  MatrixXfR blends(30, 3 * nv);
  for (int k = 0; k < blends.rows(); ++k) {
    Eigen::RowVectorXf f = Eigen::RowVectorXf::Zero(3 * nv);
    for (int j = 0; j < 4; ++j) {
      const int s = static_cast<int>(rng() % static_cast<unsigned>(S));
      const float w = U(rng);
      for (int v = 0; v < nv; ++v)
        for (int c = 0; c < 3; ++c) f[3 * v + c] += w * (shapes.frames(s, 3 * v + c) - static_cast<float>(mesh.V(v, c)));
    }
    for (int v = 0; v < nv; ++v)
      for (int c = 0; c < 3; ++c) f[3 * v + c] += static_cast<float>(mesh.V(v, c));
    blends.row(k) = f;
  }
  std::vector<int> mouth, other;
  for (int s = 0; s < S; ++s) {
    const std::string& n = shapes.frame_names[static_cast<size_t>(s)];
    (n.rfind("mouth", 0) == 0 || n.rfind("jaw", 0) == 0 ? mouth : other).push_back(s);
  }
  const MatrixXfR train_lo = rows_of(shapes.frames, other), test_lo = rows_of(shapes.frames, mouth);

  MatrixXfR rest(1, 3 * nv);
  for (int v = 0; v < nv; ++v) rest.block(0, 3 * v, 1, 3) = mesh.V.row(v).cast<float>();
  fmt::print("ICT-FaceKit LOE 3, {} regions; {} unseen blends; leave-mouth-out: train {} shapes, test {}\n\n", points.size(),
             blends.rows(), other.size(), mouth.size());
  fmt::print(
      "| variant | weights | apex lift | MVC fallback | fallback vertices | operator floats | training | unseen blends | "
      "leave-mouth-out |\n");
  fmt::print("|---|---|---|---|---|---|---|---|---|\n");
  fmt::print("| no motion | | | | | 0 | | {:.4f} | {:.4f} |\n", rmse_moving(mesh, rest.replicate(blends.rows(), 1), blends),
             rmse_moving(mesh, rest.replicate(test_lo.rows(), 1), test_lo));
  struct Row {
    CodecVariant variant;
    bool isotropic;
    double lift;
    bool fallback;
  };
  const std::vector<Row> rows{
      {CodecVariant::Paper, false, 0.0, false},  {CodecVariant::Paper, false, 0.25, false},
      {CodecVariant::Paper, false, 0.0, true},   {CodecVariant::Paper, false, 0.25, true},
      {CodecVariant::Paper, false, 0.5, true},   {CodecVariant::Paper, false, 1.0, true},
      {CodecVariant::Region, false, 0.25, true}, {CodecVariant::Region, true, 0.25, true},
      {CodecVariant::Region, true, 0.5, true},
  };
  for (const Row& row : rows) {
    CodecOptions o;
    o.variant = row.variant;
    o.isotropic = row.isotropic;
    o.apex_lift = row.lift;
    o.mvc_bound = row.fallback ? 3.0 : std::numeric_limits<double>::infinity();
    const FaceModel m = fit_face_model(mesh, shapes.frames, points.vertices, part.labels, points.names, 3, o);
    int fallbacks = 0;
    size_t floats = 0;
    for (const auto& b : m.blocks) fallbacks += b.mvc_fallbacks, floats += static_cast<size_t>(b.A.size());
    const double train = rmse_moving(mesh, decode(m, tracks_from_frames(m, shapes.frames)), shapes.frames);
    const double unseen = rmse_moving(mesh, decode(m, tracks_from_frames(m, blends)), blends);
    const FaceModel lo = fit_face_model(mesh, train_lo, points.vertices, part.labels, points.names, 3, o);
    const double left_out = rmse_moving(mesh, decode(lo, tracks_from_frames(lo, test_lo)), test_lo);
    const bool paper = row.variant == CodecVariant::Paper;
    fmt::print("| {} | {} | {} | {} | {} | {} | {:.4f} | {:.4f} | {:.4f} |\n", variant_name(row.variant),
               paper || !row.isotropic ? "3x3 matrices" : "isotropic", row.lift, row.fallback ? "bound 3" : "none", fallbacks,
               floats, train, unseen, left_out);
  }
  return 0;
}
