#pragma once
/// \file The region codec (expression/codec.hpp) as rows of the evaluation table.

#include "hanimface/eval/evaluate.hpp"
#include "hanimface/expression/codec.hpp"

#include <memory>
#include <optional>

namespace hanimface {

/// One variant of the region codec as a feature-driven row. The evaluated frames carry no rigid head
/// motion and feature-driven rows see only the feature vertices, so the head-pose channel is off
/// (`remove_rigid` is forced false). Model bytes: the operator blocks and their indices (the rest
/// mesh is known to both sides, as for every row).
class RegionCodecMethod : public EvalMethod {
 public:
  RegionCodecMethod(std::string name, CodecOptions options);
  std::string name() const override { return name_; }
  bool feature_driven() const override { return true; }
  void fit(const EvalInput& input, const MatrixXfR& train_frames) override;
  MatrixXfR reconstruct(const MatrixXfR& test_frames) override;
  std::size_t model_bytes() const override;
  double stream_bytes_per_frame() const override;
  std::string details() const override;

 private:
  std::string name_;
  CodecOptions options_;
  std::optional<FaceModel> model_;
};

/// The paper's method, the improved variant with the library defaults, and the improved variant with
/// 3x3 matrices instead of one weight per driver.
std::vector<std::unique_ptr<EvalMethod>> codec_methods();

}  // namespace hanimface
