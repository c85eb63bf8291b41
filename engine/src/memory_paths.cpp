#include "granpack/memory_paths.hpp"

#include <algorithm>

namespace granpack {

namespace {
constexpr MemoryPaths kChoice[3] = {{false, false}, {true, false}, {true, true}};
}

bool outgrew_its_trial(std::size_t bytes, std::size_t tried_bytes) {
  return bytes > tried_bytes + tried_bytes / 4 || bytes < tried_bytes - tried_bytes / 4;
}

MemoryPathTrial::MemoryPathTrial(bool streaming_allowed) : choices_(streaming_allowed ? 3 : 2) {}

std::optional<MemoryPaths> MemoryPathTrial::next() const {
  if (done_) return best_ >= 0 ? std::optional<MemoryPaths>(kChoice[best_]) : std::nullopt;
  // Warm steps take the guess; then the choices' blocks alternate, so that a slow spell of a
  // shared machine falls on all of them alike rather than on one.
  if (warm_ < kWarmSteps) return std::nullopt;
  return kChoice[block_ % choices_];
}

void MemoryPathTrial::give_up() {
  done_ = true;
  best_ = -1;
}

bool MemoryPathTrial::count_step() {
  if (done_) return false;
  if (++steps_ >= kMostSteps) {
    give_up();
    return false;
  }
  if (warm_ < kWarmSteps) {
    ++warm_;
    return false;
  }
  return true;
}

void MemoryPathTrial::skip() {
  if (!count_step()) return;
  if (in_block_ < kUntimedSteps) {
    ++in_block_;
    return;
  }
  if (++skipped_in_row_ >= kBlockSteps) give_up();
}

void MemoryPathTrial::record(double seconds) {
  if (!count_step()) return;
  skipped_in_row_ = 0;
  if (in_block_ >= kUntimedSteps) {
    block_sum_ += seconds;
    ++timed_in_block_;
  }
  if (++in_block_ < kBlockSteps) return;
  seconds_[static_cast<std::size_t>(block_ % choices_)][static_cast<std::size_t>(block_ / choices_)] =
      block_sum_ / timed_in_block_;
  block_sum_ = 0;
  in_block_ = 0;
  timed_in_block_ = 0;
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
