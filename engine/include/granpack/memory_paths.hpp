#pragma once
// Which memory paths a step takes once its arrays outgrow the caches: software prefetch
// (the touch test's, the kick's, the cohesion scatter's) and streaming stores (the drift's
// and the kick's whole rows). Neither changes a value, only how long a step takes, and where
// each pays depends on the machine and the hour: on an AMD EPYC virtual machine whose kernel
// lists no cache, the prefetch made the 25 000-sphere step 1.10× dearer and the 1e5 one 1.17×
// cheaper, and the 49 000-sphere one 1.07× dearer in one set and, with the streaming stores,
// 1.08× cheaper in the next, ten minutes later; on another machine the 25 000-sphere step had
// been 1.3× cheaper with it (bench/RESULTS.md). So a run whose state is between a quarter of
// the cache and four times it (simulation.cpp) takes its first steps on each choice in turn,
// timed, and keeps the fastest.
#include <array>
#include <cstdint>

namespace granpack {

struct MemoryPaths {
  bool prefetch = false;
  bool stream = false;
  bool operator==(const MemoryPaths&) const = default;
};

class MemoryPathTrial {
 public:
  // The choices tried: neither, prefetch alone, prefetch and streaming stores (the last only
  // where `streaming_allowed`: a scene may force the stores on or off). Each takes a block of
  // kBlockSteps steps in turn, kRounds blocks each. A block's first step is not timed: what
  // the step before left in the caches is the previous choice's (streamed rows are not
  // there), and with choices alternating step by step the 25 000-sphere bed's steps without
  // prefetch cost what those with it did, where in a run of its own they were 1.10× cheaper.
  static constexpr int kBlockSteps = 8;
  static constexpr int kUntimedSteps = 3;  // of each block, the first
  static constexpr int kRounds = 3;
  static constexpr int kWarmSteps = 2;  // first steps not timed at all (lists built, caches cold)

  explicit MemoryPathTrial(bool streaming_allowed);
  bool done() const { return done_; }
  // The choice the next step takes: during the trial the one in turn, after it the fastest.
  MemoryPaths next() const;
  // The step just taken on next()'s choice took `seconds`. A step that rebuilt the lists (or
  // is otherwise not like the rest) is not recorded, and the same choice goes again.
  void record(double seconds);
  // Of each choice, the median over its blocks of a block's mean timed step (0 until the
  // trial is done).
  double median_seconds(int choice) const;
  int choices() const { return choices_; }
  int best() const { return best_; }

 private:
  int choices_ = 2;
  int warm_ = 0;
  int block_ = 0;     // blocks completed
  int in_block_ = 0;  // steps of the current block recorded
  double block_sum_ = 0;
  std::array<std::array<double, kRounds>, 3> seconds_{};
  int best_ = 0;
  bool done_ = false;
};

}  // namespace granpack
