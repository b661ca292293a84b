// Keyshapes (paper §4.1) and keymorphs (Eq. 9's G), per expression.
//
// Selection: the expression's training shapes (aligned to the performer's reference, model frame) are put through
// PCA; along the principal axes in order, the frames with the largest and the smallest projection are candidates,
// and a candidate closer than `min_distance` × the set's RMS spread (√ of its total variance) to a keyshape already
// chosen (from a higher axis, or the other end of this one) is dropped; axes are taken until `count` keyshapes are
// chosen or they run out. Default: count 20 (10 axes), min_distance 0.25.
//
// Keymorphs: for each keyshape, one value per rig channel. `suggest_keymorphs` proposes them for the ARKit rig from
// the keyshape's geometry relative to the neutral expression's keyshapes (jaw opening, lip corners up / out,
// pucker and funnel, brows up / down, eye openness; left and right separately; the subject's left is the
// character's left, i.e. the image's right), which an artist may then edit in the bundle's keymorphs.toml.
// `check_keymorphs` is the consistency check of the paper's §7: a linear map from keyshape geometry to keymorph
// values fitted over every set, and the entries that disagree with it.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "common/rig.hpp"

namespace moodflow::retarget {

struct KeyshapeOptions {
  int count = 20;
  double min_distance = 0.25;
};

struct Keyshape {
  std::string clip;
  int frame = 0;            // frame index within its clip
  int axis = 0;             // principal axis it was taken from (0-based)
  bool high = true;         // the axis's largest (true) or smallest projection
  Eigen::VectorXd shape;    // 2n, model frame
  std::string image;        // bundle-relative path of its crop image ("" if none)
};

struct KeyshapeSet {
  std::string expression;
  std::vector<Keyshape> keyshapes;
  Eigen::MatrixXd basis() const;  // 2n × k, the keyshapes as columns (Eq. 8's B)
};

struct FrameRef {
  std::string clip;
  int frame = 0;
};

// shapes: T × 2n (one aligned shape per row) with their frame references. Needs T ≥ 2.
Result<KeyshapeSet> select_keyshapes(const std::string& expression, const Eigen::MatrixXd& shapes,
                                     const std::vector<FrameRef>& frames, const KeyshapeOptions& options = {});

// Keymorphs of one expression: k × channels (row i: keyshape i's rig values).
struct KeymorphSet {
  std::string expression;
  Eigen::MatrixXd values;
};

// Geometric measurements of a 68-point shape (model frame) that the suggestions use, by name.
struct ShapeFeatures {
  static constexpr int kCount = 12;
  static const char* name(int i);
  Eigen::Matrix<double, kCount, 1> v;
};
ShapeFeatures shape_features(const Eigen::VectorXd& shape68);

// Suggestions for the ARKit rig (Rig::arkit() channel order), for every set; `neutral` names the baseline set.
Result<std::vector<KeymorphSet>> suggest_keymorphs(const std::vector<KeyshapeSet>& sets, const std::string& neutral);

struct KeymorphIssue {
  std::string expression;
  int keyshape = 0;
  std::string channel;
  double value = 0;      // in the keymorphs
  double predicted = 0;  // by the map fitted over all sets
};
// The entries whose value differs from the fitted map's by more than `threshold` (rig units), worst first.
std::vector<KeymorphIssue> check_keymorphs(const std::vector<KeyshapeSet>& sets, const std::vector<KeymorphSet>& morphs,
                                           const Rig& rig, double threshold = 0.3);

// Bundle storage: the [keyshapes] table of performer.toml + keyshapes.mat (shapes), and keymorphs.toml (human-
// editable: per expression, per keyshape its image and its non-zero channel values by name).
Status save_keyshapes(const std::string& bundle_dir, const std::vector<KeyshapeSet>& sets);
Result<std::vector<KeyshapeSet>> load_keyshapes(const std::string& bundle_dir);
Status save_keymorphs(const std::string& bundle_dir, const std::vector<KeyshapeSet>& sets,
                      const std::vector<KeymorphSet>& morphs, const Rig& rig);
// Values for channels the rig does not have are an error naming the file and line; missing entries are 0.
Result<std::vector<KeymorphSet>> load_keymorphs(const std::string& bundle_dir, const std::vector<KeyshapeSet>& sets,
                                                const Rig& rig);

}  // namespace moodflow::retarget
