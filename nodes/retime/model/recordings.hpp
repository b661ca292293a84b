// Retiming two recordings given as files (any container FFmpeg reads, or a WAV/FLAC): their audio tracks decoded
// to 16 kHz mono, aligned (retime.hpp), and the map put into each file's own time base, where its video frames and
// audio blocks are stamped. What `moodflow retime`, `moodflow animate` and the retime node share.
#pragma once

#include <string>

#include "retime/model/retime.hpp"

namespace moodflow::retime {

// Errors name which recording could not be read ("the take's audio: ...", "the new speech: ...").
Result<Alignment> align_recordings(const std::string& take, const std::string& speech, const AlignOptions& options = {});

// The warning for an alignment cost above `threshold` (empty at or below it).
std::string different_text_warning(double cost, double threshold = kDifferentTextCost);

}  // namespace moodflow::retime
