// WavWriter (see audio_reader.hpp), on libsndfile. flush() rewrites the header (SFC_UPDATE_HEADER_NOW)
// so the file is valid up to the last block written even if the process then dies.
#include <fmt/format.h>
#include <sndfile.h>

#include "audio_reader.hpp"

namespace moodflow::media {

WavWriter::~WavWriter() { (void)close(); }

Result<std::unique_ptr<WavWriter>> WavWriter::open(const std::string& path, int rate, int channels, bool float32) {
  SF_INFO info{};
  info.samplerate = rate;
  info.channels = channels;
  // Plain WAVE_FORMAT_IEEE_FLOAT / PCM headers (what ffmpeg and most tools expect; sox 14.4 warns about a
  // missing fmt extension on any float WAV, extensible or not, and reads it correctly).
  info.format = SF_FORMAT_WAV | (float32 ? SF_FORMAT_FLOAT : SF_FORMAT_PCM_16);
  SNDFILE* f = sf_open(path.c_str(), SFM_WRITE, &info);
  if (f == nullptr) return io_error(fmt::format("{}: cannot write: {}", path, sf_strerror(nullptr)));
  std::unique_ptr<WavWriter> w(new WavWriter());
  w->file_ = f;
  w->path_ = path;
  w->channels_ = channels;
  sf_command(f, SFC_SET_CLIPPING, nullptr, SF_TRUE);
  return w;
}

Status WavWriter::write(const float* samples, std::int64_t frames) {
  auto* f = static_cast<SNDFILE*>(file_);
  if (f == nullptr) return internal_error(fmt::format("{}: write after close", path_));
  if (sf_writef_float(f, samples, frames) != frames) {
    return io_error(fmt::format("{}: write failed: {}", path_, sf_strerror(f)));
  }
  written_ += frames;
  return Status::ok();
}

Status WavWriter::flush() {
  auto* f = static_cast<SNDFILE*>(file_);
  if (f == nullptr) return Status::ok();
  sf_write_sync(f);
  sf_command(f, SFC_UPDATE_HEADER_NOW, nullptr, 0);
  if (sf_error(f) != SF_ERR_NO_ERROR) return io_error(fmt::format("{}: {}", path_, sf_strerror(f)));
  return Status::ok();
}

Status WavWriter::close() {
  auto* f = static_cast<SNDFILE*>(file_);
  if (f == nullptr) return Status::ok();
  file_ = nullptr;
  const int err = sf_close(f);
  return err == 0 ? Status::ok() : io_error(fmt::format("{}: closing failed: {}", path_, sf_error_number(err)));
}

}  // namespace moodflow::media
