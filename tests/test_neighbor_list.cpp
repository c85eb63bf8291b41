// The size-aware half list must hold exactly the pairs a brute-force search finds.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>
#include <utility>

#include "granpack/neighbor_list.hpp"
#include "granpack/rng.hpp"

using namespace granpack;

namespace {

struct Cloud {
  Vec3List x;
  std::vector<double> r;
};

// Spheres of radii 1–7 µm scattered (overlaps allowed: the list must not care).
Cloud random_cloud(int n, const Box& box, std::uint64_t seed) {
  Rng rng(seed);
  Cloud c;
  for (int i = 0; i < n; ++i) {
    c.x.emplace_back(rng.uniform(0, box.lx), rng.uniform(0, box.ly), rng.uniform(0, box.lz));
    // Many equal radii too, to exercise the tie rule.
    c.r.push_back(i % 5 == 0 ? 2e-6 : rng.uniform(1e-6, 7e-6));
  }
  return c;
}

std::set<std::pair<std::uint32_t, std::uint32_t>> brute_force(const Cloud& c, double factor, double skin) {
  std::set<std::pair<std::uint32_t, std::uint32_t>> pairs;
  for (std::uint32_t i = 0; i < c.x.size(); ++i)
    for (std::uint32_t j = i + 1; j < c.x.size(); ++j) {
      const double cut = factor * (c.r[i] + c.r[j]) + skin;
      if ((c.x[i] - c.x[j]).squaredNorm() < cut * cut) pairs.insert({i, j});
    }
  return pairs;
}

}  // namespace

TEST(HalfList, MatchesBruteForceForContactAndCohesionCutoffs) {
  const Box box{80e-6, 80e-6, 100e-6};
  const Cloud c = random_cloud(1500, box, 7);
  for (double factor : {1.0, 2.0, 3.0}) {
    CellGrid grid;
    HalfList list;
    build_half_list(c.x, c.r, box, factor, 0.5e-6, grid, list);
    ASSERT_EQ(list.start.size(), c.x.size() + 1);
    EXPECT_EQ(list.start.front(), 0u);
    EXPECT_EQ(list.start.back(), list.size());
    std::set<std::pair<std::uint32_t, std::uint32_t>> found;
    for (std::uint32_t i = 0; i < c.x.size(); ++i)
      for (std::uint32_t k = list.start[i]; k < list.start[i + 1]; ++k) {
        const std::uint32_t j = list.partner[k];
        // Owned by the larger sphere (ties: the lower index), partners in index order.
        EXPECT_TRUE(c.r[i] > c.r[j] || (c.r[i] == c.r[j] && i < j));
        if (k > list.start[i]) {
          EXPECT_LT(list.partner[k - 1], j);
        }
        const bool fresh = found.insert({std::min(i, j), std::max(i, j)}).second;
        EXPECT_TRUE(fresh) << "pair listed twice";
      }
    EXPECT_EQ(found, brute_force(c, factor, 0.5e-6)) << "factor " << factor;
  }
}

// Two threads search half the owners each and join their lists: the one-thread list, start
// offsets and partners alike, for an even and an odd count of spheres.
TEST(HalfList, TwoThreadsBuildTheOneThreadList) {
  const Box box{80e-6, 80e-6, 100e-6};
  for (int n : {1500, 1501}) {
    const Cloud c = random_cloud(n, box, 11);
    CellGrid grid;
    HalfList one, two;
    build_half_list(c.x, c.r, box, 3.0, 0.5e-6, grid, one, 1);
    build_half_list(c.x, c.r, box, 3.0, 0.5e-6, grid, two, 2);
    ASSERT_GT(one.size(), 10u * c.x.size()) << "a list worth splitting";
    EXPECT_TRUE(std::equal(one.start.begin(), one.start.end(), two.start.begin(), two.start.end())) << n;
    EXPECT_TRUE(std::equal(one.partner.begin(), one.partner.end(), two.partner.begin(), two.partner.end())) << n;
  }
}

TEST(HalfList, CellOrderIsAPermutation) {
  const Box box{40e-6, 40e-6, 40e-6};
  const Cloud c = random_cloud(500, box, 3);
  auto order = cell_order(c.x, box, 4e-6);
  std::sort(order.begin(), order.end());
  for (std::uint32_t k = 0; k < order.size(); ++k) EXPECT_EQ(order[k], k);
}
