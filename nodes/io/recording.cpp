// recording: replays a directory written by `recorder` — frames and audio blocks in the recorded order,
// with their recorded timestamps and capture times — so a live session runs again through any graph: as
// fast as possible in replay mode, at its original pace in paced or live mode. Checks that the timeline
// and the media files agree. Buffers are pooled.
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <sstream>

#include "io/model/audio_reader.hpp"
#include "io/model/av_reader.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class Recording final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Replays a recorder directory: frames and audio blocks in recorded order, at their recorded timestamps.";
  static constexpr Out<VideoFrame> kFrames{"frames", "the recorded frames"};
  static constexpr Out<AudioBlock> kAudio{"audio", "the recorded audio blocks"};
  static constexpr Param<Path> kDir{"dir", Required{}, "a directory written by `recorder`"};
  MOODFLOW_NODE_SPEC(kFrames, kAudio, kDir);

  Status open(OpenContext& ctx) override {
    dir_ = ctx.param(kDir);
    const std::string tl = dir_ + "/timeline.csv";
    std::ifstream f(tl);
    if (!f) return not_found(fmt::format("{}: no such file (is {} a recording?)", tl, dir_));
    std::string line;
    int lineno = 0;
    bool header = false;
    long long last_video = -1, last_audio = -1, audio_total = 0;
    while (std::getline(f, line)) {
      ++lineno;
      if (line.empty() || line[0] == '#') continue;
      if (!header) {
        if (line != "stream,index,timestamp_us,capture_ns,frames") {
          return data_loss(fmt::format("{}:{}: unexpected header '{}'", tl, lineno, line));
        }
        header = true;
        continue;
      }
      Row r;
      std::string stream;
      std::stringstream ss(line);
      char c1 = 0, c2 = 0, c3 = 0, c4 = 0;
      std::getline(ss, stream, ',');
      ss >> r.index >> c1 >> r.ts >> c2 >> r.capture >> c3 >> r.frames;
      (void)c4;
      if (ss.fail() || c1 != ',' || c2 != ',' || c3 != ',' || (stream != "video" && stream != "audio")) {
        return data_loss(fmt::format("{}:{}: malformed row '{}'", tl, lineno, line));
      }
      r.video = stream == "video";
      // Each stream's timestamps increase; a video row is one frame, an audio row a block of at most 2^24 samples.
      long long& last = r.video ? last_video : last_audio;
      if (r.index < 0 || r.ts < 0 || r.ts > (1LL << 55) || r.ts <= last) {
        return data_loss(fmt::format("{}:{}: {} row with index {} at {} µs: the stream's timestamps must increase from 0", tl, lineno, stream,
                                     r.index, r.ts));
      }
      if (r.video ? r.frames != 1 : (r.frames < 1 || r.frames > (1LL << 24))) {
        return data_loss(fmt::format("{}:{}: {} row with {} frames (video rows have 1, audio rows 1 to 2^24)", tl, lineno, stream, r.frames));
      }
      last = r.ts;
      if (!r.video) audio_total += r.frames;
      rows_.push_back(r);
    }
    bool any_video = false, any_audio = false;
    for (const auto& r : rows_) (r.video ? any_video : any_audio) = true;
    if (any_video) {
      std::string path = dir_ + "/video.mkv";
      if (!std::filesystem::exists(path)) path = dir_ + "/video.avi";
      media::AvOptions o;
      o.audio = false;
      auto v = media::AvReader::open(path, o);
      if (!v) return v.status();
      video_ = std::move(*v);
    }
    if (any_audio) {
      auto a = media::AudioReader::open(dir_ + "/audio.wav");
      if (!a) return a.status();
      audio_ = std::move(*a);
      if (audio_total > audio_->frames()) {
        return data_loss(fmt::format("{}: lists {} audio samples, audio.wav holds {}", tl, audio_total, audio_->frames()));
      }
    }
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (next_ >= rows_.size()) return Status::end_of_stream();
    const Row& r = rows_[next_++];
    if (r.video) {
      auto w = frame_pool_.acquire();
      Timestamp ignored = 0, ats = 0;
      std::int64_t first = 0;
      auto k = video_->next(*w, ignored, scratch_, first, ats);
      if (!k) return k.status();
      if (*k != media::AvReader::Kind::kVideo) {
        return data_loss(fmt::format("{}: the timeline lists more frames than the video holds (frame {})", dir_, r.index));
      }
      w->index = r.index;
      w->capture_ns = r.capture;
      w->dropped_before = 0;
      ctx.emit_at(kFrames, std::move(w), r.ts);
      return Status::ok();
    }
    auto b = audio_pool_.acquire();
    b->sample_rate = audio_->sample_rate();
    b->channels = audio_->channels();
    b->first_sample = audio_pos_;
    b->capture_ns = r.capture;
    b->overflows = 0;
    b->samples.resize(static_cast<std::size_t>(r.frames * audio_->channels()));
    auto n = audio_->read(b->samples.data(), r.frames);
    if (!n) return n.status();
    if (*n != r.frames) {
      return data_loss(fmt::format("{}: audio.wav ends before the timeline does (block {})", dir_, r.index));
    }
    audio_pos_ += r.frames;
    ctx.emit_at(kAudio, std::move(b), r.ts);
    return Status::ok();
  }

 private:
  struct Row {
    bool video = false;
    long long index = 0, ts = 0, capture = 0, frames = 0;
  };
  std::string dir_;
  std::vector<Row> rows_;
  std::size_t next_ = 0;
  std::unique_ptr<media::AvReader> video_;
  std::unique_ptr<media::AudioReader> audio_;
  std::int64_t audio_pos_ = 0;
  std::vector<float> scratch_;
  PacketPool<VideoFrame> frame_pool_;
  PacketPool<AudioBlock> audio_pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(recording, Recording);

}  // namespace moodflow
