#include "granpack/placement.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

#include "granpack/errors.hpp"
#include "granpack/rng.hpp"
#include "granpack/scene.hpp"
#include "granpack/size_distribution.hpp"

namespace granpack {
namespace {

const std::vector<std::string> kPaperNames = {"gaussian", "levy-I", "levy-II", "uniform"};

// Largest pair overlap (Ri + Rj − |ri − rj|, 0 if none) and largest wall overlap, brute force.
struct Overlaps {
  double pair = 0, wall = 0;
};
Overlaps worst_overlaps(const Packing& p, const Box& box) {
  Overlaps o;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& c = p.position[i];
    const double r = p.radius[i];
    for (double gap : {c.x() - r, c.y() - r, c.z() - r, box.lx - c.x() - r, box.ly - c.y() - r, box.lz - c.z() - r})
      o.wall = std::max(o.wall, -gap);
    for (std::size_t j = i + 1; j < p.size(); ++j)
      o.pair = std::max(o.pair, r + p.radius[j] - (c - p.position[j]).norm());
  }
  return o;
}

// The placement rule of design.md §5.7 written out without any spatial index: the engine's
// cell grid must reproduce it draw for draw.
Packing reference_placement(const Box& box, int n, const SizeDistribution& dist, Rng& rng) {
  Packing p;
  while (p.size() < static_cast<std::size_t>(n)) {
    const double r = dist.sample(rng);
    // Centre uniform where the sphere clears the walls; one statement each: x, y, z in order.
    const double x = rng.uniform(r, box.lx - r);
    const double y = rng.uniform(r, box.ly - r);
    const double z = rng.uniform(r, box.lz - r);
    const Vec3 c(x, y, z);
    bool rejected = !(2 * r < box.lx && 2 * r < box.ly && 2 * r < box.lz);
    for (std::size_t j = 0; j < p.size() && !rejected; ++j) {
      const double contact = r + p.radius[j];
      rejected = (c - p.position[j]).squaredNorm() < contact * contact;
    }
    if (rejected) continue;
    p.position.push_back(c);
    p.radius.push_back(r);
  }
  return p;
}

TEST(Placement, CellGridReproducesBruteForceRuleDrawForDraw) {
  // The paper's box, a box smaller than two cells (2 r_max) in every direction, and a box
  // 3 km long (a side given in metres where µm were meant), which at 2 r_max a cell would
  // need ~10^10 cells: its cells are widened to at most 8 a sphere.
  struct Case {
    Box box;
    int n;
    double r_min, r_max;
  };
  const std::vector<Case> cases = {{Box{}, 1500, 1e-6, 7e-6},
                                   {Box{10e-6, 12e-6, 9e-6}, 12, 1e-6, 2e-6},
                                   {Box{3000.0, 80e-6, 100e-6}, 40, 1e-6, 7e-6}};
  for (const Case& c : cases) {
    for (const std::string& name : kPaperNames) {
      SCOPED_TRACE(name + " n=" + std::to_string(c.n));
      const SizeDistribution dist(named_distribution(name, c.r_min, c.r_max));
      Rng engine_rng(42), reference_rng(42);
      const PlacementResult placed = place_spheres(c.box, c.n, dist, engine_rng, 10'000'000);
      const Packing reference = reference_placement(c.box, c.n, dist, reference_rng);
      ASSERT_EQ(placed.packing.size(), static_cast<std::size_t>(c.n));
      EXPECT_EQ(placed.packing.radius, reference.radius);
      EXPECT_EQ(placed.packing.position, reference.position);
      EXPECT_EQ(engine_rng.state(), reference_rng.state());  // the same number of draws
    }
  }
}

TEST(Placement, NoOverlapsAllInsideAndConsistentResult) {
  const Box box;
  for (const std::string& name : kPaperNames) {
    SCOPED_TRACE(name);
    const SizeDistribution dist(named_distribution(name));
    Rng rng(7);
    const PlacementResult placed = place_spheres(box, 5000, dist, rng, 50'000'000);
    const Packing& p = placed.packing;
    ASSERT_EQ(p.size(), 5000u);
    ASSERT_EQ(p.position.size(), 5000u);
    EXPECT_TRUE(p.velocity.empty());
    EXPECT_TRUE(p.spin.empty());
    const Overlaps o = worst_overlaps(p, box);
    EXPECT_LE(o.pair, 0.0);
    EXPECT_LE(o.wall, 0.0);
    double volume = 0;
    for (double r : p.radius) {
      EXPECT_GE(r, dist.r_min());
      EXPECT_LE(r, dist.r_max());
      volume += 4.0 / 3.0 * std::numbers::pi * r * r * r;
    }
    EXPECT_NEAR(placed.phi_box, volume / (box.lx * box.ly * box.lz), 1e-12);
    const RadiusStats st = radius_stats(p.radius);
    EXPECT_EQ(placed.radii.mean, st.mean);
    EXPECT_EQ(placed.radii.skewness, st.skewness);
    EXPECT_GE(placed.tries, 5000u);
  }
}

TEST(Placement, SameSeedSamePackingDifferentSeedDifferent) {
  const SizeDistribution dist(named_distribution("gaussian"));
  Rng a(11), b(11), c(12);
  const PlacementResult pa = place_spheres(Box{}, 2000, dist, a, 50'000'000);
  const PlacementResult pb = place_spheres(Box{}, 2000, dist, b, 50'000'000);
  const PlacementResult pc = place_spheres(Box{}, 2000, dist, c, 50'000'000);
  EXPECT_EQ(pa.packing.position, pb.packing.position);
  EXPECT_EQ(pa.packing.radius, pb.packing.radius);
  EXPECT_EQ(pa.tries, pb.tries);
  EXPECT_EQ(pa.phi_box, pb.phi_box);
  EXPECT_NE(pa.packing.position, pc.packing.position);
  EXPECT_NE(pa.packing.radius, pc.packing.radius);
}

TEST(Placement, PaperGaussianSceneInitialPackingFraction) {
  // Target 0.355 ± 0.01: design.md §5.7 measured 0.355–0.363 and the paper quotes 0.36.
  // Single seeds scatter by ~0.004 (sd), so the average of 8 seeds (sd ~0.0015) is compared.
  // Centres are drawn only where the sphere clears the walls (~0.362); drawing them in the
  // whole box and rejecting wall overlaps would give ~0.351.
  const SizeDistribution dist(named_distribution("gaussian"));
  double sum = 0;
  const int seeds = 8;
  for (int seed = 1; seed <= seeds; ++seed) {
    Rng rng(static_cast<std::uint64_t>(seed));
    const PlacementResult placed = place_spheres(Box{}, 5000, dist, rng, 50'000'000);
    std::printf("gaussian seed %d: phi_box %.4f, mean placed radius %.3f um, %llu tries\n", seed,
                placed.phi_box, placed.radii.mean * 1e6, static_cast<unsigned long long>(placed.tries));
    EXPECT_GT(placed.phi_box, 0.33);  // loose per-seed sanity bound (5 sd)
    EXPECT_LT(placed.phi_box, 0.38);
    sum += placed.phi_box;
  }
  const double mean_phi = sum / seeds;
  RecordProperty("gaussian_phi_box_mean", std::to_string(mean_phi));
  EXPECT_NEAR(mean_phi, 0.355, 0.01);
}

TEST(Placement, InitialPackingFractionOfThePaperDistributions) {
  // Reported, compared loosely: design.md §5.7 measured Gaussian 0.355–0.363, uniform 0.316,
  // Lévy I/II 0.23/0.26 (paper: 0.36, 0.32, 0.33, 0.43). What holds for any such placement:
  // the box rejects large radii, so placed spheres are smaller on average than drawn ones.
  for (const std::string& name : kPaperNames) {
    const SizeDistribution dist(named_distribution(name));
    Rng rng(2024);
    const PlacementResult placed = place_spheres(Box{}, 5000, dist, rng, 50'000'000);
    std::printf("%-8s N=5000: phi_box %.4f, mean placed radius %.3f um (distribution %.3f um), "
                "delta %.3f, %llu tries\n",
                name.c_str(), placed.phi_box, placed.radii.mean * 1e6, dist.mean() * 1e6,
                placed.radii.polydispersity, static_cast<unsigned long long>(placed.tries));
    RecordProperty(name + "_phi_box", std::to_string(placed.phi_box));
    RecordProperty(name + "_mean_placed_radius_um", std::to_string(placed.radii.mean * 1e6));
    EXPECT_LT(placed.radii.mean, dist.mean());
    EXPECT_GT(placed.phi_box, 0.15);
    EXPECT_LT(placed.phi_box, 0.45);
  }
}

TEST(Placement, ImpossibleCountThrowsInputErrorNamingN) {
  // 5000 spheres of ~7 um need 7.2e6 um³ of sphere volume in a 6.4e5 um³ box.
  const SizeDistribution dist(named_distribution("uniform", 6.99e-6, 7e-6));
  Rng rng(3);
  try {
    place_spheres(Box{}, 5000, dist, rng, 100'000);
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "n");
    EXPECT_NE(e.detail().find("could not place 5000 spheres"), std::string::npos) << e.detail();
    EXPECT_NE(e.detail().find("100000 tries"), std::string::npos) << e.detail();
    EXPECT_NE(e.detail().find("(placed "), std::string::npos) << e.detail();
  }
}

// A crowded box's placement stops when asked to, as the time loop does: after the poll
// that says so (every 65 536 tries), not at the end of its max_tries.
TEST(Placement, ACancelledPlacementStopsAtItsNextPoll) {
  const SizeDistribution dist(named_distribution("uniform", 6.99e-6, 7e-6));
  Rng rng(3);
  int polls = 0;
  const std::function<bool()> cancelled = [&polls] { return ++polls == 3; };
  EXPECT_THROW(place_spheres(Box{}, 5000, dist, rng, 4'000'000'000, cancelled), Cancelled);
  EXPECT_EQ(polls, 3);
}

TEST(Placement, TrivialAndInvalidArguments) {
  const SizeDistribution dist(named_distribution("gaussian"));
  Rng rng(1);
  const PlacementResult none = place_spheres(Box{}, 0, dist, rng, 0);
  EXPECT_EQ(none.packing.size(), 0u);
  EXPECT_EQ(none.tries, 0u);
  EXPECT_EQ(none.phi_box, 0.0);
  const auto field_of = [&](const Box& box, int n, std::uint64_t tries) {
    try {
      place_spheres(box, n, dist, rng, tries);
    } catch (const InputError& e) {
      return e.field();
    }
    return std::string("(none)");
  };
  EXPECT_EQ(field_of(Box{}, -1, 100), "n");
  EXPECT_EQ(field_of(Box{}, 1, 0), "n");
  EXPECT_EQ(field_of(Box{0.0, 80e-6, 100e-6}, 1, 100), "box.lx");
  EXPECT_EQ(field_of(Box{80e-6, -1.0, 100e-6}, 1, 100), "box.ly");
  EXPECT_EQ(field_of(Box{80e-6, 80e-6, std::nan("")}, 1, 100), "box.lz");
}

}  // namespace
}  // namespace granpack
