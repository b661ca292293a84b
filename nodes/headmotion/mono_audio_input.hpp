// One speech stream into a mono analyser, as pitch_tracker and keyword_spotter take it: the first block fixes the
// sample rate and the stream's origin (the time of sample 0); a later block at another rate, or whose first sample
// does not follow the last (backwards, or more than 60 s ahead), is an error naming the node and the time; samples
// lost on the way (a device's input overflow) come back as silence, so the analysis stays on the stream's clock; the
// channels are mixed to their mean, and a non-finite sample is an error naming its time. Reuses its buffers: no
// allocation in steady state.
#pragma once

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "moodflow/packet.hpp"
#include "moodflow/status.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {

class MonoAudioInput {
 public:
  // Takes block `a` stamped `t`: `gap` gets the silence that stands for samples lost before it (usually empty),
  // `mono` the block mixed down.
  Status take(const AudioBlock& a, Timestamp t, const std::string& node_id, std::vector<float>& gap, std::vector<float>& mono) {
    gap.clear();
    if (!started_) {
      // (A rate the analyser cannot take is its own error, when it is created from rate().)
      started_ = true;
      rate_ = a.sample_rate;
      origin_ = t - ts::from_seconds(rate_ > 0 ? static_cast<double>(a.first_sample) / rate_ : 0.0);
      next_sample_ = a.first_sample;
    } else if (a.sample_rate != rate_) {
      return invalid_argument(fmt::format("audio at {:.3f} s has sample rate {} Hz, the stream started at {} Hz", ts::to_seconds(t),
                                          a.sample_rate, rate_));
    }
    if (a.first_sample != next_sample_) {
      const std::int64_t lost = a.first_sample - next_sample_;
      if (lost < 0 || lost > 60 * static_cast<std::int64_t>(rate_)) {
        return invalid_argument(fmt::format("{}: audio at {:.3f} s starts at sample {}, the last block ended at {}: not one stream", node_id,
                                            ts::to_seconds(t), a.first_sample, next_sample_));
      }
      ++gaps_;
      gap.assign(static_cast<std::size_t>(lost), 0.0f);
    }
    const std::int64_t frames = a.frames();
    next_sample_ = a.first_sample + frames;
    mono.resize(static_cast<std::size_t>(frames));
    for (std::int64_t i = 0; i < frames; ++i) {
      float s = 0;
      for (int c = 0; c < a.channels; ++c) s += a.samples[static_cast<std::size_t>(i * a.channels + c)];
      if (!std::isfinite(s)) {
        return invalid_argument(fmt::format("{}: a non-finite audio sample (NaN or inf) at {:.3f} s", node_id,
                                            ts::to_seconds(t) + static_cast<double>(i) / std::max(1, rate_)));
      }
      mono[static_cast<std::size_t>(i)] = s / static_cast<float>(a.channels);
    }
    return Status::ok();
  }

  bool started() const noexcept { return started_; }
  int rate() const noexcept { return rate_; }
  Timestamp origin() const noexcept { return origin_; }
  int gaps() const noexcept { return gaps_; }  // blocks that followed lost samples so far

 private:
  bool started_ = false;
  int rate_ = 0;
  Timestamp origin_ = 0;
  std::int64_t next_sample_ = 0;
  int gaps_ = 0;
};

}  // namespace moodflow
