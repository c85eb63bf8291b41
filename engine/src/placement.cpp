#include "granpack/placement.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "granpack/errors.hpp"
#include "granpack/neighbor_list.hpp"

namespace granpack {

namespace {

struct PlacedSphere {
  double x, y, z, r;
};

// Uniform cells at least 2·r_max wide: any sphere overlapping a candidate has its centre
// closer than r + r_max ≤ 2·r_max, so it lies in the candidate's cell or a neighbour. Wider
// where the box would need more than 8 cells a sphere (cells_within_budget): a box side
// given as a bare number (metres) where µm were meant asked for 10^8 cells and gigabytes for
// 40 spheres. The cells only index the spheres: the overlap test, and so the packing, is the
// same.
class PlacementGrid {
 public:
  PlacementGrid(const Box& box, double r_max, int n) {
    const std::array<double, 3> side{box.lx, box.ly, box.lz};
    const auto count = cells_within_budget(side, 2.0 * r_max, 8.0 * n + 64.0);
    for (int d = 0; d < 3; ++d) {
      count_[d] = static_cast<int>(count[d]);
      width_[d] = side[d] / count_[d];
    }
    cells_.resize(static_cast<std::size_t>(count_[0]) * count_[1] * count_[2]);
  }

  void insert(const PlacedSphere& s) {
    cells_[index(cell(s.x, 0), cell(s.y, 1), cell(s.z, 2))].push_back(s);
  }

  // True if a sphere of radius r at (x, y, z) overlaps a stored sphere, all of whose radii
  // are at most r_max. Only cells within r + r_max of the centre are visited, the centre's
  // own cell first: most rejected candidates overlap something there, and stop early.
  bool overlaps(double x, double y, double z, double r, double r_max) const {
    const int ci = cell(x, 0), cj = cell(y, 1), ck = cell(z, 2);
    if (overlaps_in(cells_[index(ci, cj, ck)], x, y, z, r)) return true;
    const double reach = r + r_max;
    const int x0 = cell(x - reach, 0), x1 = cell(x + reach, 0);
    const int y0 = cell(y - reach, 1), y1 = cell(y + reach, 1);
    const int z0 = cell(z - reach, 2), z1 = cell(z + reach, 2);
    for (int k = z0; k <= z1; ++k)
      for (int j = y0; j <= y1; ++j)
        for (int i = x0; i <= x1; ++i)
          if ((i != ci || j != cj || k != ck) && overlaps_in(cells_[index(i, j, k)], x, y, z, r)) return true;
    return false;
  }

 private:
  int cell(double coordinate, int d) const {
    const int c = static_cast<int>(std::floor(coordinate / width_[d]));
    return std::clamp(c, 0, count_[d] - 1);
  }
  static bool overlaps_in(const std::vector<PlacedSphere>& cell, double x, double y, double z, double r) {
    for (const PlacedSphere& s : cell) {
      const double dx = s.x - x, dy = s.y - y, dz = s.z - z, contact = s.r + r;
      if (dx * dx + dy * dy + dz * dz < contact * contact) return true;
    }
    return false;
  }
  std::size_t index(int i, int j, int k) const {
    return (static_cast<std::size_t>(k) * count_[1] + j) * count_[0] + i;
  }

  std::array<int, 3> count_{};
  std::array<double, 3> width_{};
  std::vector<std::vector<PlacedSphere>> cells_;
};

void require_side(double side, const char* field) {
  if (!(std::isfinite(side) && side > 0))
    throw InputError(field, "box side must be finite and > 0, got " + std::to_string(side) + " m");
}

}  // namespace

PlacementResult place_spheres(const Box& box, int n, const SizeDistribution& dist, Rng& rng,
                              std::uint64_t max_tries, const std::function<bool()>& cancelled) {
  require_side(box.lx, "box.lx");
  require_side(box.ly, "box.ly");
  require_side(box.lz, "box.lz");
  if (n < 0) throw InputError("n", "must be >= 0, got " + std::to_string(n));

  const double r_max = dist.r_max();
  PlacementGrid grid(box, r_max, n);
  PlacementResult result;
  result.packing.position.reserve(static_cast<std::size_t>(n));
  result.packing.radius.reserve(static_cast<std::size_t>(n));
  double volume = 0;

  while (result.packing.size() < static_cast<std::size_t>(n)) {
    if (result.tries >= max_tries)
      throw InputError("n", "could not place " + std::to_string(n) + " spheres in the box within " +
                                std::to_string(max_tries) + " tries (placed " +
                                std::to_string(result.packing.size()) +
                                "); lower n, enlarge the box or raise initial.max_tries");
    ++result.tries;
    if (cancelled && result.tries % 65536 == 0 && cancelled()) throw Cancelled();
    const double r = dist.sample(rng);
    // The centre is drawn where this sphere clears the walls. Drawing it in the whole box
    // and rejecting wall overlaps would reject large spheres more often and give φ0 ≈ 0.351
    // for the paper's Gaussian scene; this rule gives ≈ 0.362 (paper 0.36) and 0.319 for the
    // uniform one (paper 0.32).
    const double x = rng.uniform(r, box.lx - r);
    const double y = rng.uniform(r, box.ly - r);
    const double z = rng.uniform(r, box.lz - r);
    if (!(box.lx > 2 * r && box.ly > 2 * r && box.lz > 2 * r)) continue;
    if (grid.overlaps(x, y, z, r, r_max)) continue;
    grid.insert({x, y, z, r});
    result.packing.position.emplace_back(x, y, z);
    result.packing.radius.push_back(r);
    volume += 4.0 / 3.0 * std::numbers::pi * r * r * r;
  }

  result.phi_box = volume / (box.lx * box.ly * box.lz);
  result.radii = radius_stats(result.packing.radius);
  return result;
}

}  // namespace granpack
