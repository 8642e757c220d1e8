#include "hanimface/eval/codec_method.hpp"

#include "hanimface/core/error.hpp"

#include <fmt/format.h>

namespace hanimface {

RegionCodecMethod::RegionCodecMethod(std::string name, CodecOptions options) : name_(std::move(name)), options_(options) {
  options_.remove_rigid = false;
}

void RegionCodecMethod::fit(const EvalInput& input, const MatrixXfR& train_frames) {
  if (input.labels.size() != input.mesh.num_vertices())
    throw Error(fmt::format("{}: the region codec needs region labels for every vertex", name_));
  CodecOptions o = options_;
  o.frame_names = &input.train_names;
  model_ = fit_face_model(input.mesh, train_frames, input.feature_vertices, input.labels, input.feature_names, input.loe, o);
}

MatrixXfR RegionCodecMethod::reconstruct(const MatrixXfR& test_frames) {
  if (!model_) throw Error(fmt::format("{}: reconstruct before fit", name_));
  Tracks t;
  t.names = model_->region_names;
  t.positions.resize(test_frames.rows(), 3 * model_->num_features());
  for (int j = 0; j < model_->num_features(); ++j)
    t.positions.middleCols(3 * j, 3) = test_frames.middleCols(3 * model_->feature_vertices[static_cast<size_t>(j)], 3);
  return decode(*model_, t);
}

std::size_t RegionCodecMethod::model_bytes() const {
  if (!model_) return 0;
  std::size_t bytes = 4 * static_cast<std::size_t>(model_->num_features());
  for (const RegionBlock& b : model_->blocks)
    bytes += 16 + 4 * (b.vertices.size() + b.drivers.size() + static_cast<std::size_t>(b.A.size()));
  // The correction: its weight matrix, and per mode its vertices and their displacements.
  bytes += 4 * static_cast<std::size_t>(model_->correction.G.size());
  for (const CorrectionMode& m : model_->correction.modes) bytes += 8 + 16 * m.vertices.size();
  return bytes;
}

double RegionCodecMethod::stream_bytes_per_frame() const { return model_ ? 12.0 * model_->num_features() : 0.0; }

std::string RegionCodecMethod::details() const {
  if (!model_) return {};
  std::size_t floats = 0, fallbacks = 0, drivers = 0;
  for (const RegionBlock& b : model_->blocks) {
    floats += static_cast<std::size_t>(b.A.size());
    fallbacks += static_cast<std::size_t>(b.mvc_fallbacks);
    drivers += b.drivers.size();
  }
  std::size_t mode_entries = 0;
  for (const CorrectionMode& m : model_->correction.modes) mode_entries += m.vertices.size();
  const bool improved = options_.variant == CodecVariant::Region;
  const bool cage = !improved || options_.skin_prior == CodecOptions::SkinPrior::Cage;
  std::string s =
      fmt::format("{} variant, {}, {} regions, {:.1f} drivers per region, {} operator floats, ", variant_name(options_.variant),
                  improved && options_.isotropic ? "isotropic weights" : "3x3 matrices", model_->blocks.size(),
                  model_->blocks.empty() ? 0.0 : static_cast<double>(drivers) / model_->blocks.size(), floats);
  s += cage ? fmt::format("cage interior (apex lift {}, {} vertices by distance instead of mean value coordinates)",
                          options_.apex_lift, fallbacks)
            : std::string("skin rows towards a local RBF");
  if (improved)
    s += model_->correction.empty()
             ? ", no in-span correction"
             : fmt::format(", in-span correction: {} modes, {} vertex entries", model_->correction.num_modes(), mode_entries);
  return s;
}

std::vector<std::unique_ptr<EvalMethod>> codec_methods() {
  std::vector<std::unique_ptr<EvalMethod>> out;
  CodecOptions paper;
  paper.variant = CodecVariant::Paper;
  out.push_back(std::make_unique<RegionCodecMethod>("region codec (paper)", paper));
  out.push_back(std::make_unique<RegionCodecMethod>("region codec (improved)", CodecOptions{}));
  // The same with a 3x3 matrix per driver (`encode --region-weights matrices`): nine times the
  // operator and no chunked decoder, measured beside the default because since the mouth's bones
  // and lining it is no worse on left-out expressions and better on blends (docs/eval.md).
  CodecOptions matrices;
  matrices.isotropic = false;
  out.push_back(std::make_unique<RegionCodecMethod>("region codec (improved, 3x3)", matrices));
  return out;
}

}  // namespace hanimface
