#include "hanimface/eval/evaluate.hpp"

#include "hanimface/core/error.hpp"
#include "hanimface/mesh/surface_interpolation.hpp"
#include "hanimface/render/render.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>

namespace hanimface {

namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

MatrixXfR rest_frames(const Eigen::MatrixXd& rest, Eigen::Index frames) {
  Eigen::RowVectorXf r(3 * rest.rows());
  for (Eigen::Index v = 0; v < rest.rows(); ++v)
    for (int d = 0; d < 3; ++d) r[3 * v + d] = static_cast<float>(rest(v, d));
  return r.replicate(frames, 1);
}

class NoMotion final : public EvalMethod {
 public:
  std::string name() const override { return "no motion"; }
  bool needs_training() const override { return false; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput& in, const MatrixXfR&) override { rest_ = in.mesh.V; }
  MatrixXfR reconstruct(const MatrixXfR& test) override { return rest_frames(rest_, test.rows()); }
  std::size_t model_bytes() const override { return 0; }
  double stream_bytes_per_frame() const override { return 0; }
  std::string details() const override { return "the rest pose for every frame"; }

 private:
  Eigen::MatrixXd rest_;
};

/// The frames themselves as float32: exact, 96 bits per vertex per frame, the size to beat.
class RawFloat32 final : public EvalMethod {
 public:
  std::string name() const override { return "raw float32"; }
  bool needs_training() const override { return false; }
  bool feature_driven() const override { return false; }
  void fit(const EvalInput& in, const MatrixXfR&) override { vertices_ = in.mesh.num_vertices(); }
  MatrixXfR reconstruct(const MatrixXfR& test) override { return test; }
  std::size_t model_bytes() const override { return 0; }
  double stream_bytes_per_frame() const override { return 12.0 * vertices_; }
  std::string details() const override { return "the frames as they are (96 bpvf)"; }

 private:
  int vertices_ = 0;
};

class RidgeMethod final : public EvalMethod {
 public:
  RidgeMethod(std::string name, RidgeOptions o) : name_(std::move(name)), o_(o) {}
  std::string name() const override { return name_; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput& in, const MatrixXfR& train) override {
    rest_ = in.mesh.V;
    fv_ = in.feature_vertices;
    ridge_.fit(rest_, fv_, train, o_);
  }
  MatrixXfR reconstruct(const MatrixXfR& test) override {
    MatrixXfR Y = ridge_.predict(feature_displacements(test, rest_, fv_));
    add_rest(Y, rest_);
    return Y;
  }
  std::size_t model_bytes() const override { return ridge_.model_bytes(); }
  double stream_bytes_per_frame() const override { return 12.0 * fv_.size(); }
  std::string details() const override {
    return fmt::format("lambda {:.3g} (max of {:g} x mean feature energy and ({:g} diag)^2), prior {}", ridge_.lambda(),
                       o_.relative, o_.floor, o_.prior == RidgePrior::Rbf ? "RBF operator" : "zero");
  }

 private:
  std::string name_;
  RidgeOptions o_;
  RidgeRegression ridge_;
  Eigen::MatrixXd rest_;
  std::vector<int> fv_;
};

class RbfMethod final : public EvalMethod {
 public:
  explicit RbfMethod(RbfOptions o) : o_(o) {}
  bool needs_training() const override { return false; }
  std::string name() const override { return o_.kernel == RbfKernel::Biharmonic ? "rbf-biharmonic" : "rbf-thin-plate"; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput& in, const MatrixXfR&) override {
    rest_ = in.mesh.V;
    fv_ = in.feature_vertices;
    rbf_.fit(rest_, fv_, o_);
  }
  MatrixXfR reconstruct(const MatrixXfR& test) override {
    MatrixXfR Y = rbf_.predict(feature_displacements(test, rest_, fv_));
    add_rest(Y, rest_);
    return Y;
  }
  // The operator follows from the rest mesh and the feature vertices: only the indices are stored.
  std::size_t model_bytes() const override { return 4 * fv_.size() + 4; }
  double stream_bytes_per_frame() const override { return 12.0 * fv_.size(); }
  std::string details() const override {
    return fmt::format("{} kernel + affine part, Euclidean distances, no training",
                       o_.kernel == RbfKernel::Biharmonic ? "phi=r" : "phi=r^2 log r");
  }

 private:
  RbfOptions o_;
  RbfInterpolator rbf_;
  Eigen::MatrixXd rest_;
  std::vector<int> fv_;
};

/// Feature displacements spread over the surface by the smoothest (biharmonic) field; no training.
class SurfaceBiharmonicMethod final : public EvalMethod {
 public:
  std::string name() const override { return "surface-biharmonic"; }
  bool needs_training() const override { return false; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput& in, const MatrixXfR&) override {
    rest_ = in.mesh.V;
    fv_ = in.feature_vertices;
    W_ = surface_biharmonic_weights(in.mesh, fv_);
  }
  MatrixXfR reconstruct(const MatrixXfR& test) override {
    MatrixXfR Y = apply_point_operator(W_, feature_displacements(test, rest_, fv_));
    add_rest(Y, rest_);
    return Y;
  }
  std::size_t model_bytes() const override { return 4 * fv_.size() + 4; }
  double stream_bytes_per_frame() const override { return 12.0 * fv_.size(); }
  std::string details() const override { return "cotangent biharmonic field through the feature points, no training"; }

 private:
  Eigen::MatrixXd rest_;
  std::vector<int> fv_;
  Eigen::MatrixXf W_;
};

class PcaMethod final : public EvalMethod {
 public:
  std::string name() const override { return "pca"; }
  bool feature_driven() const override { return false; }
  void set_budget(const SizeBudget& b) override { budget_ = b; }
  void fit(const EvalInput& in, const MatrixXfR& train) override {
    const int dim = 3 * in.mesh.num_vertices();
    requested_ = budget_.total_bytes > 0 ? PcaCodec::components_for_budget(budget_.total_bytes, dim, std::max(budget_.frames, 1))
                                         : static_cast<int>(std::floor(budget_.stream_bytes_per_frame / 4.0));
    codec_.fit(train, requested_);
  }
  MatrixXfR reconstruct(const MatrixXfR& test) override { return codec_.decode(codec_.encode(test)); }
  std::size_t model_bytes() const override { return codec_.model_bytes(); }
  double stream_bytes_per_frame() const override { return codec_.stream_bytes_per_frame(); }
  std::string details() const override {
    return fmt::format("k {} ({} for the budget, limited by the training rank)", codec_.components(), requested_);
  }

 private:
  SizeBudget budget_;
  PcaCodec codec_;
  int requested_ = 0;
};

class CpcaMethod final : public EvalMethod {
 public:
  CpcaMethod(bool sattler, int iterations) : sattler_(sattler), iterations_(iterations) {}
  std::string name() const override { return "cpca"; }
  bool feature_driven() const override { return false; }
  void set_budget(const SizeBudget& b) override { budget_ = b; }
  void fit(const EvalInput& in, const MatrixXfR& train) override {
    const int V = in.mesh.num_vertices();
    int clusters = sattler_ ? static_cast<int>(in.feature_vertices.size()) : in.num_regions;
    requested_ = budget_.total_bytes > 0
                     ? ClusteredPcaCodec::components_for_budget(budget_.total_bytes, V, clusters, std::max(budget_.frames, 1))
                     : static_cast<int>(std::floor(budget_.stream_bytes_per_frame / 4.0 / std::max(clusters, 1)));
    Eigen::VectorXi labels = in.labels;
    if (sattler_) {
      Animation a;
      a.rest = in.mesh.V;
      a.frames = train;
      PartitionOptions po;
      po.method = PartitionMethod::ClusteredPca;
      po.basis = std::clamp(requested_, 1, std::max(1, static_cast<int>(train.rows()) - 1));
      po.max_iterations = iterations_;
      po.progress = false;
      po.measure_recovery = false;
      const Partition p = partition_mesh(in.mesh, in.feature_vertices, &a, po);
      labels = p.labels;
      iterations_run_ = static_cast<int>(p.history.size());
    }
    codec_.fit(train, labels, clusters, requested_);
  }
  MatrixXfR reconstruct(const MatrixXfR& test) override { return codec_.decode(codec_.encode(test)); }
  std::size_t model_bytes() const override { return codec_.model_bytes(); }
  double stream_bytes_per_frame() const override { return codec_.stream_bytes_per_frame(); }
  std::string details() const override {
    return fmt::format("{} clusters ({}), k {} per cluster, {} coefficients per frame", codec_.num_clusters(),
                       sattler_ ? fmt::format("Sattler et al., {} iterations on the training frames", iterations_run_)
                                : std::string("the given labels"),
                       requested_, codec_.total_components());
  }

 private:
  bool sattler_;
  int iterations_;
  int iterations_run_ = 0;
  SizeBudget budget_;
  ClusteredPcaCodec codec_;
  int requested_ = 0;
};

MatrixXfR mask_to_features(const MatrixXfR& test, const std::vector<int>& fv) {
  MatrixXfR m = MatrixXfR::Constant(test.rows(), test.cols(), std::numeric_limits<float>::quiet_NaN());
  for (int v : fv) m.middleCols(3 * static_cast<Eigen::Index>(v), 3) = test.middleCols(3 * static_cast<Eigen::Index>(v), 3);
  return m;
}

std::string safe_name(const std::string& s) {
  std::string out;
  for (char c : s) out += std::isalnum(static_cast<unsigned char>(c)) ? c : '-';
  return out;
}

}  // namespace

std::vector<std::unique_ptr<EvalMethod>> baseline_methods(const BaselineOptions& o) {
  std::vector<std::unique_ptr<EvalMethod>> m;
  m.push_back(std::make_unique<NoMotion>());
  RidgeOptions plain = o.ridge;
  plain.prior = RidgePrior::Zero;
  m.push_back(std::make_unique<RidgeMethod>("ridge", plain));
  if (o.ridge_with_rbf_prior) {
    RidgeOptions p = o.ridge;
    p.prior = RidgePrior::Rbf;
    p.rbf = o.rbf;
    m.push_back(std::make_unique<RidgeMethod>("ridge+rbf-prior", p));
  }
  m.push_back(std::make_unique<RbfMethod>(o.rbf));
  m.push_back(std::make_unique<SurfaceBiharmonicMethod>());
  if (o.thin_plate_too) {
    RbfOptions t = o.rbf;
    t.kernel = RbfKernel::ThinPlate;
    m.push_back(std::make_unique<RbfMethod>(t));
  }
  if (o.raw_float32) m.push_back(std::make_unique<RawFloat32>());
  m.push_back(std::make_unique<PcaMethod>());
  m.push_back(std::make_unique<CpcaMethod>(o.cpca_sattler, o.cpca_iterations));
  return m;
}

EvalReport evaluate(const EvalInput& in, const MatrixXfR& train, const MatrixXfR& test,
                    std::vector<std::unique_ptr<EvalMethod>>& methods, const EvalOptions& o) {
  const int V = in.mesh.num_vertices();
  if (train.cols() != 3 * V || test.cols() != 3 * V)
    throw Error(
        fmt::format("evaluate: training frames have {} columns and test frames {}, the mesh {} vertices "
                    "(3 columns each)",
                    train.cols(), test.cols(), V));
  if (train.rows() < 1 || test.rows() < 1)
    throw Error(fmt::format("evaluate: {} training and {} test frames, expected at least 1 each", train.rows(), test.rows()));
  for (size_t i = 0; i < in.feature_vertices.size(); ++i)
    if (in.feature_vertices[i] < 0 || in.feature_vertices[i] >= V)
      throw Error(
          fmt::format("evaluate: feature point {} is vertex {}, outside the mesh's {} vertices", i, in.feature_vertices[i], V));
  if (in.labels.size() != V) throw Error(fmt::format("evaluate: {} labels for {} vertices", in.labels.size(), V));

  EvalReport r;
  r.dataset = o.dataset;
  r.split = o.split;
  r.vertices = V;
  r.feature_points = static_cast<int>(in.feature_vertices.size());
  r.loe = in.loe;
  r.regions = in.num_regions;
  r.train_frames = static_cast<int>(train.rows());
  r.test_frames = static_cast<int>(test.rows());
  r.diagonal = bounding_box(in.mesh.V).diagonal();
  r.region_names = in.feature_names;
  r.region_names.resize(static_cast<size_t>(std::max(in.num_regions, 0)));
  r.budget.stream_bytes_per_frame = 12.0 * in.feature_vertices.size();
  r.budget.frames = r.test_frames;
  r.rows.resize(methods.size());
  r.skin_mask = o.skin_mask_name;

  const MatrixXfR masked = mask_to_features(test, in.feature_vertices);
  auto run = [&](size_t i) {
    EvalMethod& m = *methods[i];
    MethodResult& row = r.rows[i];
    row.name = m.name();
    row.feature_driven = m.feature_driven();
    row.trains = m.needs_training();
    try {
      auto t0 = Clock::now();
      m.fit(in, train);
      row.fit_ms = ms_since(t0);
      t0 = Clock::now();
      const MatrixXfR out = m.reconstruct(row.feature_driven ? masked : test);
      row.decode_ms_per_frame = ms_since(t0) / double(test.rows());
      if (out.rows() != test.rows() || out.cols() != test.cols())
        throw Error(fmt::format("reconstructed {} by {}, expected {} by {}", out.rows(), out.cols(), test.rows(), test.cols()));
      row.details = m.details();
      row.error = compare_frames(test, out, in.mesh.V, o.metrics);
      row.vertex_rms = vertex_rms_error(test, out);
      row.region_rmse = region_rmse_from_vertex_rms(row.vertex_rms, in.labels, in.num_regions);
      row.size = size_metrics(double(m.model_bytes()), m.stream_bytes_per_frame(), V, r.test_frames);
      r.moving_threshold = row.error.moving_threshold;
      r.moving_vertices = row.error.moving_vertices;
      r.skin_vertices = row.error.mask_vertices;
    } catch (const std::exception& e) {
      row.failure = e.what();
    }
    if (o.progress) o.progress->tick();
  };
  for (size_t i = 0; i < methods.size(); ++i)
    if (methods[i]->feature_driven()) run(i);
  if (o.budget_bytes > 0) {
    r.budget.total_bytes = o.budget_bytes;
  } else if (!o.budget_like.empty()) {
    std::string names;
    for (const auto& row : r.rows) {
      if (row.name == o.budget_like && row.failure.empty() && row.feature_driven) r.budget.total_bytes = row.size.total_bytes;
      if (row.feature_driven) names += (names.empty() ? "" : ", ") + row.name;
    }
    if (r.budget.total_bytes <= 0)
      throw Error(
          fmt::format("evaluate: no feature-driven row named '{}' to take the budget from (rows: {})", o.budget_like, names));
  }
  for (size_t i = 0; i < methods.size(); ++i)
    if (!methods[i]->feature_driven()) {
      methods[i]->set_budget(r.budget);
      run(i);
    }
  return r;
}

nlohmann::json report_json(const EvalReport& r) {
  using nlohmann::json;
  json j;
  j["dataset"] = r.dataset;
  j["split"] = r.split;
  j["vertices"] = r.vertices;
  j["feature_points"] = r.feature_points;
  j["loe"] = r.loe;
  j["regions"] = r.regions;
  j["train_frames"] = r.train_frames;
  j["test_frames"] = r.test_frames;
  j["diagonal"] = r.diagonal;
  j["moving_threshold"] = r.moving_threshold;
  j["moving_vertices"] = r.moving_vertices;
  j["skin_vertices"] = r.skin_vertices;
  j["skin_mask"] = r.skin_mask;
  j["budget"] = {{"total_bytes", r.budget.total_bytes},
                 {"stream_bytes_per_frame", r.budget.stream_bytes_per_frame},
                 {"frames", r.budget.frames}};
  json rows = json::array();
  for (const auto& m : r.rows) {
    json row{{"method", m.name}, {"regime", m.feature_driven ? "feature-driven" : "compression"}};
    if (!m.failure.empty()) {
      row["failure"] = m.failure;
      rows.push_back(row);
      continue;
    }
    row["details"] = m.details;
    const ErrorMetrics& e = m.error;
    row["rmse"] = e.rmse;
    row["max_error"] = e.max_error;
    row["rmse_pct_diagonal"] = e.rmse_pct;
    row["max_pct_diagonal"] = e.max_pct;
    row["kg"] = e.kg;
    row["moving_rmse"] = e.moving_rmse;
    row["moving_max"] = e.moving_max;
    row["moving_rmse_pct_diagonal"] = e.moving_rmse_pct;
    row["moving_max_pct_diagonal"] = e.moving_max_pct;
    row["skin_rmse"] = e.mask_vertices > 0 ? e.mask_rmse : e.moving_rmse;
    row["skin_max"] = e.mask_vertices > 0 ? e.mask_max : e.moving_max;
    row["model_bytes"] = m.size.model_bytes;
    row["stream_bytes_per_frame"] = m.size.stream_bytes_per_frame;
    row["stream_bpvf"] = m.size.stream_bpvf;
    row["total_bpvf"] = m.size.total_bpvf;
    row["total_bytes"] = m.size.total_bytes;
    row["fit_ms"] = m.fit_ms;
    row["decode_ms_per_frame"] = m.decode_ms_per_frame;
    json regions = json::object();
    for (Eigen::Index k = 0; k < m.region_rmse.size(); ++k) {
      const std::string n = static_cast<size_t>(k) < r.region_names.size() && !r.region_names[k].empty()
                                ? r.region_names[k]
                                : fmt::format("region {}", k);
      regions[n] = m.region_rmse[k];
    }
    row["region_rmse"] = regions;
    rows.push_back(row);
  }
  j["rows"] = rows;
  return j;
}

std::string report_markdown(const EvalReport& r) {
  std::string s = fmt::format("### {}, split {}\n\n", r.dataset.empty() ? "evaluation" : r.dataset, r.split);
  s += fmt::format(
      "{} vertices, {} feature points (LOE {}, {} regions), {} training and {} test frames; bounding-box "
      "diagonal {:.4g}; {} vertices move in the test frames (displacement above {:.3g}). ",
      r.vertices, r.feature_points, r.loe, r.regions, r.train_frames, r.test_frames, r.diagonal, r.moving_vertices,
      r.moving_threshold);
  if (r.budget.total_bytes > 0) s += fmt::format("Compression rows sized to {:.0f} bytes in total.\n\n", r.budget.total_bytes);
  else
    s += fmt::format("Compression rows sized to the feature stream ({:.0f} bytes per frame).\n\n",
                     r.budget.stream_bytes_per_frame);
  s += fmt::format("Skin: {}.\n\n", r.skin_vertices > 0 ? fmt::format("{} moving vertices of {}", r.skin_vertices, r.skin_mask)
                                                        : std::string("no skin mask, every moving vertex"));
  s += "| method | regime | trains | RMSE | max | RMSE % diag | max % diag | KG | moving RMSE | moving max | skin RMSE | model "
       "bytes | "
       "stream bpvf | total bpvf | fit ms | decode ms/frame |\n";
  s += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  std::string notes;
  for (const auto& m : r.rows) {
    const char* regime = m.feature_driven ? "feature" : "compression";
    if (!m.failure.empty()) {
      s += fmt::format("| {} | {} | {} | failed: {} |||||||||||||\n", m.name, regime, m.trains ? "yes" : "no", m.failure);
      continue;
    }
    const ErrorMetrics& e = m.error;
    s += fmt::format(
        "| {} | {} | {} | {:.4g} | {:.4g} | {:.3g} | {:.3g} | {:.4g} | {:.4g} | {:.4g} | {:.4g} | {:.0f} | {:.3g} | "
        "{:.3g} | {:.3g} | {:.3g} |\n",
        m.name, regime, m.trains ? "yes" : "no", e.rmse, e.max_error, e.rmse_pct, e.max_pct, e.kg, e.moving_rmse, e.moving_max,
        e.mask_vertices > 0 ? e.mask_rmse : e.moving_rmse, m.size.model_bytes, m.size.stream_bpvf, m.size.total_bpvf, m.fit_ms,
        m.decode_ms_per_frame);
    if (!m.details.empty()) notes += fmt::format("- {}: {}\n", m.name, m.details);
  }
  if (!notes.empty()) s += "\n" + notes;
  return s + "\n";
}

double shared_heatmap_max(const std::vector<const MethodResult*>& rows) {
  double top = 0.0;
  for (const MethodResult* r : rows)
    if (r->failure.empty() && r->vertex_rms.size()) {
      std::vector<double> v(r->vertex_rms.data(), r->vertex_rms.data() + r->vertex_rms.size());
      const size_t k = (v.size() * 99) / 100;
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
      top = std::max(top, v[k]);
    }
  return top;
}

std::vector<fs::path> write_error_heatmaps(const fs::path& dir, const std::string& prefix, const Mesh& mesh,
                                           const EvalReport& report, const MethodResult& row, const Eigen::VectorXi& labels,
                                           double value_max) {
  if (!row.failure.empty() || row.vertex_rms.size() != mesh.num_vertices()) return {};
  Eigen::VectorXd by_region = Eigen::VectorXd::Zero(mesh.num_vertices());
  for (Eigen::Index v = 0; v < labels.size() && v < by_region.size(); ++v)
    if (labels[v] >= 0 && labels[v] < row.region_rmse.size()) by_region[v] = row.region_rmse[labels[v]];
  std::vector<fs::path> written;
  fs::create_directories(dir);
  const std::string base = prefix + safe_name(row.name);
  for (const bool regions : {true, false}) {
    RenderLayers layers;
    layers.values = regions ? by_region : row.vertex_rms;
    layers.labels = labels;
    RenderOptions ro;
    ro.width = ro.height = 768;
    ro.value_min = 0.0;
    ro.value_max = value_max > 0 ? value_max : std::max(layers.values.maxCoeff(), 1e-12);
    ro.draw_borders = regions;
    ro.title = fmt::format("{} {}: {} {} (mesh units)", report.dataset, report.split, row.name,
                           regions ? "RMSE per region" : "RMS error per vertex");
    const fs::path p = dir / (base + (regions ? "-regions.png" : "-vertices.png"));
    write_png(p, render_mesh(mesh, mesh.V, layers, ro));
    written.push_back(p);
  }
  return written;
}

}  // namespace hanimface
