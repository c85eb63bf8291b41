// The trial of memory paths (memory_paths.hpp): which choice each step takes, which steps
// count, and that the fastest choice is kept, from step times given here.
#include <gtest/gtest.h>

#include <optional>
#include <vector>

#include "granpack/memory_paths.hpp"

namespace granpack {
namespace {

using Trial = MemoryPathTrial;
constexpr MemoryPaths kNeither{false, false}, kPrefetch{true, false}, kBoth{true, true};

// Runs a trial to its end, each step taking `seconds(choice, step)`, the guess being both
// paths; returns the choices in the order the steps took them.
template <class Seconds>
std::vector<MemoryPaths> run_trial(Trial& trial, Seconds seconds) {
  std::vector<MemoryPaths> taken;
  for (int step = 0; !trial.done() && step < 1000; ++step) {
    const MemoryPaths paths = trial.next().value_or(kBoth);
    taken.push_back(paths);
    const int choice = paths == kNeither ? 0 : paths == kPrefetch ? 1 : 2;
    trial.record(seconds(choice, step));
  }
  return taken;
}

TEST(MemoryPathTrial, EachChoiceTakesBlocksInTurnAfterTheWarmSteps) {
  Trial trial(true);
  const std::vector<MemoryPaths> taken = run_trial(trial, [](int, int) { return 1.0; });
  ASSERT_EQ(taken.size(), std::size_t(Trial::kWarmSteps + 3 * Trial::kRounds * Trial::kBlockSteps));
  for (int s = 0; s < Trial::kWarmSteps; ++s) EXPECT_EQ(taken[s], kBoth) << s;  // the guess
  const MemoryPaths order[3] = {kNeither, kPrefetch, kBoth};
  for (std::size_t s = Trial::kWarmSteps; s < taken.size(); ++s) {
    const std::size_t block = (s - Trial::kWarmSteps) / Trial::kBlockSteps;
    EXPECT_EQ(taken[s], order[block % 3]) << s;
  }
}

TEST(MemoryPathTrial, TheFastestChoiceIsKept) {
  for (int fastest = 0; fastest < 3; ++fastest) {
    SCOPED_TRACE(fastest);
    Trial trial(true);
    run_trial(trial, [&](int choice, int) { return choice == fastest ? 1.0 : 1.2; });
    ASSERT_TRUE(trial.done());
    EXPECT_EQ(trial.best(), fastest);
    const MemoryPaths expected[3] = {kNeither, kPrefetch, kBoth};
    EXPECT_EQ(trial.next(), std::optional<MemoryPaths>(expected[fastest]));
    EXPECT_DOUBLE_EQ(trial.median_seconds(fastest), 1.0);
  }
}

TEST(MemoryPathTrial, WithoutStreamingOnlyTwoChoicesAreTried) {
  Trial trial(false);
  const std::vector<MemoryPaths> taken = run_trial(trial, [](int choice, int) { return choice == 1 ? 0.5 : 1.0; });
  EXPECT_EQ(taken.size(), std::size_t(Trial::kWarmSteps + 2 * Trial::kRounds * Trial::kBlockSteps));
  for (std::size_t s = Trial::kWarmSteps; s < taken.size(); ++s) EXPECT_FALSE(taken[s].stream) << s;
  EXPECT_EQ(trial.next(), std::optional<MemoryPaths>(kPrefetch));
}

TEST(MemoryPathTrial, WarmAndFirstStepsOfABlockDoNotCount) {
  // Only those steps are slow on choice 0 (the cold start, what the previous choice left in
  // the caches): choice 0 is still the fastest.
  Trial trial(true);
  run_trial(trial, [](int choice, int step) {
    if (step < Trial::kWarmSteps) return 100.0;
    const int in_block = (step - Trial::kWarmSteps) % Trial::kBlockSteps;
    if (in_block < Trial::kUntimedSteps) return choice == 0 ? 100.0 : 1.0;
    return choice == 0 ? 0.9 : 1.0;
  });
  EXPECT_EQ(trial.best(), 0);
}

TEST(MemoryPathTrial, OneSlowBlockDoesNotDecide) {
  // A slow spell of the machine over one of choice 1's blocks: its median is the other two.
  Trial trial(true);
  int blocks_of_1 = 0, last_block = -1;
  run_trial(trial, [&](int choice, int step) {
    const int block = (step - Trial::kWarmSteps) / Trial::kBlockSteps;
    if (step >= Trial::kWarmSteps && choice == 1 && block != last_block) ++blocks_of_1;
    last_block = block;
    if (choice == 1) return blocks_of_1 == 2 ? 10.0 : 0.8;
    return 1.0;
  });
  EXPECT_EQ(trial.best(), 1);
  EXPECT_DOUBLE_EQ(trial.median_seconds(1), 0.8);
}

TEST(MemoryPathTrial, SkippedStepsAreNotTimedButFillTheUntimedOnes) {
  // Every block's first steps skipped (a chunk that ends and begins there, say), the other
  // steps recorded: the trial takes no more steps than one that records them all, and the
  // skipped steps' times (they are not given) cannot decide.
  Trial trial(true);
  int steps = 0;
  while (!trial.done() && steps < 1000) {
    const MemoryPaths p = trial.next().value_or(kBoth);
    const int s = steps++;
    const bool untimed = s < Trial::kWarmSteps || (s - Trial::kWarmSteps) % Trial::kBlockSteps < Trial::kUntimedSteps;
    if (untimed) trial.skip();
    else trial.record(p == kPrefetch ? 0.5 : 1.0);
  }
  EXPECT_EQ(steps, Trial::kWarmSteps + 3 * Trial::kRounds * Trial::kBlockSteps);
  EXPECT_EQ(trial.best(), 1);
}

TEST(MemoryPathTrial, ATrialOfSkippedStepsGivesUpOnTheGuessSoon) {
  // A list rebuilt every step: no step is like the rest. The trial gives up at the block's
  // kBlockSteps-th skipped step where a timed one should be, and leaves the guess (nothing).
  Trial trial(true);
  int steps = 0, on_trial = 0;
  for (; !trial.done() && steps < 10 * Trial::kMostSteps; ++steps) {
    if (trial.next().has_value()) ++on_trial;
    trial.skip();
  }
  EXPECT_EQ(steps, Trial::kWarmSteps + Trial::kUntimedSteps + Trial::kBlockSteps);
  EXPECT_EQ(on_trial, Trial::kUntimedSteps + Trial::kBlockSteps);
  EXPECT_EQ(trial.best(), -1);
  EXPECT_FALSE(trial.next().has_value());
  EXPECT_EQ(trial.median_seconds(0), 0.0);
}

TEST(MemoryPathTrial, AlternatelySkippedStepsStillEndTheTrial) {
  // Every other step skipped: never kBlockSteps in a row, so no giving up; the recorded steps
  // close the blocks, and the trial ends within kMostSteps.
  Trial trial(true);
  int steps = 0;
  for (; !trial.done() && steps < 10 * Trial::kMostSteps; ++steps) {
    if (steps % 2 == 0) trial.skip();
    else trial.record(1.0);
  }
  EXPECT_LE(steps, Trial::kMostSteps);
  EXPECT_TRUE(trial.done());
  EXPECT_GE(trial.best(), 0);
}

TEST(MemoryPathTrial, AStateGrownOrShrunkByAQuarterIsTriedAnew) {
  EXPECT_FALSE(outgrew_its_trial(1000, 1000));
  EXPECT_FALSE(outgrew_its_trial(1250, 1000));
  EXPECT_TRUE(outgrew_its_trial(1251, 1000));
  EXPECT_FALSE(outgrew_its_trial(750, 1000));
  EXPECT_TRUE(outgrew_its_trial(749, 1000));
  // Sizes near a size_t's end do not wrap.
  const std::size_t big = std::size_t{1} << 60;
  EXPECT_FALSE(outgrew_its_trial(big, big));
  EXPECT_TRUE(outgrew_its_trial(big + big / 2, big));
}

TEST(MemoryPathTrial, NoMediansBeforeTheEnd) {
  Trial trial(true);
  for (int s = 0; s < Trial::kWarmSteps + Trial::kBlockSteps; ++s) trial.record(1.0);
  EXPECT_FALSE(trial.done());
  EXPECT_EQ(trial.median_seconds(0), 0.0);
  EXPECT_EQ(trial.next(), std::optional<MemoryPaths>(kPrefetch));  // the second choice's block is next
}

}  // namespace
}  // namespace granpack
