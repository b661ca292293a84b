// Is the tracked face the performer's? The performer model explains the performer's own face, in any expression,
// with a small texture residual (normalised gray RMS after projection onto the texture basis, Eq. 2); another
// person's face, or a bundle trained on somebody else, leaves a large one. The check takes the median residual of the
// last kWindow tracked frames (one odd frame does not flip it) against a threshold. docs/tracking.md gives the
// residuals measured for performers and for other people. Engine-free; allocates nothing per frame; one thread.
#pragma once

#include <cstddef>
#include <vector>

namespace moodflow::face {

class PerformerCheck {
 public:
  static constexpr std::size_t kWindow = 15;
  explicit PerformerCheck(double threshold = 0.65);

  struct Verdict {
    bool not_performer = false;  // the window's median is above the threshold
    bool changed = false;        // ... and that differs from the last verdict (say so once, when it starts and ends)
  };
  // Adds one tracked frame's texture residual.
  Verdict update(float residual);
  // A new face (lost and found again, a new pass over the media): the window starts empty.
  void reset();

  float median() const noexcept { return median_; }
  std::size_t frames() const noexcept { return residuals_.size(); }
  double threshold() const noexcept { return threshold_; }

 private:
  double threshold_;
  std::vector<float> residuals_, sorted_;
  float median_ = 0;
  bool not_performer_ = false;
};

}  // namespace moodflow::face
