// The person-specific face model of paper §3.1: a reference (mean) shape, the shape PCA (Eq. 1) over shapes
// aligned to it by similarity Procrustes, the texture PCA (Eq. 2) over gray-normalised shape-free patches, and the
// diagonal weighting B_s of Eq. 3, giving the facial configuration y = [B_s·b_s ; b_g] per frame.
//
// PerformerTrainer collects tracked frames (landmarks + a downscaled crop of the face) and fits the model;
// PerformerModel turns one frame into (b_s, b_g, y), splits a y back into b_s and b_g (for the expression
// shader, which maps them through the PCA bases), and saves to / loads from a performer bundle: a directory with a TOML manifest
// (`performer.toml`, its [face] table) and the two PCA files. Other capabilities add their own tables and files to
// the same bundle; saving the face model keeps them.
//
// Thread-safety: a fitted or loaded PerformerModel is immutable; configure() writes only into the caller's
// Workspace and FaceConfiguration, so one model serves many threads. configure() allocates nothing once the
// workspace and outputs have their sizes (the first call sizes them).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <moodflow/status.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "tracking/model/pca.hpp"
#include "tracking/model/procrustes.hpp"
#include "tracking/model/warp.hpp"

namespace moodflow::face {

struct PerformerOptions {
  // Shape-free patch (Eq. 2): the mean shape scaled into width × height pixels, inside `margin` × the size.
  int patch_width = 64;
  int patch_height = 64;
  double patch_margin = 0.04;
  // Components kept: the fewest whose explained variance reaches the fraction, at most the count (≤ 0: no cap).
  double shape_variance = 0.98;
  int shape_components = 0;
  double texture_variance = 0.95;
  int texture_components = 0;
  // B_s of Eq. 3. ≤ 0 ("balance", the default): one weight w for every shape component, chosen so that the
  // weighted shape parameters carry `shape_variance_ratio` × the total variance of the texture parameters
  // (w² Σλ_s = ratio · Σλ_g over the kept components). > 0: that weight, fixed.
  double shape_weight = 0.0;
  // 0.01 by default: expression is mostly in the texture (paper §3.3: "the change in appearance is primarily
  // due to the changes in small facial details encoded in the texture"); measured on CREMA-D and MEAD, clips'
  // expressions are recognised best with the shape part at about 1% of the texture's variance (README).
  double shape_variance_ratio = 0.01;
  // Training crops are downscaled so the face's bounding box is at most this many times the patch size: the
  // warp then samples about one crop pixel per patch pixel (less aliasing, bounded memory: ~16 KB per frame).
  double crop_oversample = 2.0;
};

// One frame's facial configuration (Eq. 1–3).
struct FaceConfiguration {
  Eigen::VectorXd b_s;  // shape parameters, shape_components()
  Eigen::VectorXd b_g;  // texture parameters, texture_components()
  Eigen::VectorXd y;    // [B_s·b_s ; b_g], y_dims()
  // The similarity taking the frame's landmarks onto the reference shape (image → model frame): the rigid
  // head motion that b_s leaves out.
  Similarity to_model;
  GrayStats gray;           // what the texture normalisation removed (to restore brightness when rendering)
  double shape_residual = 0;    // RMS per point between the aligned shape and its reconstruction (model units)
  double texture_residual = 0;  // RMS per pixel between g and its reconstruction (normalised gray units)
  int folded_triangles = 0;     // mesh folds in this frame's landmarks (tracking-quality signal)
};

// Buffers that only grow, for the per-frame face crop.
struct FaceCropBuffers {
  cv::Mat gray, full, small;
};

// The image the texture is sampled from: a gray float crop around `points` (padded by 10% of their extent),
// downscaled with area averaging so the points' larger extent is at most oversample × patch_size pixels.
// `crop` becomes a view into `buf`; crop_points are the points in its coordinates. Training and configure()
// both use it, so the model is trained on what it sees at run time. Allocates only when `buf` must grow.
Status prepare_face_crop(const cv::Mat& image, const Points2& points, double oversample, int patch_size,
                         FaceCropBuffers& buf, cv::Mat& crop, Points2& crop_points);

class PerformerModel {
 public:
  // Per-thread scratch for configure().
  struct Workspace {
    Points2 aligned, crop_points;
    Eigen::VectorXd x, x_hat, g, g_hat;
    cv::Mat patch, crop;
    FaceCropBuffers crop_buffers;
  };

  PerformerModel() = default;

  bool empty() const { return shape_.empty(); }
  int landmarks() const { return static_cast<int>(reference_.rows()); }
  int shape_components() const { return shape_.components(); }
  int texture_components() const { return texture_.components(); }
  int y_dims() const { return shape_components() + texture_components(); }
  // The reference shape every frame is aligned to: the generalised Procrustes mean of the training shapes,
  // centred, unit RMS size, outer eye corners level.
  const Points2& reference_shape() const { return reference_; }
  const Pca& shape_pca() const { return shape_; }
  const Pca& texture_pca() const { return texture_; }
  const ShapeFreeWarp& warp() const { return warp_; }
  // The diagonal of B_s (shape_components() entries).
  const Eigen::VectorXd& shape_weights() const { return weights_; }
  const PerformerOptions& options() const { return options_; }
  // Training provenance: clip names and frames per clip, in the order added.
  const std::vector<std::pair<std::string, int>>& training_clips() const { return clips_; }

  // One frame: aligns `landmarks` (image pixels, landmarks() points) to the reference shape, projects on the
  // shape PCA (b_s); warps `image` (CV_8UC1/3/4 or CV_32FC1) to the shape-free patch, normalises its gray levels,
  // projects on the texture PCA (b_g); y = [B_s b_s ; b_g]. Errors: wrong point count, non-finite points, an
  // empty image. Allocates nothing once `ws` and `out` are sized.
  Status configure(const cv::Mat& image, const Points2& landmarks, Workspace& ws, FaceConfiguration& out) const;
  // Shape only (no image): b_s and the alignment; out.b_g / y untouched.
  Status configure_shape(const Points2& landmarks, Workspace& ws, FaceConfiguration& out) const;

  // Inverse of Eq. 3: b_s = B_s⁻¹ y[0:ks], b_g = y[ks:]. Sizes must match.
  void split(const Eigen::Ref<const Eigen::VectorXd>& y, Eigen::Ref<Eigen::VectorXd> b_s,
             Eigen::Ref<Eigen::VectorXd> b_g) const;
  // Writes the [face] table of DIR/performer.toml (creating DIR and the manifest if needed, keeping every
  // other table of an existing manifest), DIR/face_shape.pca and DIR/face_texture.pca. Each file is written to
  // a temporary name and renamed.
  Status save(const std::string& bundle_dir) const;
  // Loads and validates: the manifest's format and version, the PCA files (their own checks), and their
  // agreement with the manifest (point count, components, patch size vs the texture dimension, weights finite
  // and positive). Every error names the file (manifest errors with line:column).
  static Result<PerformerModel> load(const std::string& bundle_dir);

  static constexpr const char* kManifest = "performer.toml";
  static constexpr std::int64_t kFaceVersion = 1;

 private:
  friend class PerformerTrainer;
  Status finish_setup();  // the warp over the reference; checks dims

  PerformerOptions options_;
  Points2 reference_;
  Pca shape_;
  Pca texture_;
  ShapeFreeWarp warp_;
  Eigen::VectorXd weights_;
  std::vector<std::pair<std::string, int>> clips_;
};

class PerformerTrainer {
 public:
  explicit PerformerTrainer(PerformerOptions options = {}) : options_(options) {}

  // Adds one tracked frame of `clip`: its landmarks (image pixels) and the image (any type configure() takes).
  // Keeps the landmarks and a gray crop around them (downscaled, see crop_oversample). Errors: non-finite
  // points, a point count different from the first frame's, fewer than 3 points, an empty image.
  Status add(const std::string& clip, const cv::Mat& image, const Points2& landmarks);

  int frames() const { return static_cast<int>(shapes_.size()); }

  // Fits the model: generalised Procrustes mean (rotated so the outer eye corners, points 36 and 45 of a
  // 68-point shape, are level), shapes re-aligned to it, shape PCA; the warp over the mean; textures; texture
  // PCA; B_s. Needs ≥ 2 frames.
  Result<PerformerModel> fit() const;

 private:
  PerformerOptions options_;
  std::vector<Points2> shapes_;       // image coordinates
  std::vector<Points2> crop_points_;  // the same points in the crop's coordinates
  std::vector<cv::Mat> crops_;        // CV_32FC1 gray
  std::vector<std::pair<std::string, int>> clips_;
};

}  // namespace moodflow::face
