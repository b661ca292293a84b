// Keyshape selection, keymorph suggestion and checking, bundle storage (see keyshapes.hpp).
#include "retarget/model/keyshapes.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "common/bundle_manifest.hpp"
#include "common/matrix_file.hpp"

namespace moodflow::retarget {
namespace {

namespace fs = std::filesystem;
constexpr const char* kShapesFile = "keyshapes.mat";
constexpr const char* kMorphsFile = "keymorphs.toml";

Eigen::Vector2d pt(const Eigen::VectorXd& s, int i) { return {s[2 * i], s[2 * i + 1]}; }
double clamp01(double v) { return std::clamp(v, 0.0, 1.0); }

}  // namespace

Eigen::MatrixXd KeyshapeSet::basis() const {
  if (keyshapes.empty()) return {};
  Eigen::MatrixXd b(keyshapes[0].shape.size(), static_cast<Eigen::Index>(keyshapes.size()));
  for (std::size_t i = 0; i < keyshapes.size(); ++i) b.col(static_cast<Eigen::Index>(i)) = keyshapes[i].shape;
  return b;
}

Result<KeyshapeSet> select_keyshapes(const std::string& expression, const Eigen::MatrixXd& shapes,
                                     const std::vector<FrameRef>& frames, const KeyshapeOptions& o) {
  const Eigen::Index n = shapes.rows();
  if (n < 2) return invalid_argument("keyshapes of '" + expression + "': needs at least 2 frames");
  if (static_cast<Eigen::Index>(frames.size()) != n) return invalid_argument("keyshapes: one frame reference per shape");
  if (!shapes.allFinite()) return invalid_argument("keyshapes of '" + expression + "': non-finite shapes");
  if (o.count < 1) return invalid_argument("keyshapes: count must be ≥ 1");
  const Eigen::RowVectorXd mean = shapes.colwise().mean();
  const Eigen::MatrixXd centred = shapes.rowwise() - mean;
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeThinV);
  const double spread = std::sqrt(centred.squaredNorm() / static_cast<double>(n));
  const Eigen::MatrixXd proj = centred * svd.matrixV();
  KeyshapeSet set;
  set.expression = expression;
  std::vector<Eigen::Index> chosen;
  for (Eigen::Index axis = 0; axis < proj.cols() && static_cast<int>(chosen.size()) < o.count; ++axis) {
    if (svd.singularValues()[axis] <= 1e-12 * std::max(1.0, svd.singularValues()[0])) break;
    for (const bool high : {true, false}) {
      if (static_cast<int>(chosen.size()) >= o.count) break;
      Eigen::Index at = 0;
      if (high) {
        proj.col(axis).maxCoeff(&at);
      } else {
        proj.col(axis).minCoeff(&at);
      }
      bool near = false;
      for (Eigen::Index c : chosen) near = near || (shapes.row(at) - shapes.row(c)).norm() < o.min_distance * spread;
      if (near) continue;
      chosen.push_back(at);
      set.keyshapes.push_back({frames[static_cast<std::size_t>(at)].clip, frames[static_cast<std::size_t>(at)].frame,
                               static_cast<int>(axis), high, shapes.row(at).transpose(), ""});
    }
  }
  return set;
}

const char* ShapeFeatures::name(int i) {
  static const char* names[kCount] = {"mouth_open",       "mouth_width",     "corner_up_left",  "corner_up_right",
                                      "corner_out_left",  "corner_out_right", "brow_inner_up",  "brow_outer_up_left",
                                      "brow_outer_up_right", "eye_open_left", "eye_open_right", "jaw_drop"};
  return names[i];
}

ShapeFeatures shape_features(const Eigen::VectorXd& s) {
  ShapeFeatures f;
  const double mid_y = 0.5 * (s[2 * 62 + 1] + s[2 * 66 + 1]);
  const double mid_x = 0.5 * (s[2 * 51] + s[2 * 57]);
  f.v[0] = ((pt(s, 67) - pt(s, 61)).norm() + (pt(s, 66) - pt(s, 62)).norm() + (pt(s, 65) - pt(s, 63)).norm()) / 3;
  f.v[1] = (pt(s, 54) - pt(s, 48)).norm();
  f.v[2] = mid_y - s[2 * 54 + 1];  // the subject's left corner is point 54 (image right); y points down
  f.v[3] = mid_y - s[2 * 48 + 1];
  f.v[4] = s[2 * 54] - mid_x;
  f.v[5] = mid_x - s[2 * 48];
  f.v[6] = 0.5 * ((s[2 * 39 + 1] - s[2 * 21 + 1]) + (s[2 * 42 + 1] - s[2 * 22 + 1]));
  f.v[7] = s[2 * 45 + 1] - s[2 * 26 + 1];
  f.v[8] = s[2 * 36 + 1] - s[2 * 17 + 1];
  f.v[9] = 0.5 * (std::abs(s[2 * 47 + 1] - s[2 * 43 + 1]) + std::abs(s[2 * 46 + 1] - s[2 * 44 + 1])) /
           std::max(1e-9, std::abs(s[2 * 45] - s[2 * 42]));
  f.v[10] = 0.5 * (std::abs(s[2 * 41 + 1] - s[2 * 37 + 1]) + std::abs(s[2 * 40 + 1] - s[2 * 38 + 1])) /
            std::max(1e-9, std::abs(s[2 * 39] - s[2 * 36]));
  f.v[11] = s[2 * 8 + 1] - s[2 * 33 + 1];
  return f;
}

Result<std::vector<KeymorphSet>> suggest_keymorphs(const std::vector<KeyshapeSet>& sets, const std::string& neutral) {
  const KeyshapeSet* base = nullptr;
  for (const auto& s : sets) {
    if (s.expression == neutral) base = &s;
    for (const auto& k : s.keyshapes)
      if (k.shape.size() != 136) return invalid_argument("keymorph suggestions need 68-point keyshapes");
  }
  if (base == nullptr || base->keyshapes.empty()) return invalid_argument("keymorph suggestions: no keyshapes for the baseline '" + neutral + "'");
  // Baseline: the neutral keyshapes' mean, except the mouth and jaw opening, whose baseline is the most closed.
  Eigen::Matrix<double, ShapeFeatures::kCount, 1> lo, mean = Eigen::Matrix<double, ShapeFeatures::kCount, 1>::Zero();
  lo.setConstant(INFINITY);
  for (const auto& k : base->keyshapes) {
    const auto f = shape_features(k.shape).v;
    mean += f;
    lo = lo.cwiseMin(f);
  }
  mean /= static_cast<double>(base->keyshapes.size());
  Eigen::Matrix<double, ShapeFeatures::kCount, 1> baseline = mean;
  baseline[0] = lo[0];
  baseline[11] = lo[11];
  // Scale: the largest deviation from the baseline over every keyshape, per feature.
  Eigen::Matrix<double, ShapeFeatures::kCount, 1> scale = Eigen::Matrix<double, ShapeFeatures::kCount, 1>::Constant(1e-9);
  for (const auto& s : sets)
    for (const auto& k : s.keyshapes) scale = scale.cwiseMax((shape_features(k.shape).v - baseline).cwiseAbs());
  const Rig& rig = Rig::arkit();
  std::vector<KeymorphSet> out;
  for (const auto& s : sets) {
    KeymorphSet m{s.expression, Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(s.keyshapes.size()), rig.size())};
    for (std::size_t i = 0; i < s.keyshapes.size(); ++i) {
      const Eigen::Matrix<double, ShapeFeatures::kCount, 1> d = (shape_features(s.keyshapes[i].shape).v - baseline).cwiseQuotient(scale);
      auto set = [&](const char* ch, double v) { m.values(static_cast<Eigen::Index>(i), rig.index_of(ch)) = clamp01(v); };
      const double open = clamp01(0.7 * d[0] + 0.3 * d[11]);
      set("jawOpen", open);
      set("mouthSmileLeft", d[2]);
      set("mouthSmileRight", d[3]);
      set("mouthFrownLeft", -d[2]);
      set("mouthFrownRight", -d[3]);
      set("mouthStretchLeft", d[4] - std::max(d[2], 0.0));
      set("mouthStretchRight", d[5] - std::max(d[3], 0.0));
      const double narrow = clamp01(-d[1]);
      set("mouthPucker", narrow * (1 - open));
      set("mouthFunnel", narrow * open);
      set("browInnerUp", d[6]);
      set("browOuterUpLeft", d[7]);
      set("browOuterUpRight", d[8]);
      set("browDownLeft", -d[7]);
      set("browDownRight", -d[8]);
      set("eyeBlinkLeft", -d[9]);
      set("eyeBlinkRight", -d[10]);
      set("eyeWideLeft", d[9]);
      set("eyeWideRight", d[10]);
    }
    out.push_back(std::move(m));
  }
  return out;
}

std::vector<KeymorphIssue> check_keymorphs(const std::vector<KeyshapeSet>& sets, const std::vector<KeymorphSet>& morphs,
                                           const Rig& rig, double threshold) {
  std::vector<std::pair<int, int>> where;
  int rows = 0;
  for (const auto& s : sets) rows += static_cast<int>(s.keyshapes.size());
  Eigen::MatrixXd x(rows, ShapeFeatures::kCount + 1), y(rows, rig.size());
  int r = 0;
  for (std::size_t a = 0; a < sets.size() && a < morphs.size(); ++a) {
    for (std::size_t i = 0; i < sets[a].keyshapes.size(); ++i, ++r) {
      x.row(r) << shape_features(sets[a].keyshapes[i].shape).v.transpose(), 1.0;
      y.row(r) = morphs[a].values.row(static_cast<Eigen::Index>(i));
      where.emplace_back(static_cast<int>(a), static_cast<int>(i));
    }
  }
  std::vector<KeymorphIssue> issues;
  if (r < x.cols() + 2) return issues;  // too few keyshapes to fit a map
  x.conservativeResize(r, Eigen::NoChange);
  y.conservativeResize(r, Eigen::NoChange);
  // Standardise the features so the ridge term is scale-free; a small ridge keeps the map stable.
  const Eigen::RowVectorXd mu = x.colwise().mean();
  Eigen::RowVectorXd sd = ((x.rowwise() - mu).cwiseAbs2().colwise().mean()).cwiseSqrt();
  sd[sd.size() - 1] = 1;
  Eigen::MatrixXd xs = (x.rowwise() - mu).array().rowwise() / sd.array().max(1e-12);
  xs.col(xs.cols() - 1).setOnes();
  const Eigen::MatrixXd g = xs.transpose() * xs + 1e-3 * Eigen::MatrixXd::Identity(xs.cols(), xs.cols());
  const Eigen::MatrixXd beta = g.ldlt().solve(xs.transpose() * y);
  const Eigen::MatrixXd pred = xs * beta;
  for (int i = 0; i < r; ++i) {
    for (int c = 0; c < rig.size(); ++c) {
      if (std::abs(y(i, c) - pred(i, c)) > threshold) {
        issues.push_back({sets[static_cast<std::size_t>(where[static_cast<std::size_t>(i)].first)].expression,
                          where[static_cast<std::size_t>(i)].second, rig.channels()[static_cast<std::size_t>(c)].name, y(i, c), pred(i, c)});
      }
    }
  }
  std::sort(issues.begin(), issues.end(), [](const KeymorphIssue& a, const KeymorphIssue& b) {
    return std::abs(a.value - a.predicted) > std::abs(b.value - b.predicted);
  });
  return issues;
}

Status save_keyshapes(const std::string& bundle_dir, const std::vector<KeyshapeSet>& sets) {
  std::error_code ec;
  fs::create_directories(bundle_dir, ec);
  std::vector<NamedMatrix> mats;
  toml::array tsets;
  for (const auto& s : sets) {
    mats.push_back({"shapes/" + s.expression, s.basis()});
    toml::array clips, frames, axes, images;
    for (const auto& k : s.keyshapes) {
      clips.push_back(k.clip);
      frames.push_back(static_cast<std::int64_t>(k.frame));
      axes.push_back(static_cast<std::int64_t>(k.high ? k.axis + 1 : -(k.axis + 1)));
      images.push_back(k.image);
    }
    tsets.push_back(toml::table{{"expression", s.expression}, {"clips", std::move(clips)}, {"frames", std::move(frames)},
                                {"axes", std::move(axes)}, {"images", std::move(images)}});
  }
  if (Status st = save_matrices((fs::path(bundle_dir) / kShapesFile).string(), "KEYSHAPE", 1, mats); !st.is_ok()) return st;
  return update_bundle_manifest(bundle_dir, "keyshapes",
                                toml::table{{"version", 1}, {"file", kShapesFile}, {"sets", std::move(tsets)}});
}

Result<std::vector<KeyshapeSet>> load_keyshapes(const std::string& bundle_dir) {
  auto doc = load_bundle_manifest(bundle_dir);
  if (!doc) return doc.status();
  const std::string manifest = (fs::path(bundle_dir) / kBundleManifest).string();
  const toml::table* t = doc->get_as<toml::table>("keyshapes");
  if (t == nullptr) return invalid_argument(manifest + ": error: no [keyshapes] table: the bundle has no keyshapes");
  const auto* v = t->get_as<std::int64_t>("version");
  if (v == nullptr || v->get() != 1) return invalid_argument(manifest_position(manifest, t) + ": error: [keyshapes] version must be 1");
  auto f = load_matrices((fs::path(bundle_dir) / kShapesFile).string(), "KEYSHAPE", 1);
  if (!f) return f.status();
  const toml::array* tsets = t->get_as<toml::array>("sets");
  if (tsets == nullptr) return invalid_argument(manifest_position(manifest, t) + ": error: [keyshapes] needs 'sets'");
  std::vector<KeyshapeSet> out;
  for (const toml::node& n : *tsets) {
    const toml::table* s = n.as_table();
    const auto* e = s ? s->get_as<std::string>("expression") : nullptr;
    if (e == nullptr) return invalid_argument(manifest_position(manifest, &n) + ": error: a keyshape set needs 'expression'");
    const Eigen::MatrixXd* m = f->find("shapes/" + e->get());
    const toml::array* clips = s->get_as<toml::array>("clips");
    const toml::array* frames = s->get_as<toml::array>("frames");
    const toml::array* axes = s->get_as<toml::array>("axes");
    const toml::array* images = s->get_as<toml::array>("images");
    if (m == nullptr || !clips || !frames || !axes || !images || static_cast<Eigen::Index>(clips->size()) != m->cols() ||
        frames->size() != clips->size() || axes->size() != clips->size() || images->size() != clips->size()) {
      return data_loss(manifest_position(manifest, &n) + ": error: keyshape set '" + e->get() + "' does not match " + kShapesFile);
    }
    KeyshapeSet ks;
    ks.expression = e->get();
    for (std::size_t i = 0; i < clips->size(); ++i) {
      const std::int64_t ax = axes->get(i)->value<std::int64_t>().value_or(1);
      ks.keyshapes.push_back({clips->get(i)->value<std::string>().value_or(""), static_cast<int>(frames->get(i)->value<std::int64_t>().value_or(0)),
                              static_cast<int>(std::abs(ax) - 1), ax > 0, m->col(static_cast<Eigen::Index>(i)),
                              images->get(i)->value<std::string>().value_or("")});
    }
    out.push_back(std::move(ks));
  }
  return out;
}

Status save_keymorphs(const std::string& bundle_dir, const std::vector<KeyshapeSet>& sets,
                      const std::vector<KeymorphSet>& morphs, const Rig& rig) {
  toml::array tsets;
  for (std::size_t a = 0; a < sets.size() && a < morphs.size(); ++a) {
    toml::array keys;
    for (std::size_t i = 0; i < sets[a].keyshapes.size(); ++i) {
      toml::table values;
      for (int c = 0; c < rig.size(); ++c) {
        const double v = morphs[a].values(static_cast<Eigen::Index>(i), c);
        if (v != 0.0) values.insert(rig.channels()[static_cast<std::size_t>(c)].name, std::round(v * 1000) / 1000);
      }
      keys.push_back(toml::table{{"index", static_cast<std::int64_t>(i)}, {"image", sets[a].keyshapes[i].image},
                                 {"values", std::move(values)}});
    }
    tsets.push_back(toml::table{{"expression", sets[a].expression}, {"keyshape", std::move(keys)}});
  }
  toml::table doc{{"rig", rig.name()}, {"set", std::move(tsets)}};
  const fs::path path = fs::path(bundle_dir) / kMorphsFile;
  std::ofstream out(path, std::ios::trunc);
  out << "# Keymorphs (paper Eq. 9's G): for each keyshape of each expression, the rig's channel values.\n"
         "# Edit freely: channels not listed are 0; names may use any common spelling (eyeBlink_L, EyeBlinkLeft).\n"
      << doc << "\n";
  if (!out) return io_error(path.string() + ": write failed");
  return Status::ok();
}

Result<std::vector<KeymorphSet>> load_keymorphs(const std::string& bundle_dir, const std::vector<KeyshapeSet>& sets,
                                                const Rig& rig) {
  const fs::path path = fs::path(bundle_dir) / kMorphsFile;
  toml::table doc;
  try {
    doc = toml::parse_file(path.string());
  } catch (const toml::parse_error& e) {
    return invalid_argument(path.string() + ":" + std::to_string(e.source().begin.line) + ":" +
                            std::to_string(e.source().begin.column) + ": error: " + std::string(e.description()));
  }
  std::vector<KeymorphSet> out;
  for (const auto& s : sets) out.push_back({s.expression, Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(s.keyshapes.size()), rig.size())});
  const toml::array* tsets = doc.get_as<toml::array>("set");
  if (tsets == nullptr) return invalid_argument(path.string() + ": error: no [[set]] entries");
  for (const toml::node& n : *tsets) {
    const toml::table* t = n.as_table();
    const auto* e = t ? t->get_as<std::string>("expression") : nullptr;
    if (e == nullptr) return invalid_argument(manifest_position(path.string(), &n) + ": error: a set needs 'expression'");
    std::size_t a = 0;
    while (a < sets.size() && sets[a].expression != e->get()) ++a;
    if (a == sets.size()) return invalid_argument(manifest_position(path.string(), e) + ": error: no keyshapes for expression '" + e->get() + "'");
    const toml::array* keys = t->get_as<toml::array>("keyshape");
    if (keys == nullptr) continue;
    for (const toml::node& kn : *keys) {
      const toml::table* k = kn.as_table();
      const auto* idx = k ? k->get_as<std::int64_t>("index") : nullptr;
      if (idx == nullptr || idx->get() < 0 || idx->get() >= static_cast<std::int64_t>(sets[a].keyshapes.size())) {
        return invalid_argument(manifest_position(path.string(), &kn) + ": error: keyshape 'index' missing or out of range");
      }
      if (const toml::table* values = k->get_as<toml::table>("values")) {
        for (const auto& [name, v] : *values) {
          const int c = rig.index_of(std::string(name.str()));
          if (c < 0) return invalid_argument(manifest_position(path.string(), &v) + ": error: rig '" + rig.name() + "' has no channel '" + std::string(name.str()) + "'");
          const double x = v.value<double>().value_or(NAN);
          if (!std::isfinite(x)) return invalid_argument(manifest_position(path.string(), &v) + ": error: channel value must be a finite number");
          out[a].values(idx->get(), c) = x;
        }
      }
    }
  }
  return out;
}

}  // namespace moodflow::retarget
