#include "granpack/size_distribution.hpp"
#include "granpack/units.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "granpack/errors.hpp"

namespace granpack {

namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();

// Gauss–Kronrod 15-point nodes on [0, 1) (the rule is symmetric) and weights; the 7-point
// Gauss rule uses the odd-indexed nodes. Values from the standard tables (Kronrod 1965).
constexpr double kKronrodNode[8] = {
    0.991455371120812639206854697526329, 0.949107912342758524526189684047851,
    0.864864423359769072789712788640926, 0.741531185599394439863864773280788,
    0.586087235467691130294144845693013, 0.405845151377397166906606412076961,
    0.207784955007898467600689403773245, 0.0};
constexpr double kKronrodWeight[8] = {
    0.022935322010529224963732008058970, 0.063092092629978553290700663189204,
    0.104790010322250183839876322541518, 0.140653259715525918745189590510238,
    0.169004726639267902826583426598550, 0.190350578064785409913256402421014,
    0.204432940075298892414161999234649, 0.209482141084727828012999174891714};
constexpr double kGaussWeight[4] = {
    0.129484966168869693270611432679082, 0.279705391489276667901467771423780,
    0.381830050505118944950369775488975, 0.417959183673469387755102040816327};

struct Panel {
  double a, b;
  double kronrod;   // 15-point estimate
  double error;     // |K15 − G7|: a pessimistic bound, since K15 is far better than G7
  double absolute;  // K15 estimate of ∫|f|
};

Panel gauss_kronrod(const std::function<double(double)>& f, double a, double b) {
  const double centre = 0.5 * (a + b), half = 0.5 * (b - a);
  double kronrod = 0, gauss = 0, absolute = 0;
  for (int i = 0; i < 8; ++i) {
    const double dx = half * kKronrodNode[i];
    const double left = f(centre - dx), right = i == 7 ? 0.0 : f(centre + dx);
    const double sum = left + right, abs_sum = std::abs(left) + std::abs(right);
    kronrod += kKronrodWeight[i] * sum;
    absolute += kKronrodWeight[i] * abs_sum;
    if (i % 2 == 1) gauss += kGaussWeight[i / 2] * sum;
  }
  return {a, b, kronrod * half, std::abs((kronrod - gauss) * half), absolute * half};
}

void require(bool ok, const char* field, const std::string& detail) {
  if (!ok) throw InputError(std::string("size_distribution.") + field, detail);
}

// erf⁻¹(x) to ~0.2 % relative (Winitzki's closed form, a = 0.147), given 1 − x² computed
// by the caller without cancellation. Only a starting point for Halley's method.
double approximate_inverse_erf(double x, double one_minus_x2) {
  constexpr double a = 0.147;
  const double ln = std::log(one_minus_x2);
  const double t = 2.0 / (std::numbers::pi * a) + 0.5 * ln;
  return std::copysign(std::sqrt(std::sqrt(t * t - ln / a) - t), x);
}

std::string micrometres(double x) { return format_number(x * 1e6) + " um"; }

}  // namespace

double integrate_adaptive(const std::function<double(double)>& f, double a, double b,
                          double rel_tol) {
  if (!(b > a)) return 0.0;
  // Globally adaptive: always split the panel with the largest error estimate.
  constexpr std::size_t kMaxPanels = 4000;
  std::vector<Panel> panels{gauss_kronrod(f, a, b)};
  auto larger_error = [](const Panel& p, const Panel& q) { return p.error < q.error; };
  while (panels.size() < kMaxPanels) {
    double error = 0, absolute = 0;
    for (const Panel& p : panels) {
      error += p.error;
      absolute += p.absolute;
    }
    if (error <= rel_tol * absolute) break;
    std::pop_heap(panels.begin(), panels.end(), larger_error);
    const Panel worst = panels.back();
    panels.pop_back();
    const double mid = 0.5 * (worst.a + worst.b);
    panels.push_back(gauss_kronrod(f, worst.a, mid));
    std::push_heap(panels.begin(), panels.end(), larger_error);
    panels.push_back(gauss_kronrod(f, mid, worst.b));
    std::push_heap(panels.begin(), panels.end(), larger_error);
  }
  // Summing small panels first keeps the rounding of the total near one ulp.
  std::sort(panels.begin(), panels.end(),
            [](const Panel& p, const Panel& q) { return std::abs(p.kronrod) < std::abs(q.kronrod); });
  double total = 0;
  for (const Panel& p : panels) total += p.kronrod;
  return total;
}

SizeDistribution::SizeDistribution(const SizeDistributionSpec& spec) : spec_(spec) {
  const double a = spec_.r_min, b = spec_.r_max;
  require(std::isfinite(a) && a > 0, "r_min", "must be a finite radius > 0, got " + micrometres(a));
  require(std::isfinite(b) && b > a, "r_max",
          "must be finite and > r_min = " + micrometres(a) + ", got " + micrometres(b));

  switch (spec_.kind) {
    case DistributionKind::Uniform:
      mass_ = b - a;
      primitive_min_ = 0;
      break;
    case DistributionKind::Gaussian: {
      require(std::isfinite(spec_.mean), "mean", "must be finite");
      require(std::isfinite(spec_.std_dev) && spec_.std_dev > 0, "std_dev",
              "must be finite and > 0, got " + micrometres(spec_.std_dev));
      // Differences of Φ or of Q = 1 − Φ: take the side whose values are smaller in the
      // range, so the truncated CDF keeps full relative precision in a far tail.
      const double za = (a - spec_.mean) / spec_.std_dev, zb = (b - spec_.mean) / spec_.std_dev;
      complementary_ = 0.5 * std::erfc(za / std::numbers::sqrt2) < 0.5 * std::erfc(-zb / std::numbers::sqrt2);
      break;
    }
    case DistributionKind::Levy: {
      require(std::isfinite(spec_.scale) && spec_.scale > 0, "scale",
              "the Levy scale c must be finite and > 0, got " + micrometres(spec_.scale));
      require(std::isfinite(spec_.location) && spec_.location < a, "location",
              "the Levy location mu must be finite and < r_min = " + micrometres(a) + ", got " +
                  micrometres(spec_.location));
      // The untruncated CDF is erfc(s), s = sqrt(c/(2(r − μ))); as for the Gaussian, take
      // differences of erfc(s) or of erf(s), whichever is smaller over the range.
      const auto s = [&](double r) { return std::sqrt(spec_.scale / (2.0 * (r - spec_.location))); };
      complementary_ = std::erfc(s(b)) < std::erf(s(a));
      break;
    }
  }
  if (spec_.kind != DistributionKind::Uniform) {
    primitive_min_ = raw_primitive(a);
    mass_ = raw_primitive(b) - primitive_min_;
    // Below ~1e-290 the primitives are subnormal and the truncated CDF loses its precision.
    const bool gaussian = spec_.kind == DistributionKind::Gaussian;
    require(std::isfinite(mass_) && mass_ > 1e-290, gaussian ? "mean" : "scale",
            std::string(gaussian ? "the Gaussian of mean " + micrometres(spec_.mean) + " and std_dev " +
                                       micrometres(spec_.std_dev)
                                 : "the Levy distribution of scale " + micrometres(spec_.scale) + " and location " +
                                       micrometres(spec_.location)) +
                " has no usable probability mass in [r_min, r_max] = [" + micrometres(a) + ", " + micrometres(b) +
                "]: move the range or the distribution (radii in a bare number are metres)");
  }

  mean_ = expectation([](double r) { return r; });
  std_dev_ = std::sqrt(central_moment(2));
  skewness_ = central_moment(3) / (std_dev_ * std_dev_ * std_dev_);
}

double SizeDistribution::raw_pdf(double r) const {
  switch (spec_.kind) {
    case DistributionKind::Uniform:
      return 1.0;
    case DistributionKind::Gaussian: {
      const double z = (r - spec_.mean) / spec_.std_dev;
      return std::exp(-0.5 * z * z) * (0.5 * std::numbers::inv_sqrtpi * std::numbers::sqrt2) / spec_.std_dev;
    }
    case DistributionKind::Levy: {
      const double x = r - spec_.location;
      return std::sqrt(spec_.scale / (2.0 * std::numbers::pi * x)) / x * std::exp(-spec_.scale / (2.0 * x));
    }
  }
  return 0.0;
}

double SizeDistribution::raw_primitive(double r) const {
  switch (spec_.kind) {
    case DistributionKind::Uniform:
      return r - spec_.r_min;
    case DistributionKind::Gaussian: {
      const double t = (r - spec_.mean) / (spec_.std_dev * std::numbers::sqrt2);
      return complementary_ ? -0.5 * std::erfc(t) : 0.5 * std::erfc(-t);
    }
    case DistributionKind::Levy: {
      const double s = std::sqrt(spec_.scale / (2.0 * (r - spec_.location)));
      return complementary_ ? std::erfc(s) : -std::erf(s);
    }
  }
  return 0.0;
}

double SizeDistribution::pdf(double r) const {
  if (std::isnan(r)) return r;
  if (r < spec_.r_min || r > spec_.r_max) return 0.0;
  return raw_pdf(r) / mass_;
}

double SizeDistribution::cdf(double r) const {
  if (std::isnan(r)) return r;
  if (r <= spec_.r_min) return 0.0;
  if (r >= spec_.r_max) return 1.0;
  return std::clamp((raw_primitive(r) - primitive_min_) / mass_, 0.0, 1.0);
}

double SizeDistribution::raw_pdf_log_slope(double r) const {
  switch (spec_.kind) {
    case DistributionKind::Uniform:
      return 0.0;
    case DistributionKind::Gaussian:
      return -(r - spec_.mean) / (spec_.std_dev * spec_.std_dev);
    case DistributionKind::Levy: {
      const double x = r - spec_.location;
      return (spec_.scale / (2.0 * x) - 1.5) / x;
    }
  }
  return 0.0;
}

double SizeDistribution::starting_guess(double u) const {
  // The truncated CDF is the untruncated one mapped linearly, so the root is where the
  // primitive equals p; the approximate erf⁻¹ gets within ~0.2 % of it.
  const double p = primitive_min_ + u * mass_;
  double r = std::numeric_limits<double>::quiet_NaN();
  if (spec_.kind == DistributionKind::Gaussian) {
    // Φ(z) = p, or Q(z) = −p on the complementary side; erf(z/√2) = 2Φ − 1.
    const double tail = complementary_ ? -p : p;
    const double y = approximate_inverse_erf(2.0 * tail - 1.0, 4.0 * tail * (1.0 - tail));
    r = spec_.mean + (complementary_ ? -1.0 : 1.0) * std::numbers::sqrt2 * spec_.std_dev * y;
  } else if (spec_.kind == DistributionKind::Levy) {
    // erfc(s) = p, or erf(s) = −p; then r = μ + c/(2s²).
    const double e = complementary_ ? p : 1.0 + p;  // erfc(s)
    const double s = approximate_inverse_erf(1.0 - e, e * (2.0 - e));
    r = spec_.location + spec_.scale / (2.0 * s * s);
  }
  if (!(r > spec_.r_min && r < spec_.r_max)) r = spec_.r_min + u * (spec_.r_max - spec_.r_min);
  return r;
}

double SizeDistribution::inverse_cdf(double u) const {
  if (!(u >= 0.0 && u <= 1.0)) throw std::domain_error("inverse_cdf: u must lie in [0, 1]");
  const double a = spec_.r_min, b = spec_.r_max;
  if (u == 0.0) return a;
  if (u == 1.0) return b;
  if (spec_.kind == DistributionKind::Uniform) return std::min(a + u * (b - a), b);

  // Halley's method on the closed-form CDF, kept inside a bracket [lo, hi] that always
  // holds the root; a step that leaves it is replaced by bisection.
  double lo = a, hi = b, x = starting_guess(u);
  for (int iteration = 0; iteration < 200; ++iteration) {
    const double residual = (raw_primitive(x) - primitive_min_) / mass_ - u;
    if (residual == 0.0) return x;
    (residual < 0.0 ? lo : hi) = x;
    const double slope = raw_pdf(x) / mass_;
    const double halley = x - residual / (slope - 0.5 * residual * raw_pdf_log_slope(x));
    const double step = halley - x;
    const bool inside = halley > lo && halley < hi;  // false for a NaN or infinite step
    // The residual cannot get below the rounding of the CDF (~eps): the step from there is
    // the last one. Halley's error is cubic in the previous one, so after a step below
    // 1e-7·x (and a pdf that varies on the scale of x) the new point is exact to rounding.
    if (inside && (std::abs(residual) <= 2.0 * kEps || std::abs(step) <= 1e-7 * x)) return halley;
    if (std::abs(residual) <= 2.0 * kEps) return x;
    const double next = inside ? halley : 0.5 * (lo + hi);
    if (std::abs(next - x) <= 2.0 * kEps * x || hi - lo <= 2.0 * kEps * hi) return next;
    x = next;
  }
  return x;
}

double SizeDistribution::expectation(const std::function<double(double)>& g) const {
  return integrate_adaptive([&](double r) { return g(r) * pdf(r); }, spec_.r_min, spec_.r_max);
}

double SizeDistribution::central_moment(int k) const {
  if (k < 0) throw std::domain_error("central_moment: k must be >= 0");
  const double m = mean_;
  return expectation([m, k](double r) { return std::pow(r - m, k); });
}

}  // namespace granpack
