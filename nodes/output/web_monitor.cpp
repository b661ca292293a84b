// web_monitor: a live page in the browser (HTTP + WebSocket, output/model/web_server.hpp) showing the avatar (the
// `rig` character, or the reference head) driven by the rig channels and the head pose, α per expression, the
// strongest channels, and the run's per-node statistics as --stats prints them (calls, compute and queue p50/p99,
// drops, end-to-end latency), refreshed twice a second. The URL, with its token, is printed at open.
// The graph runs the same whether or not anyone watches: process() only copies the frame's values under a lock
// (no allocation in steady state); the server's own thread turns the newest of them into a message every 20 ms,
// only while a page is connected, and a page still reading an earlier message gets only the newest one (the
// skipped ones are counted: `dropped` in the page and in the summary at close).
#include <fmt/format.h>

#include <cmath>
#include <mutex>
#include <nlohmann/json.hpp>

#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/stats.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "output/model/gltf_animation.hpp"
#include "output/model/web_server.hpp"
#include "output/model/web_site.hpp"

namespace moodflow {
namespace {

// The page's character as a .glb in memory: `rig` (or the reference head) through the glTF encoder with one frame,
// so the page finds the morph targets and head node exactly as gltf_export's files have them.
Result<std::pair<web::Asset, std::string>> character_glb(const std::string& rig) {
  output::AnimationTrack track;
  track.channels = output::reference_head_targets();
  track.times = {0.0f};
  track.weights.assign(track.channels.size(), 0.0f);
  track.rotations = {{0.0f, 0.0f, 0.0f, 1.0f}};
  auto enc = output::encode_gltf_animation(track, rig, true, "rest", rig.empty() ? "the monitor's character" : rig);
  if (!enc) return enc.status();
  return std::pair{web::Asset{"model/gltf-binary", std::make_shared<const std::string>(std::move(enc->bytes))}, enc->summary.head_node};
}

class WebMonitor final : public Node {
 public:
  static constexpr std::string_view kDoc = "A live page in the browser: the avatar, α, the strongest channels and the per-node statistics (HTTP + WebSocket).";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's channels (the avatar's morph targets)", PortFlags::kOptional};
  static constexpr In<HeadPose> kPose{"pose", "head pose (face_tracker or head_motion)", PortFlags::kOptional};
  static constexpr In<ExpressionEstimate> kExpr{"expression", "bilinear_factor's estimate (α per expression)", PortFlags::kOptional};
  static constexpr Param<std::int64_t> kPort{"port", 8710, Range{0, 65535}, "TCP port (0: a free one); the URL is printed at open"};
  static constexpr Param<std::string> kBind{"bind", "127.0.0.1", "address to listen on (anything but the loopback is said at open)"};
  static constexpr Param<std::string> kCharacter{"rig", "", "the character shown (.glb/.gltf/.vrm); \"\" or \"arkit\": the reference head"};
  static constexpr Param<std::string> kToken{"token", "", "the URL's token (16+ letters, digits, - or _); \"\": this user's, kept across runs"};
  MOODFLOW_NODE_SPEC(kRig, kPose, kExpr, kPort, kBind, kCharacter, kToken);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    if (!ctx.connected(kRig) && !ctx.connected(kPose) && !ctx.connected(kExpr))
      return invalid_argument("web_monitor needs 'channels', 'pose' or 'expression' connected");
    auto site = web::page_site(web::Page::kMonitor);
    if (!site) return site.status();
    std::string rig = ctx.param(kCharacter);
    if (rig == "arkit") rig.clear();
    auto model = character_glb(rig);
    if (!model) return model.status();
    site->assets.emplace("/model.glb", std::move(model->first));
    head_node_ = model->second;
    live_ = ctx.live_stats();
    run_ = web::random_token().substr(0, 8);
    id_ = ctx.node_id();
    web::Options o;
    o.bind = ctx.param(kBind);
    o.port = static_cast<int>(ctx.param(kPort));
    o.token = ctx.param(kToken);
    if (!o.token.empty() && !web::valid_token(o.token))
      return invalid_argument("web_monitor: token must be 16 or more letters, digits, '-' or '_'");
    if (o.token.empty()) {
      o.token = web::user_token();  // kept across runs, so that an open page follows the next one
      if (o.token.empty()) log_.warn("cannot keep a token under ~/.local/state/moodflow: this run's URL has its own");
    }
    o.on_tick = [this](const web::Counters& c) { return tick(c); };
    o.greeting = [this] { return greeting(); };
    auto server = web::Server::start(*site, o);
    if (!server && o.port != 0) {
      // Another program (or another graph's monitor) has the port: the graph still runs, on a free one.
      log_.warn(fmt::format("{}; using a free port instead", server.status().message()));
      o.port = 0;
      server = web::Server::start(std::move(*site), std::move(o));
    }
    if (!server) return server.status();
    server_ = std::move(*server);
    if (!web::is_loopback(ctx.param(kBind)))
      log_.warn(fmt::format("listening on {} port {}, not only on this machine: whoever reaches it with the token sees the monitor", ctx.param(kBind), server_->port()));
    log_.info(fmt::format("live monitor: {}", server_->url()));
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const RigFrame* r = ctx.get(kRig);
    const HeadPose* p = ctx.get(kPose);
    const ExpressionEstimate* e = ctx.get(kExpr);
    const std::int64_t entry = ctx.entry_ns();
    std::lock_guard lk(mu_);
    state_.seq++;
    state_.t = ts::to_seconds(ctx.timestamp());
    state_.latency_ns = entry != 0 ? monotonic_now_ns() - entry : -1;
    if (r != nullptr) {
      state_.channels_valid = r->valid;
      state_.frame = r->frame_index;
      if (r->names && r->names != state_.names) state_.names = r->names;  // shared by every packet: rarely new
      state_.values.assign(r->values.begin(), r->values.end());
    }
    if (p != nullptr) state_.pose = *p;
    if (e != nullptr) {
      state_.expression_valid = e->valid;
      if (e->names && e->names != state_.expressions) state_.expressions = e->names;
      state_.alpha.assign(e->alpha.begin(), e->alpha.end());
    }
    return Status::ok();
  }

  Status close() override {
    if (server_) {
      const web::Counters c = server_->counters();
      server_.reset();
      log_.info(fmt::format("live monitor: {} page connection(s), {} messages sent, {} skipped for slow pages, {} requests refused",
                            c.connections, c.sent, c.dropped, c.refused));
    }
    return Status::ok();
  }

 private:
  struct State {
    std::uint64_t seq = 0;
    double t = 0;
    std::int64_t latency_ns = -1, frame = 0;
    bool channels_valid = false, expression_valid = false;
    std::shared_ptr<const std::vector<std::string>> names, expressions;
    std::vector<float> values, alpha;
    HeadPose pose;
  };

  static nlohmann::json finite(const std::vector<float>& v) {
    auto a = nlohmann::json::array();
    for (float x : v) a.push_back(std::isfinite(x) ? nlohmann::json(std::round(x * 1e5) / 1e5) : nlohmann::json(nullptr));
    return a;
  }

  std::shared_ptr<const std::string> greeting() const {
    nlohmann::json j{{"type", "hello"}, {"run", run_}, {"node", id_}, {"head_node", head_node_}, {"model", "/model.glb"}};
    return std::make_shared<const std::string>(dump(j));
  }

  // Channel and expression names that are not UTF-8 are written with U+FFFD, not an exception.
  static std::string dump(const nlohmann::json& j) { return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace); }

  // On the server's thread: the newest frame and, twice a second, the statistics, as messages (streams 0 and 1).
  std::vector<std::shared_ptr<const std::string>> tick(const web::Counters& c) {
    std::vector<std::shared_ptr<const std::string>> out(2);
    if (c.clients == 0) return out;
    State& s = snap_;  // copied into the same vectors every time: no allocation under the lock in steady state
    bool fresh = false;
    {
      std::lock_guard lk(mu_);
      if (state_.seq != sent_seq_) {
        s = state_;
        sent_seq_ = state_.seq;
        fresh = true;
      }
    }
    if (fresh) {
      nlohmann::json j{{"type", "state"}, {"run", run_}, {"seq", s.seq}, {"t", s.t}, {"frame", s.frame},
                       {"latency_ms", s.latency_ns >= 0 ? nlohmann::json(static_cast<double>(s.latency_ns) / 1e6) : nlohmann::json(nullptr)}};
      if (s.names) j["channels"] = {{"valid", s.channels_valid}, {"names", *s.names}, {"values", finite(s.values)}};
      if (s.pose.valid) {
        const auto q = output::head_rotation(s.pose.pitch_deg, s.pose.yaw_deg, s.pose.roll_deg);
        j["head"] = {{"pitch", s.pose.pitch_deg}, {"yaw", s.pose.yaw_deg}, {"roll", s.pose.roll_deg}, {"q", {q[0], q[1], q[2], q[3]}}};
      }
      if (s.expressions) j["expression"] = {{"valid", s.expression_valid}, {"names", *s.expressions}, {"alpha", finite(s.alpha)}};
      out[0] = std::make_shared<const std::string>(dump(j));
    }
    // The statistics whenever the runtime has refreshed them (twice a second).
    if (live_ && live_->version() != stats_version_) {
      stats_version_ = live_->version();
      out[1] = stats_message(c);
    }
    return out;
  }

  std::shared_ptr<const std::string> stats_message(const web::Counters& c) const {
    nlohmann::json j{{"type", "stats"},
                     {"run", run_},
                     {"monitor", {{"clients", c.clients}, {"sent", c.sent}, {"dropped", c.dropped}, {"refused", c.refused}}}};
    auto nodes = nlohmann::json::array();
    std::uint64_t dropped = 0;
    if (live_) {
      for (const auto& r : live_->rows()) {
        const NodeFigures& f = r.figures;
        dropped += f.dropped;
        nlohmann::json n{{"id", r.id}, {"type", r.type}, {"calls", f.calls}, {"emitted", f.emitted}, {"dropped", f.dropped},
                         {"compute_us", {f.compute_p50_ns / 1e3, f.compute_p99_ns / 1e3}}, {"wait_us", {f.wait_p50_ns / 1e3, f.wait_p99_ns / 1e3}},
                         {"max_queue", f.max_queue_depth}};
        if (r.is_sink) n["latency_ms"] = {f.latency_p50_ns / 1e6, f.latency_p99_ns / 1e6};
        nodes.push_back(std::move(n));
      }
      j["version"] = live_->version();
    }
    j["nodes"] = std::move(nodes);
    j["dropped"] = dropped;
    return std::make_shared<const std::string>(dump(j));
  }

  NodeLog log_;
  std::string id_, run_, head_node_;
  std::shared_ptr<const LiveStats> live_;
  mutable std::mutex mu_;
  State state_;
  State snap_;                  // the server thread's copy of state_
  std::uint64_t sent_seq_ = 0;  // the server thread's
  std::uint64_t stats_version_ = 0;  // the server thread's: the LiveStats version last sent
  std::unique_ptr<web::Server> server_;  // last: destroyed (its thread joined) before what tick() reads
};

}  // namespace

MOODFLOW_REGISTER_NODE(web_monitor, WebMonitor);

}  // namespace moodflow
