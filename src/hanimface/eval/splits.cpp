#include "hanimface/eval/splits.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/hanim/x3d_import.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <map>
#include <numeric>
#include <random>
#include <set>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

/// Random sparse weight rows over the shapes in `pool` (indices into the set).
MatrixXfR random_mixes(int count, int num_shapes, const std::vector<int>& pool, int min_active, int max_active,
                       const ComboOptions& o, std::mt19937& rng) {
  MatrixXfR W = MatrixXfR::Zero(count, num_shapes);
  const int n = static_cast<int>(pool.size());
  const int lo = std::clamp(min_active, 1, n), hi = std::clamp(max_active, lo, n);
  std::uniform_int_distribution<int> active(lo, hi);
  std::uniform_real_distribution<float> weight(o.min_weight, o.max_weight);
  std::vector<int> order = pool;
  for (int f = 0; f < count; ++f) {
    const int a = active(rng);
    // Partial Fisher-Yates: the first `a` entries are a uniform sample without repetition.
    for (int i = 0; i < a; ++i) {
      std::uniform_int_distribution<int> pick(i, n - 1);
      std::swap(order[i], order[pick(rng)]);
      W(f, order[i]) = weight(rng);
    }
  }
  return W;
}

MatrixXfR blend(const BlendshapeSet& set, const MatrixXfR& W) {
  const Eigen::RowVectorXf neutral = [&] {
    Eigen::RowVectorXf r(3 * set.neutral.V.rows());
    for (Eigen::Index v = 0; v < set.neutral.V.rows(); ++v)
      for (int d = 0; d < 3; ++d) r[3 * v + d] = static_cast<float>(set.neutral.V(v, d));
    return r;
  }();
  MatrixXfR frames(W.rows(), neutral.size());
  frames.noalias() = W * set.deltas;
  frames.rowwise() += neutral;
  return frames;
}

std::string mix_name(const BlendshapeSet& set, const Eigen::Ref<const Eigen::RowVectorXf>& w) {
  std::string s;
  for (Eigen::Index i = 0; i < w.size(); ++i)
    if (w[i] != 0.0f) s += fmt::format("{}{}*{:.2f}", s.empty() ? "" : "+", set.names[i], w[i]);
  return s.empty() ? "rest" : s;
}

void fill(Split& s, const BlendshapeSet& set, const MatrixXfR& Wtrain, const MatrixXfR& Wtest) {
  s.shape_names = set.names;
  s.train_weights = Wtrain;
  s.test_weights = Wtest;
  s.train = blend(set, Wtrain);
  s.test = blend(set, Wtest);
  for (Eigen::Index f = 0; f < Wtrain.rows(); ++f) s.train_names.push_back(mix_name(set, Wtrain.row(f)));
  for (Eigen::Index f = 0; f < Wtest.rows(); ++f) s.test_names.push_back(mix_name(set, Wtest.row(f)));
}

void check_set(const BlendshapeSet& set, const char* what) {
  if (set.num_shapes() < 1) throw Error(fmt::format("{}: the blendshape set has no shapes", what));
  if (set.deltas.rows() != set.num_shapes() || set.deltas.cols() != 3 * set.neutral.V.rows())
    throw Error(fmt::format("{}: {} shape names, deltas {} by {}, neutral {} vertices", what, set.num_shapes(), set.deltas.rows(),
                            set.deltas.cols(), set.neutral.V.rows()));
}

void check_options(const ComboOptions& o, const char* what) {
  if (o.test_frames < 1 || o.train_mixes < 0 || o.min_active < 1 || o.max_active < o.min_active)
    throw Error(
        fmt::format("{}: {} test frames, {} training mixes, {}..{} active shapes: expected at least 1 test "
                    "frame, no negative count and 1 <= min_active <= max_active",
                    what, o.test_frames, o.train_mixes, o.min_active, o.max_active));
  if (!(o.min_weight >= 0 && o.min_weight <= o.max_weight))
    throw Error(fmt::format("{}: weights in [{}, {}]: expected 0 <= min_weight <= max_weight", what, o.min_weight, o.max_weight));
}

bool contains(const std::string& s, const char* word) { return s.find(word) != std::string::npos; }

}  // namespace

Split combination_split(const BlendshapeSet& set, const ComboOptions& o) {
  check_set(set, "combination split");
  check_options(o, "combination split");
  std::mt19937 rng(o.seed);
  const int S = set.num_shapes();
  std::vector<int> all(S);
  std::iota(all.begin(), all.end(), 0);
  MatrixXfR Wtrain(S + o.train_mixes, S);
  Wtrain.topRows(S).setIdentity();
  Wtrain.bottomRows(o.train_mixes) = random_mixes(o.train_mixes, S, all, o.min_active, o.max_active, o, rng);
  const MatrixXfR Wtest = random_mixes(o.test_frames, S, all, o.min_active, o.max_active, o, rng);
  Split s;
  s.name = "combos";
  fill(s, set, Wtrain, Wtest);
  return s;
}

std::string expression_group(const std::string& name) {
  std::string s = name;
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (contains(s, "cheek") || contains(s, "nasolabial")) return "cheek";
  if (contains(s, "brow")) return "brow";
  for (const char* w : {"eye", "lid", "blink", "wink", "squint", "slit"})
    if (contains(s, w)) return "eye";
  if (contains(s, "nose")) return "nose";
  for (const char* w : {"mouth", "jaw", "lip", "chin", "dimple", "tongue"})
    if (contains(s, w)) return "mouth";
  return "other";
}

Split leave_out_split(const BlendshapeSet& set, const std::string& group, const ComboOptions& o) {
  check_set(set, "leave-out split");
  check_options(o, "leave-out split");
  const int S = set.num_shapes();
  std::vector<int> in, out;
  std::set<std::string> groups;
  for (int i = 0; i < S; ++i) {
    const std::string g = expression_group(set.names[i]);
    groups.insert(g);
    (g == group ? in : out).push_back(i);
  }
  std::string present;
  for (const auto& g : groups) present += (present.empty() ? "" : ", ") + g;
  if (in.empty()) throw Error(fmt::format("leave-out split: no shape of group '{}' (groups present: {})", group, present));
  if (out.empty()) throw Error(fmt::format("leave-out split: every shape is in group '{}', none is left to train on", group));
  std::mt19937 rng(o.seed);
  const int nout = static_cast<int>(out.size());
  MatrixXfR Wtrain = MatrixXfR::Zero(nout + o.train_mixes, S);
  for (int i = 0; i < nout; ++i) Wtrain(i, out[i]) = 1.0f;
  Wtrain.bottomRows(o.train_mixes) = random_mixes(o.train_mixes, S, out, o.min_active, o.max_active, o, rng);
  const MatrixXfR Wtest = random_mixes(o.test_frames, S, in, 1, o.max_active, o, rng);
  Split s;
  s.name = "leave-out:" + group;
  fill(s, set, Wtrain, Wtest);
  return s;
}

Split temporal_split(const Animation& anim, double train_fraction) {
  const int F = anim.num_frames();
  const int ntrain = static_cast<int>(std::floor(train_fraction * F));
  if (!(train_fraction > 0 && train_fraction < 1) || ntrain < 1 || ntrain >= F)
    throw Error(fmt::format("temporal split: {} frames with training fraction {} leave an empty part", F, train_fraction));
  Split s;
  s.name = "temporal";
  s.train = anim.frames.topRows(ntrain);
  s.test = anim.frames.bottomRows(F - ntrain);
  for (int f = 0; f < F; ++f) {
    const std::string n = f < static_cast<int>(anim.frame_names.size()) ? anim.frame_names[f] : fmt::format("frame {}", f);
    (f < ntrain ? s.train_names : s.test_names).push_back(n);
  }
  return s;
}

JinExpressions load_jin_expressions(const fs::path& folder, const std::string& reference) {
  if (!fs::is_directory(folder)) throw IoError(fmt::format("{}: not a folder of Jin X3D files", folder.string()));
  const X3dImport ref = import_x3d(folder / reference);
  JinExpressions out;
  out.set.neutral = ref.mesh;
  out.labels = ref.labels;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(folder)) {
    const std::string n = e.path().filename().string();
    if (e.is_regular_file() && n.rfind("Jin", 0) == 0 && e.path().extension() == ".x3d") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  const Eigen::MatrixXd& R = ref.mesh.V;
  const Eigen::Index nv = R.rows();
  // The files agree to 0.01 (LipCornerPuller is shifted by that much; a few lower-lip vertices of
  // the files with glitch segments by 0.003-0.008), far below the 0.07 weld distance.
  const double tol = 3e-4 * bounding_box(R).diagonal();
  std::vector<std::string> names;
  std::vector<Eigen::RowVectorXf> rows;
  for (const fs::path& file : files) {
    const X3dImport imp = file.filename() == reference ? ref : import_x3d(file);
    const std::string stem = file.stem().string().substr(3);
    // Map each reference vertex to the file's vertex at the same place (identity when the meshes agree).
    std::vector<int> map(static_cast<size_t>(nv), -1);
    const Eigen::MatrixXd& P = imp.mesh.V;
    int unmatched = 0;
    for (Eigen::Index v = 0; v < nv; ++v) {
      if (v < P.rows() && (P.row(v) - R.row(v)).norm() <= tol) {
        map[v] = static_cast<int>(v);
        continue;
      }
      Eigen::Index best = -1;
      const double d = P.rows() ? (P.rowwise() - R.row(v)).rowwise().squaredNorm().minCoeff(&best) : 1e300;
      if (std::sqrt(d) <= tol) map[v] = static_cast<int>(best);
      else ++unmatched;
    }
    if (unmatched > 0) {
      out.skipped.push_back(fmt::format("{}: {} of the reference's {} vertices have no vertex at their place",
                                        file.filename().string(), unmatched, nv));
      continue;
    }
    const BlendshapeSet& e = imp.expressions;
    for (int s = 0; s < e.num_shapes(); ++s) {
      Eigen::RowVectorXf row(3 * nv);
      for (Eigen::Index v = 0; v < nv; ++v) row.segment(3 * v, 3) = e.deltas.row(s).segment(3 * map[v], 3);
      names.push_back(e.num_shapes() == 1 ? stem : stem + "_" + e.names[s]);
      rows.push_back(std::move(row));
    }
  }
  out.set.names = names;
  out.set.deltas.resize(static_cast<Eigen::Index>(rows.size()), 3 * nv);
  for (size_t i = 0; i < rows.size(); ++i) out.set.deltas.row(static_cast<Eigen::Index>(i)) = rows[i];
  return out;
}

}  // namespace hanimface
