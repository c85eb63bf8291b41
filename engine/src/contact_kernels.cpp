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

// Two passes per chunk of neighbours: the pair terms into a buffer (a plain loop the
// compiler vectorises, gathering xj), then a sum in 8 fixed lanes. A vector reduction
// would be faster to write but its order would follow the instruction set.
template <bool Shifted>
[[gnu::always_inline]] inline void cohesion_lanes(const CohesionParams& law, const double* xyz, const double* r,
                                                  std::uint32_t i, const std::uint32_t* nbr, std::uint32_t begin,
                                                  std::uint32_t end, double out[3]) {
  constexpr std::uint32_t kLanes = 8, kChunk = 256;
  alignas(64) double gx[kChunk], gy[kChunk], gz[kChunk];
  alignas(64) double ax[kLanes] = {}, ay[kLanes] = {}, az[kLanes] = {};
  const double xi = xyz[3 * i], yi = xyz[3 * i + 1], zi = xyz[3 * i + 2], ri = r[i];
  const double sigma_factor = lj_sigma_factor();
  const double cut = law.cutoff_factor;
  const double eps = law.epsilon;
  for (std::uint32_t q0 = begin; q0 < end; q0 += kChunk) {
    const std::uint32_t count = std::min(kChunk, end - q0);
    const std::uint32_t* partner = nbr + q0;
#pragma omp simd
    for (std::uint32_t q = 0; q < count; ++q) {
      const std::uint32_t j = partner[q];
      const double dx = xi - xyz[3 * j], dy = yi - xyz[3 * j + 1], dz = zi - xyz[3 * j + 2];
      const double r2 = dx * dx + dy * dy + dz * dz;
      const double sum_r = ri + r[j];
      const double rc = cut * sum_r;
      const bool in_range = (r2 > sum_r * sum_r) & (r2 < rc * rc);
      const double sigma = sigma_factor * sum_r;
      const double safe_r2 = in_range ? r2 : sum_r * sum_r;
      double f_over_r;
      if constexpr (Shifted) {
        const double dist = std::sqrt(safe_r2);
        f_over_r = (lj_force(eps, sigma, dist) - lj_force(eps, sigma, rc)) / dist;
      } else {
        f_over_r = lj_force_over_r(eps, sigma * sigma, safe_r2);
      }
      f_over_r = in_range ? f_over_r : 0.0;
      gx[q] = f_over_r * dx;
      gy[q] = f_over_r * dy;
      gz[q] = f_over_r * dz;
    }
    const std::uint32_t padded = (count + kLanes - 1) / kLanes * kLanes;
    for (std::uint32_t q = count; q < padded; ++q) gx[q] = gy[q] = gz[q] = 0.0;
    for (std::uint32_t q = 0; q < padded; q += kLanes)
      for (std::uint32_t l = 0; l < kLanes; ++l) {
        ax[l] += gx[q + l];
        ay[l] += gy[q + l];
        az[l] += gz[q + l];
      }
  }
  out[0] = ((ax[0] + ax[1]) + (ax[2] + ax[3])) + ((ax[4] + ax[5]) + (ax[6] + ax[7]));
  out[1] = ((ay[0] + ay[1]) + (ay[2] + ay[3])) + ((ay[4] + ay[5]) + (ay[6] + ay[7]));
  out[2] = ((az[0] + az[1]) + (az[2] + az[3])) + ((az[4] + az[5]) + (az[6] + az[7]));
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
void accumulate_cohesion(const CohesionParams& law, const double* xyz, const double* r, std::uint32_t i,
                         const std::uint32_t* nbr, std::uint32_t begin, std::uint32_t end, double out[3]) {
  if (law.force_shifted) cohesion_lanes<true>(law, xyz, r, i, nbr, begin, end, out);
  else cohesion_lanes<false>(law, xyz, r, i, nbr, begin, end, out);
}

}  // namespace granpack::kernels
