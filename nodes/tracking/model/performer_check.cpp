// The performer check's window (see performer_check.hpp).
#include "tracking/model/performer_check.hpp"

#include <algorithm>

namespace moodflow::face {

PerformerCheck::PerformerCheck(double threshold) : threshold_(threshold) {
  residuals_.reserve(kWindow);
  sorted_.reserve(kWindow);
}

PerformerCheck::Verdict PerformerCheck::update(float residual) {
  if (residuals_.size() == kWindow) residuals_.erase(residuals_.begin());
  residuals_.push_back(residual);
  sorted_.assign(residuals_.begin(), residuals_.end());
  const auto mid = sorted_.begin() + static_cast<std::ptrdiff_t>(sorted_.size() / 2);
  std::nth_element(sorted_.begin(), mid, sorted_.end());
  median_ = *mid;
  Verdict v;
  v.not_performer = median_ > threshold_;
  v.changed = v.not_performer != not_performer_;
  not_performer_ = v.not_performer;
  return v;
}

void PerformerCheck::reset() { residuals_.clear(); }

}  // namespace moodflow::face
