// The training report (see report.hpp).
#include "report.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "bilinear/model/factorizer.hpp"
#include "common/binary_file.hpp"
#include "headmotion/model/pitch.hpp"
#include "headmotion/model/prosody.hpp"
#include "svg_plot.hpp"

namespace moodflow::app {
namespace {

namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr const char* kPalette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
const char* color(std::size_t i) { return kPalette[i % std::size(kPalette)]; }

std::string esc(std::string_view s) { return xml_escape(s); }
double pct(double part, double whole) { return whole > 0 ? 100.0 * part / whole : 0.0; }

// The page being written: its HTML and the files beside it in `dir`.
struct Page {
  fs::path dir;
  std::string html;

  template <class... A>
  void add(fmt::format_string<A...> f, A&&... a) {
    fmt::format_to(std::back_inserter(html), f, std::forward<A>(a)...);
  }
  // NAME.svg beside the page, shown as a figure.
  Status plot(const std::string& name, const SvgPlot& p, const std::string& alt) {
    const fs::path path = dir / (name + ".svg");
    if (Status st = p.save(path.string()); !st.is_ok()) return st;
    add(R"(<img class="plot" src="{}.svg" alt="{}">)"
        "\n",
        esc(name), esc(alt));
    return Status::ok();
  }
  Status png(const std::string& name, const cv::Mat& image) {
    const fs::path path = dir / (name + ".png");
    bool ok = false;
    try {
      ok = cv::imwrite(path.string(), image);
    } catch (const cv::Exception& e) {
      return io_error(path.string() + ": cannot write: " + e.what());
    }
    return ok ? Status::ok() : io_error(path.string() + ": cannot write");
  }
  void note(std::string_view text) { add("<p class=\"note\">{}</p>\n", esc(text)); }
};

// ----- 1. Tracked landmarks.

// The face with its landmarks (and, for 68 points, the feature outlines), cropped around them to `size` pixels.
cv::Mat landmark_thumbnail(const ReportFrame& f, int size) {
  cv::Mat bgr;
  if (f.image.channels() == 1) {
    cv::cvtColor(f.image, bgr, cv::COLOR_GRAY2BGR);
  } else {
    bgr = f.image;
  }
  const Eigen::Index n = f.points.rows();
  double x0 = f.points.col(0).minCoeff(), x1 = f.points.col(0).maxCoeff(), y0 = f.points.col(1).minCoeff(), y1 = f.points.col(1).maxCoeff();
  const double side = 1.5 * std::max(x1 - x0, y1 - y0), cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
  cv::Rect crop(static_cast<int>(cx - side / 2), static_cast<int>(cy - side / 2), static_cast<int>(side), static_cast<int>(side));
  crop &= cv::Rect(0, 0, bgr.cols, bgr.rows);
  if (crop.width < 2 || crop.height < 2) crop = cv::Rect(0, 0, bgr.cols, bgr.rows);
  const double scale = static_cast<double>(size) / std::max(crop.width, crop.height);
  cv::Mat thumb;
  cv::resize(bgr(crop), thumb, cv::Size(), scale, scale, scale < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  constexpr int kShift = 4;  // sub-pixel drawing: coordinates × 16
  auto at = [&](Eigen::Index i) {
    return cv::Point(static_cast<int>(std::lround((f.points(i, 0) - crop.x) * scale * (1 << kShift))),
                     static_cast<int>(std::lround((f.points(i, 1) - crop.y) * scale * (1 << kShift))));
  };
  if (n == 68) {
    // Jaw, brows, nose bridge, nostrils (open); eyes and lips (closed).
    const int groups[][3] = {{0, 17, 0}, {17, 22, 0}, {22, 27, 0}, {27, 31, 0}, {31, 36, 0}, {36, 42, 1}, {42, 48, 1}, {48, 60, 1}, {60, 68, 1}};
    for (const auto& g : groups) {
      std::vector<cv::Point> poly;
      for (int i = g[0]; i < g[1]; ++i) poly.push_back(at(i));
      cv::polylines(thumb, poly, g[2] == 1, cv::Scalar(0, 200, 255), 1, cv::LINE_AA, kShift);
    }
  }
  for (Eigen::Index i = 0; i < n; ++i) cv::circle(thumb, at(i), 2 << kShift, cv::Scalar(0, 255, 0), -1, cv::LINE_AA, kShift);
  return thumb;
}

Status section_landmarks(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"landmarks\">1. Tracked landmarks on sample frames</h2>\n");
  if (in.clips.empty()) {
    p.note("No clips were tracked.");
    return Status::ok();
  }
  int decoded = 0, tracked = 0;
  for (const ReportClip& c : in.clips) decoded += c.decoded, tracked += c.tracked;
  p.add("<p class=\"caption\">The {} landmarks the face tracker found on the first, middle and last tracked frame of each clip "
        "(green points; the feature outlines in yellow), cropped around the face. {} of {} decoded frames ({:.1f}%) had a face; "
        "only those train the model.</p>\n",
        in.clips[0].samples.empty() ? 68 : in.clips[0].samples[0].points.rows(), tracked, decoded, pct(tracked, decoded));
  p.add("<table><tr><th>clip</th><th>video</th><th>decoded frames</th><th>with a face</th></tr>\n");
  for (const ReportClip& c : in.clips) {
    p.add("<tr><td>{}</td><td><code>{}</code></td><td>{}</td><td>{} ({:.1f}%)</td></tr>\n", esc(c.expression),
          esc(fs::path(c.video).filename().string()), c.decoded, c.tracked, pct(c.tracked, c.decoded));
  }
  p.add("</table>\n");
  for (std::size_t c = 0; c < in.clips.size(); ++c) {
    const ReportClip& clip = in.clips[c];
    p.add("<div class=\"row\"><h3>{}</h3>\n", esc(clip.expression));
    for (std::size_t k = 0; k < clip.samples.size(); ++k) {
      const ReportFrame& f = clip.samples[k];
      const std::string name = fmt::format("landmarks_{}_{}", c, k);
      if (Status st = p.png(name, landmark_thumbnail(f, 220)); !st.is_ok()) return st;
      p.add(R"(<figure><img src="{}.png" alt="{} frame {}"><figcaption>frame {} of {}, {:.2f} s</figcaption></figure>)"
            "\n",
            name, esc(clip.expression), f.index, f.index, clip.tracked, f.time);
    }
    p.add("</div>\n");
  }
  return Status::ok();
}

// ----- 2. PCA variance.

void cumulative_variance(const Eigen::VectorXd& spectrum, std::vector<double>& x, std::vector<double>& y) {
  const double total = spectrum.sum();
  double acc = 0;
  x = {0}, y = {0};
  for (Eigen::Index i = 0; i < spectrum.size(); ++i) {
    acc += spectrum[i];
    x.push_back(static_cast<double>(i + 1));
    y.push_back(pct(acc, total));
  }
}

Status section_pca(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"pca\">2. PCA variance</h2>\n");
  if (in.face == nullptr || in.face->empty()) {
    p.note("No face model.");
    return Status::ok();
  }
  const face::PerformerModel& m = *in.face;
  const face::Pca &s = m.shape_pca(), &t = m.texture_pca();
  const face::PerformerOptions& o = m.options();
  const double w = m.shape_weights().size() > 0 ? m.shape_weights()[0] : 1.0;
  const double ws = w * w * s.eigenvalues().sum(), wt = t.eigenvalues().sum();
  p.add("<p class=\"caption\">Cumulative explained variance against the number of components kept, for the shape PCA (Eq. 1: "
        "aligned landmarks) and the texture PCA (Eq. 2: shape-free gray patches), over {} training frames. Shape: {} of {} "
        "components kept, explaining {:.1f}% of the shape variance (target {:.0f}%); texture: {} of {}, explaining {:.1f}% "
        "(target {:.0f}%). Dashed lines: the cuts. B<sub>s</sub> weighs the shape parameters by {:.3g}, so they carry {:.1f}% "
        "of the texture parameters' variance; y = [B<sub>s</sub>b<sub>s</sub>; b<sub>g</sub>] has {} dims.</p>\n",
        s.samples(), s.components(), s.spectrum().size(), 100 * s.explained_variance(), 100 * o.shape_variance, t.components(),
        t.spectrum().size(), 100 * t.explained_variance(), 100 * o.texture_variance, w, pct(ws, wt), m.y_dims());
  std::vector<double> sx, sy, tx, ty;
  cumulative_variance(s.spectrum(), sx, sy);
  cumulative_variance(t.spectrum(), tx, ty);
  // The interesting part is around the cuts: show up to 4× the larger one (the rest of the curves is flat).
  const int longest = static_cast<int>(std::max(s.spectrum().size(), t.spectrum().size()));
  const int shown = std::min(longest, std::max(20, 4 * std::max(s.components(), t.components())));
  PlotOptions po{.title = "Cumulative explained variance", .x_label = "components kept", .y_label = "explained variance (%)", .width = 720, .height = 320};
  po.x_min = 0, po.x_max = shown, po.y_min = 0, po.y_max = 100;
  SvgPlot plot(po);
  plot.line("shape PCA", sx, sy, color(0), 2).line("texture PCA", tx, ty, color(1), 2);
  plot.vline(s.components(), fmt::format("shape: {}", s.components()), color(0)).vline(t.components(), fmt::format("texture: {}", t.components()), color(1));
  if (shown < longest) p.add("<p class=\"caption\">The first {} of {} components are shown.</p>\n", shown, longest);
  return p.plot("pca_variance", plot, "cumulative explained variance of the shape and texture PCA");
}

// ----- 3. Bilinear fit.

Status section_bilinear(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"bilinear\">3. Bilinear fit convergence</h2>\n");
  if (in.bilinear == nullptr) {
    p.note("No bilinear model.");
    return Status::ok();
  }
  const bilinear::BilinearModel& m = *in.bilinear;
  const bilinear::FitDiagnostics& d = m.diagnostics();
  const int contents = in.aligned != nullptr ? in.aligned->table.contents() : static_cast<int>(m.content_vectors().cols());
  p.add("<p class=\"caption\">The {} bilinear model y<sub>k,s,c</sub> = e<sub>s</sub>ᵀW<sub>k</sub>c (Eq. 4) fitted by alternating "
        "SVDs: the fraction of ‖Y‖² it explains after each iteration. The table holds {} expressions × {} content samples "
        "(the reference clip's frames, the others aligned to it by DTW) × {} dims; e has {} dims, c has {}. {} after {} "
        "iteration{} at {:.2f}% explained; RMS residual {:.4g} per entry.</p>\n",
        m.kind() == bilinear::ModelKind::kSymmetric ? "symmetric" : "asymmetric", m.styles(), contents, m.dims(), m.expression_dims(),
        m.content_dims(), d.converged ? "Converged" : "Not converged", d.iterations, d.iterations == 1 ? "" : "s",
        100 * (d.explained.empty() ? 0.0 : d.explained.back()), d.rms_residual);
  if (d.explained.empty()) {
    p.note("The fit recorded no iterations.");
  } else {
    std::vector<double> it, ex;
    for (std::size_t i = 0; i < d.explained.size(); ++i) it.push_back(static_cast<double>(i + 1)), ex.push_back(100 * d.explained[i]);
    PlotOptions po{.title = "Bilinear fit", .x_label = "iteration", .y_label = "explained (% of ‖Y‖²)", .width = 560, .height = 280};
    // Iterations 0 .. n + 1 (no point on the frame); explained from halfway between the lowest value and 100%, to 100%.
    const double lowest = *std::min_element(ex.begin(), ex.end());
    po.x_min = 0, po.x_max = static_cast<double>(ex.size()) + 0.5, po.y_min = std::max(0.0, 2 * lowest - 100), po.y_max = 100;
    po.x_integer = true, po.legend = false;
    SvgPlot plot(po);
    plot.line("explained", it, ex, color(0), 2).points("", it, ex, color(0), 3.5);
    if (Status st = p.plot("bilinear_convergence", plot, "bilinear fit: explained variance per iteration"); !st.is_ok()) return st;
  }
  if (in.aligned != nullptr) {
    p.add("<p class=\"caption\">Time alignment onto the reference clip ({}): the DTW path's mean normalised frame cost (1 is the "
          "average cost of any frame pair; lower is a closer match).</p>\n<table><tr><th>clip</th><th>frames</th><th>mean path cost</th></tr>\n",
          esc(in.aligned->table.expressions[static_cast<std::size_t>(in.aligned->reference)]));
    for (std::size_t s = 0; s < in.aligned->table.expressions.size(); ++s) {
      const int frames = s < in.clips.size() ? static_cast<int>(in.clips[s].y.rows()) : 0;
      const double cost = s < in.aligned->mean_costs.size() ? in.aligned->mean_costs[s] : kNaN;
      p.add("<tr><td>{}</td><td>{}</td><td>{}</td></tr>\n", esc(in.aligned->table.expressions[s]), frames,
            static_cast<int>(s) == in.aligned->reference ? std::string("reference") : fmt::format("{:.3f}", cost));
    }
    p.add("</table>\n");
  }
  return Status::ok();
}

// ----- 4. Expression vectors.

Status section_expressions(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"expressions\">4. Expression vectors of each clip</h2>\n");
  if (in.bilinear == nullptr || in.clips.empty()) {
    p.note("No bilinear model or no clips.");
    return Status::ok();
  }
  const bilinear::BilinearModel& m = *in.bilinear;
  const auto& names = m.expressions();
  bilinear::FactorOptions fo;
  fo.prior = 1.0;  // the bilinear_factor node's default
  p.add("<p class=\"caption\">Each training clip factored frame by frame into expression e and content c (Eq. 5–6, as the "
        "bilinear_factor node does it, temporal prior {}), and e's barycentric weights α over the training expressions (Eq. 9). "
        "A clip that the model separates well stays near its own expression: α of that expression near 1. The table gives the "
        "mean α per clip, the share of frames whose largest α is the clip's own expression, and the mean relative residual "
        "‖y − ŷ‖/‖y‖.</p>\n",
        fo.prior);
  struct Fit {
    std::vector<double> t;
    std::vector<std::vector<double>> alpha;  // per expression, per frame
    std::vector<double> e0, e1;
    Eigen::VectorXd mean_alpha;
    int own = 0, frames = 0;
    double residual = 0;
    std::string error;
  };
  std::vector<Fit> fits(in.clips.size());
  for (std::size_t c = 0; c < in.clips.size(); ++c) {
    const ReportClip& clip = in.clips[c];
    Fit& f = fits[c];
    f.alpha.assign(names.size(), {});
    f.mean_alpha = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(names.size()));
    if (clip.y.cols() != m.dims()) {
      f.error = "its configurations do not match the model";
      continue;
    }
    const int own = m.expression_index(clip.expression);
    bilinear::Factorizer fz(m, fo);
    for (Eigen::Index i = 0; i < clip.y.rows(); ++i) {
      if (Status st = fz.solve(clip.y.row(i).transpose()); !st.is_ok()) {
        f.error = st.message();
        break;
      }
      const bilinear::Factoring& r = fz.result();
      f.t.push_back(static_cast<std::size_t>(i) < clip.times.size() ? clip.times[static_cast<std::size_t>(i)] : static_cast<double>(i));
      for (std::size_t s = 0; s < names.size(); ++s) f.alpha[s].push_back(r.alpha[static_cast<Eigen::Index>(s)]);
      f.mean_alpha += r.alpha;
      f.own += r.label == own ? 1 : 0;
      f.residual += r.relative_residual;
      if (r.e.size() >= 2) f.e0.push_back(r.e[0]), f.e1.push_back(r.e[1]);
      ++f.frames;
    }
    if (f.frames > 0) f.mean_alpha /= f.frames, f.residual /= f.frames;
  }
  p.add("<table><tr><th>clip</th>");
  for (const auto& n : names) p.add("<th>mean α {}</th>", esc(n));
  p.add("<th>labelled as itself</th><th>mean relative residual</th></tr>\n");
  for (std::size_t c = 0; c < in.clips.size(); ++c) {
    const Fit& f = fits[c];
    p.add("<tr><td>{}</td>", esc(in.clips[c].expression));
    if (!f.error.empty()) {
      p.add("<td colspan=\"{}\">not factored: {}</td></tr>\n", names.size() + 2, esc(f.error));
      continue;
    }
    for (Eigen::Index s = 0; s < f.mean_alpha.size(); ++s) {
      const bool own = names[static_cast<std::size_t>(s)] == in.clips[c].expression;
      p.add("<td>{}{:.3f}{}</td>", own ? "<b>" : "", f.mean_alpha[s], own ? "</b>" : "");
    }
    p.add("<td>{} of {} ({:.0f}%)</td><td>{:.3f}</td></tr>\n", f.own, f.frames, pct(f.own, f.frames), f.residual);
  }
  p.add("</table>\n<div class=\"row\">\n");
  for (std::size_t c = 0; c < in.clips.size(); ++c) {
    const Fit& f = fits[c];
    if (f.frames == 0) continue;
    PlotOptions po{.title = fmt::format("α over time: {} clip", in.clips[c].expression), .x_label = "time (s)", .y_label = "α", .width = 420, .height = 240};
    po.y_min = 0, po.y_max = 1;
    SvgPlot plot(po);
    for (std::size_t s = 0; s < names.size(); ++s) plot.line(names[s], f.t, f.alpha[s], color(s), 1.8);
    if (Status st = p.plot(fmt::format("alpha_{}", c), plot, "alpha over time for the " + in.clips[c].expression + " clip"); !st.is_ok()) return st;
  }
  p.add("</div>\n");
  if (m.expression_dims() >= 2) {
    p.add("<p class=\"caption\">The first two dimensions of e per frame, one colour per clip; the large dark points are the training "
          "expression vectors e<sub>s</sub>.</p>\n");
    PlotOptions po{.title = "Expression vectors e (dims 1 and 2)", .x_label = "e[1]", .y_label = "e[2]", .width = 520, .height = 420};
    SvgPlot plot(po);
    for (std::size_t c = 0; c < in.clips.size(); ++c) plot.points(in.clips[c].expression, fits[c].e0, fits[c].e1, color(c), 2.5);
    std::vector<double> ex, ey;
    for (Eigen::Index s = 0; s < m.expression_vectors().cols(); ++s) ex.push_back(m.expression_vectors()(0, s)), ey.push_back(m.expression_vectors()(1, s));
    plot.points("training e_s", ex, ey, "#222", 6);
    if (Status st = p.plot("expression_vectors", plot, "expression vectors per frame, first two dims"); !st.is_ok()) return st;
  }
  return Status::ok();
}

// ----- 5. Keyshapes.

Status section_keyshapes(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"keyshapes\">5. Keyshape contact sheets</h2>\n");
  if (in.keyshapes == nullptr || in.keyshapes->empty()) {
    p.note("No keyshapes.");
    return Status::ok();
  }
  std::size_t total = 0;
  for (const auto& s : *in.keyshapes) total += s.keyshapes.size();
  p.add("<p class=\"caption\">The keyshapes chosen per expression (§4.1: the frames at both ends of each principal axis of its shapes, "
        "dropping near-duplicates), {} in all, as the contact sheets in <code>keyshapes/</code> show them: index, clip and frame "
        "under each crop. Their keymorphs (rig values) are in <code>keymorphs.toml</code>.</p>\n",
        total);
  for (const auto& s : *in.keyshapes) {
    const std::string file = s.expression + "_sheet.png";
    int axes = 0;
    for (const auto& k : s.keyshapes) axes = std::max(axes, k.axis + 1);
    if (!fs::exists(fs::path(in.bundle) / "keyshapes" / file)) {
      p.note(fmt::format("{}: {} keyshapes; no contact sheet at keyshapes/{}.", s.expression, s.keyshapes.size(), file));
      continue;
    }
    p.add(R"(<figure class="sheet"><img src="../keyshapes/{}" alt="{} keyshapes"><figcaption>{}: {} keyshapes from the first {} principal axes</figcaption></figure>)"
          "\n",
          esc(file), esc(s.expression), esc(s.expression), s.keyshapes.size(), axes);
  }
  return Status::ok();
}

// ----- 6. Pitch contour.

// f0 at 100 Hz of mono speech, as load_motion_clip() computes it.
std::vector<double> pitch_of(const std::vector<float>& mono, int rate) {
  std::vector<double> f0;
  if (auto frames = headmotion::pitch_of_utterance(mono.data(), mono.size(), rate))
    for (const auto& f : *frames) f0.push_back(f.f0);
  return f0;
}

Status section_pitch(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"pitch\">6. Pitch contour with segments</h2>\n");
  std::vector<double> f0;
  double rate = 100;
  std::string name;
  if (in.motion_clips != nullptr && !in.motion_clips->empty()) {
    f0 = in.motion_clips->front().f0;
    rate = in.motion_clips->front().frame_rate;
    name = "head-motion clip " + in.motion_clips->front().name;
  } else if (!in.speech.empty() && in.speech_rate > 0) {
    f0 = pitch_of(in.speech, in.speech_rate);
    name = "training clip audio " + in.speech_name;
  }
  if (f0.size() < 10) {
    p.note("No speech to analyse: no [[headmotion]] entries and no clip audio.");
    return Status::ok();
  }
  const headmotion::SegmentOptions so = in.motion != nullptr ? in.motion->segment_options() : headmotion::SegmentOptions{};
  const std::vector<double> clean = headmotion::clean_pitch(f0, so);
  const headmotion::Segmentation seg = headmotion::segment_pitch(clean, rate, so);
  std::vector<double> t, raw, cl;
  int voiced_raw = 0, voiced = 0;
  for (std::size_t i = 0; i < f0.size(); ++i) {
    t.push_back(static_cast<double>(i) / rate);
    raw.push_back(f0[i] > 0 ? f0[i] : kNaN);
    cl.push_back(clean[i] > 0 ? clean[i] : kNaN);
    voiced_raw += f0[i] > 0 ? 1 : 0;
    voiced += clean[i] > 0 ? 1 : 0;
  }
  std::vector<double> voiced_f0;
  for (double v : clean)
    if (v > 0) voiced_f0.push_back(v);
  std::nth_element(voiced_f0.begin(), voiced_f0.begin() + static_cast<std::ptrdiff_t>(voiced_f0.size() / 2), voiced_f0.end());
  const double median = voiced_f0.empty() ? 0 : voiced_f0[voiced_f0.size() / 2];
  const double duration = static_cast<double>(f0.size()) / rate;
  double seg_len = 0;
  for (const auto& s : seg.segments) seg_len += s.length() / rate;
  const double shown = std::min(duration, 30.0);
  p.add("<p class=\"caption\">The f0 contour of the {} ({:.1f} s at {:.0f} frames/s, Boersma's autocorrelation method): grey points "
        "the pitch tracker's raw f0, the line the cleaned f0 that is segmented (outside {:.0f}–{:.0f} Hz dropped, octave jumps fixed, gaps "
        "≤ {} frames filled). {:.1f}% of frames voiced raw, {:.1f}% cleaned; median f0 {:.0f} Hz. Grey lines: the {} segment starts "
        "(voiced onsets; mean segment {:.2f} s); red dashed: the {} phrase starts (after a pause ≥ {} ms).{}</p>\n",
        esc(name), duration, rate, so.min_f0, so.max_f0, so.max_gap, pct(voiced_raw, static_cast<double>(f0.size())),
        pct(voiced, static_cast<double>(f0.size())), median, seg.segments.size(),
        seg.segments.empty() ? 0.0 : seg_len / static_cast<double>(seg.segments.size()), seg.phrases.size(),
        static_cast<int>(std::lround(1000.0 * so.breath / rate)), shown < duration ? fmt::format(" The first {:.0f} s are shown.", shown) : std::string());
  PlotOptions po{.title = "Pitch contour: " + name, .x_label = "time (s)", .y_label = "f0 (Hz)", .width = 960, .height = 340};
  po.x_min = 0, po.x_max = shown;
  SvgPlot plot(po);
  plot.points("raw f0", t, raw, "#9a9a9a", 1.3).line("cleaned f0", t, cl, color(0), 1.8);
  plot.line("segment start", {}, {}, "#b5b5b5").line("phrase start", {}, {}, color(3));
  for (const auto& s : seg.segments) plot.vline(s.begin / rate, "", "#c8c8c8", false);
  for (std::size_t k = 0; k < seg.phrases.size(); ++k) plot.vline(seg.phrases[k].begin / rate, fmt::format("P{}", k + 1), color(3), true);
  return p.plot("pitch_contour", plot, "pitch contour with segment and phrase boundaries");
}

// ----- 7. Head-motion database coverage.

Status section_coverage(const ReportInput& in, Page& p) {
  p.add("<h2 id=\"coverage\">7. Head-motion database coverage</h2>\n");
  if (in.motion == nullptr || in.motion_clips == nullptr || in.motion_clips->empty()) {
    p.note("No [[headmotion]] entries in the training file: no head-motion database was built.");
    return Status::ok();
  }
  const headmotion::MotionDatabase& db = *in.motion;
  const auto& clips = *in.motion_clips;
  const auto& segs = db.segments();
  int mirrored = 0;
  for (const auto& s : segs) mirrored += s.mirrored ? 1 : 0;
  double total_s = 0;
  for (const auto& c : clips) total_s += static_cast<double>(c.f0.size()) / c.frame_rate;
  p.add("<p class=\"caption\">What the head-motion database holds to choose from (§5.2): {} clips, {:.1f} s of speech with head pose, "
        "{} segments ({} of them mirrored copies: yaw, roll and sideways position negated) in {} phrases. The plots use the original segments "
        "(mirroring keeps lengths, pitch and rotation ranges) except the pose coverage, which shows both.</p>\n",
        clips.size(), total_s, segs.size(), mirrored, db.phrases().size());
  p.add("<table><tr><th>clip</th><th>duration (s)</th><th>segments</th><th>phrases</th><th>mean segment (s)</th>"
        "<th>pitch range (°)</th><th>yaw range (°)</th><th>roll range (°)</th></tr>\n");
  for (std::size_t c = 0; c < clips.size(); ++c) {
    int ns = 0;
    double len = 0;
    std::vector<int> phrases;
    for (const auto& s : segs) {
      if (s.clip != static_cast<int>(c) || s.mirrored) continue;
      ++ns, len += s.prosody.length() / clips[c].frame_rate;
      if (phrases.empty() || phrases.back() != s.phrase) phrases.push_back(s.phrase);
    }
    const Eigen::MatrixXd& pose = clips[c].pose;
    auto range = [&](int col) {
      return pose.rows() ? fmt::format("{:.1f} … {:.1f}", pose.col(col).minCoeff(), pose.col(col).maxCoeff()) : std::string("–");
    };
    p.add("<tr><td>{}</td><td>{:.1f}</td><td>{}</td><td>{}</td><td>{:.2f}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n", esc(clips[c].name),
          static_cast<double>(clips[c].f0.size()) / clips[c].frame_rate, ns, phrases.size(), ns ? len / ns : 0.0, range(0), range(1), range(2));
  }
  p.add("</table>\n<div class=\"row\">\n");
  // Segment lengths.
  std::vector<double> lengths;
  for (const auto& s : segs)
    if (!s.mirrored) lengths.push_back(s.prosody.length() / clips[static_cast<std::size_t>(s.clip)].frame_rate);
  const double longest = lengths.empty() ? 1.0 : *std::max_element(lengths.begin(), lengths.end());
  const double bin = nice_ticks(0, std::max(longest, 0.1), 25)[1];
  std::vector<double> centres, counts;
  for (double b = 0; b < longest + 1e-9; b += bin) centres.push_back(b + bin / 2), counts.push_back(0);
  for (double l : lengths) {
    const auto k = std::min(counts.size() - 1, static_cast<std::size_t>(l / bin));
    counts[k] += 1;
  }
  {
    PlotOptions po{.title = "Segment lengths", .x_label = "segment length (s)", .y_label = "segments", .width = 460, .height = 300};
    po.legend = false, po.y_integer = true;
    SvgPlot plot(po);
    plot.bars("segments", centres, counts, bin, color(0));
    if (Status st = p.plot("segment_lengths", plot, "histogram of segment lengths"); !st.is_ok()) return st;
  }
  // Pitch mean vs rotation range per segment.
  {
    PlotOptions po{.title = "Pitch vs head rotation per segment", .x_label = "mean pitch (semitones re 100 Hz)",
                   .y_label = "largest rotation range (°)", .width = 460, .height = 300};
    SvgPlot plot(po);
    for (std::size_t c = 0; c < clips.size(); ++c) {
      std::vector<double> x, y;
      for (const auto& s : segs) {
        if (s.clip != static_cast<int>(c) || s.mirrored || s.prosody.geometry.size() < 7 || s.motion.rows() == 0) continue;
        x.push_back(s.prosody.geometry[6]);
        y.push_back((s.motion.leftCols(3).colwise().maxCoeff() - s.motion.leftCols(3).colwise().minCoeff()).maxCoeff());
      }
      plot.points(clips[c].name, x, y, color(c), 3);
    }
    if (Status st = p.plot("segment_pitch_rotation", plot, "per-segment pitch mean against rotation range"); !st.is_ok()) return st;
  }
  // Pose coverage: yaw vs pitch of the database's frames.
  {
    PlotOptions po{.title = "Head pose covered (every 4th frame)", .x_label = "yaw (°)", .y_label = "pitch (°)", .width = 460, .height = 300};
    SvgPlot plot(po);
    for (int mir = 0; mir < 2; ++mir) {
      std::vector<double> x, y;
      for (const auto& s : segs) {
        if (s.mirrored != (mir == 1)) continue;
        for (Eigen::Index i = 0; i < s.motion.rows(); i += 4) x.push_back(s.motion(i, 1)), y.push_back(s.motion(i, 0));
      }
      plot.points(mir ? "mirrored" : "original", x, y, color(mir ? 1 : 0), 1.6);
    }
    if (Status st = p.plot("pose_coverage", plot, "yaw against pitch over the database"); !st.is_ok()) return st;
  }
  p.add("</div>\n");
  return Status::ok();
}

constexpr const char* kStyle = R"(body{font-family:sans-serif;max-width:1180px;margin:1.5em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.6em}h2{margin-top:2em;border-bottom:1px solid #ccc;padding-bottom:.2em}h3{margin:.6em 0 .3em;font-size:1.05em}
table{border-collapse:collapse;margin:.6em 0}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left;font-size:.92em}
th{background:#f3f3f3}.caption{color:#333;max-width:60em}.note{color:#a33;font-style:italic}code{font-size:.92em}
figure{display:inline-block;margin:.3em .6em .6em 0;vertical-align:top}figcaption{font-size:.85em;color:#555;text-align:center}
img.plot{margin:.3em .6em .6em 0;vertical-align:top;border:1px solid #eee}.row{margin-bottom:.6em}nav a{margin-right:1em}
.sheet img{max-width:100%})";

}  // namespace

Result<std::string> write_report(const ReportInput& in) {
  const fs::path dir = fs::path(in.bundle) / "report";
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  if (ec) return io_error(dir.string() + ": cannot create: " + ec.message());
  Page p{dir, {}};
  const std::time_t now = std::time(nullptr);
  char when[32] = "";
  std::strftime(when, sizeof when, "%Y-%m-%d %H:%M", std::localtime(&now));
  const std::string title = in.performer.empty() ? fs::path(in.bundle).filename().string() : in.performer;
  p.add("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>moodflow training report: {}</title>\n<style>{}</style></head>\n<body>\n",
        esc(title), kStyle);
  p.add("<h1>Training report: {}</h1>\n<p>Training file <code>{}</code> → performer bundle <code>{}</code>, {}.</p>\n", esc(title),
        esc(in.training_file), esc(in.bundle), when);
  p.add("<table><tr><th>step</th><th>result</th><th>time (s)</th></tr>\n");
  for (const ReportStep& s : in.steps) p.add("<tr><td>{}</td><td>{}</td><td>{:.1f}</td></tr>\n", esc(s.name), esc(s.summary), s.seconds);
  p.add("</table>\n<nav><a href=\"#landmarks\">landmarks</a><a href=\"#pca\">PCA</a><a href=\"#bilinear\">bilinear fit</a>"
        "<a href=\"#expressions\">expressions</a><a href=\"#keyshapes\">keyshapes</a><a href=\"#pitch\">pitch</a>"
        "<a href=\"#coverage\">head-motion coverage</a></nav>\n");
  for (auto* section : {section_landmarks, section_pca, section_bilinear, section_expressions, section_keyshapes, section_pitch, section_coverage}) {
    if (Status st = section(in, p); !st.is_ok()) return st;
  }
  p.add("</body></html>\n");
  const std::string index = (dir / "index.html").string();
  if (Status st = write_file_atomically(index, p.html, index + ": "); !st.is_ok()) return st;
  return index;
}

}  // namespace moodflow::app
