#pragma once
#include <functional>
#include <vector>
#include "granpack/scene.hpp"
#include "granpack/vec.hpp"

namespace granpack {

// A set of spheres: what placement produces, a configuration file holds, and a run ends with.
struct Packing {
  Vec3List position;  // [m]
  std::vector<double> radius;  // [m]
  Vec3List velocity;  // [m/s]; empty means all zero
  Vec3List spin;      // [rad/s]; empty means all zero
  std::size_t size() const { return radius.size(); }
};

// Calls visit(i, j, |xi − xj|) for every pair of spheres that overlap (|xi − xj| < Ri + Rj),
// once, from its larger sphere i (ties: the lower index), in order of i, over a uniform cell
// grid of `box` (centres outside it are taken as in its nearest cell).
void for_each_overlapping_pair(const Packing& p, const Box& box,
                               const std::function<void(std::size_t, std::size_t, double)>& visit);

struct RadiusStats {
  double mean = 0, std_dev = 0, min = 0, max = 0, skewness = 0;
  double polydispersity = 0;  // δ = σ/⟨R⟩
};
RadiusStats radius_stats(const std::vector<double>& r);

}  // namespace granpack
