#include "contact_kernels.hpp"

#include <algorithm>
#include <cmath>

// Each kernel is compiled for the baseline and for x86-64-v3 (AVX2) and -v4 (AVX-512); the
// loader picks the best the CPU runs. The build turns floating-point contraction off, so
// the clones differ in speed only.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define GRANPACK_VECTOR_CLONES __attribute__((target_clones("default", "arch=x86-64-v3", "arch=x86-64-v4")))
#else
#define GRANPACK_VECTOR_CLONES
#endif

namespace granpack::kernels {

namespace {

template <bool Tangential, bool Restitution>
[[gnu::always_inline]] inline void contact_lane(const ContactLawParams& law, ContactBatch& b, std::size_t q) {
  const ContactConstants& cc = law.cc;
  const double dx = b.dx[q], dy = b.dy[q], dz = b.dz[q];
  const double dist = std::sqrt(dx * dx + dy * dy + dz * dz);
  const double inv_dist = 1.0 / dist;
  const double nx = dx * inv_dist, ny = dy * inv_dist, nz = dz * inv_dist;
  const double delta = b.sum_r[q] - dist;
  b.overlap_ratio[q] = delta * b.inv_r_min[q];
  const double vx = b.vx[q], vy = b.vy[q], vz = b.vz[q];
  const double vn = vx * nx + vy * ny + vz * nz;
  const double fn = Restitution ? hertz_restitution_normal_force(cc.E, b.sqrt_rbar[q], delta, vn, b.mbar[q],
                                                                 cc.restitution_factor)
                                : hertz_normal_force(cc.E, b.sqrt_rbar[q], delta, vn, cc.gamma_n);
  double fx = fn * nx, fy = fn * ny, fz = fn * nz;
  if constexpr (Tangential) {
    double hx = b.hx[q], hy = b.hy[q], hz = b.hz[q];
    // rotate_into_tangent_plane
    const double len2 = hx * hx + hy * hy + hz * hz;
    const double hn = hx * nx + hy * ny + hz * nz;
    hx -= hn * nx;
    hy -= hn * ny;
    hz -= hn * nz;
    const double keep = tangent_plane_rescale(len2, hx * hx + hy * hy + hz * hz);
    hx *= keep;
    hy *= keep;
    hz *= keep;
    // contact_point_velocity v_ij + n̂ × (Ri ωi + Rj ωj), its tangential part × dt
    const double wx = b.wx[q], wy = b.wy[q], wz = b.wz[q];
    const double cx = vx + (ny * wz - nz * wy);
    const double cy = vy + (nz * wx - nx * wz);
    const double cz = vz + (nx * wy - ny * wx);
    const double cn = cx * nx + cy * ny + cz * nz;
    hx += (cx - cn * nx) * law.history_dt;
    hy += (cy - cn * ny) * law.history_dt;
    hz += (cz - cn * nz) * law.history_dt;
    const MindlinCoefficients m = mindlin_coefficients(hx * hx + hy * hy + hz * hz, fn, delta, cc.mu, cc.slip_ratio);
    const double tx = m.force_per_history * hx, ty = m.force_per_history * hy, tz = m.force_per_history * hz;
    b.hx[q] = hx * m.history_scale;
    b.hy[q] = hy * m.history_scale;
    b.hz[q] = hz * m.history_scale;
    fx += tx;
    fy += ty;
    fz += tz;
    b.ax[q] = ny * tz - nz * ty;
    b.ay[q] = nz * tx - nx * tz;
    b.az[q] = nx * ty - ny * tx;
  } else {
    b.ax[q] = b.ay[q] = b.az[q] = 0.0;
  }
  b.fx[q] = fx;
  b.fy[q] = fy;
  b.fz[q] = fz;
  b.fn[q] = fn;
}

template <bool Tangential, bool Restitution>
[[gnu::always_inline]] inline void contact_lanes(const ContactLawParams& law, ContactBatch& b, std::size_t count) {
#pragma omp simd
  for (std::size_t q = 0; q < count; ++q) contact_lane<Tangential, Restitution>(law, b, q);
}

// F(r)/r of eq. 10 for a pair at squared distance r2 with radii summing to sum_r; 0 outside
// Ri + Rj < r < rc. Symmetric in the pair, so both spheres of a pair get the same value.
template <bool Shifted>
[[gnu::always_inline]] inline double cohesion_f_over_r(const CohesionParams& law, double r2, double sum_r) {
  const double rc = law.cutoff_factor * sum_r;
  const bool in_range = (r2 > sum_r * sum_r) & (r2 < rc * rc);
  const double sigma = lj_sigma_factor() * sum_r;
  const double safe_r2 = in_range ? r2 : sum_r * sum_r;
  double f_over_r;
  if constexpr (Shifted) {
    const double dist = std::sqrt(safe_r2);
    f_over_r = (lj_force(law.epsilon, sigma, dist) - lj_force(law.epsilon, sigma, rc)) / dist;
  } else {
    f_over_r = lj_force_over_r(law.epsilon, sigma * sigma, safe_r2);
  }
  return in_range ? f_over_r : 0.0;
}

// The terms on sphere i from its partners: a plain loop the compiler vectorises (xi
// broadcast, xj gathered).
template <bool Shifted>
[[gnu::always_inline]] inline void cohesion_terms_on(const CohesionParams& law, const double* xyz, const double* r,
                                                      std::uint32_t i, const std::uint32_t* partner,
                                                      std::uint32_t count, double* gx, double* gy, double* gz) {
  const double xi = xyz[3 * i], yi = xyz[3 * i + 1], zi = xyz[3 * i + 2], ri = r[i];
#pragma omp simd
  for (std::uint32_t q = 0; q < count; ++q) {
    const std::uint32_t j = partner[q];
    const double dx = xi - xyz[3 * j], dy = yi - xyz[3 * j + 1], dz = zi - xyz[3 * j + 2];
    const double f_over_r = cohesion_f_over_r<Shifted>(law, dx * dx + dy * dy + dz * dz, ri + r[j]);
    gx[q] = f_over_r * dx;
    gy[q] = f_over_r * dy;
    gz[q] = f_over_r * dz;
  }
}

}  // namespace

GRANPACK_VECTOR_CLONES
void evaluate_contacts(const ContactLawParams& law, ContactBatch& b, std::size_t count) {
  if (law.cc.constant_restitution) {
    if (law.tangential) contact_lanes<true, true>(law, b, count);
    else contact_lanes<false, true>(law, b, count);
  } else {
    if (law.tangential) contact_lanes<true, false>(law, b, count);
    else contact_lanes<false, false>(law, b, count);
  }
}

GRANPACK_VECTOR_CLONES
void cohesion_terms(const CohesionParams& law, const double* xyz, const double* r, std::uint32_t i,
                    const std::uint32_t* partner, std::uint32_t count, double* gx, double* gy, double* gz) {
  if (law.force_shifted) cohesion_terms_on<true>(law, xyz, r, i, partner, count, gx, gy, gz);
  else cohesion_terms_on<false>(law, xyz, r, i, partner, count, gx, gy, gz);
}

}  // namespace granpack::kernels
