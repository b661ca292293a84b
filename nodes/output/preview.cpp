// preview: what the performer drives, for a person to watch — the input frame with its tracked landmarks and
// pupils, beside a 2-D face drawn from the rig's ARKit channels (eyes, lids, pupils, brows, mouth, jaw, cheeks, tongue,
// turned by the head pose), and a panel with live bars for α per expression, the strongest channels and the head pose. Emits the
// composite as frames (to video_writer: an MP4 in replay) and/or shows it in a window (`window = true`, highgui; for
// live mode). Each output frame is stamped with its primary input's time: the first connected of frames, channels.
// Live, with the composite going nowhere but the window, it is drawn on the node's own thread at the idle priority
// (the newest input set; one arriving while another is drawn replaces the one waiting): the tracker and the VMC path
// never wait for the drawing nor lose a core to it. q or Esc in the window, or closing it, ends the run, as Ctrl-C does.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <condition_variable>
#include <mutex>
#include <thread>
#if defined(__linux__)
#include <pthread.h>
#include <sched.h>
#endif
#include <memory>
#include <numbers>
#include <optional>
#include <opencv2/imgproc.hpp>

#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "common/rig.hpp"
#include "output/window.hpp"

namespace moodflow {
namespace {

// Channel values by ARKit name: the rig's names are resolved to ARKit's once per name list (any spelling the rig
// uses), so a lookup is a comparison of canonical names, with no allocation per frame.
class Channels {
 public:
  void bind(const RigFrame& r) {
    if (r.names.get() != names_) {
      names_ = r.names.get();
      index_.assign(Rig::arkit().size(), -1);
      for (std::size_t i = 0; i < r.names->size(); ++i) {
        const int k = Rig::arkit().index_of((*r.names)[i]);
        if (k >= 0) index_[static_cast<std::size_t>(k)] = static_cast<int>(i);
      }
    }
    values_ = &r.values;
  }
  // `name` is ARKit's canonical spelling ("jawOpen").
  float operator()(std::string_view name) const {
    if (values_ == nullptr) return 0;
    const auto& ch = Rig::arkit().channels();
    for (std::size_t k = 0; k < ch.size(); ++k) {
      if (ch[k].name != name) continue;
      const int i = index_[k];
      if (i < 0 || static_cast<std::size_t>(i) >= values_->size()) return 0;
      const float v = (*values_)[static_cast<std::size_t>(i)];
      return std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
    }
    return 0;
  }

 private:
  const std::vector<std::string>* names_ = nullptr;
  std::vector<int> index_;
  const std::vector<float>* values_ = nullptr;
};

const cv::Scalar kSkin(150, 190, 235), kLine(40, 50, 70), kWhite(245, 245, 245), kIris(70, 90, 40), kLip(80, 80, 190),
    kMouth(40, 30, 90), kTongue(140, 130, 230), kBrow(40, 60, 90);

// Draws the face on a square canvas. "Left" channels move the character's left, drawn on the image's right (the
// character faces the viewer).
void draw_face(cv::Mat& img, const Channels& c, const HeadPose* pose) {
  img.setTo(cv::Scalar(60, 60, 60));
  const double s = img.rows / 2.6;
  const double roll = pose && pose->valid ? -pose->roll_deg * std::numbers::pi / 180 : 0;
  const double yaw = pose && pose->valid ? pose->yaw_deg * std::numbers::pi / 180 : 0;
  const double pitch = pose && pose->valid ? pose->pitch_deg * std::numbers::pi / 180 : 0;
  const cv::Point2d centre(img.cols / 2.0, img.rows / 2.0 + 0.05 * s);
  // Face coordinates (x right in the image, y down, units of s) to pixels: features shift with yaw and pitch on a
  // sphere-like face, then the whole turns by the roll.
  auto P = [&](double x, double y) {
    const double depth = std::sqrt(std::max(0.0, 1.0 - 0.35 * x * x));
    const double xx = x * std::cos(yaw) + 0.55 * depth * std::sin(yaw);
    const double yy = y * std::cos(pitch) - 0.55 * depth * std::sin(pitch);
    return cv::Point(static_cast<int>(std::lround(centre.x + s * (xx * std::cos(roll) - yy * std::sin(roll)))),
                     static_cast<int>(std::lround(centre.y + s * (xx * std::sin(roll) + yy * std::cos(roll)))));
  };
  const float jaw = c("jawOpen"), close = c("mouthClose");
  const float open = std::max(0.0f, jaw - close);
  // Head outline: the lower half lengthens as the jaw opens.
  std::vector<cv::Point> head;
  for (int i = 0; i < 64; ++i) {
    const double a = 2 * std::numbers::pi * i / 64;
    const double y = std::sin(a) * (std::sin(a) > 0 ? 1.0 + 0.12 * jaw : 1.05);
    const double puff = 0.08 * c("cheekPuff") * std::exp(-std::pow((std::sin(a) - 0.35) / 0.3, 2));
    head.push_back(P((0.74 + puff) * std::cos(a), y));
  }
  cv::fillPoly(img, std::vector<std::vector<cv::Point>>{head}, kSkin, cv::LINE_AA);
  cv::polylines(img, head, true, kLine, 2, cv::LINE_AA);
  // Eyes.
  for (int side = 0; side < 2; ++side) {
    const bool left = side == 0;  // the character's left: image right
    const double sx = left ? 1.0 : -1.0;
    char name[32];
    auto ch = [&](const char* base) {
      std::snprintf(name, sizeof name, "%s%s", base, left ? "Left" : "Right");
      return c(name);
    };
    const double ex = 0.30 * sx, ey = -0.18;
    const double openness = std::clamp(1.0 - ch("eyeBlink") + 0.5 * ch("eyeWide") - 0.4 * ch("eyeSquint"), 0.0, 1.5);
    const double w = 0.15, h = 0.075 * openness;
    std::vector<cv::Point> eye;
    for (int i = 0; i < 32; ++i) {
      const double a = 2 * std::numbers::pi * i / 32;
      eye.push_back(P(ex + w * std::cos(a), ey + h * std::sin(a)));
    }
    if (h > 0.01) {
      cv::fillPoly(img, std::vector<std::vector<cv::Point>>{eye}, kWhite, cv::LINE_AA);
      const double look_x = (ch("eyeLookOut") - ch("eyeLookIn")) * sx * 0.07;
      const double look_y = (ch("eyeLookDown") - ch("eyeLookUp")) * 0.04;
      const cv::Point pc = P(ex + look_x, ey + look_y);
      const int r = std::max(1, static_cast<int>(std::min(0.05, h) * s));
      cv::circle(img, pc, r, kIris, cv::FILLED, cv::LINE_AA);
      cv::circle(img, pc, std::max(1, r / 2), cv::Scalar(20, 20, 20), cv::FILLED, cv::LINE_AA);
    }
    // Upper lid line (closed eye: a line).
    std::vector<cv::Point> lid;
    for (int i = 0; i <= 16; ++i) {
      const double a = std::numbers::pi + std::numbers::pi * i / 16;
      lid.push_back(P(ex + w * std::cos(a), ey + std::max(h, 0.004) * std::sin(a)));
    }
    cv::polylines(img, lid, false, kLine, 2, cv::LINE_AA);
    // Brow: inner end and outer end.
    const double inner_up = c("browInnerUp"), down = ch("browDown"), outer_up = ch("browOuterUp");
    const cv::Point bi = P(0.12 * sx, -0.36 - 0.10 * inner_up + 0.07 * down), bo = P(0.50 * sx, -0.36 - 0.10 * outer_up + 0.04 * down);
    const cv::Point bm = P(0.31 * sx, -0.42 - 0.05 * (inner_up + outer_up) + 0.06 * down);
    cv::polylines(img, std::vector<cv::Point>{bi, bm, bo}, false, kBrow, std::max(2, static_cast<int>(0.035 * s)), cv::LINE_AA);
    // Cheek squint / sneer: short creases.
    if (ch("noseSneer") > 0.05) cv::line(img, P(0.08 * sx, 0.02), P(0.12 * sx, 0.10), kLine, 1 + static_cast<int>(2 * ch("noseSneer")), cv::LINE_AA);
    if (ch("cheekSquint") > 0.05) cv::ellipse(img, P(0.32 * sx, 0.02), cv::Size(static_cast<int>(0.12 * s), static_cast<int>(0.03 * s)), 0, 200, 340, kLine, 1, cv::LINE_AA);
  }
  // Nose.
  cv::polylines(img, std::vector<cv::Point>{P(0.0, -0.08), P(0.05, 0.11), P(-0.03, 0.13)}, false, kLine, 2, cv::LINE_AA);
  // Mouth: corners and the lips' mid points, Bézier-curved.
  const double smile_l = c("mouthSmileLeft"), smile_r = c("mouthSmileRight"), frown_l = c("mouthFrownLeft"), frown_r = c("mouthFrownRight");
  const double narrow = 0.5 * c("mouthPucker") + 0.4 * c("mouthFunnel");
  const double shift = 0.10 * (c("mouthLeft") - c("mouthRight")) + 0.06 * (c("jawLeft") - c("jawRight"));
  const double my = 0.42 + 0.06 * jaw;
  auto corner = [&](double sx, double smile, double frown, double stretch, double dimple) {
    return cv::Point2d(shift + sx * 0.24 * (1 + 0.35 * stretch + 0.20 * smile + 0.1 * dimple - narrow), my - 0.09 * smile + 0.08 * frown + 0.02 * stretch);
  };
  const auto cl = corner(1, smile_l, frown_l, c("mouthStretchLeft"), c("mouthDimpleLeft"));
  const auto cr = corner(-1, smile_r, frown_r, c("mouthStretchRight"), c("mouthDimpleRight"));
  const double up = 0.5 * (c("mouthUpperUpLeft") + c("mouthUpperUpRight")), lo = 0.5 * (c("mouthLowerDownLeft") + c("mouthLowerDownRight"));
  const double upper_y = my - 0.03 - 0.05 * up + 0.02 * c("mouthShrugUpper") - 0.03 * c("mouthFunnel");
  const double lower_y = my + 0.03 + 0.30 * open + 0.06 * lo - 0.02 * c("mouthShrugLower") + 0.03 * c("mouthFunnel");
  const double inner_upper = upper_y + 0.025 * (1 - c("mouthRollUpper")), inner_lower = lower_y - 0.03 * (1 - c("mouthRollLower"));
  auto curve = [&](cv::Point2d a, cv::Point2d mid, cv::Point2d b, std::vector<cv::Point>& out) {
    for (int i = 0; i <= 16; ++i) {
      const double t = i / 16.0;
      const double x = (1 - t) * (1 - t) * a.x + 2 * (1 - t) * t * mid.x + t * t * b.x, y = (1 - t) * (1 - t) * a.y + 2 * (1 - t) * t * mid.y + t * t * b.y;
      out.push_back(P(x, y));
    }
  };
  const double press = 0.5 * (c("mouthPressLeft") + c("mouthPressRight"));
  std::vector<cv::Point> lips, inner;
  curve(cr, {shift, 2 * upper_y - 0.5 * (cr.y + cl.y)}, cl, lips);
  curve(cl, {shift, 2 * lower_y - 0.5 * (cr.y + cl.y)}, cr, lips);
  curve(cr, {shift, 2 * inner_upper - 0.5 * (cr.y + cl.y)}, cl, inner);
  curve(cl, {shift, 2 * std::max(inner_upper, inner_lower - 0.02 * press) - 0.5 * (cr.y + cl.y)}, cr, inner);
  cv::fillPoly(img, std::vector<std::vector<cv::Point>>{lips}, kLip, cv::LINE_AA);
  cv::fillPoly(img, std::vector<std::vector<cv::Point>>{inner}, kMouth, cv::LINE_AA);
  if (c("tongueOut") > 0.05)
    cv::ellipse(img, P(shift, lower_y - 0.01 + 0.06 * c("tongueOut")), cv::Size(static_cast<int>(0.09 * s), static_cast<int>((0.03 + 0.07 * c("tongueOut")) * s)), 0, 0, 360,
                kTongue, cv::FILLED, cv::LINE_AA);
  cv::polylines(img, lips, true, kLine, 1, cv::LINE_AA);
}

cv::Scalar expression_colour(std::size_t i) {
  static const cv::Scalar k[] = {{200, 200, 200}, {60, 200, 250}, {60, 60, 230}, {220, 120, 60}, {120, 200, 80}, {200, 80, 200}, {80, 160, 255}, {160, 160, 60}};
  return k[i % 8];
}

class Preview final : public Node {
 public:
  static constexpr std::string_view kDoc = "The input with landmarks beside a 2-D face driven by the rig channels, with α, channel and pose bars.";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<VideoFrame> kFrames{"frames", "the input video (drawn on the left)", PortFlags::kOptional};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's channels (drive the face)", PortFlags::kOptional};
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's landmarks (drawn on the input)", PortFlags::kOptional};
  static constexpr In<ExpressionEstimate> kExpr{"expression", "bilinear_factor's α (bars)", PortFlags::kOptional};
  static constexpr In<HeadPose> kPose{"pose", "head pose (turns the face)", PortFlags::kOptional};
  static constexpr Out<VideoFrame> kOut{"preview", "the composite frame"};
  static constexpr Param<std::int64_t> kHeight{"height", 360, Range{120, 2160}, "output height in pixels (width follows)"};
  static constexpr Param<bool> kWindow{"window", false, "also show it in a window (needs a display; q or Esc there, or closing it, ends the run)"};
  MOODFLOW_NODE_SPEC(kFrames, kRig, kFace, kExpr, kPose, kOut, kHeight, kWindow);

  Status open(OpenContext& ctx) override {
    id_ = ctx.node_id();
    h_ = static_cast<int>(ctx.param(kHeight)) & ~1;
    has_frames_ = ctx.connected(kFrames);
    if (!has_frames_ && !ctx.connected(kRig)) return invalid_argument(id_ + ": connect 'frames' or 'channels'");
    if (ctx.param(kWindow)) {
      if (const std::string why = output::display_problem(); !why.empty()) return unavailable(id_ + ": window = true, but " + why);
      window_ = std::make_unique<output::Window>(id_);
    }
    // Live, with nothing downstream of the composite (a window to watch): it is drawn off the graph's path, so the
    // tracker and the VMC path never wait for it nor lose a core to it.
    if (ctx.mode() == RunMode::kLive && !ctx.connected(kOut)) drawer_ = std::thread([this] { drawer_loop(); });
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (window_) quit_on_window(ctx);
    const VideoFrame* f = ctx.get(kFrames);
    const RigFrame* r = ctx.get(kRig);
    if (has_frames_ ? f == nullptr : r == nullptr) return Status::ok();
    if (drawer_.joinable()) {  // off the graph's path: the newest set replaces the one waiting
      auto keep = [&](const auto& port) { const Packet* p = ctx.packet(port); return p != nullptr ? *p : Packet{}; };
      {
        std::lock_guard lk(mu_);
        waiting_ = Set{keep(kFrames), keep(kRig), keep(kFace), keep(kExpr), keep(kPose), ctx.timestamp()};
      }
      cv_.notify_one();
      return Status::ok();
    }
    draw(f, r, ctx.get(kFace), ctx.get(kExpr), ctx.get(kPose), ctx.timestamp());
    if (window_) window_->show(canvas_);
    auto out = pool_.acquire();  // a recycled frame: its pixel buffer is reused once the pool is warm
    assign(*out, canvas_, PixelFormat::kBgr8);
    out->index = frames_++;
    out->capture_ns = f != nullptr ? f->capture_ns : 0;
    out->dropped_before = 0;
    ctx.emit(kOut, std::move(out));
    return Status::ok();
  }

  Status close() override {
    stop_drawer();
    window_.reset();
    return Status::ok();
  }

  ~Preview() override { stop_drawer(); }

 private:
  // An input set kept for the drawing thread (empty packets for the inputs it lacked).
  struct Set {
    Packet frames, rig, face, expr, pose;
    Timestamp t = 0;
  };

  // q or Esc in the window, or closing it, ends the run as Ctrl-C does (every output flushed), and without an error.
  void quit_on_window(ProcessContext& ctx) {
    for (int k = window_->key(); k >= 0; k = window_->key()) {
      if (quit_ || (k != 'q' && k != 'Q' && k != 27)) continue;
      quit_ = true;
      ctx.log().info(fmt::format("{} in the window: stopping the run", k == 27 ? "Esc" : "q"));
      ctx.request_stop();
    }
    if (!quit_ && window_->closed()) {
      quit_ = true;
      ctx.log().info("the window was closed: stopping the run");
      ctx.request_stop();
    }
  }

  void stop_drawer() {
    if (!drawer_.joinable()) return;
    {
      std::lock_guard lk(mu_);
      stop_ = true;
    }
    cv_.notify_one();
    drawer_.join();
  }

  // The drawing thread, at the idle priority: it takes a core only when the graph leaves one free.
  void drawer_loop() {
#if defined(__linux__)
    sched_param sp{};
    pthread_setschedparam(pthread_self(), SCHED_IDLE, &sp);
#endif
    std::unique_lock lk(mu_);
    for (;;) {
      cv_.wait(lk, [&] { return stop_ || waiting_.has_value(); });
      if (stop_) return;
      Set set = std::move(*waiting_);
      waiting_.reset();
      lk.unlock();
      draw(set.frames.get_if<VideoFrame>(), set.rig.get_if<RigFrame>(), set.face.get_if<FaceObservation>(),
           set.expr.get_if<ExpressionEstimate>(), set.pose.get_if<HeadPose>(), set.t);
      if (window_) window_->show(canvas_);
      set = Set{};  // the packets go back to their pools before the wait
      lk.lock();
    }
  }

  // The composite into canvas_. Layout: [input | face | panel], each h_ tall.
  void draw(const VideoFrame* f, const RigFrame* r, const FaceObservation* o, const ExpressionEstimate* e, const HeadPose* p, Timestamp t) {
    if (r != nullptr && r->names) channels_.bind(*r);
    int in_w = 0;
    double scale = 1;
    if (f != nullptr && f->height > 0) {
      scale = static_cast<double>(h_) / f->height;
      in_w = static_cast<int>(std::lround(f->width * scale)) & ~1;
    }
    const int panel_w = h_ & ~1;
    canvas_.create(h_, in_w + h_ + panel_w, CV_8UC3);
    canvas_.setTo(cv::Scalar(30, 30, 30));
    if (in_w > 0) {
      cv::Mat src = as_mat(*f);
      if (f->format == PixelFormat::kGray8) cv::cvtColor(src, gray_, cv::COLOR_GRAY2BGR), src = gray_;
      if (f->format == PixelFormat::kRgb8) cv::cvtColor(src, gray_, cv::COLOR_RGB2BGR), src = gray_;
      cv::Mat roi = canvas_(cv::Rect(0, 0, in_w, h_));
      cv::resize(src, roi, roi.size(), 0, 0, cv::INTER_AREA);
      if (o != nullptr && o->success) {
        for (int i = 0; i < kLandmarks; ++i) {
          const float x = o->landmarks[static_cast<std::size_t>(2 * i)], y = o->landmarks[static_cast<std::size_t>(2 * i + 1)];
          if (std::isfinite(x) && std::isfinite(y))
            cv::circle(roi, cv::Point(static_cast<int>(x * scale), static_cast<int>(y * scale)), std::max(1, h_ / 240), cv::Scalar(80, 255, 80), cv::FILLED, cv::LINE_AA);
        }
        // The pupils (none for a closed eye): a cyan ring.
        for (int e = 0; e < 2; ++e) {
          const float x = o->pupils[static_cast<std::size_t>(2 * e)], y = o->pupils[static_cast<std::size_t>(2 * e + 1)];
          if (std::isfinite(x) && std::isfinite(y))
            cv::circle(roi, cv::Point(static_cast<int>(x * scale), static_cast<int>(y * scale)), std::max(2, h_ / 120), cv::Scalar(255, 255, 0), 1, cv::LINE_AA);
        }
      } else if (o != nullptr) {
        cv::putText(roi, "no face", cv::Point(10, h_ - 12), cv::FONT_HERSHEY_SIMPLEX, h_ / 720.0, cv::Scalar(80, 80, 255), 1, cv::LINE_AA);
      }
    }
    cv::Mat face = canvas_(cv::Rect(in_w, 0, h_, h_));
    draw_face(face, channels_, p);
    if (r != nullptr && !r->valid) cv::putText(face, "no face: holding", cv::Point(8, h_ - 10), cv::FONT_HERSHEY_SIMPLEX, h_ / 900.0, cv::Scalar(200, 200, 200), 1, cv::LINE_AA);
    draw_panel(canvas_(cv::Rect(in_w + h_, 0, panel_w, h_)), r, e, p, t);
  }

  void draw_panel(cv::Mat panel, const RigFrame* r, const ExpressionEstimate* e, const HeadPose* p, Timestamp t) {
    const double fs = h_ / 900.0;
    const int line = std::max(10, h_ / 28), x0 = 6, bar_x = panel.cols / 2, bar_w = panel.cols - bar_x - 8;
    int y = line;
    auto text = [&](const std::string& s, int yy, cv::Scalar col = cv::Scalar(220, 220, 220)) {
      cv::putText(panel, s, cv::Point(x0, yy), cv::FONT_HERSHEY_SIMPLEX, fs, col, 1, cv::LINE_AA);
    };
    auto bar = [&](double v, int yy, cv::Scalar col) {
      cv::rectangle(panel, cv::Rect(bar_x, yy - line * 2 / 3, bar_w, line * 2 / 3), cv::Scalar(70, 70, 70), cv::FILLED);
      cv::rectangle(panel, cv::Rect(bar_x, yy - line * 2 / 3, static_cast<int>(bar_w * std::clamp(v, 0.0, 1.0)), line * 2 / 3), col, cv::FILLED);
    };
    text(fmt::format("t = {:.2f} s", ts::to_seconds(t)), y);
    y += line + line / 2;
    if (e != nullptr && e->valid && e->names) {
      text("expression", y, cv::Scalar(160, 200, 255));
      y += line;
      for (std::size_t i = 0; i < e->alpha.size() && i < e->names->size(); ++i, y += line) {
        text((*e->names)[i], y);
        bar(e->alpha[i], y, expression_colour(i));
      }
      y += line / 2;
    }
    if (r != nullptr && r->names) {
      text("channels", y, cv::Scalar(160, 200, 255));
      y += line;
      order_.resize(std::min(r->values.size(), r->names->size()));
      for (std::size_t i = 0; i < order_.size(); ++i) order_[i] = i;
      auto val = [&](std::size_t i) { return std::isfinite(r->values[i]) ? r->values[i] : 0.0f; };
      const std::size_t top = std::min<std::size_t>(order_.size(), 8);
      std::partial_sort(order_.begin(), order_.begin() + static_cast<long>(top), order_.end(), [&](std::size_t a, std::size_t b) { return val(a) > val(b); });
      for (std::size_t k = 0; k < top && y < h_ - 3 * line; ++k, y += line) {
        text((*r->names)[order_[k]], y);
        bar(val(order_[k]), y, cv::Scalar(120, 200, 120));
      }
      y += line / 2;
    }
    if (p != nullptr && p->valid) {
      text(fmt::format("pitch {:+.1f}  yaw {:+.1f}", p->pitch_deg, p->yaw_deg), std::min(y, h_ - line - 4), cv::Scalar(200, 200, 160));
      text(fmt::format("roll {:+.1f} deg", p->roll_deg), std::min(y + line, h_ - 4), cv::Scalar(200, 200, 160));
    }
  }

  std::string id_;
  int h_ = 360;
  std::unique_ptr<output::Window> window_;
  bool has_frames_ = false;
  Channels channels_;
  cv::Mat canvas_, gray_;
  std::vector<std::size_t> order_;
  PacketPool<VideoFrame> pool_;
  std::int64_t frames_ = 0;
  bool quit_ = false;  // q or Esc was pressed, or the window closed: the run is stopping
  // Live with nothing downstream: the drawing thread and the set it draws next.
  std::thread drawer_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::optional<Set> waiting_;
  bool stop_ = false;
};

}  // namespace

MOODFLOW_REGISTER_NODE(preview, Preview);

}  // namespace moodflow
