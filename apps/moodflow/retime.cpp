// `moodflow retime SOURCE NEW -o map.csv`: the time map that plays a take (SOURCE: its audio, or a video with an
// audio track) on the timing of the same text spoken again (NEW), paper §6; retime/model/retime.hpp has the method.
// Prints the alignment cost and how much the timing changes; warns when the cost says the texts differ.
// Exit: 0 ok, 1 the recordings cannot be read or aligned, 2 a missing file.
#include <fmt/format.h>

#include "commands.hpp"
#include "retime/model/recordings.hpp"

namespace moodflow::app {

int cmd_retime(const RetimeArgs& a) {
  if (!inputs_exist("retime", {{"the take", a.source}, {"the new speech", a.target}})) return 2;
  auto r = retime::align_recordings(a.source, a.target, {.band = a.band});
  if (!r) {
    fmt::print(stderr, "moodflow retime: {}\n", r.status().message());
    return 1;
  }
  if (Status s = retime::write_map_csv(r->map, a.out); !s.is_ok()) {
    fmt::print(stderr, "moodflow retime: {}\n", s.message());
    return 1;
  }
  fmt::print("{}: {:.2f} s of new speech on {:.2f} s of take ({} rows, 10 ms)\n", a.out, r->map.new_duration_s(),
             r->map.source_end_s - r->map.source_start_s, r->map.source_s.size());
  fmt::print("speech: take {:.2f}..{:.2f} s, new {:.2f}..{:.2f} s\n", r->source_speech_s[0], r->source_speech_s[1], r->new_speech_s[0],
             r->new_speech_s[1]);
  fmt::print("alignment cost {:.3f} (above {:.2f}: not the same text)\n", r->cost, retime::kDifferentTextCost);
  fmt::print("timing change: {:.0f} ms mean from a linear stretch; the take's local rate {:.2f}..{:.2f} (5th..95th percentile); longest hold {:.2f} s\n",
             r->linear_deviation_ms, r->rate_p5, r->rate_p95, r->longest_hold_s);
  if (std::string w = retime::different_text_warning(r->cost); !w.empty()) fmt::print(stderr, "moodflow retime: warning: {}\n", w);
  return 0;
}

}  // namespace moodflow::app
