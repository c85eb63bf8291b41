#include "granpack/neighbor_list.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace granpack {

std::array<std::int64_t, 3> cells_within_budget(const std::array<double, 3>& side, double min_cell, double max_cells) {
  for (double width = min_cell;; width *= 1.26) {
    std::array<std::int64_t, 3> count{};
    double total = 1.0;
    for (int d = 0; d < 3; ++d) {
      const double along = std::max(1.0, std::floor(side[d] / width));
      total *= along;
      count[d] = static_cast<std::int64_t>(std::min(along, 1e18));
    }
    if (total <= std::max(max_cells, 1.0)) return count;
  }
}

void CellGrid::build(const Vec3List& x, const Box& box, double cell_size, std::size_t max_cells) {
  const double lengths[3] = {box.lx, box.ly, box.lz};
  const auto count = cells_within_budget({box.lx, box.ly, box.lz}, cell_size, static_cast<double>(max_cells));
  std::size_t total = 1;
  for (int d = 0; d < 3; ++d) {
    dims_[d] = static_cast<int>(count[d]);
    total *= static_cast<std::size_t>(dims_[d]);
  }
  for (int d = 0; d < 3; ++d) inv_size_[d] = dims_[d] / lengths[d];

  cell_start_.assign(total + 1, 0);
  std::vector<std::uint32_t> cell(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) {
    cell[i] = static_cast<std::uint32_t>(cell_of(x[i]));
    ++cell_start_[cell[i] + 1];
  }
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  sorted_.resize(x.size());
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t i = 0; i < x.size(); ++i) sorted_[fill[cell[i]]++] = static_cast<std::uint32_t>(i);
}

std::size_t CellGrid::cell_of(const Vec3& p) const {
  const int cx = clamp_index(p.x(), 0), cy = clamp_index(p.y(), 1), cz = clamp_index(p.z(), 2);
  return (static_cast<std::size_t>(cz) * dims_[1] + cy) * dims_[0] + cx;
}

void build_half_list(const Vec3List& x, std::span<const double> r, const Box& box, double factor, double skin,
                     CellGrid& grid, HalfList& out, int threads) {
  out.partner.clear();
  out.start.assign(x.size() + 1, 0);
  if (x.empty()) return;
  const double r_min = *std::min_element(r.begin(), r.end());
  // Cells sized for the smallest pair's reach: small spheres (the many) scan ~27 cells,
  // large ones scan more cells but are few.
  grid.build(x, box, factor * 2.0 * r_min + skin, 4 * x.size() + 64);
  // Owners [begin, end) onto `partners`, owner i's end offset (from the first owner's start)
  // into end_of[i + 1].
  auto search = [&](std::uint32_t begin, std::uint32_t end, BulkVector<std::uint32_t>& partners,
                    std::uint32_t* end_of) {
    for (std::uint32_t i = begin; i < end; ++i) {
      const double ri = r[i];
      const double reach = factor * 2.0 * ri + skin;
      const Vec3 lo = x[i].array() - reach, hi = x[i].array() + reach;
      const Vec3 xi = x[i];
      const std::size_t first = partners.size();
      grid.for_each_in_range(lo, hi, [&](std::uint32_t j) {
        const double rj = r[j];
        if (rj > ri || (rj == ri && j <= i)) return;
        const double cut = factor * (ri + rj) + skin;
        if ((xi - x[j]).squaredNorm() < cut * cut) partners.push_back(j);
      });
      // Cell visiting order is not index order; sort so the list (and force sums) do not
      // depend on the grid's shape.
      std::sort(partners.begin() + static_cast<std::ptrdiff_t>(first), partners.end());
      end_of[i + 1] = static_cast<std::uint32_t>(partners.size());
    }
  };
  const std::uint32_t n = static_cast<std::uint32_t>(x.size());
  if (threads < 2 || n < 2) {
    search(0, n, out.partner, out.start.data());
    return;
  }
  // Two threads, the owners in halves; the second half's list is appended to the first's.
  // The same list, whatever the thread count.
  const std::uint32_t half = n / 2;
  BulkVector<std::uint32_t> upper;
#pragma omp parallel num_threads(2)
  {
    if (omp_get_num_threads() < 2) {
      search(0, half, out.partner, out.start.data());
      search(half, n, upper, out.start.data());
    } else if (omp_get_thread_num() == 0) {
      search(0, half, out.partner, out.start.data());
    } else {
      search(half, n, upper, out.start.data());
    }
  }
  const std::uint32_t lower = out.start[half];
  for (std::uint32_t i = half + 1; i <= n; ++i) out.start[i] += lower;
  out.partner.insert(out.partner.end(), upper.begin(), upper.end());
}

namespace {

// Spreads the low 21 bits of v so that two zero bits follow each (for a 3D Morton code).
std::uint64_t spread_bits(std::uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

}  // namespace

std::uint64_t CellGrid::morton_key(const Vec3& p) const {
  return spread_bits(static_cast<std::uint64_t>(clamp_index(p.x(), 0))) |
         spread_bits(static_cast<std::uint64_t>(clamp_index(p.y(), 1))) << 1 |
         spread_bits(static_cast<std::uint64_t>(clamp_index(p.z(), 2))) << 2;
}

std::vector<std::uint32_t> cell_order(const Vec3List& x, const Box& box, double cell_size) {
  CellGrid grid;
  grid.build(x, box, cell_size, x.size() + 64);
  std::vector<std::uint32_t> order(x.size());
  std::iota(order.begin(), order.end(), 0u);
  // Cells in Morton (Z) order: neighbours in all three directions stay close in memory,
  // which a row-major cell order does not give along z once a layer outgrows the cache.
  std::vector<std::uint64_t> key(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) key[i] = grid.morton_key(x[i]);
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
  return order;
}

}  // namespace granpack
