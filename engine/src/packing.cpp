#include "granpack/packing.hpp"

#include "granpack/neighbor_list.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace granpack {

// A uniform cell grid. Each pair is tested from its larger sphere, which searches the cells
// within twice its own radius: small spheres then look only at the cells
// next to them, and one large sphere does not make every small one search far.
void for_each_overlapping_pair(const Packing& p, const Box& box,
                               const std::function<void(std::size_t, std::size_t, double)>& visit) {
  const std::size_t n = p.size();
  if (n < 2) return;
  double mean_r = 0;
  for (double r : p.radius) mean_r += r;
  mean_r /= static_cast<double>(n);
  // Cells of a mean diameter, but never more than ~4 cells per sphere.
  const double volume = box.lx * box.ly * box.lz;
  const double cell = std::max(2.0 * mean_r, std::cbrt(volume / (4.0 * static_cast<double>(n))));
  // Within a budget as well: a box far longer along one side than the others (a side given
  // in metres where µm were meant) would have ~side/cell cells along it whatever its volume.
  const auto cells = cells_within_budget({box.lx, box.ly, box.lz}, cell, 8.0 * static_cast<double>(n) + 64.0);
  const std::int64_t nx = cells[0], ny = cells[1], nz = cells[2];
  const Vec3 size(box.lx / static_cast<double>(nx), box.ly / static_cast<double>(ny), box.lz / static_cast<double>(nz));
  const auto cell_of = [&](double x, double width, std::int64_t count) {
    return std::clamp(static_cast<std::int64_t>(std::floor(x / width)), std::int64_t{0}, count - 1);
  };

  // Counting sort of sphere indices by cell.
  const auto total = static_cast<std::size_t>(nx * ny * nz);
  std::vector<std::size_t> start(total + 1, 0);
  std::vector<std::size_t> cell_index(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& x = p.position[i];
    const std::int64_t c =
        (cell_of(x.z(), size.z(), nz) * ny + cell_of(x.y(), size.y(), ny)) * nx + cell_of(x.x(), size.x(), nx);
    cell_index[i] = static_cast<std::size_t>(c);
    ++start[cell_index[i] + 1];
  }
  for (std::size_t c = 0; c < total; ++c) start[c + 1] += start[c];
  std::vector<std::size_t> members(n);
  {
    std::vector<std::size_t> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < n; ++i) members[fill[cell_index[i]]++] = i;
  }

  for (std::size_t i = 0; i < n; ++i) {
    const Vec3& xi = p.position[i];
    const double ri = p.radius[i];
    const double reach = 2.0 * ri;
    const std::int64_t x0 = cell_of(xi.x() - reach, size.x(), nx), x1 = cell_of(xi.x() + reach, size.x(), nx);
    const std::int64_t y0 = cell_of(xi.y() - reach, size.y(), ny), y1 = cell_of(xi.y() + reach, size.y(), ny);
    const std::int64_t z0 = cell_of(xi.z() - reach, size.z(), nz), z1 = cell_of(xi.z() + reach, size.z(), nz);
    for (std::int64_t cz = z0; cz <= z1; ++cz)
      for (std::int64_t cy = y0; cy <= y1; ++cy)
        for (std::int64_t cx = x0; cx <= x1; ++cx) {
          const auto c = static_cast<std::size_t>((cz * ny + cy) * nx + cx);
          for (std::size_t k = start[c]; k < start[c + 1]; ++k) {
            const std::size_t j = members[k];
            const double rj = p.radius[j];
            // The pair belongs to its larger sphere (ties: the earlier line).
            if (rj > ri || (rj == ri && j <= i)) continue;
            const double dist = (xi - p.position[j]).norm();
            if (dist < ri + rj) visit(i, j, dist);
          }
        }
  }
}

RadiusStats radius_stats(const std::vector<double>& r) {
  RadiusStats s;
  if (r.empty()) return s;
  const double n = static_cast<double>(r.size());
  double sum = 0;
  for (double x : r) sum += x;
  s.mean = sum / n;
  double m2 = 0, m3 = 0;
  for (double x : r) {
    const double d = x - s.mean;
    m2 += d * d;
    m3 += d * d * d;
  }
  m2 /= n;
  m3 /= n;
  s.std_dev = std::sqrt(m2);
  s.skewness = m2 > 0 ? m3 / std::pow(m2, 1.5) : 0.0;
  s.polydispersity = s.mean > 0 ? s.std_dev / s.mean : 0.0;
  const auto [lo, hi] = std::minmax_element(r.begin(), r.end());
  s.min = *lo;
  s.max = *hi;
  return s;
}

}  // namespace granpack
