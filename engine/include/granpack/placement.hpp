#pragma once
// Random sequential placement of the initial packing (design.md §5.7).
#include <cstdint>
#include <functional>

#include "granpack/packing.hpp"
#include "granpack/rng.hpp"
#include "granpack/scene.hpp"
#include "granpack/size_distribution.hpp"

namespace granpack {

struct PlacementResult {
  Packing packing;          // positions and radii; velocity and spin empty (at rest)
  double phi_box = 0;       // placed sphere volume / box volume (every sphere lies inside)
  RadiusStats radii;        // of the placed spheres, not of the distribution
  std::uint64_t tries = 0;  // (radius, centre) draws used, accepted ones included
};

// Places n non-overlapping spheres in the box. Each try draws a radius from `dist`
// (one rng.uniform_open()), then a centre uniformly where that sphere clears the walls,
// [r, L − r] on each axis (x, y, z: one rng.uniform() each); it is rejected if the sphere
// overlaps a placed sphere (touching is allowed), and then both are drawn again. The result depends only on
// the rng's state. Throws InputError("n", ...) for n < 0 or when n spheres are not placed
// within max_tries tries, and InputError("box.l*", ...) for a non-positive box side.
// `cancelled`, where given, is polled every 65 536 tries (a crowded box can take minutes of
// them); Cancelled is thrown when it says so.
PlacementResult place_spheres(const Box& box, int n, const SizeDistribution& dist, Rng& rng,
                              std::uint64_t max_tries, const std::function<bool()>& cancelled = {});

}  // namespace granpack
