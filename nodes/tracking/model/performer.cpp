// The person-specific shape + texture model (paper §3.1, Eq. 1–3): training, per-frame configuration, synthesis,
// and the [face] part of the performer bundle.
#include "tracking/model/performer.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <system_error>
#include <toml++/toml.h>

#include "common/bundle_manifest.hpp"

namespace moodflow::face {
namespace {

namespace fs = std::filesystem;

constexpr const char* kShapeFile = "face_shape.pca";
constexpr const char* kTextureFile = "face_texture.pca";

// A buffer that only grows: the result is a w × h header into it, reallocated only when larger than any
// earlier request, so per-frame crops of varying size allocate nothing once warm.
cv::Mat grow_view(cv::Mat& buffer, int w, int h, int type) {
  if (buffer.empty() || buffer.type() != type || buffer.cols < w || buffer.rows < h) {
    buffer.create(std::max(h, buffer.empty() ? 0 : buffer.rows), std::max(w, buffer.empty() ? 0 : buffer.cols), type);
  }
  return buffer(cv::Rect(0, 0, w, h));
}

}  // namespace

// The texture is sampled from a gray float crop around the points, downscaled (INTER_AREA) so the face's larger
// extent is at most oversample × the patch size: the warp then reads about one crop pixel per patch pixel, which
// keeps the texture free of aliasing whatever the face's size in the frame. Training and configure() both go
// through here, so the model is trained on exactly what it sees at run time.
Status prepare_face_crop(const cv::Mat& image, const Points2& points, double oversample, int patch_size,
                         FaceCropBuffers& buf, cv::Mat& crop, Points2& crop_points) {
  if (image.empty() || image.dims != 2) return invalid_argument("performer model: empty image");
  const int type = image.type();
  if (type != CV_8UC1 && type != CV_8UC3 && type != CV_8UC4 && type != CV_32FC1) {
    return invalid_argument("performer model: image type must be CV_8UC1, CV_8UC3, CV_8UC4 or CV_32FC1");
  }
  const Eigen::Vector2d lo = points.colwise().minCoeff().transpose();
  const Eigen::Vector2d hi = points.colwise().maxCoeff().transpose();
  const Eigen::Vector2d pad = 0.1 * (hi - lo) + Eigen::Vector2d::Constant(2.0);
  const int x0 = std::clamp(static_cast<int>(std::floor(lo.x() - pad.x())), 0, image.cols - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(lo.y() - pad.y())), 0, image.rows - 1);
  const int x1 = std::clamp(static_cast<int>(std::ceil(hi.x() + pad.x())), x0 + 1, image.cols);
  const int y1 = std::clamp(static_cast<int>(std::ceil(hi.y() + pad.y())), y0 + 1, image.rows);
  const int w = x1 - x0, h = y1 - y0;
  const cv::Mat roi = image(cv::Rect(x0, y0, w, h));
  cv::Mat gray;
  if (type == CV_8UC3 || type == CV_8UC4) {
    gray = grow_view(buf.gray, w, h, CV_8UC1);
    cv::cvtColor(roi, gray, type == CV_8UC3 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGRA2GRAY);
  } else {
    gray = roi;
  }
  cv::Mat f = grow_view(buf.full, w, h, CV_32FC1);
  gray.convertTo(f, CV_32F);
  const double extent = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const double factor = std::min(1.0, oversample * patch_size / std::max(extent, 1.0));
  if (crop_points.rows() != points.rows()) crop_points.resize(points.rows(), 2);
  crop_points.col(0) = points.col(0).array() - x0;
  crop_points.col(1) = points.col(1).array() - y0;
  if (factor < 1.0) {
    const int sw = std::max(1, static_cast<int>(std::lround(w * factor)));
    const int sh = std::max(1, static_cast<int>(std::lround(h * factor)));
    crop = grow_view(buf.small, sw, sh, CV_32FC1);
    cv::resize(f, crop, crop.size(), 0, 0, cv::INTER_AREA);
    // Pixel centres map as (x + 0.5)·(sw / w) − 0.5.
    const double fx = static_cast<double>(sw) / w, fy = static_cast<double>(sh) / h;
    crop_points.col(0) = (crop_points.col(0).array() + 0.5) * fx - 0.5;
    crop_points.col(1) = (crop_points.col(1).array() + 0.5) * fy - 0.5;
  } else {
    crop = f;
  }
  return Status::ok();
}

Status PerformerModel::finish_setup() {
  if (shape_.dims() % 2 != 0 || shape_.dims() < 6) {
    return invalid_argument("performer model: shape dimension " + std::to_string(shape_.dims()) +
                            " is not 2 × a point count ≥ 3");
  }
  if (reference_.rows() * 2 != shape_.dims()) {
    return invalid_argument("performer model: the reference shape has " + std::to_string(reference_.rows()) +
                            " points, the shape model " + std::to_string(shape_.dims() / 2));
  }
  auto w = ShapeFreeWarp::create(reference_, options_.patch_width, options_.patch_height, options_.patch_margin);
  if (!w) return w.status();
  warp_ = std::move(*w);
  return Status::ok();
}

Status PerformerModel::configure_shape(const Points2& landmarks, Workspace& ws, FaceConfiguration& out) const {
  if (empty()) return invalid_argument("performer model: not loaded");
  if (landmarks.rows() != reference_.rows()) {
    return invalid_argument("performer model: expected " + std::to_string(reference_.rows()) + " landmarks, got " +
                            std::to_string(landmarks.rows()));
  }
  if (!landmarks.allFinite()) return invalid_argument("performer model: landmarks are not finite");
  const int ks = shape_components();
  if (ws.x.size() != shape_.dims()) {
    ws.x.resize(shape_.dims());
    ws.x_hat.resize(shape_.dims());
  }
  if (out.b_s.size() != ks) out.b_s.resize(ks);
  out.to_model = align_similarity(landmarks, reference_);
  out.to_model.apply(landmarks, ws.aligned);
  to_shape_vector(ws.aligned, ws.x);
  shape_.project(ws.x, out.b_s);
  shape_.reconstruct(out.b_s, ws.x_hat);
  out.shape_residual = std::sqrt((ws.x - ws.x_hat).squaredNorm() / static_cast<double>(reference_.rows()));
  return Status::ok();
}

Status PerformerModel::configure(const cv::Mat& image, const Points2& landmarks, Workspace& ws,
                                 FaceConfiguration& out) const {
  if (Status st = configure_shape(landmarks, ws, out); !st.is_ok()) return st;
  if (Status st = prepare_face_crop(image, landmarks, options_.crop_oversample,
                                    std::max(options_.patch_width, options_.patch_height), ws.crop_buffers, ws.crop,
                                    ws.crop_points);
      !st.is_ok())
    return st;
  if (Status st = warp_.warp(ws.crop, ws.crop_points, ws.patch); !st.is_ok()) return st;
  out.gray = ShapeFreeWarp::normalise_gray(ws.patch, warp_.mask());
  const int kg = texture_components(), ks = shape_components();
  if (ws.g.size() != texture_.dims()) {
    ws.g.resize(texture_.dims());
    ws.g_hat.resize(texture_.dims());
  }
  if (out.b_g.size() != kg) out.b_g.resize(kg);
  if (out.y.size() != ks + kg) out.y.resize(ks + kg);
  warp_.to_vector(ws.patch, ws.g);
  texture_.project(ws.g, out.b_g);
  texture_.reconstruct(out.b_g, ws.g_hat);
  out.texture_residual = std::sqrt((ws.g - ws.g_hat).squaredNorm() / static_cast<double>(texture_.dims()));
  out.y.head(ks) = weights_.cwiseProduct(out.b_s);
  out.y.tail(kg) = out.b_g;
  out.folded_triangles = warp_.folded_triangles(landmarks);
  return Status::ok();
}

void PerformerModel::split(const Eigen::Ref<const Eigen::VectorXd>& y, Eigen::Ref<Eigen::VectorXd> b_s,
                           Eigen::Ref<Eigen::VectorXd> b_g) const {
  const int ks = shape_components();
  b_s = y.head(ks).cwiseQuotient(weights_);
  b_g = y.tail(texture_components());
}

Status PerformerModel::save(const std::string& bundle_dir) const {
  if (empty()) return invalid_argument("performer model: nothing to save");
  const fs::path dir(bundle_dir);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return io_error("performer bundle '" + dir.string() + "': cannot create: " + ec.message());
  if (Status st = shape_.save((dir / kShapeFile).string()); !st.is_ok()) return st;
  if (Status st = texture_.save((dir / kTextureFile).string()); !st.is_ok()) return st;
  toml::array weights;
  for (Eigen::Index i = 0; i < weights_.size(); ++i) weights.push_back(weights_[i]);
  toml::array reference;
  for (Eigen::Index i = 0; i < reference_.rows(); ++i) {
    reference.push_back(reference_(i, 0));
    reference.push_back(reference_(i, 1));
  }
  toml::array clips;
  for (const auto& [name, frames] : clips_) {
    clips.push_back(toml::table{{"name", name}, {"frames", static_cast<std::int64_t>(frames)}});
  }
  toml::table face{
      {"version", kFaceVersion},
      {"landmarks", static_cast<std::int64_t>(landmarks())},
      {"shape_model", kShapeFile},
      {"texture_model", kTextureFile},
      {"shape_components", static_cast<std::int64_t>(shape_components())},
      {"texture_components", static_cast<std::int64_t>(texture_components())},
      {"texture_dims", static_cast<std::int64_t>(texture_.dims())},
      {"patch_width", static_cast<std::int64_t>(options_.patch_width)},
      {"patch_height", static_cast<std::int64_t>(options_.patch_height)},
      {"patch_margin", options_.patch_margin},
      {"crop_oversample", options_.crop_oversample},
      {"shape_variance", options_.shape_variance},
      {"texture_variance", options_.texture_variance},
      {"shape_weighting", options_.shape_weight > 0 ? "fixed" : "balance"},
      {"shape_variance_ratio", options_.shape_variance_ratio},
      {"shape_weights", std::move(weights)},
      {"reference_shape", std::move(reference)},
      {"explained_shape_variance", shape_.explained_variance()},
      {"explained_texture_variance", texture_.explained_variance()},
      {"clips", std::move(clips)},
  };
  return update_bundle_manifest(bundle_dir, "face", std::move(face));
}

Result<PerformerModel> PerformerModel::load(const std::string& bundle_dir) {
  const fs::path dir(bundle_dir);
  const fs::path manifest = dir / kManifest;
  auto loaded = load_bundle_manifest(bundle_dir);
  if (!loaded) return loaded.status();
  const toml::table& doc = *loaded;
  auto fail = [&](const toml::node* n, const std::string& what) {
    return invalid_argument(manifest_position(manifest.string(), n) + ": error: " + what);
  };
  const toml::table* face = doc.get_as<toml::table>("face");
  if (face == nullptr) return fail(nullptr, "no [face] table: the bundle has no face model (train one first)");
  auto integer = [&](const char* key, std::int64_t& v) -> Status {
    const auto* n = face->get_as<std::int64_t>(key);
    if (n == nullptr) return fail(face->get(key) ? face->get(key) : face, std::string("[face] needs integer '") + key + "'");
    v = n->get();
    return Status::ok();
  };
  auto real = [&](const char* key, double& v) -> Status {
    const toml::node* n = face->get(key);
    if (n == nullptr || !n->is_number()) return fail(n ? n : face, std::string("[face] needs number '") + key + "'");
    v = n->value<double>().value_or(NAN);
    if (!std::isfinite(v)) return fail(n, std::string("[face] '") + key + "' is not finite");
    return Status::ok();
  };
  std::int64_t version = 0, points = 0, ks = 0, kg = 0, kdims = 0, pw = 0, ph = 0;
  for (auto [key, v] : {std::pair{"version", &version}, {"landmarks", &points}, {"shape_components", &ks},
                        {"texture_components", &kg}, {"texture_dims", &kdims}, {"patch_width", &pw},
                        {"patch_height", &ph}}) {
    if (Status st = integer(key, *v); !st.is_ok()) return st;
  }
  if (version < 1 || version > kFaceVersion) {
    return fail(face->get("version"), "[face] version " + std::to_string(version) +
                                          " is not supported by this moodflow (it reads versions 1.." +
                                          std::to_string(kFaceVersion) + ")");
  }
  PerformerModel m;
  m.options_.patch_width = static_cast<int>(pw);
  m.options_.patch_height = static_cast<int>(ph);
  if (Status st = real("patch_margin", m.options_.patch_margin); !st.is_ok()) return st;
  if (Status st = real("crop_oversample", m.options_.crop_oversample); !st.is_ok()) return st;
  if (!(m.options_.crop_oversample > 0)) return fail(face->get("crop_oversample"), "[face] crop_oversample must be > 0");
  if (const toml::node* n = face->get("shape_variance"); n != nullptr && n->is_number())
    m.options_.shape_variance = n->value<double>().value_or(0);
  if (const toml::node* n = face->get("texture_variance"); n != nullptr && n->is_number())
    m.options_.texture_variance = n->value<double>().value_or(0);

  auto file_of = [&](const char* key, const char* def) {
    const auto* n = face->get_as<std::string>(key);
    return dir / (n != nullptr ? n->get() : std::string(def));
  };
  auto shape = Pca::load(file_of("shape_model", kShapeFile).string());
  if (!shape) return shape.status();
  auto texture = Pca::load(file_of("texture_model", kTextureFile).string());
  if (!texture) return texture.status();
  m.shape_ = std::move(*shape);
  m.texture_ = std::move(*texture);
  const std::string sf = file_of("shape_model", kShapeFile).string();
  const std::string tf = file_of("texture_model", kTextureFile).string();
  if (m.shape_.dims() != 2 * points) {
    return data_loss("pca file '" + sf + "': dimension " + std::to_string(m.shape_.dims()) + " does not match " +
                     manifest_position(manifest.string(), face->get("landmarks")) + " (landmarks = " + std::to_string(points) + ", so " +
                     std::to_string(2 * points) + ")");
  }
  if (m.shape_.components() != ks) {
    return data_loss("pca file '" + sf + "': " + std::to_string(m.shape_.components()) + " components, but " +
                     manifest_position(manifest.string(), face->get("shape_components")) + " says " + std::to_string(ks));
  }
  if (m.texture_.components() != kg) {
    return data_loss("pca file '" + tf + "': " + std::to_string(m.texture_.components()) + " components, but " +
                     manifest_position(manifest.string(), face->get("texture_components")) + " says " + std::to_string(kg));
  }
  if (m.texture_.dims() != kdims) {
    return data_loss("pca file '" + tf + "': dimension " + std::to_string(m.texture_.dims()) + ", but " +
                     manifest_position(manifest.string(), face->get("texture_dims")) + " says " + std::to_string(kdims));
  }
  const toml::array* weights = face->get_as<toml::array>("shape_weights");
  if (weights == nullptr) return fail(face, "[face] needs the array 'shape_weights'");
  if (static_cast<std::int64_t>(weights->size()) != ks) {
    return fail(weights, "[face] 'shape_weights' has " + std::to_string(weights->size()) + " entries, expected " +
                             std::to_string(ks) + " (shape_components)");
  }
  m.weights_.resize(ks);
  for (std::size_t i = 0; i < weights->size(); ++i) {
    const toml::node& n = *weights->get(i);
    const double w = n.is_number() ? n.value<double>().value_or(NAN) : NAN;
    if (!std::isfinite(w) || w <= 0) return fail(&n, "[face] shape weight " + std::to_string(i) + " must be a finite number > 0");
    m.weights_[static_cast<Eigen::Index>(i)] = w;
  }
  const toml::array* reference = face->get_as<toml::array>("reference_shape");
  if (reference == nullptr) return fail(face, "[face] needs the array 'reference_shape'");
  if (static_cast<std::int64_t>(reference->size()) != 2 * points) {
    return fail(reference, "[face] 'reference_shape' has " + std::to_string(reference->size()) + " numbers, expected " +
                               std::to_string(2 * points) + " (2 × landmarks)");
  }
  m.reference_.resize(points, 2);
  for (std::size_t i = 0; i < reference->size(); ++i) {
    const toml::node& n = *reference->get(i);
    const double v = n.is_number() ? n.value<double>().value_or(NAN) : NAN;
    if (!std::isfinite(v)) return fail(&n, "[face] reference_shape entry " + std::to_string(i) + " must be a finite number");
    m.reference_(static_cast<Eigen::Index>(i / 2), static_cast<Eigen::Index>(i % 2)) = v;
  }
  if (const double size = rms_size(m.reference_); !(size > 0.5 && size < 2.0)) {
    return fail(reference, "[face] reference_shape has RMS size " + std::to_string(size) + ", expected about 1");
  }
  if (const toml::array* clips = face->get_as<toml::array>("clips")) {
    for (const toml::node& c : *clips) {
      const toml::table* t = c.as_table();
      if (t == nullptr) continue;
      m.clips_.emplace_back(t->get_as<std::string>("name") ? t->get_as<std::string>("name")->get() : std::string(),
                            static_cast<int>(t->get_as<std::int64_t>("frames") ? t->get_as<std::int64_t>("frames")->get() : 0));
    }
  }
  if (Status st = m.finish_setup(); !st.is_ok()) {
    return invalid_argument(manifest.string() + ": " + st.message());
  }
  if (m.warp_.pixel_count() != m.texture_.dims()) {
    return data_loss("pca file '" + tf + "': dimension " + std::to_string(m.texture_.dims()) + ", but a " +
                     std::to_string(pw) + " × " + std::to_string(ph) + " patch over the mean shape has " +
                     std::to_string(m.warp_.pixel_count()) + " pixels (" + manifest.string() + " and the PCA files disagree)");
  }
  return m;
}

Status PerformerTrainer::add(const std::string& clip, const cv::Mat& image, const Points2& landmarks) {
  if (landmarks.rows() < 3) return invalid_argument("performer training: a frame needs at least 3 landmarks");
  if (!shapes_.empty() && landmarks.rows() != shapes_.front().rows()) {
    return invalid_argument("performer training: frame has " + std::to_string(landmarks.rows()) +
                            " landmarks, the first had " + std::to_string(shapes_.front().rows()));
  }
  if (!landmarks.allFinite()) return invalid_argument("performer training: landmarks are not finite");
  FaceCropBuffers buf;
  cv::Mat crop;
  Points2 cp;
  if (Status st = prepare_face_crop(image, landmarks, options_.crop_oversample,
                                    std::max(options_.patch_width, options_.patch_height), buf, crop, cp);
      !st.is_ok())
    return st;
  shapes_.push_back(landmarks);
  crop_points_.push_back(std::move(cp));
  crops_.push_back(crop.clone());
  if (clips_.empty() || clips_.back().first != clip) clips_.emplace_back(clip, 0);
  ++clips_.back().second;
  return Status::ok();
}

Result<PerformerModel> PerformerTrainer::fit() const {
  const int n = frames();
  if (n < 2) return invalid_argument("performer training: needs at least 2 frames, got " + std::to_string(n));
  // Reference orientation: the Procrustes mean with the eye line level (68-point shapes), y down.
  Points2 mean = procrustes_mean(shapes_);
  if (mean.rows() == 68) {
    const Eigen::Vector2d d = mean.row(45).transpose() - mean.row(36).transpose();
    const double a = -std::atan2(d.y(), d.x());
    Eigen::Matrix2d r;
    r << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
    mean = mean * r.transpose();
  }
  const Eigen::Index d = 2 * mean.rows();
  Eigen::MatrixXd xs(n, d);
  Points2 aligned;
  // Every shape aligned to that reference: the same operation configure() applies at run time. (The PCA mean x0
  // is the mean of the aligned shapes, a little smaller than the unit-size reference: alignment shrinks.)
  for (int i = 0; i < n; ++i) {
    align_similarity(shapes_[static_cast<std::size_t>(i)], mean).apply(shapes_[static_cast<std::size_t>(i)], aligned);
    Eigen::VectorXd x(d);
    to_shape_vector(aligned, x);
    xs.row(i) = x.transpose();
  }
  PerformerModel m;
  m.options_ = options_;
  m.clips_ = clips_;
  m.reference_ = mean;
  if (Status st = m.shape_.fit(xs, options_.shape_variance, options_.shape_components); !st.is_ok()) return st;
  if (Status st = m.finish_setup(); !st.is_ok()) return st;

  const int kdims = m.warp_.pixel_count();
  Eigen::MatrixXd gs(n, kdims);
  cv::Mat patch;
  Eigen::VectorXd g(kdims);
  for (int i = 0; i < n; ++i) {
    if (Status st = m.warp_.warp(crops_[static_cast<std::size_t>(i)], crop_points_[static_cast<std::size_t>(i)], patch);
        !st.is_ok())
      return st;
    ShapeFreeWarp::normalise_gray(patch, m.warp_.mask());
    m.warp_.to_vector(patch, g);
    gs.row(i) = g.transpose();
  }
  if (Status st = m.texture_.fit(gs, options_.texture_variance, options_.texture_components); !st.is_ok()) return st;
  const int ks = m.shape_.components();
  double w = options_.shape_weight;
  if (!(w > 0)) {
    const double vs = m.shape_.eigenvalues().sum(), vg = m.texture_.eigenvalues().sum();
    w = vs > 0 && vg > 0 ? std::sqrt(options_.shape_variance_ratio * vg / vs) : 1.0;
  }
  m.weights_ = Eigen::VectorXd::Constant(ks, w);
  return m;
}

}  // namespace moodflow::face
