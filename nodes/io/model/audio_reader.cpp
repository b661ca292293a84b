// AudioReader and mix_to_mono (see audio_reader.hpp), on libsndfile.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <sndfile.h>

#include <filesystem>

#include "audio_reader.hpp"

namespace moodflow::media {

AudioReader::~AudioReader() {
  if (file_) sf_close(static_cast<SNDFILE*>(file_));
}

Result<std::unique_ptr<AudioReader>> AudioReader::open(const std::string& path) {
  if (!std::filesystem::exists(path)) return not_found(fmt::format("{}: no such file", path));
  SF_INFO info{};
  SNDFILE* f = sf_open(path.c_str(), SFM_READ, &info);
  if (f == nullptr) {
    return invalid_argument(fmt::format("{}: not an audio file libsndfile can read: {}", path, sf_strerror(nullptr)));
  }
  std::unique_ptr<AudioReader> r(new AudioReader());
  r->file_ = f;
  r->path_ = path;
  r->rate_ = info.samplerate;
  r->channels_ = info.channels;
  r->frames_ = info.frames;
  SF_FORMAT_INFO fi{};
  fi.format = info.format & SF_FORMAT_TYPEMASK;
  if (sf_command(nullptr, SFC_GET_FORMAT_INFO, &fi, sizeof(fi)) == 0 && fi.name) r->format_ = fi.name;
  if (r->rate_ <= 0 || r->channels_ <= 0) return data_loss(fmt::format("{}: invalid sample rate or channel count", path));
  // libsndfile clamps the sample count to what the file holds and notes the header's own in its log, as
  // "data : DECLARED (should be PRESENT)" (what sndfile-info prints). A streamed WAV's unknown size (0 or
  // 0xFFFFFFFF) and a header that declares less than is there (a writer stopped before its last update) are not cuts.
  std::string log(8192, '\0');
  sf_command(f, SFC_GET_LOG_INFO, log.data(), static_cast<int>(log.size()));
  for (std::size_t at = log.find("data : "); at != std::string::npos; at = log.find("data : ", at + 1)) {
    long long declared = 0, present = 0;
    if (std::sscanf(log.c_str() + at, "data : %lld (should be %lld)", &declared, &present) == 2 && declared > present && present >= 0 &&
        declared != 0xFFFFFFFFLL && declared != 0) {
      r->truncation_ = fmt::format("{}: the header declares {} bytes of audio, the file holds {}: it may be truncated", path, declared, present);
    }
  }
  return r;
}

Result<std::int64_t> AudioReader::read(float* out, std::int64_t n) {
  auto* f = static_cast<SNDFILE*>(file_);
  const sf_count_t got = sf_readf_float(f, out, n);
  if (got < 0 || (got < n && sf_error(f) != SF_ERR_NO_ERROR)) {
    return data_loss(fmt::format("{}: read error at t={:.3f} s: {}", path_, static_cast<double>(pos_) / rate_,
                                 sf_strerror(f)));
  }
  // A float file can hold NaN or inf; nothing downstream can use it (the pitch tracker's autocorrelation would
  // spread it over a whole window): an error naming the file and the time.
  for (sf_count_t i = 0; i < got * channels_; ++i) {
    if (!std::isfinite(out[i])) {
      return data_loss(fmt::format("{}: a non-finite sample (NaN or inf) at t={:.3f} s", path_, static_cast<double>(pos_ + i / channels_) / rate_));
    }
  }
  pos_ += got;
  return static_cast<std::int64_t>(got);
}

Status AudioReader::seek(std::int64_t frame) {
  if (sf_seek(static_cast<SNDFILE*>(file_), frame, SEEK_SET) < 0) {
    return io_error(fmt::format("{}: cannot seek to sample {}", path_, frame));
  }
  pos_ = frame;
  return Status::ok();
}

void mix_to_mono(std::vector<float>& s, int channels) {
  if (channels <= 1) return;
  const std::size_t frames = s.size() / static_cast<std::size_t>(channels);
  for (std::size_t i = 0; i < frames; ++i) {
    float acc = 0;
    for (int c = 0; c < channels; ++c) acc += s[i * static_cast<std::size_t>(channels) + static_cast<std::size_t>(c)];
    s[i] = acc / static_cast<float>(channels);
  }
  s.resize(frames);
}

}  // namespace moodflow::media
