// Resampler (see audio_reader.hpp), on libsamplerate's streaming API.
#include <fmt/format.h>
#include <samplerate.h>

#include "audio_reader.hpp"

namespace moodflow::media {

Resampler::~Resampler() {
  if (state_) src_delete(static_cast<SRC_STATE*>(state_));
}

Result<std::unique_ptr<Resampler>> Resampler::create(int in_rate, int out_rate, int channels, int quality) {
  if (in_rate <= 0 || out_rate <= 0 || channels <= 0) return invalid_argument("resampler: rates and channels must be positive");
  int err = 0;
  SRC_STATE* s = src_new(quality, channels, &err);
  if (s == nullptr) return internal_error(fmt::format("libsamplerate: {}", src_strerror(err)));
  std::unique_ptr<Resampler> r(new Resampler());
  r->state_ = s;
  r->channels_ = channels;
  r->ratio_ = static_cast<double>(out_rate) / in_rate;
  return r;
}

Status Resampler::process(const float* in, std::int64_t frames, bool end, std::vector<float>& out) {
  auto* s = static_cast<SRC_STATE*>(state_);
  std::int64_t done = 0;
  for (;;) {
    const auto room = static_cast<long>(static_cast<double>(frames - done) * ratio_) + 256;
    scratch_.resize(static_cast<std::size_t>(room) * static_cast<std::size_t>(channels_));
    SRC_DATA d{};
    d.data_in = in + done * channels_;
    d.input_frames = static_cast<long>(frames - done);
    d.data_out = scratch_.data();
    d.output_frames = room;
    d.src_ratio = ratio_;
    d.end_of_input = end ? 1 : 0;
    const int err = src_process(s, &d);
    if (err) return internal_error(fmt::format("libsamplerate: {}", src_strerror(err)));
    out.insert(out.end(), scratch_.begin(), scratch_.begin() + d.output_frames_gen * channels_);
    done += d.input_frames_used;
    if (done >= frames && (!end || d.output_frames_gen == 0)) break;
  }
  return Status::ok();
}

}  // namespace moodflow::media
