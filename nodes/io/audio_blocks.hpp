// Cutting a stream of samples into fixed-size AudioBlocks stamped by sample count: block k starts at
// sample k × block_frames, timestamp = start + first_sample / rate. Shared by the file sources.
// Single-threaded; reuses its buffer.
#pragma once

#include <cmath>
#include <vector>

#include "moodflow/node.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow::io {

class BlockChunker {
 public:
  void reset(int rate, int channels, std::int64_t block_frames, Timestamp start) {
    rate_ = rate;
    channels_ = channels;
    block_ = block_frames;
    start_ = start;
    next_first_ = 0;
    buf_.clear();
  }
  void append(const float* s, std::size_t n) { buf_.insert(buf_.end(), s, s + n); }
  // Emits every full block (and, with `flush`, the partial last one) on `port`.
  template <class Port>
  void emit(ProcessContext& ctx, const Port& port, PacketPool<AudioBlock>& pool, bool flush) {
    const std::size_t per = static_cast<std::size_t>(block_ * channels_);
    std::size_t off = 0;
    while (buf_.size() - off >= per || (flush && buf_.size() > off)) {
      const std::size_t n = std::min(per, buf_.size() - off);
      auto w = pool.acquire();
      w->sample_rate = rate_;
      w->channels = channels_;
      w->first_sample = next_first_;
      w->capture_ns = 0;
      w->overflows = 0;
      w->samples.assign(buf_.begin() + static_cast<long>(off), buf_.begin() + static_cast<long>(off + n));
      const Timestamp t = start_ + static_cast<Timestamp>(std::llround(static_cast<double>(next_first_) * 1e6 / rate_));
      ctx.emit_at(port, std::move(w), t);
      next_first_ += static_cast<std::int64_t>(n) / channels_;
      off += n;
    }
    buf_.erase(buf_.begin(), buf_.begin() + static_cast<long>(off));
  }
  std::int64_t samples_emitted() const noexcept { return next_first_; }

 private:
  int rate_ = 16000, channels_ = 1;
  std::int64_t block_ = 320;
  Timestamp start_ = 0;
  std::int64_t next_first_ = 0;
  std::vector<float> buf_;
};

}  // namespace moodflow::io
