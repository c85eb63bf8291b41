#pragma once
// Which memory paths a step takes once its arrays outgrow the caches: software prefetch
// (the touch test's, the kick's, the cohesion scatter's) and streaming stores (the drift's
// and the kick's whole rows). Neither changes a value, only how long a step takes, and where
// each pays depends on the machine and the hour: on an AMD EPYC virtual machine whose kernel
// lists no cache, the prefetch made the 25 000-sphere step 1.10× dearer; the prefetch and the
// streaming stores made the 1e5 one 1.17× cheaper, and the 49 000-sphere one 1.07× dearer in
// one set and 1.08× cheaper in the next, ten minutes later; on another machine the 25 000-
// sphere step had been 1.3× cheaper with the prefetch (bench/RESULTS.md). So a run whose state
// is between a quarter of the cache and four times it (simulation.cpp) takes steps on each
// choice in turn, timed, and keeps the fastest.
#include <array>
#include <cstddef>
#include <optional>

namespace granpack {

struct MemoryPaths {
  bool prefetch = false;
  bool stream = false;
  bool operator==(const MemoryPaths&) const = default;
};

// Whether a state of `bytes` is to be tried anew after a trial started on `tried_bytes`: a
// trial holds for the state it timed, and one grown or shrunk by a quarter since (a bed that
// formed from a fall, whose first steps touched almost nowhere) is no longer that state.
bool outgrew_its_trial(std::size_t bytes, std::size_t tried_bytes);

class MemoryPathTrial {
 public:
  // The choices tried: neither, prefetch alone, prefetch and streaming stores (the last only
  // where `streaming_allowed`: a scene may force the stores on or off). Each takes a block of
  // kBlockSteps steps in turn, kRounds blocks each. A block's first kUntimedSteps steps are
  // not timed: what the step before left in the caches is the previous choice's (streamed
  // rows are not there), and with choices alternating step by step the 25 000-sphere bed's
  // steps without prefetch cost what those with it did, where in a run of its own they were
  // 1.10× cheaper.
  static constexpr int kBlockSteps = 8;
  static constexpr int kUntimedSteps = 3;
  static constexpr int kRounds = 3;
  static constexpr int kWarmSteps = 2;  // first steps not timed at all (lists built, caches cold)
  // A trial gives up, and leaves the guess, at a block's kBlockSteps-th step in a row that is
  // not like the rest where a timed one should be (steps of one or two at a time, a list
  // rebuilt every step), or after kMostSteps steps in all.
  static constexpr int kMostSteps = 4 * (kWarmSteps + 3 * kRounds * kBlockSteps);

  explicit MemoryPathTrial(bool streaming_allowed);
  bool done() const { return done_; }
  // The choice the next step takes: during the trial the one in turn, after it the fastest;
  // nothing where the guess (the caller's) goes: warm steps, and after a trial gave up.
  std::optional<MemoryPaths> next() const;
  // The step just taken on next()'s choice took `seconds`.
  void record(double seconds);
  // The step just taken is not like the rest (it rebuilt the lists, or did more or less of
  // the drift than the others): it is not timed, but counts as one of its block's untimed
  // steps where it falls among them, and towards giving up.
  void skip();
  // Of each choice, the median over its blocks of a block's mean timed step (0 until the
  // trial is done, or where it gave up).
  double median_seconds(int choice) const;
  int choices() const { return choices_; }
  int best() const { return best_; }  // -1 where the trial gave up (or is not done)

 private:
  bool count_step();  // a step taken; false where it has no more to do (done, given up, warm)
  void give_up();
  int choices_ = 2;
  int steps_ = 0;  // steps offered, warm, skipped and timed
  int skipped_in_row_ = 0;  // where timed steps should be
  int warm_ = 0;
  int block_ = 0;     // blocks completed
  int in_block_ = 0;  // steps of the current block taken
  int timed_in_block_ = 0;
  double block_sum_ = 0;
  std::array<std::array<double, kRounds>, 3> seconds_{};
  int best_ = -1;
  bool done_ = false;
};

}  // namespace granpack
