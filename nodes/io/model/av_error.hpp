// FFmpeg's text for an AVERROR code, for the messages of av_reader.cpp and av_mux.cpp (internal to moodflow_media:
// it includes libavutil).
#pragma once

#include <string>

extern "C" {
#include <libavutil/error.h>
}

namespace moodflow::media {

inline std::string av_error(int err) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(err, buf, sizeof(buf));
  return buf;
}

}  // namespace moodflow::media
