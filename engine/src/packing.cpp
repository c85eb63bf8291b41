#include "granpack/packing.hpp"

#include <algorithm>
#include <cmath>

namespace granpack {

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
