// bench_peer_gst: GStreamer 1.x as moodflow's peer, N `identity` elements as passthrough stages.
// inline: fakesrc ! identity x N ! fakesink, no queues (one streaming thread); hop/burst: appsrc pushed
// from the main thread ! (queue ! identity) x N ! fakesink. A probe on the sink pad counts and times.

#include <gst/app/gstappsrc.h>
#include <gst/gst.h>

#include <stdexcept>
#include <string>

#include "peer_common.hpp"

namespace {

using peer::Mode;
using peer::Msg;

// What the probe on the sink pad sees. It runs on the last streaming thread only; the main thread
// reads it after EOS has come through the bus (whose lock orders the two).
struct SinkState {
  Mode mode = Mode::inline_;
  std::int64_t expected = 0;
  std::int64_t received = 0;
  std::int64_t last_ns = 0;              // burst: when the last packet arrived
  std::vector<std::int64_t> latency_ns;  // hop: now - stamp per packet
};

GstPadProbeReturn on_sink_buffer(GstPad*, GstPadProbeInfo* info, gpointer data) {
  auto& s = *static_cast<SinkState*>(data);
  switch (s.mode) {
    case Mode::inline_:
      ++s.received;
      break;
    case Mode::hop: {
      const std::int64_t now = peer::now_ns();
      std::int64_t stamp = 0;
      gst_buffer_extract(GST_PAD_PROBE_INFO_BUFFER(info), 0, &stamp, sizeof stamp);
      s.latency_ns.push_back(now - stamp);
      ++s.received;
      break;
    }
    case Mode::burst:
      if (++s.received == s.expected) s.last_ns = peer::now_ns();
      break;
  }
  return GST_PAD_PROBE_OK;
}

std::string pipeline_description(const peer::Options& o) {
  std::string d;
  if (o.mode == Mode::inline_) {
    d = "fakesrc name=src num-buffers=" + std::to_string(o.packets) +
        " sizetype=fixed sizemax=" + std::to_string(sizeof(Msg)) + " filltype=nothing silent=true";
    for (std::int64_t i = 0; i < o.chain; ++i) d += " ! identity silent=true";
  } else {
    // appsrc's own limit is in buffers (max-bytes off); block=true gives back-pressure in burst.
    d = "appsrc name=src is-live=true format=time do-timestamp=false block=true max-bytes=0 max-buffers=" +
        std::to_string(peer::kInFlight);
    for (std::int64_t i = 0; i < o.chain; ++i) d += " ! queue ! identity silent=true";
  }
  return d + " ! fakesink name=sink sync=false silent=true";
}

// Blocks until EOS; throws on an error message from the pipeline.
void wait_for_eos(GstElement* pipeline) {
  GstBus* bus = gst_element_get_bus(pipeline);
  GstMessage* msg = gst_bus_timed_pop_filtered(bus, GST_CLOCK_TIME_NONE,
                                               static_cast<GstMessageType>(GST_MESSAGE_EOS | GST_MESSAGE_ERROR));
  gst_object_unref(bus);
  std::string error;
  if (GST_MESSAGE_TYPE(msg) == GST_MESSAGE_ERROR) {
    GError* err = nullptr;
    gst_message_parse_error(msg, &err, nullptr);
    error = err->message;
    g_error_free(err);
  }
  gst_message_unref(msg);
  if (!error.empty()) throw std::runtime_error("pipeline error: " + error);
}

void set_state(GstElement* pipeline, GstState state) {
  if (gst_element_set_state(pipeline, state) == GST_STATE_CHANGE_FAILURE)
    throw std::runtime_error(std::string("cannot go to ") + gst_element_state_get_name(state));
}

// The source side of hop and burst. Each packet is a fresh 64-byte buffer from the default
// (system memory) allocator, gst_buffer_new_allocate, no GstBufferPool, the stamp in its first 8 bytes.
void push_packets(GstAppSrc* src, const peer::Options& o) {
  const double period_ns = 1e9 / o.rate_hz;
  const std::int64_t start = peer::now_ns() + 1'000'000;
  for (std::int64_t i = 0; i < o.packets; ++i) {
    GstBuffer* buf = gst_buffer_new_allocate(nullptr, sizeof(Msg), nullptr);
    Msg msg;
    if (o.mode == Mode::hop) {
      peer::sleep_until_ns(start + std::llround(static_cast<double>(i) * period_ns));
      msg.stamp_ns = peer::now_ns();
    } else {
      msg.stamp_ns = i;
    }
    gst_buffer_fill(buf, 0, &msg, sizeof msg);
    const GstFlowReturn ret = gst_app_src_push_buffer(src, buf);
    if (ret != GST_FLOW_OK) throw std::runtime_error(std::string("appsrc push: ") + gst_flow_get_name(ret));
  }
  gst_app_src_end_of_stream(src);
}

peer::Result run(const peer::Options& o) {
  GError* err = nullptr;
  GstElement* pipeline = gst_parse_launch(pipeline_description(o).c_str(), &err);
  if (err != nullptr) {
    const std::string what = err->message;
    g_error_free(err);
    if (pipeline != nullptr) gst_object_unref(pipeline);
    throw std::runtime_error("cannot build pipeline: " + what);
  }

  SinkState state;
  state.mode = o.mode;
  state.expected = o.packets;
  if (o.mode == Mode::hop) state.latency_ns.reserve(static_cast<std::size_t>(o.packets));
  GstElement* sink = gst_bin_get_by_name(GST_BIN(pipeline), "sink");
  GstPad* sink_pad = gst_element_get_static_pad(sink, "sink");
  gst_pad_add_probe(sink_pad, GST_PAD_PROBE_TYPE_BUFFER, on_sink_buffer, &state, nullptr);
  gst_object_unref(sink_pad);
  gst_object_unref(sink);

  peer::Result r;
  if (o.mode == Mode::inline_) {
    // Timed from the switch to PLAYING (from READY) to EOS on the bus, with nothing subtracted.
    set_state(pipeline, GST_STATE_READY);
    const std::int64_t t0 = peer::now_ns();
    set_state(pipeline, GST_STATE_PLAYING);
    wait_for_eos(pipeline);
    const std::int64_t t1 = peer::now_ns();
    r.per_hop_ns = static_cast<double>(t1 - t0) / static_cast<double>(o.packets * o.chain);
  } else {
    // appsrc is live, so PLAYING is reached at once (the sink completes its own state change on
    // the first buffer, which is why there is no gst_element_get_state() wait here).
    set_state(pipeline, GST_STATE_PLAYING);
    GstElement* src = gst_bin_get_by_name(GST_BIN(pipeline), "src");
    const std::int64_t t0 = peer::now_ns();
    push_packets(GST_APP_SRC(src), o);
    gst_object_unref(src);
    wait_for_eos(pipeline);
    if (o.mode == Mode::burst)
      r.throughput_pps = static_cast<double>(o.packets) / (static_cast<double>(state.last_ns - t0) / 1e9);
  }
  set_state(pipeline, GST_STATE_NULL);
  gst_object_unref(pipeline);

  if (state.received != o.packets) throw std::runtime_error("sink lost packets");
  if (o.mode == Mode::hop) {
    state.latency_ns.erase(state.latency_ns.begin(), state.latency_ns.begin() + peer::kWarmup);
    r = peer::latency_result(std::move(state.latency_ns), o.chain);
  }
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const peer::Options o = peer::parse_args(argc, argv);
  gst_init(nullptr, nullptr);
  try {
    peer::print_json("gstreamer", o, run(o));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_peer_gst: %s\n", e.what());
    return 1;
  }
  return 0;
}
