#pragma once
// Neighbour search for polydisperse spheres: one uniform cell grid, half Verlet lists with
// a skin, built size-aware. A pair (i, j) is listed once, by its larger sphere (ties by
// index), and sphere i searches only the cells within its own reach f·2Ri + skin. With a
// 1:7 radius ratio this keeps the many small spheres' searches short instead of making
// every sphere search as far as the largest pair needs.
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "granpack/scene.hpp"
#include "granpack/vec.hpp"

namespace granpack {

// A half list by owner: owner i's partners are partner[start[i] .. start[i+1]), in index
// order. Entry k is the pair (owner, partner[k]); 4 bytes a pair.
struct HalfList {
  BulkVector<std::uint32_t> start;  // size n + 1
  BulkVector<std::uint32_t> partner;
  std::size_t size() const { return partner.size(); }
};

// A uniform grid's cell counts along sides `side`: cells at least `min_cell` wide, widened
// ×1.26 at a time until there are at most `max_cells` (a huge box with few spheres, e.g. a
// side given in metres where µm were meant, would otherwise ask for billions). In floating
// point, so that no count overflows before the budget is checked.
std::array<std::int64_t, 3> cells_within_budget(const std::array<double, 3>& side, double min_cell, double max_cells);

class CellGrid {
 public:
  // Cells of side ≥ cell_size over the box, at most ~max_cells of them.
  void build(const Vec3List& x, const Box& box, double cell_size, std::size_t max_cells);
  // Index of the cell holding point p (clamped to the grid).
  std::size_t cell_of(const Vec3& p) const;
  // Morton (Z-order) code of the cell holding p.
  std::uint64_t morton_key(const Vec3& p) const;
  std::size_t cell_count() const { return cell_start_.empty() ? 0 : cell_start_.size() - 1; }
  // Visits every particle index in the cells overlapping [lo, hi].
  template <class F>
  void for_each_in_range(const Vec3& lo, const Vec3& hi, F&& visit) const {
    int a[3], b[3];
    for (int d = 0; d < 3; ++d) {
      a[d] = clamp_index(lo[d], d);
      b[d] = clamp_index(hi[d], d);
    }
    for (int cz = a[2]; cz <= b[2]; ++cz)
      for (int cy = a[1]; cy <= b[1]; ++cy) {
        const std::size_t row = (static_cast<std::size_t>(cz) * dims_[1] + cy) * dims_[0];
        const std::uint32_t begin = cell_start_[row + a[0]];
        const std::uint32_t end = cell_start_[row + b[0] + 1];
        for (std::uint32_t k = begin; k < end; ++k) visit(sorted_[k]);
      }
  }

 private:
  int clamp_index(double coord, int d) const {
    int c = static_cast<int>(coord * inv_size_[d]);
    return c < 0 ? 0 : (c >= dims_[d] ? dims_[d] - 1 : c);
  }
  int dims_[3] = {1, 1, 1};
  double inv_size_[3] = {1, 1, 1};
  std::vector<std::uint32_t> cell_start_;  // prefix sums, size cells + 1
  std::vector<std::uint32_t> sorted_;      // particle indices ordered by cell
};

// Half list of pairs with |xi − xj| < factor·(Ri + Rj) + skin, each pair once, owned by the
// larger sphere (ties by index). With `threads` ≥ 2, two threads search half the owners
// each; the list is the same.
void build_half_list(const Vec3List& x, std::span<const double> r, const Box& box, double factor, double skin,
                     CellGrid& grid, HalfList& out, int threads = 1);

// A permutation that orders particles by cell, cells in Morton order (for memory locality of
// the force loops).
std::vector<std::uint32_t> cell_order(const Vec3List& x, const Box& box, double cell_size);

}  // namespace granpack
