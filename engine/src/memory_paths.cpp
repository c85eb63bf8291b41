#include "granpack/memory_paths.hpp"

#include <algorithm>

namespace granpack {

namespace {
constexpr MemoryPaths kChoice[3] = {{false, false}, {true, false}, {true, true}};
}

MemoryPathTrial::MemoryPathTrial(bool streaming_allowed) : choices_(streaming_allowed ? 3 : 2) {}

MemoryPaths MemoryPathTrial::next() const {
  if (done_) return kChoice[best_];
  // Warm steps take the first choice; then the choices' blocks alternate, so that a slow
  // spell of a shared machine falls on all of them alike rather than on one.
  return kChoice[warm_ < kWarmSteps ? 0 : block_ % choices_];
}

void MemoryPathTrial::record(double seconds) {
  if (done_) return;
  if (warm_ < kWarmSteps) {
    ++warm_;
    return;
  }
  if (in_block_ >= kUntimedSteps) block_sum_ += seconds;
  if (++in_block_ < kBlockSteps) return;
  seconds_[static_cast<std::size_t>(block_ % choices_)][static_cast<std::size_t>(block_ / choices_)] =
      block_sum_ / (kBlockSteps - kUntimedSteps);
  block_sum_ = 0;
  in_block_ = 0;
  if (++block_ < kRounds * choices_) return;
  done_ = true;
  best_ = 0;
  for (int c = 1; c < choices_; ++c)
    if (median_seconds(c) < median_seconds(best_)) best_ = c;
}

double MemoryPathTrial::median_seconds(int choice) const {
  if (choice < 0 || choice >= choices_ || block_ < kRounds * choices_) return 0;
  std::array<double, kRounds> s = seconds_[static_cast<std::size_t>(choice)];
  std::nth_element(s.begin(), s.begin() + kRounds / 2, s.end());
  return s[kRounds / 2];
}

}  // namespace granpack
