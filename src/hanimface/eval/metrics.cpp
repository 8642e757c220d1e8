#include "hanimface/eval/metrics.hpp"
#include <cctype>

#include "hanimface/core/error.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace hanimface {

namespace {

void check_same_shape(const MatrixXfR& truth, const MatrixXfR& approx, const char* what) {
  if (truth.rows() != approx.rows() || truth.cols() != approx.cols())
    throw Error(fmt::format("{}: truth is {} by {}, approximation {} by {}: expected the same shape", what, truth.rows(),
                            truth.cols(), approx.rows(), approx.cols()));
  if (truth.cols() % 3 != 0) throw Error(fmt::format("{}: {} columns is not 3 per vertex", what, truth.cols()));
}

double sq_err(const float* a, const float* b) {
  const double dx = double(a[0]) - b[0], dy = double(a[1]) - b[1], dz = double(a[2]) - b[2];
  return dx * dx + dy * dy + dz * dz;
}

}  // namespace

double kg_error(const MatrixXfR& truth, const MatrixXfR& approx) {
  check_same_shape(truth, approx, "kg_error");
  const Eigen::Index nv = truth.cols() / 3;
  double num = 0.0, den = 0.0;
  for (Eigen::Index f = 0; f < truth.rows(); ++f) {
    const float* t = truth.row(f).data();
    const float* a = approx.row(f).data();
    double c[3] = {0, 0, 0};
    for (Eigen::Index v = 0; v < nv; ++v)
      for (int d = 0; d < 3; ++d) c[d] += t[3 * v + d];
    for (double& x : c) x /= double(std::max<Eigen::Index>(nv, 1));
    for (Eigen::Index v = 0; v < nv; ++v) {
      num += sq_err(t + 3 * v, a + 3 * v);
      for (int d = 0; d < 3; ++d) {
        const double s = t[3 * v + d] - c[d];
        den += s * s;
      }
    }
  }
  if (num == 0.0) return 0.0;
  if (den == 0.0) return std::numeric_limits<double>::infinity();
  return 100.0 * std::sqrt(num / den);
}

ErrorMetrics compare_frames(const MatrixXfR& truth, const MatrixXfR& approx, const Eigen::MatrixXd& rest,
                            const MetricsOptions& options) {
  check_same_shape(truth, approx, "compare_frames");
  const Eigen::Index nv = truth.cols() / 3;
  if (rest.rows() != nv || rest.cols() != 3)
    throw Error(fmt::format("compare_frames: rest is {} by {}, expected {} by 3", rest.rows(), rest.cols(), nv));
  ErrorMetrics m;
  m.diagonal = bounding_box(rest).diagonal();
  m.moving_threshold = options.moving_threshold * m.diagonal;

  // Which vertices move in the truth decides the second set of figures.
  std::vector<char> moving(static_cast<size_t>(nv), 0);
  const double thr2 = m.moving_threshold * m.moving_threshold;
  for (Eigen::Index f = 0; f < truth.rows(); ++f) {
    const float* t = truth.row(f).data();
    for (Eigen::Index v = 0; v < nv; ++v) {
      if (moving[v]) continue;
      const double dx = t[3 * v] - rest(v, 0), dy = t[3 * v + 1] - rest(v, 1), dz = t[3 * v + 2] - rest(v, 2);
      if (dx * dx + dy * dy + dz * dz > thr2) moving[v] = 1;
    }
  }
  m.moving_vertices = static_cast<int>(std::count(moving.begin(), moving.end(), 1));
  const bool masked = !options.mask.empty();
  if (masked && static_cast<Eigen::Index>(options.mask.size()) != nv)
    throw Error(fmt::format("compare_frames: the vertex mask has {} entries for {} vertices", options.mask.size(), nv));
  std::vector<char> in_mask(static_cast<size_t>(nv), 0);
  for (Eigen::Index v = 0; v < nv; ++v)
    in_mask[static_cast<size_t>(v)] = moving[static_cast<size_t>(v)] && (!masked || options.mask[static_cast<size_t>(v)]);
  m.mask_vertices = masked ? static_cast<int>(std::count(in_mask.begin(), in_mask.end(), 1)) : 0;

  double sum = 0.0, sum_moving = 0.0, max2 = 0.0, max2_moving = 0.0, sum_mask = 0.0, max2_mask = 0.0;
  bool finite = true;
  for (Eigen::Index f = 0; f < truth.rows(); ++f) {
    const float* t = truth.row(f).data();
    const float* a = approx.row(f).data();
    for (Eigen::Index v = 0; v < nv; ++v) {
      const double e = sq_err(t + 3 * v, a + 3 * v);
      if (!std::isfinite(e)) finite = false;
      sum += e;
      max2 = std::max(max2, e);
      if (moving[v]) {
        sum_moving += e;
        max2_moving = std::max(max2_moving, e);
      }
      if (in_mask[static_cast<size_t>(v)]) {
        sum_mask += e;
        max2_mask = std::max(max2_mask, e);
      }
    }
  }
  const double inf = std::numeric_limits<double>::infinity();
  const double n = double(nv) * double(truth.rows());
  m.rmse = finite ? (n > 0 ? std::sqrt(sum / n) : 0.0) : inf;
  m.max_error = finite ? std::sqrt(max2) : inf;
  const double nm = double(m.moving_vertices) * double(truth.rows());
  m.moving_rmse = finite ? (nm > 0 ? std::sqrt(sum_moving / nm) : 0.0) : inf;
  m.moving_max = finite ? std::sqrt(max2_moving) : inf;
  const double pct = m.diagonal > 0 ? 100.0 / m.diagonal : 0.0;
  m.rmse_pct = m.rmse * pct;
  m.max_pct = m.max_error * pct;
  m.moving_rmse_pct = m.moving_rmse * pct;
  m.moving_max_pct = m.moving_max * pct;
  const double nk = double(std::count(in_mask.begin(), in_mask.end(), 1)) * double(truth.rows());
  m.mask_rmse = finite ? (nk > 0 ? std::sqrt(sum_mask / nk) : 0.0) : inf;
  m.mask_max = finite ? std::sqrt(max2_mask) : inf;
  m.mask_rmse_pct = m.mask_rmse * pct;
  m.kg = finite ? kg_error(truth, approx) : inf;
  return m;
}

std::vector<char> visible_skin_mask(const Mesh& mesh) {
  auto named = [](const std::string& s) {
    std::string l(s);
    for (char& c : l) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return l.find("face") != std::string::npos || l.find("skin") != std::string::npos;
  };
  if (static_cast<int>(mesh.poly_part.size()) != mesh.num_polygons()) return {};
  for (const bool by_material : {true, false}) {
    std::vector<char> part_in(mesh.parts.size(), 0);
    bool any = false;
    for (size_t k = 0; k < mesh.parts.size(); ++k)
      any |= (part_in[k] = named(by_material ? mesh.parts[k].material : mesh.parts[k].group)) != 0;
    if (!any) continue;
    std::vector<char> mask(static_cast<size_t>(mesh.num_vertices()), 0);
    for (int p = 0; p < mesh.num_polygons(); ++p)
      if (part_in[static_cast<size_t>(mesh.poly_part[static_cast<size_t>(p)])])
        for (int v : mesh.polygon(p)) mask[static_cast<size_t>(v)] = 1;
    return mask;
  }
  return {};
}

Eigen::VectorXd vertex_rms_error(const MatrixXfR& truth, const MatrixXfR& approx) {
  check_same_shape(truth, approx, "vertex_rms_error");
  const Eigen::Index nv = truth.cols() / 3;
  Eigen::VectorXd acc = Eigen::VectorXd::Zero(nv);
  for (Eigen::Index f = 0; f < truth.rows(); ++f) {
    const float* t = truth.row(f).data();
    const float* a = approx.row(f).data();
    for (Eigen::Index v = 0; v < nv; ++v) acc[v] += sq_err(t + 3 * v, a + 3 * v);
  }
  if (truth.rows() > 0) acc /= double(truth.rows());
  return acc.cwiseSqrt();
}

Eigen::VectorXd region_rmse_from_vertex_rms(const Eigen::VectorXd& vertex_rms, const Eigen::VectorXi& labels, int num_regions) {
  if (labels.size() != vertex_rms.size())
    throw Error(fmt::format("region_rmse: {} labels for {} vertices", labels.size(), vertex_rms.size()));
  if (num_regions < 0) throw Error(fmt::format("region_rmse: {} regions", num_regions));
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(num_regions);
  Eigen::VectorXi count = Eigen::VectorXi::Zero(num_regions);
  for (Eigen::Index v = 0; v < labels.size(); ++v) {
    const int r = labels[v];
    if (r < -1 || r >= num_regions)
      throw Error(fmt::format("region_rmse: label {} of vertex {} is outside [-1, {}]", r, v, num_regions - 1));
    if (r < 0) continue;
    // Every vertex has the same number of frames, so averaging squared per-vertex RMS is exact.
    sum[r] += vertex_rms[v] * vertex_rms[v];
    ++count[r];
  }
  for (int r = 0; r < num_regions; ++r) sum[r] = count[r] > 0 ? std::sqrt(sum[r] / count[r]) : 0.0;
  return sum;
}

Eigen::VectorXd region_rmse(const MatrixXfR& truth, const MatrixXfR& approx, const Eigen::VectorXi& labels, int num_regions) {
  return region_rmse_from_vertex_rms(vertex_rms_error(truth, approx), labels, num_regions);
}

SizeMetrics size_metrics(double model_bytes, double stream_bytes_per_frame, int vertices, int frames) {
  if (vertices < 1 || frames < 1)
    throw Error(fmt::format("size_metrics: {} vertices and {} frames, expected at least 1 each", vertices, frames));
  if (model_bytes < 0 || stream_bytes_per_frame < 0)
    throw Error(fmt::format("size_metrics: negative size (model {}, stream {})", model_bytes, stream_bytes_per_frame));
  SizeMetrics s;
  s.model_bytes = model_bytes;
  s.stream_bytes_per_frame = stream_bytes_per_frame;
  s.total_bytes = model_bytes + double(frames) * stream_bytes_per_frame;
  s.stream_bpvf = 8.0 * stream_bytes_per_frame / vertices;
  s.total_bpvf = 8.0 * s.total_bytes / (double(vertices) * frames);
  return s;
}

}  // namespace hanimface
