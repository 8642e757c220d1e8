#include "hanimface/eval/retarget_eval.hpp"

#include "hanimface/catalog/catalog.hpp"
#include "hanimface/core/error.hpp"
#include "hanimface/io/blendshape_io.hpp"
#include "hanimface/io/file.hpp"
#include "hanimface/retarget/contact.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>
#include <sstream>

namespace hanimface {

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The side a shape name ends with: +1 left (`_L`, `Left`), -1 right, 0 none.
int side_of(const std::string& name, std::string* stem) {
  const std::string l = lower(name);
  auto ends = [&](const std::string& suffix) { return l.size() > suffix.size() && l.ends_with(suffix); };
  for (const auto& [suffix, side] : std::vector<std::pair<std::string, int>>{{"_l", 1}, {"left", 1}, {"_r", -1}, {"right", -1}})
    if (ends(suffix)) {
      if (stem) *stem = name.substr(0, name.size() - suffix.size());
      return side;
    }
  return 0;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return kNoValue;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

double mean_of(const std::vector<double>& v) {
  if (v.empty()) return kNoValue;
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

Eigen::MatrixXd shape_matrix(const BlendshapeSet& set, const std::vector<std::string>& names) {
  const int nv = set.neutral.num_vertices();
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(nv, 3);
  for (const auto& n : names) {
    const int s = set.find(n);
    if (s < 0) throw Error(fmt::format("retarget-eval: no shape '{}'", n));
    for (int v = 0; v < nv; ++v)
      for (int j = 0; j < 3; ++j) d(v, j) += set.deltas(s, 3 * v + j);
  }
  return d;
}

}  // namespace

std::vector<ShapeMatch> match_shapes_by_name(const BlendshapeSet& source, const BlendshapeSet& target) {
  std::vector<ShapeMatch> out;
  for (const std::string& t : target.names) {
    ShapeMatch m;
    m.target = t;
    for (int s : shapes_named(source, t)) m.sources.push_back(source.names[static_cast<size_t>(s)]);
    if (m.sources.empty()) {
      std::string stem;
      if (const int side = side_of(t, &stem); side != 0)
        if (const int s = source.find(stem); s >= 0 || !shapes_named(source, stem).empty()) {
          for (int k : shapes_named(source, stem)) m.sources.push_back(source.names[static_cast<size_t>(k)]);
          m.side = side;
        }
    }
    if (!m.sources.empty()) out.push_back(std::move(m));
  }
  return out;
}

std::vector<ShapeMatch> read_shape_matches(const std::filesystem::path& path) {
  return parse_shape_matches(read_file_bytes(path), path);
}

std::vector<ShapeMatch> parse_shape_matches(std::string_view text, const std::filesystem::path& path) {
  std::vector<ShapeMatch> out;
  std::istringstream in{std::string(text)};
  std::string line;
  bool seen_entry = false;
  for (int n = 1; std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto comma = line.find(',');
    if (comma == std::string::npos) throw ParseError(path, fmt::format("line {}", n), "expected `target,source[+source...]`");
    auto trim = [](std::string s) {
      const auto a = s.find_first_not_of(" \t"), b = s.find_last_not_of(" \t");
      return a == std::string::npos ? std::string() : s.substr(a, b - a + 1);
    };
    ShapeMatch m;
    m.target = trim(line.substr(0, comma));
    std::string rest = line.substr(comma + 1);
    if (rest.find(',') != std::string::npos)
      throw ParseError(path, fmt::format("line {}", n), "one comma per line: `target,source[+source...]`");
    // The header may follow comments: it is the first line that is neither blank nor one.
    const bool first_entry = !seen_entry;
    seen_entry = true;
    if (first_entry && lower(m.target) == "target" && lower(trim(rest)) == "source") continue;
    for (size_t at = 0; at <= rest.size();) {
      const size_t plus = std::min(rest.find('+', at), rest.size());
      const std::string s = trim(rest.substr(at, plus - at));
      if (s.empty()) throw ParseError(path, fmt::format("line {}", n), "an empty source shape name");
      m.sources.push_back(s);
      at = plus + 1;
    }
    if (m.target.empty()) throw ParseError(path, fmt::format("line {}", n), "an empty target shape name");
    out.push_back(std::move(m));
  }
  if (out.empty()) throw ParseError(path, "line 1", "no match in the file");
  return out;
}

namespace {

// Per target vertex, how much a one-sided judgement keeps: 1 on the side, 0 on the other, a ramp
// a tenth of the face wide across the midline.
Eigen::VectorXd side_weight(const Mesh& mesh, const FeaturePoints& points, int side) {
  Eigen::VectorXd w = Eigen::VectorXd::Ones(mesh.num_vertices());
  const auto axes = face_axes(points);
  if (side == 0 || !axes) return w;
  const Eigen::Vector3d& left = axes->left;
  const Eigen::Vector3d c = points.positions.colwise().mean().transpose();
  const Eigen::VectorXd x = (mesh.V.rowwise() - c.transpose()) * left;
  const Eigen::VectorXd along = points.positions * left;
  const double width = along.maxCoeff() - along.minCoeff();
  for (int v = 0; v < mesh.num_vertices(); ++v) w[v] = std::clamp(0.5 + side * x[v] / (0.1 * width), 0.0, 1.0);
  return w;
}

struct ShapeError {
  int moving = 0;
  double motion = 0, skin_motion = 0;
  std::vector<char> moves, on_skin;
};

ShapeError moving_set(const Eigen::MatrixXd& truth, double threshold, const std::vector<char>& skin) {
  ShapeError e;
  e.moves.assign(static_cast<size_t>(truth.rows()), 0);
  e.on_skin.assign(static_cast<size_t>(truth.rows()), 0);
  double s = 0, sk = 0;
  int nsk = 0;
  for (Eigen::Index v = 0; v < truth.rows(); ++v) {
    const double n2 = truth.row(v).squaredNorm();
    if (n2 <= threshold * threshold) continue;
    e.moves[static_cast<size_t>(v)] = 1;
    ++e.moving;
    s += n2;
    if (skin.empty() || skin[static_cast<size_t>(v)]) e.on_skin[static_cast<size_t>(v)] = 1, sk += n2, ++nsk;
  }
  e.motion = e.moving ? std::sqrt(s / e.moving) : 0.0;
  e.skin_motion = nsk ? std::sqrt(sk / nsk) : 0.0;
  return e;
}

double rms_over(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, const std::vector<char>& mask) {
  double s = 0;
  int n = 0;
  for (Eigen::Index v = 0; v < a.rows(); ++v)
    if (mask[static_cast<size_t>(v)]) s += (a.row(v) - b.row(v)).squaredNorm(), ++n;
  return n ? std::sqrt(s / n) : 0.0;
}

}  // namespace

RetargetEval evaluate_retarget(const BlendshapeSet& source, const FeaturePoints& source_points, const BlendshapeSet& target,
                               const FeaturePoints& target_points, std::vector<ShapeMatch> matches,
                               const RetargetEvalOptions& o) {
  if (matches.empty()) matches = match_shapes_by_name(source, target);
  if (matches.empty()) throw Error("retarget-eval: no shape of the target has a source shape of the same name");
  for (const ShapeMatch& m : matches) {
    if (target.find(m.target) < 0) throw Error(fmt::format("retarget-eval: the target has no shape '{}'", m.target));
    for (const auto& s : m.sources)
      if (source.find(s) < 0) throw Error(fmt::format("retarget-eval: the source has no shape '{}'", s));
  }
  if (!o.skin.empty() && static_cast<int>(o.skin.size()) != target.neutral.num_vertices())
    throw Error(fmt::format("retarget-eval: a skin mask of {} for {} vertices", o.skin.size(), target.neutral.num_vertices()));
  RetargetEval out;
  out.methods = o.methods;
  const Retargeter r(source.neutral, source_points, target.neutral, target_points, o.retarget);
  out.correspondence = r.correspondence();
  const Mesh& mesh = target.neutral;
  const double threshold = o.moving_threshold * bounding_box(mesh.V).diagonal();
  const size_t M = o.methods.size();
  out.predicted.resize(M);
  for (size_t k = 0; k < M; ++k) {
    out.predicted[k].neutral = mesh;
    out.predicted[k].deltas.resize(static_cast<Eigen::Index>(matches.size()), 3 * mesh.num_vertices());
  }
  // jawOpen's own and carried shapes, the base of mouthClose's lip gap.
  std::optional<Eigen::MatrixXd> jaw_truth;
  std::vector<Eigen::MatrixXd> jaw_pred(M);
  for (const ShapeMatch& m : matches)
    if (lower(m.target) == "jawopen" && m.side == 0) {
      jaw_truth = shape_matrix(target, {m.target});
      for (size_t k = 0; k < M; ++k) jaw_pred[k] = r.carry(shape_matrix(source, m.sources), o.methods[k]);
    }
  for (size_t i = 0; i < matches.size(); ++i) {
    const ShapeMatch& m = matches[i];
    const Eigen::MatrixXd truth = shape_matrix(target, {m.target});
    const Eigen::MatrixXd d = shape_matrix(source, m.sources);
    const Eigen::VectorXd w = side_weight(mesh, target_points, m.side);
    RetargetShapeScore row;
    row.match = m;
    const ShapeError e = moving_set(truth, threshold, o.skin);
    row.moving = e.moving;
    row.motion = e.motion;
    row.skin_motion = e.skin_motion;
    const std::optional<Opening> opening = closed_by(m.target);
    const std::optional<OpeningGap> gap =
        opening ? find_opening(mesh, target_points, out.correspondence.target.region, *opening) : std::nullopt;
    const bool mouth = opening == Opening::Mouth;
    if (gap && (!mouth || jaw_truth)) row.truth_closure = closure(mesh, *gap, truth, mouth ? &*jaw_truth : nullptr);
    for (size_t k = 0; k < M; ++k) {
      const Eigen::MatrixXd pred = w.asDiagonal() * r.carry(d, o.methods[k]);
      row.ratio.push_back(e.motion > 0 ? rms_over(pred, truth, e.moves) / e.motion : kNoValue);
      row.skin_ratio.push_back(e.skin_motion > 0 ? rms_over(pred, truth, e.on_skin) / e.skin_motion : kNoValue);
      row.closure.push_back(gap && (!mouth || jaw_pred[k].size()) ? closure(mesh, *gap, pred, mouth ? &jaw_pred[k] : nullptr)
                                                                  : kNoValue);
      for (int v = 0; v < mesh.num_vertices(); ++v)
        for (int j = 0; j < 3; ++j)
          out.predicted[k].deltas(static_cast<Eigen::Index>(i), 3 * v + j) = static_cast<float>(pred(v, j));
    }
    for (const MissingMotion& lost : r.missing(d))
      out.warnings.push_back(fmt::format("shape '{}' moves the {} ({:.0f}% of its motion), which the target lacks", m.target,
                                         anatomy_name(lost.anatomy), 100 * lost.share));
    out.shapes.push_back(std::move(row));
  }
  for (size_t k = 0; k < M; ++k) {
    out.predicted[k].names.clear();
    for (const ShapeMatch& m : matches) out.predicted[k].names.push_back(m.target);
    std::vector<double> all, skin;
    for (const auto& s : out.shapes) {
      if (std::isfinite(s.ratio[k])) all.push_back(s.ratio[k]);
      if (std::isfinite(s.skin_ratio[k])) skin.push_back(s.skin_ratio[k]);
    }
    out.summary.push_back({o.methods[k], mean_of(all), median_of(all), mean_of(skin), median_of(skin)});
  }
  return out;
}

}  // namespace hanimface
