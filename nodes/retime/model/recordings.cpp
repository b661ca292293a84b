// Decode, align, shift (see recordings.hpp).
#include "retime/model/recordings.hpp"

#include <cstdio>

#include "io/model/av_reader.hpp"

namespace moodflow::retime {

Result<Alignment> align_recordings(const std::string& take, const std::string& speech, const AlignOptions& options) {
  constexpr int kRate = 16000;
  auto a = media::decode_audio_track(take, kRate);
  if (!a) return Status(a.status().code(), "the take's audio: " + a.status().message());
  auto b = media::decode_audio_track(speech, kRate);
  if (!b) return Status(b.status().code(), "the new speech: " + b.status().message());
  auto r = align_audio(a->samples, a->rate, b->samples, b->rate, options);
  if (!r) return r.status();
  r->map.shift(a->start_s, b->start_s);
  return r;
}

std::string different_text_warning(double cost, double threshold) {
  if (!(cost > threshold)) return "";
  char buf[160];
  std::snprintf(buf, sizeof buf, "alignment cost %.3f is above %.2f: the new speech is most likely not the take's text", cost,
                threshold);
  return buf;
}

}  // namespace moodflow::retime
