// Where the leave-mouth-out error of the region codec sits on ICT-FaceKit (docs/codec.md, "The
// mouth interior rides on bones"): moving RMSE per geometry of the ICT mesh (vertex ranges from
// ICT-FaceKit's README), with and without the jaw prior, against RBF and no motion. Same split,
// feature points and regions as `hanimface eval --split leave-out:mouth` at LOE 3 (expansion
// regions of the training frames, seed 1). Last, a diagnostic that is not a method: the mouth
// socket's decoder rows scaled by a constant chosen on the test frames, to show how far the codec
// over-moves the socket. Run: build/mouth_parts (configured with -DHANIMFACE_BUILD_EXPERIMENTS=ON)  (prints Markdown tables)
#include "experiment_support.hpp"
#include "hanimface/eval/baselines.hpp"
#include "hanimface/eval/splits.hpp"
#include "hanimface/expression/codec.hpp"
#include "hanimface/expression/jaw.hpp"
#include "hanimface/io/annotations.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/mesh/rigid.hpp"
#include "hanimface/mesh/topology.hpp"
#include "hanimface/partition/partition.hpp"

#include <fmt/format.h>

#include <array>
#include <filesystem>

namespace fs = std::filesystem;
using namespace hanimface;

namespace {

struct Part {
  const char* name;
  int first, last;
};
// ICT-FaceKit README, "Geometry name / Vertex indices"; the teeth split by its tooth table.
constexpr std::array<Part, 8> kParts{{{"face", 0, 9408},
                                      {"head and neck", 9409, 11247},
                                      {"mouth socket", 11248, 13293},
                                      {"eye sockets", 13294, 14061},
                                      {"gums and tongue", 14062, 17038},
                                      {"upper teeth", 17039, 19246},
                                      {"lower teeth", 19247, 21450},
                                      {"eyes, lashes", 21451, 26718}}};

/// Moving RMSE over all parts, then per part (RMSE, share of the squared error).
void row(const std::string& name, const MatrixXfR& truth, const MatrixXfR& approx, const Mesh& mesh) {
  const double threshold = 1e-4 * bounding_box(mesh.V).diagonal();  // as hanimface eval
  std::array<double, kParts.size()> sq{};
  std::array<long, kParts.size()> n{};
  size_t p = 0;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    while (v > kParts[p].last) ++p;
    double moved = 0.0;
    for (int k = 0; k < truth.rows(); ++k)
      moved = std::max<double>(moved, (truth.block(k, 3 * v, 1, 3) - mesh.V.row(v).cast<float>()).norm());
    if (moved <= threshold) continue;
    sq[p] += (approx.middleCols(3 * v, 3) - truth.middleCols(3 * v, 3)).squaredNorm();
    n[p] += truth.rows();
  }
  double total = 0.0;
  long count = 0;
  for (size_t i = 0; i < kParts.size(); ++i) total += sq[i], count += n[i];
  std::string line = fmt::format("| {} | {:.4f} |", name, std::sqrt(total / static_cast<double>(count)));
  for (size_t i = 0; i < kParts.size(); ++i)
    line +=
        n[i] ? fmt::format(" {:.3f} ({:.0f}%) |", std::sqrt(sq[i] / static_cast<double>(n[i])), 100.0 * sq[i] / total) : " – |";
  fmt::print("{}\n", line);
}

MatrixXfR decode_frames(const FaceModel& model, const MatrixXfR& dr, const Mesh& mesh) {
  MatrixXfR out;
  decode_displacements(model, dr, out);
  add_rest(out, mesh.V);
  return out;
}

}  // namespace

int main() {
  const auto [set, mesh, points] = bench::ict_loe3_or_exit();
  if (mesh.num_vertices() != kParts.back().last + 1) {
    fmt::print(stderr, "expected ICT-FaceKit's {} vertices, got {}\n", kParts.back().last + 1, mesh.num_vertices());
    return 1;
  }
  const Split split = leave_out_split(set, "mouth");
  const Eigen::VectorXi labels = bench::training_regions(mesh, points.vertices, split);
  const MatrixXfR dr = feature_displacements(split.test, mesh.V, points.vertices);

  // The binding of the gums and tongue against jawOpen: a vertex is carried by the mandible there
  // when more than half of the mandible's rigid motion at its place (Kabsch on the lower teeth)
  // shows in its own displacement.
  {
    const JawBinding binding = bind_jaw(mesh, vertex_adjacency(mesh), labels, points.vertices, points.names, 3);
    const auto it = std::find(set.names.begin(), set.names.end(), "jawOpen");
    if (binding.active() && it != set.names.end()) {
      const auto s = static_cast<Eigen::Index>(it - set.names.begin());
      MatrixXfR open(1, 3 * mesh.num_vertices());
      for (int v = 0; v < mesh.num_vertices(); ++v)
        for (int c = 0; c < 3; ++c) open(0, 3 * v + c) = static_cast<float>(mesh.V(v, c)) + set.deltas(s, 3 * v + c);
      const Part& lower = kParts[6];
      std::vector<int> lower_teeth;
      for (int v = lower.first; v <= lower.last; ++v) lower_teeth.push_back(v);
      const ConstFrameMap frame(open.row(0).data(), mesh.num_vertices(), 3);
      const RigidPose jaw = fit_rigid_pose(mesh.V, frame, lower_teeth);
      int agree = 0, total = 0, teeth_agree = 0, teeth = 0;
      for (int v = kParts[4].first; v <= kParts[6].last; ++v) {
        const Eigen::Vector3d x = mesh.V.row(v).transpose();
        const Eigen::Vector3d d = frame.row(v).transpose().cast<double>() - x, j = jaw.apply(x) - x;
        const Bone truth = d.dot(j) > 0.5 * j.squaredNorm() ? Bone::Jaw : Bone::Skull;
        const bool same = binding.bone[static_cast<size_t>(v)] == truth;
        if (v <= kParts[4].last) agree += same, ++total;
        else teeth_agree += same, ++teeth;
      }
      fmt::print("Bones against jawOpen: gums and tongue {} of {} vertices agree ({:.0f}%), teeth {} of {}\n", agree, total,
                 100.0 * agree / total, teeth_agree, teeth);
      std::string lining = "Lining vertices by part:";
      for (const Part& p : kParts) {
        int n = 0;
        for (int v = p.first; v <= p.last; ++v) n += binding.lining[static_cast<size_t>(v)];
        lining += fmt::format(" {} {},", p.name, n);
      }
      lining.back() = '\n';
      fmt::print("{}\n", lining);
    }
  }

  fmt::print("ICT-FaceKit LOE 3, leave-out:mouth: moving RMSE (cm), then per part RMSE (share of the squared error)\n\n");
  std::string head = "| row | all |", rule = "|---|---|";
  for (const Part& p : kParts) head += fmt::format(" {} |", p.name), rule += "---|";
  fmt::print("{}\n{}\n", head, rule);
  MatrixXfR none = MatrixXfR::Zero(split.test.rows(), split.test.cols());
  add_rest(none, mesh.V);
  row("no motion", split.test, none, mesh);
  RbfInterpolator rbf;
  rbf.fit(mesh.V, points.vertices);
  MatrixXfR r = rbf.predict(dr);
  add_rest(r, mesh.V);
  row("rbf-biharmonic", split.test, r, mesh);
  CodecOptions co;
  co.remove_rigid = false;  // as in hanimface eval: the test frames carry no head motion
  co.jaw_prior = false;
  row("improved, jaw_prior off (no bones, no lining)", split.test,
      decode_frames(fit_face_model(mesh, split.train, points.vertices, labels, points.names, 3, co), dr, mesh), mesh);
  co.jaw_prior = true;
  const FaceModel model = fit_face_model(mesh, split.train, points.vertices, labels, points.names, 3, co);
  row("improved (default)", split.test, decode_frames(model, dr, mesh), mesh);

  fmt::print(
      "\nDiagnostic, not a method (the factor is chosen on the test frames): the default model with the "
      "mouth socket's rows scaled\n\n{}\n{}\n",
      head, rule);
  const Part& socket = kParts[2];
  for (double factor : {0.8, 0.6, 0.4}) {
    FaceModel scaled = model;
    for (RegionBlock& b : scaled.blocks)
      for (size_t i = 0; i < b.vertices.size(); ++i)
        if (b.vertices[i] >= socket.first && b.vertices[i] <= socket.last)
          b.A.row(static_cast<Eigen::Index>(i)) *= static_cast<float>(factor);
    index_blocks(scaled);
    row(fmt::format("socket rows x {}", factor), split.test, decode_frames(scaled, dr, mesh), mesh);
  }
}
