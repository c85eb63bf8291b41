#pragma once
#include <vector>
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

struct RadiusStats {
  double mean = 0, std_dev = 0, min = 0, max = 0, skewness = 0;
  double polydispersity = 0;  // δ = σ/⟨R⟩
};
RadiusStats radius_stats(const std::vector<double>& r);

}  // namespace granpack
