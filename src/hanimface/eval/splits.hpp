#pragma once
/// \file Training / test splits for the evaluation (docs/eval.md): unseen random combinations of the
/// shapes, leave-expressions-out (train without a group of shapes, test on that group), and a
/// temporal split of a sequence; plus the Web3D Jin LOE 1 action units as one blendshape set.

#include "hanimface/mesh/blendshapes.hpp"

#include <Eigen/Core>

#include <filesystem>
#include <string>
#include <vector>

namespace hanimface {

/// Frames (absolute positions, #F by 3#V) to fit on and frames to judge on.
struct Split {
  std::string name;  ///< "combos", "leave-out:mouth", "temporal"
  MatrixXfR train, test;
  std::vector<std::string> train_names;   ///< one per training frame
  std::vector<std::string> test_names;    ///< one per test frame
  std::vector<std::string> shape_names;   ///< the shapes the weights refer to (empty for temporal)
  MatrixXfR train_weights, test_weights;  ///< #frames by #shapes (empty for temporal)
};

struct ComboOptions {
  int test_frames = 40;   ///< random mixes to test on
  int train_mixes = 100;  ///< random mixes added to the shapes themselves for training
  int min_active = 2;     ///< shapes active in one mix (clamped to the shapes available)
  int max_active = 4;
  float min_weight = 0.2f;  ///< each active shape's weight is uniform in [min_weight, max_weight]
  float max_weight = 1.0f;
  unsigned seed = 1;
};

/// Unseen combinations: training = every shape alone at weight 1 plus `train_mixes` random sparse
/// mixes; test = `test_frames` other random sparse mixes (independent draws from the seed).
/// Error without shapes.
Split combination_split(const BlendshapeSet& set, const ComboOptions& options = {});

/// Expression group of a shape name, for ARKit / ICT-FaceKit names (mouth*, jaw*, brow*, eye*,
/// cheek*, nose*), the procedural head's 11 names and the FACS action-unit names of the Jin files
/// (LipCornerPuller, JawDrop, ChinRaiser, Dimpler → mouth; LidDroop, Blink, Wink, Squint, Slit →
/// eye; CheekPuffer, NasolabialDeepener → cheek; NoseWrinkler → nose; ...). Rules, first match
/// wins, case-insensitive: "cheek"/"nasolabial" → cheek; "brow" → brow; "eye"/"lid"/"blink"/
/// "wink"/"squint"/"slit" → eye; "nose" → nose; "mouth"/"jaw"/"lip"/"chin"/"dimple"/"tongue" →
/// mouth; anything else → other.
std::string expression_group(const std::string& shape_name);

/// Leave-expressions-out: training = the shapes outside `group` alone plus random mixes of them;
/// test = random mixes of the group's shapes (1 to max_active of them). Error naming the groups
/// present when the group has no shape or no shape is left to train on.
Split leave_out_split(const BlendshapeSet& set, const std::string& group, const ComboOptions& options = {});

/// First `train_fraction` of the frames train, the rest test. Error when either part is empty.
Split temporal_split(const Animation& anim, double train_fraction = 0.5);

/// The Jin LOE 1 action units as one blendshape set over the welded mesh of `reference`.
struct JinExpressions {
  BlendshapeSet set;                 ///< neutral = reference mesh; names = file stems without "Jin"
  Eigen::VectorXi labels;            ///< the reference's LOE 1 segment labels (catalog order)
  std::vector<std::string> skipped;  ///< files left out, each with the reason
};

/// Import every Jin*.x3d of `folder` (import_x3d, default options) and take each file's expressions
/// as shapes over the reference file's welded vertices: a file whose welded mesh has other vertices
/// is matched vertex by vertex by position (within 3e-4 of the diagonal, 0.02 on Jin); a file where some
/// reference vertex finds no match is skipped with its reason. Error when the folder or the
/// reference cannot be read.
JinExpressions load_jin_expressions(const std::filesystem::path& folder, const std::string& reference = "JinJawDrop.x3d");

}  // namespace hanimface
