#include "contact_kernels.hpp"

#include <algorithm>
#include <cstddef>
#include <cmath>
#include <limits>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

// Each kernel is compiled for the baseline and for x86-64-v3 (AVX2) and -v4 (AVX-512); the
// loader picks the best the CPU runs. The build turns floating-point contraction off, so
// the clones differ in speed only.
// GRANPACK_NO_AVX512_CLONES (CMake option of that name) leaves the -v4 clone out, so that a
// CPU with AVX-512 can measure the AVX2 code; GRANPACK_NO_VECTOR_CLONES leaves the baseline
// only (the kernel tests are also built both ways, to run that code on any CPU).
#if defined(GRANPACK_NO_VECTOR_CLONES)
#define GRANPACK_VECTOR_CLONES
#elif defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(GRANPACK_NO_AVX512_CLONES)
#define GRANPACK_VECTOR_CLONES __attribute__((target_clones("default", "arch=x86-64-v3")))
#elif defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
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

// Lanes [first, count) from the entries' motion rows (A: sphere i's, O: sphere j's).
template <bool Tangential, bool Restitution>
[[gnu::always_inline]] inline void fill_contact_lanes_from(const LaneSources& s, const std::uint32_t* entry,
                                                           std::size_t first, std::size_t count, ContactBatch& b) {
  const double* MR = s.motion;
#pragma omp simd
  for (std::size_t q = first; q < count; ++q) {
    const ContactEntry& e = s.C[entry[q]];
    const double* A = MR + kMotionStride * e.i;
    const double* O = MR + kMotionStride * e.j;
    b.inv_r_min[q] = std::max(A[kMotionInvR], O[kMotionInvR]);
    b.sqrt_rbar[q] = e.sqrt_rbar;
    if constexpr (Restitution) b.mbar[q] = A[kMotionMass] * O[kMotionMass] / (A[kMotionMass] + O[kMotionMass]);
    b.vx[q] = A[kMotionV] - O[kMotionV];
    b.vy[q] = A[kMotionV + 1] - O[kMotionV + 1];
    b.vz[q] = A[kMotionV + 2] - O[kMotionV + 2];
    if constexpr (Tangential) {
      b.wx[q] = A[kMotionRW] + O[kMotionRW];
      b.wy[q] = A[kMotionRW + 1] + O[kMotionRW + 1];
      b.wz[q] = A[kMotionRW + 2] + O[kMotionRW + 2];
      b.hx[q] = e.history.x();
      b.hy[q] = e.history.y();
      b.hz[q] = e.history.z();
    }
  }
}

template <bool Tangential, bool Restitution>
[[gnu::always_inline]] inline void fill_contact_lanes(const LaneSources& s, const std::uint32_t* entry,
                                                      std::size_t count, ContactBatch& b) {
  fill_contact_lanes_from<Tangential, Restitution>(s, entry, 0, count, b);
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
[[gnu::always_inline]] inline void cohesion_terms_on(const CohesionParams& law, const double* xr, std::uint32_t i,
                                                      const std::uint32_t* partner, std::uint32_t count, double* gx,
                                                      double* gy, double* gz) {
  const double xi = xr[4 * i], yi = xr[4 * i + 1], zi = xr[4 * i + 2], ri = xr[4 * i + 3];
#pragma omp simd
  for (std::uint32_t q = 0; q < count; ++q) {
    const std::uint32_t j = partner[q];
    const double dx = xi - xr[4 * j], dy = yi - xr[4 * j + 1], dz = zi - xr[4 * j + 2];
    const double f_over_r = cohesion_f_over_r<Shifted>(law, dx * dx + dy * dy + dz * dz, ri + xr[4 * j + 3]);
    gx[q] = f_over_r * dx;
    gy[q] = f_over_r * dy;
    gz[q] = f_over_r * dz;
  }
}

// The order in which an owner takes its own terms, the same on every path: its k-th listed
// partner goes into lane k mod kLanes (an owner's list padded with the owner itself to a
// multiple of kLanes: r = 0 there, outside the range, a +0 term), each lane summed in list
// order from +0, then the lanes pairwise, ((0+4) + (2+6)) + ((1+5) + (3+7)), and that total
// added to what the owner's slot holds (the terms of earlier owners). Eight lanes are the
// AVX-512 path's registers; the owner's sum is then no serial chain of one add a partner.
constexpr std::uint32_t kLanes = 8;

inline double lane_total(const double* a) { return ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7])); }

// The sums a scatter writes: those of spheres [lo, hi) (a thread's share; all of them on one
// thread). The owners outside the share add only their runs of partners inside it
// (OwnerRun, by owner; those below lo come before the share's own owners, those from hi on
// after, as in the owner order of the whole scatter). A term bound for a sphere outside the
// share goes to a scratch row instead (the owner's own terms still take it).
struct SumShare {
  std::uint32_t lo = 0, hi = 0;
  const OwnerRun *runs = nullptr, *runs_end = nullptr;
  bool holds(std::uint32_t j) const { return j - lo < hi - lo; }
#if defined(__x86_64__) && defined(__GNUC__)
  // Whether the share holds all of p[0, 8): the AVX-512 path's test for a group whose terms
  // all stay in the share (most), one compare instead of eight.
  __attribute__((target("avx512f"), always_inline)) bool holds_all8(const std::uint32_t* p) const {
    const __m512i v = _mm512_castsi256_si512(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
    const __mmask16 in = _mm512_cmp_epu32_mask(_mm512_sub_epi32(v, _mm512_set1_epi32(static_cast<int>(lo))),
                                                _mm512_set1_epi32(static_cast<int>(hi - lo)), _MM_CMPINT_LT);
    return (in & 0xFF) == 0xFF;
  }
#endif
  // Owner i's partners to take, [first, end): its whole list as given if i is in the share,
  // else its run (the next of `runs`, which advances past it), or none.
  bool owner_run(std::uint32_t i, const OwnerRun*& run, std::uint32_t& first, std::uint32_t& end) const {
    if (holds(i)) return true;
    first = end = 0;
    if (run != runs_end && run->owner == i) {
      first = run->begin;
      end = run->end;
      ++run;
    }
    return false;
  }
};

template <bool Shifted, bool Shared>
void scatter_cohesion_portable(const CohesionParams& law, const double* xr, const std::uint32_t* start,
                               const std::uint32_t* partner, std::size_t n, SumShare share, double* sum4) {
  constexpr std::uint32_t kChunk = 256;
  static_assert(kChunk % kLanes == 0, "a chunk holds whole lane groups");
  alignas(64) double gx[kChunk], gy[kChunk], gz[kChunk];
  std::uint32_t padded[kChunk];
  double scratch[4] = {0, 0, 0, 0};
  const OwnerRun* run = share.runs;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t own = static_cast<std::uint32_t>(i);
    std::uint32_t b = start[i], e = start[i + 1];
    const bool owned = !Shared || share.owner_run(own, run, b, e);
    double ax[kLanes] = {}, ay[kLanes] = {}, az[kLanes] = {};
    for (std::uint32_t k0 = b; k0 < e; k0 += kChunk) {
      const std::uint32_t count = std::min(kChunk, e - k0);
      const std::uint32_t lanes = (count + kLanes - 1) / kLanes * kLanes;
      for (std::uint32_t q = 0; q < lanes; ++q) padded[q] = q < count ? partner[k0 + q] : own;
      cohesion_terms_on<Shifted>(law, xr, own, padded, lanes, gx, gy, gz);
      for (std::uint32_t q = 0; q < lanes; ++q) {
        double* sj = !Shared || share.holds(padded[q]) ? sum4 + 4 * std::size_t{padded[q]} : scratch;
        ax[q % kLanes] += gx[q];
        ay[q % kLanes] += gy[q];
        az[q % kLanes] += gz[q];
        sj[0] -= gx[q];
        sj[1] -= gy[q];
        sj[2] -= gz[q];
      }
    }
    if (!owned) continue;
    sum4[4 * i] = sum4[4 * i] + lane_total(ax);
    sum4[4 * i + 1] = sum4[4 * i + 1] + lane_total(ay);
    sum4[4 * i + 2] = sum4[4 * i + 2] + lane_total(az);
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
// The intrinsics paths (AVX2 and AVX-512: the scatter, the kick, the drift), picked at run time.
#define GRANPACK_HAVE_AVX2_PATH 1

// lj_force(ε, σ, r) of contact_law.hpp, four lanes: 24ε/σ · s⁷(2s⁶ − 1), s = σ/r.
__attribute__((target("avx2"), always_inline)) inline __m256d lj_force_avx2(__m256d eps24, __m256d sigma, __m256d r) {
  const __m256d one = _mm256_set1_pd(1.0), two = _mm256_set1_pd(2.0);
  const __m256d s = _mm256_div_pd(sigma, r);
  const __m256d s2 = _mm256_mul_pd(s, s);
  const __m256d s6 = _mm256_mul_pd(_mm256_mul_pd(s2, s2), s2);
  const __m256d s7 = _mm256_mul_pd(s6, s);
  return _mm256_mul_pd(_mm256_mul_pd(_mm256_div_pd(eps24, sigma), s7), _mm256_sub_pd(_mm256_mul_pd(two, s6), one));
}

// The owner's lane sums (x: lanes 0–3 in lo, 4–7 in hi; y, z alike) totalled in lane_total's
// order and added to its row x y z 0.
__attribute__((target("avx2"), always_inline)) inline void add_lane_totals(double* row, __m256d x_lo, __m256d x_hi,
                                                                           __m256d y_lo, __m256d y_hi, __m256d z_lo,
                                                                           __m256d z_hi) {
  const __m256d sx = _mm256_add_pd(x_lo, x_hi), sy = _mm256_add_pd(y_lo, y_hi), sz = _mm256_add_pd(z_lo, z_hi);
  const __m256d zero = _mm256_setzero_pd();
  const __m256d xy02 = _mm256_unpacklo_pd(sx, sy), xy13 = _mm256_unpackhi_pd(sx, sy);  // x0 y0 x2 y2, x1 y1 x3 y3
  const __m256d z02 = _mm256_unpacklo_pd(sz, zero), z13 = _mm256_unpackhi_pd(sz, zero);
  const __m256d t02 = _mm256_add_pd(_mm256_permute2f128_pd(xy02, z02, 0x20), _mm256_permute2f128_pd(xy02, z02, 0x31));
  const __m256d t13 = _mm256_add_pd(_mm256_permute2f128_pd(xy13, z13, 0x20), _mm256_permute2f128_pd(xy13, z13, 0x31));
  _mm256_storeu_pd(row, _mm256_add_pd(_mm256_loadu_pd(row), _mm256_add_pd(t02, t13)));
}

// Eight partners a group, as two halves of four: their x y z R rows are loaded whole and
// transposed into lanes, the four terms transposed back into x y z 0 rows, so a partner's
// sum is one load, subtract and store (the plain path spends ~20 scalar loads and stores a
// pair). Lane arithmetic is cohesion_f_over_r's, operation for operation (no FMA: the
// target is AVX2 alone).
template <bool Shifted, bool Shared>
__attribute__((target("avx2"))) void scatter_cohesion_avx2(const CohesionParams& law, const double* xr,
                                                           const std::uint32_t* start, const std::uint32_t* partner,
                                                           std::size_t n, SumShare share, double* sum4) {
  const __m256d cutoff = _mm256_set1_pd(law.cutoff_factor);
  const __m256d sigma_factor = _mm256_set1_pd(lj_sigma_factor());
  const __m256d eps24 = _mm256_set1_pd(24.0 * law.epsilon);
  const __m256d one = _mm256_set1_pd(1.0), two = _mm256_set1_pd(2.0), zero = _mm256_setzero_pd();
  // One scratch row a lane (SumShare): terms for other shares make no chain through one row.
  alignas(32) double scratch[4][4] = {};
  const OwnerRun* run = share.runs;
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t own = static_cast<std::uint32_t>(i);
    std::uint32_t first = start[i], end = start[i + 1];
    const bool owned = !Shared || share.owner_run(own, run, first, end);
    const __m256d xi = _mm256_set1_pd(xr[4 * i]), yi = _mm256_set1_pd(xr[4 * i + 1]),
                  zi = _mm256_set1_pd(xr[4 * i + 2]), ri = _mm256_set1_pd(xr[4 * i + 3]);
    __m256d ax[2] = {zero, zero}, ay[2] = {zero, zero}, az[2] = {zero, zero};
    for (std::uint32_t k0 = first; k0 < end; k0 += kLanes)
      for (std::uint32_t h = 0; h < 2; ++h) {
        // A short last group is filled up with the owner itself: its lanes see r = 0,
        // outside the range, add +0 to the lane sums and take −(+0) from the owner's slot.
        const std::uint32_t k = k0 + 4 * h;
        const std::uint32_t j0 = k < end ? partner[k] : own;
        const std::uint32_t j1 = k + 1 < end ? partner[k + 1] : own;
        const std::uint32_t j2 = k + 2 < end ? partner[k + 2] : own;
        const std::uint32_t j3 = k + 3 < end ? partner[k + 3] : own;
        auto row_of = [&](std::uint32_t j, int lane) {
          return !Shared || share.holds(j) ? sum4 + 4 * std::size_t{j} : scratch[lane];
        };
        double* s0 = row_of(j0, 0);
        double* s1 = row_of(j1, 1);
        double* s2 = row_of(j2, 2);
        double* s3 = row_of(j3, 3);
        const __m256d a0 = _mm256_loadu_pd(xr + 4 * std::size_t{j0});
        const __m256d a1 = _mm256_loadu_pd(xr + 4 * std::size_t{j1});
        const __m256d a2 = _mm256_loadu_pd(xr + 4 * std::size_t{j2});
        const __m256d a3 = _mm256_loadu_pd(xr + 4 * std::size_t{j3});
        const __m256d t0 = _mm256_unpacklo_pd(a0, a1);  // x0 x1 z0 z1
        const __m256d t1 = _mm256_unpackhi_pd(a0, a1);  // y0 y1 R0 R1
        const __m256d t2 = _mm256_unpacklo_pd(a2, a3);
        const __m256d t3 = _mm256_unpackhi_pd(a2, a3);
        const __m256d dx = _mm256_sub_pd(xi, _mm256_permute2f128_pd(t0, t2, 0x20));
        const __m256d dy = _mm256_sub_pd(yi, _mm256_permute2f128_pd(t1, t3, 0x20));
        const __m256d dz = _mm256_sub_pd(zi, _mm256_permute2f128_pd(t0, t2, 0x31));
        const __m256d sum_r = _mm256_add_pd(ri, _mm256_permute2f128_pd(t1, t3, 0x31));
        const __m256d r2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
                                         _mm256_mul_pd(dz, dz));
        // cohesion_f_over_r
        const __m256d rc = _mm256_mul_pd(cutoff, sum_r);
        const __m256d contact2 = _mm256_mul_pd(sum_r, sum_r);
        const __m256d in_range = _mm256_and_pd(_mm256_cmp_pd(r2, contact2, _CMP_GT_OQ),
                                               _mm256_cmp_pd(r2, _mm256_mul_pd(rc, rc), _CMP_LT_OQ));
        const __m256d sigma = _mm256_mul_pd(sigma_factor, sum_r);
        const __m256d safe_r2 = _mm256_blendv_pd(contact2, r2, in_range);
        __m256d f_over_r;
        if constexpr (Shifted) {
          const __m256d dist = _mm256_sqrt_pd(safe_r2);
          f_over_r =
              _mm256_div_pd(_mm256_sub_pd(lj_force_avx2(eps24, sigma, dist), lj_force_avx2(eps24, sigma, rc)), dist);
        } else {
          const __m256d inv_r2 = _mm256_div_pd(one, safe_r2);
          const __m256d q2 = _mm256_mul_pd(_mm256_mul_pd(sigma, sigma), inv_r2);
          const __m256d q6 = _mm256_mul_pd(_mm256_mul_pd(q2, q2), q2);
          f_over_r = _mm256_mul_pd(
              _mm256_mul_pd(_mm256_mul_pd(eps24, q6), _mm256_sub_pd(_mm256_mul_pd(two, q6), one)), inv_r2);
        }
        f_over_r = _mm256_blendv_pd(zero, f_over_r, in_range);
        const __m256d gx = _mm256_mul_pd(f_over_r, dx), gy = _mm256_mul_pd(f_over_r, dy),
                      gz = _mm256_mul_pd(f_over_r, dz);
        ax[h] = _mm256_add_pd(ax[h], gx);
        ay[h] = _mm256_add_pd(ay[h], gy);
        az[h] = _mm256_add_pd(az[h], gz);
        const __m256d u0 = _mm256_unpacklo_pd(gx, gy);    // gx0 gy0 gx2 gy2
        const __m256d u1 = _mm256_unpackhi_pd(gx, gy);    // gx1 gy1 gx3 gy3
        const __m256d u2 = _mm256_unpacklo_pd(gz, zero);  // gz0 0 gz2 0
        const __m256d u3 = _mm256_unpackhi_pd(gz, zero);
        _mm256_storeu_pd(s0, _mm256_sub_pd(_mm256_loadu_pd(s0), _mm256_permute2f128_pd(u0, u2, 0x20)));
        _mm256_storeu_pd(s1, _mm256_sub_pd(_mm256_loadu_pd(s1), _mm256_permute2f128_pd(u1, u3, 0x20)));
        _mm256_storeu_pd(s2, _mm256_sub_pd(_mm256_loadu_pd(s2), _mm256_permute2f128_pd(u0, u2, 0x31)));
        _mm256_storeu_pd(s3, _mm256_sub_pd(_mm256_loadu_pd(s3), _mm256_permute2f128_pd(u1, u3, 0x31)));
      }
    if (owned) add_lane_totals(sum4 + 4 * i, ax[0], ax[1], ay[0], ay[1], az[0], az[1]);
  }
}

// Eight partners a group in 512-bit registers: rows are paired into registers (e, e+4) and
// transposed into lanes with two-source permutes. The terms go to the partners without a
// transpose back: each lane's F/r is broadcast over its row, times the row's xi − xj, with
// the R column masked to 0, so two partners' sums take one 512-bit subtract.
__attribute__((target("avx512f"), always_inline)) inline __m512d lj_force_avx512(__m512d eps24, __m512d sigma,
                                                                                 __m512d r) {
  const __m512d one = _mm512_set1_pd(1.0), two = _mm512_set1_pd(2.0);
  const __m512d s = _mm512_div_pd(sigma, r);
  const __m512d s2 = _mm512_mul_pd(s, s);
  const __m512d s6 = _mm512_mul_pd(_mm512_mul_pd(s2, s2), s2);
  const __m512d s7 = _mm512_mul_pd(s6, s);
  return _mm512_mul_pd(_mm512_mul_pd(_mm512_div_pd(eps24, sigma), s7), _mm512_sub_pd(_mm512_mul_pd(two, s6), one));
}

template <bool Shifted, bool Shared>
__attribute__((target("avx512f"))) void scatter_cohesion_avx512(const CohesionParams& law, const double* xr,
                                                               const std::uint32_t* start,
                                                               const std::uint32_t* partner, std::size_t n,
                                                               SumShare share, double* sum4) {
  const __m512d cutoff = _mm512_set1_pd(law.cutoff_factor);
  const __m512d sigma_factor = _mm512_set1_pd(lj_sigma_factor());
  const __m512d eps24 = _mm512_set1_pd(24.0 * law.epsilon);
  const __m512d one = _mm512_set1_pd(1.0), two = _mm512_set1_pd(2.0), zero = _mm512_setzero_pd();
  // Lanes 2k, 2k+1 of the first source and of the second, alternating by pairs.
  const __m512i even_pairs = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i odd_pairs = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  // Lane e over the first row of a register, lane e+4 over the second.
  const __m512i lane_over_rows[4] = {
      _mm512_setr_epi64(0, 0, 0, 0, 4, 4, 4, 4), _mm512_setr_epi64(1, 1, 1, 1, 5, 5, 5, 5),
      _mm512_setr_epi64(2, 2, 2, 2, 6, 6, 6, 6), _mm512_setr_epi64(3, 3, 3, 3, 7, 7, 7, 7)};
  constexpr std::uint32_t kPrefetchAhead = 32;  // list entries, across owners
  const std::uint32_t total = start[n];
  // One scratch row a lane and group parity (SumShare): no chain through one row.
  alignas(64) double scratch[2][kLanes][4] = {};
  const OwnerRun* run = share.runs;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t first = start[i], end = start[i + 1];
    const bool owned = !Shared || share.owner_run(static_cast<std::uint32_t>(i), run, first, end);
    if (!owned && first == end) continue;
    const __m512d xi = _mm512_set1_pd(xr[4 * i]), yi = _mm512_set1_pd(xr[4 * i + 1]),
                  zi = _mm512_set1_pd(xr[4 * i + 2]), ri = _mm512_set1_pd(xr[4 * i + 3]);
    const __m512d xi_rows = _mm512_broadcast_f64x4(_mm256_loadu_pd(xr + 4 * i));  // x y z R, twice
    __m512d ax = zero, ay = zero, az = zero;
    for (std::uint32_t k = first; k < end; k += kLanes) {
      // A short last group is filled up with the owner itself, as in the AVX2 path.
      std::uint32_t j[kLanes];
      for (std::uint32_t e = 0; e < kLanes; ++e) j[e] = k + e < end ? partner[k + e] : static_cast<std::uint32_t>(i);
      if (law.prefetch && k + kPrefetchAhead + kLanes <= total)
        for (std::uint32_t e = 0; e < kLanes; ++e) {
          const std::size_t ahead = partner[k + kPrefetchAhead + e];
          __builtin_prefetch(xr + 4 * ahead, 0, kCohesionPrefetchLocality);
          __builtin_prefetch(sum4 + 4 * ahead, 1, kCohesionPrefetchLocality);
        }
      double* dst[kLanes];
      if (!Shared || (k + kLanes <= end && share.holds_all8(partner + k)))
        for (std::uint32_t e = 0; e < kLanes; ++e) dst[e] = sum4 + 4 * std::size_t{j[e]};
      else
        for (std::uint32_t e = 0; e < kLanes; ++e)
          dst[e] = share.holds(j[e]) ? sum4 + 4 * std::size_t{j[e]} : scratch[(k / kLanes) & 1][e];
      __m256d row[8];
      for (int e = 0; e < 8; ++e) row[e] = _mm256_loadu_pd(xr + 4 * std::size_t{j[e]});
      // z_e = rows e and e+4: x_e y_e z_e R_e x_{e+4} ...
      const __m512d z0 = _mm512_insertf64x4(_mm512_castpd256_pd512(row[0]), row[4], 1);
      const __m512d z1 = _mm512_insertf64x4(_mm512_castpd256_pd512(row[1]), row[5], 1);
      const __m512d z2 = _mm512_insertf64x4(_mm512_castpd256_pd512(row[2]), row[6], 1);
      const __m512d z3 = _mm512_insertf64x4(_mm512_castpd256_pd512(row[3]), row[7], 1);
      const __m512d t0 = _mm512_unpacklo_pd(z0, z1);  // x0 x1 z0 z1 x4 x5 z4 z5
      const __m512d t1 = _mm512_unpackhi_pd(z0, z1);  // y0 y1 R0 R1 y4 y5 R4 R5
      const __m512d t2 = _mm512_unpacklo_pd(z2, z3);  // x2 x3 z2 z3 x6 x7 z6 z7
      const __m512d t3 = _mm512_unpackhi_pd(z2, z3);
      const __m512d dx = _mm512_sub_pd(xi, _mm512_permutex2var_pd(t0, even_pairs, t2));
      const __m512d dy = _mm512_sub_pd(yi, _mm512_permutex2var_pd(t1, even_pairs, t3));
      const __m512d dz = _mm512_sub_pd(zi, _mm512_permutex2var_pd(t0, odd_pairs, t2));
      const __m512d sum_r = _mm512_add_pd(ri, _mm512_permutex2var_pd(t1, odd_pairs, t3));
      const __m512d r2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)),
                                       _mm512_mul_pd(dz, dz));
      // cohesion_f_over_r
      const __m512d rc = _mm512_mul_pd(cutoff, sum_r);
      const __m512d contact2 = _mm512_mul_pd(sum_r, sum_r);
      const __mmask8 in_range = _mm512_cmp_pd_mask(r2, contact2, _CMP_GT_OQ) &
                                _mm512_cmp_pd_mask(r2, _mm512_mul_pd(rc, rc), _CMP_LT_OQ);
      const __m512d sigma = _mm512_mul_pd(sigma_factor, sum_r);
      const __m512d safe_r2 = _mm512_mask_blend_pd(in_range, contact2, r2);
      __m512d f_over_r;
      if constexpr (Shifted) {
        const __m512d dist = _mm512_sqrt_pd(safe_r2);
        f_over_r =
            _mm512_div_pd(_mm512_sub_pd(lj_force_avx512(eps24, sigma, dist), lj_force_avx512(eps24, sigma, rc)), dist);
      } else {
        const __m512d inv_r2 = _mm512_div_pd(one, safe_r2);
        const __m512d q2 = _mm512_mul_pd(_mm512_mul_pd(sigma, sigma), inv_r2);
        const __m512d q6 = _mm512_mul_pd(_mm512_mul_pd(q2, q2), q2);
        f_over_r = _mm512_mul_pd(_mm512_mul_pd(_mm512_mul_pd(eps24, q6), _mm512_sub_pd(_mm512_mul_pd(two, q6), one)),
                                 inv_r2);
      }
      f_over_r = _mm512_mask_blend_pd(in_range, zero, f_over_r);
      ax = _mm512_add_pd(ax, _mm512_mul_pd(f_over_r, dx));
      ay = _mm512_add_pd(ay, _mm512_mul_pd(f_over_r, dy));
      az = _mm512_add_pd(az, _mm512_mul_pd(f_over_r, dz));
      const __m512d pair_rows[4] = {z0, z1, z2, z3};
      for (int e = 0; e < 4; ++e) {
        // x y z of the terms on partners e and e+4 (0 in the R column): F/r · (xi − xj),
        // the same product as the lanes' f_over_r · dx.
        const __m512d fe = _mm512_permutexvar_pd(lane_over_rows[e], f_over_r);
        const __m512d ge = _mm512_maskz_mul_pd(0x77, fe, _mm512_sub_pd(xi_rows, pair_rows[e]));
        double* lo = dst[e];
        double* hi = dst[e + 4];
        const __m512d sums = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_loadu_pd(lo)), _mm256_loadu_pd(hi), 1);
        const __m512d left = _mm512_sub_pd(sums, ge);
        _mm256_storeu_pd(lo, _mm512_castpd512_pd256(left));
        _mm256_storeu_pd(hi, _mm512_extractf64x4_pd(left, 1));
      }
    }
    if (owned)
      add_lane_totals(sum4 + 4 * i, _mm512_castpd512_pd256(ax), _mm512_extractf64x4_pd(ax, 1), _mm512_castpd512_pd256(ay),
                    _mm512_extractf64x4_pd(ay, 1), _mm512_castpd512_pd256(az), _mm512_extractf64x4_pd(az, 1));
  }
}
#endif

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
static void load_contact_lanes_plain(const LaneSources& s, const std::uint32_t* entry, std::size_t count,
                                     bool tangential, bool restitution, ContactBatch& b) {
  if (restitution) {
    if (tangential) fill_contact_lanes<true, true>(s, entry, count, b);
    else fill_contact_lanes<false, true>(s, entry, count, b);
  } else {
    if (tangential) fill_contact_lanes<true, false>(s, entry, count, b);
    else fill_contact_lanes<false, false>(s, entry, count, b);
  }
}

#if defined(__x86_64__) && defined(__GNUC__)
namespace {

// Eight registers of eight doubles, rows into columns (element e of register k becomes
// element k of register e): pairs unpacked, then 256- and 128-bit blocks exchanged.
__attribute__((target("avx512f"), always_inline)) inline void transpose8x8(__m512d* r) {
  __m512d a[8], b[8];
  for (int k = 0; k < 4; ++k) {
    a[2 * k] = _mm512_unpacklo_pd(r[2 * k], r[2 * k + 1]);      // e0 e2 e4 e6 of rows 2k, 2k+1
    a[2 * k + 1] = _mm512_unpackhi_pd(r[2 * k], r[2 * k + 1]);  // e1 e3 e5 e7
  }
  for (int odd = 0; odd < 2; ++odd)
    for (int h = 0; h < 2; ++h) {  // rows 0-3 (h = 0) or 4-7
      b[4 * odd + 2 * h] = _mm512_shuffle_f64x2(a[4 * h + odd], a[4 * h + 2 + odd], 0x88);      // e0|e4 (e1|e5)
      b[4 * odd + 2 * h + 1] = _mm512_shuffle_f64x2(a[4 * h + odd], a[4 * h + 2 + odd], 0xDD);  // e2|e6 (e3|e7)
    }
  for (int odd = 0; odd < 2; ++odd)
    for (int pair = 0; pair < 2; ++pair) {  // (e0, e4) or (e2, e6), plus odd
      r[odd + 2 * pair] = _mm512_shuffle_f64x2(b[4 * odd + pair], b[4 * odd + 2 + pair], 0x88);
      r[odd + 2 * pair + 4] = _mm512_shuffle_f64x2(b[4 * odd + pair], b[4 * odd + 2 + pair], 0xDD);
    }
}

// fill_contact_lanes eight lanes a pass: each entry's two motion rows loaded whole, combined
// elementwise (vi − vj, max of 1/R, Ri ωi + Rj ωj) into one row, the eight rows transposed
// into lanes; with the tangential law the histories and √R̄ from 32-byte loads of the entries
// and a transpose (without it √R̄ gathered); for the restitution law, which needs M̄, the
// masses from the motion rows' slot 7. Same operations per element as
// fill_contact_lanes_from, which takes the rest.
template <bool Tangential, bool Restitution>
__attribute__((target("avx512f"))) void fill_lanes_avx512(const LaneSources& s, const std::uint32_t* entry,
                                                         std::size_t count, ContactBatch& b) {
  static_assert(kMotionStride == 8 && kMotionV == 0 && kMotionInvR == 3 && kMotionRW == 4 && kMotionMass == 7,
                "the masks assume this row");
  static_assert(sizeof(ContactEntry) == 5 * sizeof(double) && offsetof(ContactEntry, history) == 8 &&
                    offsetof(ContactEntry, sqrt_rbar) == 32,
                "the loads read an entry as five doubles: i j, history x y z, sqrt_rbar");
  const double* MR = s.motion;
  const double* words = reinterpret_cast<const double*>(s.C);
  // Lanes 2k, 2k+1 of the first source and of the second, alternating by pairs.
  const __m512i even_pairs = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
  const __m512i odd_pairs = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
  // Elements 7 of two unpacked pairs of registers (o0 o1 from the first, o2 o3 from the second).
  const __m512i last_of_pairs = _mm512_setr_epi64(6, 7, 14, 15, 6, 7, 14, 15);
  std::size_t q = 0;
  for (; q + 8 <= count; q += 8) {
    __m512d row[8], o[8];
    for (int e = 0; e < 8; ++e) {
      const ContactEntry& c = s.C[entry[q + static_cast<std::size_t>(e)]];
      const __m512d a = _mm512_loadu_pd(MR + kMotionStride * c.i);
      o[e] = _mm512_loadu_pd(MR + kMotionStride * c.j);
      row[e] = _mm512_mask_max_pd(_mm512_mask_add_pd(_mm512_sub_pd(a, o[e]), 0x70, a, o[e]), 0x08, a, o[e]);
      if constexpr (Restitution) row[e] = _mm512_mask_mov_pd(row[e], 0x80, a);  // m_i in the last column
    }
    transpose8x8(row);
    _mm512_storeu_pd(b.vx + q, row[0]);
    _mm512_storeu_pd(b.vy + q, row[1]);
    _mm512_storeu_pd(b.vz + q, row[2]);
    _mm512_storeu_pd(b.inv_r_min + q, row[3]);
    if constexpr (Restitution) {
      // m_j: the last element of the eight partner rows, by unpacking pairs of rows.
      __m512d hi[4];
      for (int e = 0; e < 4; ++e) hi[e] = _mm512_unpackhi_pd(o[2 * e], o[2 * e + 1]);
      const __m512d mj = _mm512_shuffle_f64x2(_mm512_permutex2var_pd(hi[0], last_of_pairs, hi[1]),
                                              _mm512_permutex2var_pd(hi[2], last_of_pairs, hi[3]), 0x44);
      const __m512d mi = row[7];
      _mm512_storeu_pd(b.mbar + q, _mm512_div_pd(_mm512_mul_pd(mi, mj), _mm512_add_pd(mi, mj)));
    }
    if constexpr (Tangential) {
      _mm512_storeu_pd(b.wx + q, row[4]);
      _mm512_storeu_pd(b.wy + q, row[5]);
      _mm512_storeu_pd(b.wz + q, row[6]);
      // History x y z and √R̄ of each entry, one 32-byte load, transposed as the cohesion
      // scatter's rows: z_e holds entries e and e + 4.
      __m256d tail[8];
      for (int e = 0; e < 8; ++e) tail[e] = _mm256_loadu_pd(words + 5 * std::size_t{entry[q + static_cast<std::size_t>(e)]} + 1);
      __m512d z[4];
      for (int e = 0; e < 4; ++e) z[e] = _mm512_insertf64x4(_mm512_castpd256_pd512(tail[e]), tail[e + 4], 1);
      const __m512d t0 = _mm512_unpacklo_pd(z[0], z[1]);  // hx0 hx1 hz0 hz1 | hx4 hx5 hz4 hz5
      const __m512d t1 = _mm512_unpackhi_pd(z[0], z[1]);  // hy0 hy1 s0 s1 | hy4 hy5 s4 s5
      const __m512d t2 = _mm512_unpacklo_pd(z[2], z[3]);
      const __m512d t3 = _mm512_unpackhi_pd(z[2], z[3]);
      _mm512_storeu_pd(b.hx + q, _mm512_permutex2var_pd(t0, even_pairs, t2));
      _mm512_storeu_pd(b.hy + q, _mm512_permutex2var_pd(t1, even_pairs, t3));
      _mm512_storeu_pd(b.hz + q, _mm512_permutex2var_pd(t0, odd_pairs, t2));
      _mm512_storeu_pd(b.sqrt_rbar + q, _mm512_permutex2var_pd(t1, odd_pairs, t3));
    } else {
      const __m512i k = _mm512_cvtepu32_epi64(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(entry + q)));
      const __m512i at = _mm512_add_epi64(k, _mm512_slli_epi64(k, 2));  // 5 doubles an entry
      _mm512_storeu_pd(b.sqrt_rbar + q, _mm512_i64gather_pd(_mm512_add_epi64(at, _mm512_set1_epi64(4)), words, 8));
    }
  }
  fill_contact_lanes_from<Tangential, Restitution>(s, entry, q, count, b);
}

}  // namespace
#endif

void load_contact_lanes(const LaneSources& s, const std::uint32_t* entry, std::size_t count, bool tangential,
                        bool restitution, ContactBatch& b, Isa isa) {
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool avx512 = __builtin_cpu_supports("avx512f");
  if (avx512 && isa == Isa::best) {
    if (restitution) {
      if (tangential) fill_lanes_avx512<true, true>(s, entry, count, b);
      else fill_lanes_avx512<false, true>(s, entry, count, b);
    } else {
      if (tangential) fill_lanes_avx512<true, false>(s, entry, count, b);
      else fill_lanes_avx512<false, false>(s, entry, count, b);
    }
    return;
  }
#endif
  (void)isa;
  load_contact_lanes_plain(s, entry, count, tangential, restitution, b);
}

namespace {

// Entry k's spheres' data, asked for ahead of the passes that read it: the partner's (no
// hardware prefetcher follows an index) and the owner's (owners rise in index order, but
// without it the 1e5 and 1e6 steps were dearer: bench/RESULTS.md), into the cache level
// kPrefetchLocality names.
[[gnu::always_inline]] inline void prefetch_entry(const TouchSources& s, std::size_t k) {
  const ContactEntry& ahead = s.C[k];
  const std::size_t i = ahead.i, j = ahead.j;
  __builtin_prefetch(s.XR + 4 * j, 0, kPrefetchLocality);
  __builtin_prefetch(s.motion + kMotionStride * j, 0, kPrefetchLocality);
  __builtin_prefetch(s.XR + 4 * i, 0, kPrefetchLocality);
  __builtin_prefetch(s.motion + kMotionStride * i, 0, kPrefetchLocality);
  if (s.S) {  // the one-thread path adds into both spheres' sums next
    __builtin_prefetch(s.S + kSumsStride * j, 1, kPrefetchLocality);
    __builtin_prefetch(s.S + kSumsStride * i, 1, kPrefetchLocality);
  }
}

constexpr std::size_t kPrefetchDistance = 32;  // contact entries

// Entries [k0, k1) one at a time, branch-free (about half touch, in no predictable order):
// each entry's lane is written whether or not it is kept, a store being cheaper than a
// branch. `count` lanes and `missed` misses are there already.
[[gnu::always_inline]] inline std::size_t touch_one_by_one(const TouchSources& s, std::size_t k0, std::size_t k1,
                                                           ContactBatch& b, std::uint32_t* entry,
                                                           std::uint32_t* miss, std::size_t count,
                                                           std::size_t& missed) {
  const double* XR = s.XR;
  for (std::size_t k = k0; k < k1; ++k) {
    if (s.prefetch && k + kPrefetchDistance < s.entries) {
      prefetch_entry(s, k + kPrefetchDistance);
      __builtin_prefetch(s.C + k + 4 * kPrefetchDistance);
    }
    const ContactEntry& e = s.C[k];
    const double* a = XR + 4 * static_cast<std::size_t>(e.i);
    const double* c = XR + 4 * static_cast<std::size_t>(e.j);
    const double dx = a[0] - c[0], dy = a[1] - c[1], dz = a[2] - c[2];
    const double sum_r = a[3] + c[3];
    b.dx[count] = dx;
    b.dy[count] = dy;
    b.dz[count] = dz;
    b.sum_r[count] = sum_r;
    const bool touch = dx * dx + dy * dy + dz * dz < sum_r * sum_r;
    entry[count] = static_cast<std::uint32_t>(k);
    miss[missed] = static_cast<std::uint32_t>(k);
    count += touch ? 1 : 0;
    missed += touch ? 0 : 1;
  }
  return count;
}

#if defined(__x86_64__) && defined(__GNUC__)
// Eight entries a pass: each entry's two rows (x y z R) loaded whole, xi − xj with Ri + Rj in
// the R column, the eight rows transposed into lanes, the test as in touch_one_by_one, and
// the touching lanes (the missing entries) packed to the front by compress and stored under
// a mask.
__attribute__((target("avx512f"))) std::size_t touch_avx512(const TouchSources& s, std::size_t k0, std::size_t k1,
                                                           ContactBatch& b, std::uint32_t* entry,
                                                           std::uint32_t* miss, std::size_t& missed) {
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 0, 0, 0, 0, 0, 0, 0, 0);
  // Two rows a register (row 2p in elements 0–3, 2p + 1 in 4–7): components 0, 1 (2, 3) of
  // four rows from two registers.
  const __m512i first_half = _mm512_setr_epi64(0, 4, 8, 12, 1, 5, 9, 13);
  const __m512i second_half = _mm512_setr_epi64(2, 6, 10, 14, 3, 7, 11, 15);
  const double* XR = s.XR;
  std::size_t count = 0, k = k0;
  for (; k + 8 <= k1; k += 8) {
    if (s.prefetch)
      for (std::size_t a = k + kPrefetchDistance; a < std::min(k + kPrefetchDistance + 8, s.entries); ++a) {
        prefetch_entry(s, a);
        __builtin_prefetch(s.C + a + 4 * kPrefetchDistance);
      }
    __m256d row[8];
    for (int e = 0; e < 8; ++e) {
      const ContactEntry& c = s.C[k + static_cast<std::size_t>(e)];
      const __m256d a = _mm256_loadu_pd(XR + 4 * static_cast<std::size_t>(c.i));
      const __m256d o = _mm256_loadu_pd(XR + 4 * static_cast<std::size_t>(c.j));
      row[e] = _mm256_blend_pd(_mm256_sub_pd(a, o), _mm256_add_pd(a, o), 0x8);
    }
    __m512d pair[4];
    for (int p = 0; p < 4; ++p)
      pair[p] = _mm512_insertf64x4(_mm512_castpd256_pd512(row[2 * p]), row[2 * p + 1], 1);
    const __m512d xy_lo = _mm512_permutex2var_pd(pair[0], first_half, pair[1]);
    const __m512d zr_lo = _mm512_permutex2var_pd(pair[0], second_half, pair[1]);
    const __m512d xy_hi = _mm512_permutex2var_pd(pair[2], first_half, pair[3]);
    const __m512d zr_hi = _mm512_permutex2var_pd(pair[2], second_half, pair[3]);
    const __m512d dx = _mm512_shuffle_f64x2(xy_lo, xy_hi, 0x44), dy = _mm512_shuffle_f64x2(xy_lo, xy_hi, 0xEE);
    const __m512d dz = _mm512_shuffle_f64x2(zr_lo, zr_hi, 0x44), sum_r = _mm512_shuffle_f64x2(zr_lo, zr_hi, 0xEE);
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
    const __mmask8 touch = _mm512_cmp_pd_mask(d2, _mm512_mul_pd(sum_r, sum_r), _CMP_LT_OQ);
    const unsigned kept = static_cast<unsigned>(__builtin_popcount(touch));
    const __mmask8 first = static_cast<__mmask8>((1u << kept) - 1u);
    _mm512_mask_storeu_pd(b.dx + count, first, _mm512_maskz_compress_pd(touch, dx));
    _mm512_mask_storeu_pd(b.dy + count, first, _mm512_maskz_compress_pd(touch, dy));
    _mm512_mask_storeu_pd(b.dz + count, first, _mm512_maskz_compress_pd(touch, dz));
    _mm512_mask_storeu_pd(b.sum_r + count, first, _mm512_maskz_compress_pd(touch, sum_r));
    const __m512i index = _mm512_add_epi32(_mm512_set1_epi32(static_cast<int>(k)), lane);
    _mm512_mask_storeu_epi32(entry + count, first, _mm512_maskz_compress_epi32(touch, index));
    const __mmask16 away = static_cast<__mmask16>(~touch & 0xFFu);
    const __mmask16 first_away = static_cast<__mmask16>((1u << (8u - kept)) - 1u);
    _mm512_mask_storeu_epi32(miss + missed, first_away, _mm512_maskz_compress_epi32(away, index));
    count += kept;
    missed += 8u - kept;
  }
  return touch_one_by_one(s, k, k1, b, entry, miss, count, missed);
}
#endif

}  // namespace

std::size_t touch_contacts(const TouchSources& s, std::size_t k0, std::size_t k1, ContactBatch& b,
                           std::uint32_t* entry, std::uint32_t* miss, std::size_t& misses, Isa isa) {
  misses = 0;
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool avx512 = __builtin_cpu_supports("avx512f");
  if (avx512 && isa == Isa::best) return touch_avx512(s, k0, k1, b, entry, miss, misses);
#endif
  (void)isa;
  return touch_one_by_one(s, k0, k1, b, entry, miss, 0, misses);
}

void OwnerSums::take(const double* S, std::size_t i) {
  owner = i;
  std::copy_n(S + kSumsStride * i, 4, lo);
  std::copy_n(S + kSumsStride * i + 4, 4, hi);
}

void OwnerSums::put(double* S) const {
  std::copy_n(lo, 4, S + kSumsStride * owner);
  std::copy_n(hi, 4, S + kSumsStride * owner + 4);
}

namespace {

// Four doubles as one value: a record's half, one vector operation on every instruction set.
typedef double Half __attribute__((vector_size(32)));

// Always inlined, internal: no call passes a Half by value across an ABI boundary, so the
// AVX calling-convention note (-Wpsabi) on the return does not apply; stores take it by
// reference.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
[[gnu::always_inline]] inline Half load_half(const double* p) {
  Half h;
  __builtin_memcpy(&h, p, sizeof h);
  return h;
}
[[gnu::always_inline]] inline void store_half(double* p, const Half& h) { __builtin_memcpy(p, &h, sizeof h); }

template <bool Rolling, bool Tangential, bool Holding>
[[gnu::always_inline]] inline double scatter_lanes(const ContactBatch& b, const std::uint32_t* lane_entry,
                                                   std::size_t count, ContactEntry* C, double* S, OwnerSums& o,
                                                   HeldPartnerTerms* held) {
  static_assert(kSumFx == 0 && kSumFn == 3 && kSumAx == 4 && kSumsStride == 8, "the halves assume this record");
  // j gets −F and +|F_n|: a + (−b) is a − b to the bit. A slot a lane does not add to gets
  // −0, which leaves every value as it is (+0 + −0 is +0).
  const Half to_partner = {-1.0, -1.0, -1.0, 1.0};
  Half own_lo = load_half(o.lo), own_hi = load_half(o.hi);
  std::size_t owner = o.owner;
  double worst = 0;
  for (std::size_t q = 0; q < count; ++q) {
    ContactEntry& e = C[lane_entry[q]];
    const std::size_t i = e.i;
    if (i != owner) {
      store_half(S + kSumsStride * owner, own_lo);
      store_half(S + kSumsStride * owner + 4, own_hi);
      owner = i;
      own_lo = load_half(S + kSumsStride * i);
      own_hi = load_half(S + kSumsStride * i + 4);
    }
    const Half lo = {b.fx[q], b.fy[q], b.fz[q], Rolling ? b.fn[q] : -0.0};
    own_lo += lo;
    const Half hi = Tangential ? Half{b.ax[q], b.ay[q], b.az[q], -0.0} : Half{-0.0, -0.0, -0.0, -0.0};
    if (Holding && e.j < held->below) {
      double* t = held->add + kSumsStride * held->count;
      held->partner[held->count++] = e.j;
      store_half(t, lo * to_partner);
      store_half(t + 4, hi);  // −0 without the tangential law: add_held leaves the arms alone
    } else {
      double* rj = S + kSumsStride * e.j;
      store_half(rj, load_half(rj) + lo * to_partner);
      if constexpr (Tangential) store_half(rj + 4, load_half(rj + 4) + hi);
    }
    if constexpr (Tangential) {
      own_hi += hi;
      double* h = e.history.data();
      h[0] = b.hx[q];
      h[1] = b.hy[q];
      h[2] = b.hz[q];
    }
    worst = std::max(worst, b.overlap_ratio[q]);
  }
  o.owner = owner;
  store_half(o.lo, own_lo);
  store_half(o.hi, own_hi);
  return worst;
}
#pragma GCC diagnostic pop

}  // namespace

GRANPACK_VECTOR_CLONES
double scatter_contact_lanes(const ContactBatch& b, const std::uint32_t* lane_entry, std::size_t count,
                             ContactEntry* C, double* S, OwnerSums& owner, bool rolling, bool tangential,
                             HeldPartnerTerms* held) {
  if (held) {
    if (rolling) {
      return tangential ? scatter_lanes<true, true, true>(b, lane_entry, count, C, S, owner, held)
                        : scatter_lanes<true, false, true>(b, lane_entry, count, C, S, owner, held);
    }
    return tangential ? scatter_lanes<false, true, true>(b, lane_entry, count, C, S, owner, held)
                      : scatter_lanes<false, false, true>(b, lane_entry, count, C, S, owner, held);
  }
  if (rolling) {
    return tangential ? scatter_lanes<true, true, false>(b, lane_entry, count, C, S, owner, nullptr)
                      : scatter_lanes<true, false, false>(b, lane_entry, count, C, S, owner, nullptr);
  }
  return tangential ? scatter_lanes<false, true, false>(b, lane_entry, count, C, S, owner, nullptr)
                    : scatter_lanes<false, false, false>(b, lane_entry, count, C, S, owner, nullptr);
}

void add_held(const HeldPartnerTerms& held, double* S) {
  for (std::size_t k = 0; k < held.count; ++k) {
    double* rj = S + kSumsStride * held.partner[k];
    const double* t = held.add + kSumsStride * k;
    for (std::size_t c = 0; c < kSumsStride; ++c) rj[c] = rj[c] + t[c];
  }
}

namespace {

template <bool Cohesive, bool Tangential, bool Rolling>
[[gnu::always_inline]] inline bool kick_spheres(const KickParams& p, const KickState& s, std::size_t begin,
                                                std::size_t end) {
  double* __restrict S = s.S;
  double* __restrict V = s.V;
  double* __restrict W = s.W;
  const double* __restrict C = s.cohesion;
  const double* __restrict R = s.R;
  const double* __restrict IM = s.inv_m;
  const double* __restrict II = s.inv_i;
  const double h = p.h;
  bool bad = false;
  for (std::size_t i = begin; i < end; ++i) {
    double* sum = S + kSumsStride * i;
    double fx = sum[kSumFx], fy = sum[kSumFx + 1], fz = sum[kSumFx + 2];
    if constexpr (Cohesive) {  // else the record holds the total already: no store
      fx = fx + C[4 * i];
      fy = fy + C[4 * i + 1];
      fz = fz + C[4 * i + 2];
      sum[kSumFx] = fx;
      sum[kSumFx + 1] = fy;
      sum[kSumFx + 2] = fz;
    }
    const double cv = h * IM[i];
    const double vx = V[3 * i] + cv * fx, vy = V[3 * i + 1] + cv * fy, vz = V[3 * i + 2] + cv * fz;
    V[3 * i] = vx;
    V[3 * i + 1] = vy;
    V[3 * i + 2] = vz;
    bool finite = (std::fabs(vx) <= std::numeric_limits<double>::max()) &
                  (std::fabs(vy) <= std::numeric_limits<double>::max()) &
                  (std::fabs(vz) <= std::numeric_limits<double>::max());
    const double roll = Rolling ? rolling_resistance_torque(p.mu_r, R[i], sum[kSumFn]) : 0.0;
    const double nr = -R[i];
    const double tx = nr * sum[kSumAx], ty = nr * sum[kSumAx + 1], tz = nr * sum[kSumAx + 2];
    double wx = W[3 * i], wy = W[3 * i + 1], wz = W[3 * i + 2];
    if constexpr (Tangential) {
      const double cw = h * II[i];
      wx = wx + cw * tx;
      wy = wy + cw * ty;
      wz = wz + cw * tz;
    }
    if constexpr (Rolling) {
      // Selects, not branches: ω stops where the resistance exceeds |ω|, else shrinks.
      const bool resisted = roll != 0.0;
      const double wn = std::sqrt((wx * wx + wy * wy) + wz * wz);
      const double dw = h * roll * II[i];
      const bool stops = resisted & (wn <= dw);
      const double keep = (wn - dw) / (stops | !resisted ? 1.0 : wn);
      wx = stops ? 0.0 : (resisted ? wx * keep : wx);
      wy = stops ? 0.0 : (resisted ? wy * keep : wy);
      wz = stops ? 0.0 : (resisted ? wz * keep : wz);
    }
    W[3 * i] = wx;
    W[3 * i + 1] = wy;
    W[3 * i + 2] = wz;
    if (s.motion) write_motion_row(s.motion + kMotionStride * i, V + 3 * i, s.inv_r[i], R[i], W + 3 * i, s.mass[i]);
    finite = finite & (std::fabs(wx) <= std::numeric_limits<double>::max()) &
             (std::fabs(wy) <= std::numeric_limits<double>::max()) &
             (std::fabs(wz) <= std::numeric_limits<double>::max());
    bad |= !finite;
  }
  return !bad;
}

#ifdef GRANPACK_HAVE_AVX2_PATH
// A whole 64-byte line, past the caches when `stream` (p then 64-byte aligned).
__attribute__((target("avx512f"), always_inline)) inline void store_line(double* p, __m512d v, bool stream) {
  if (stream)
    _mm512_stream_pd(p, v);
  else
    _mm512_storeu_pd(p, v);
}
inline bool line_aligned(const void* p) { return reinterpret_cast<std::uintptr_t>(p) % 64 == 0; }

// Eight spheres' x y z triples as they lie in memory (three registers, sphere k's component c
// at element 3k + c) taken apart into x, y and z lanes.
__attribute__((target("avx512f"), always_inline)) inline void triples_to_lanes(const __m512d* t, __m512d* lanes) {
  // Component c of the spheres from the first two registers, then from the third
  // (x: spheres 0–5 then 6–7; y and z: 0–4 then 5–7).
  const __m512i first[3] = {_mm512_setr_epi64(0, 3, 6, 9, 12, 15, 0, 0), _mm512_setr_epi64(1, 4, 7, 10, 13, 0, 0, 0),
                            _mm512_setr_epi64(2, 5, 8, 11, 14, 0, 0, 0)};
  const __m512i last[3] = {_mm512_setr_epi64(0, 0, 0, 0, 0, 0, 2, 5), _mm512_setr_epi64(0, 0, 0, 0, 0, 0, 3, 6),
                           _mm512_setr_epi64(0, 0, 0, 0, 0, 1, 4, 7)};
  const __mmask8 from_third[3] = {0xC0, 0xE0, 0xE0};
  for (int c = 0; c < 3; ++c)
    lanes[c] = _mm512_mask_permutexvar_pd(_mm512_permutex2var_pd(t[0], first[c], t[1]), from_third[c], last[c], t[2]);
}

// Eight spheres' x y z triples (three registers) into rows x y z w, two spheres a register,
// w from the eight lanes of `fourth`.
__attribute__((target("avx512f"), always_inline)) inline void triples_to_rows(const __m512d* t, __m512d fourth,
                                                                             __m512d* rows) {
  // Elements of (register, next register) for spheres 2q and 2q + 1; their w columns after.
  const __m512i row_from[4] = {_mm512_setr_epi64(0, 1, 2, 0, 3, 4, 5, 0), _mm512_setr_epi64(6, 7, 8, 0, 9, 10, 11, 0),
                               _mm512_setr_epi64(4, 5, 6, 0, 7, 8, 9, 0), _mm512_setr_epi64(2, 3, 4, 0, 5, 6, 7, 0)};
  const __m512i w_at[4] = {_mm512_setr_epi64(0, 0, 0, 0, 0, 0, 0, 1), _mm512_setr_epi64(0, 0, 0, 2, 0, 0, 0, 3),
                           _mm512_setr_epi64(0, 0, 0, 4, 0, 0, 0, 5), _mm512_setr_epi64(0, 0, 0, 6, 0, 0, 0, 7)};
  const __m512d first[4] = {t[0], t[0], t[1], t[2]}, next[4] = {t[1], t[1], t[2], t[2]};
  for (int q = 0; q < 4; ++q)
    rows[q] = _mm512_mask_permutexvar_pd(_mm512_permutex2var_pd(first[q], row_from[q], next[q]), 0x88, w_at[q], fourth);
}

// kick_spheres, eight spheres a pass: their x y z triples fill three registers as they lie in
// memory (sphere k's component c at element 3k + c), per-sphere factors are spread over
// their triples by permutes, and |ω| takes the triples apart into x, y, z lanes. Every
// element sees kick_spheres' operations in its order; the rest of the range goes to it.
template <bool Cohesive, bool Tangential, bool Rolling>
__attribute__((target("avx512f"))) bool kick_avx512(const KickParams& p, const KickState& s, std::size_t begin,
                                                    std::size_t end) {
  // Sphere of each element of the three registers of a triple row.
  const __m512i spread[3] = {_mm512_setr_epi64(0, 0, 0, 1, 1, 1, 2, 2), _mm512_setr_epi64(2, 3, 3, 3, 4, 4, 4, 5),
                             _mm512_setr_epi64(5, 5, 6, 6, 6, 7, 7, 7)};
  // x y z 0 rows of four registers into x y z triples: elements of (a, b) pairs.
  const __m512i rows_to_triples[3] = {_mm512_setr_epi64(0, 1, 2, 4, 5, 6, 8, 9),
                                      _mm512_setr_epi64(2, 4, 5, 6, 8, 9, 10, 12),
                                      _mm512_setr_epi64(5, 6, 8, 9, 10, 12, 13, 14)};
  const __m512d h = _mm512_set1_pd(p.h), mu_r = _mm512_set1_pd(p.mu_r), one = _mm512_set1_pd(1.0);
  const __m512d zero = _mm512_setzero_pd(), largest = _mm512_set1_pd(std::numeric_limits<double>::max());
  const __m512i sign = _mm512_set1_epi64(static_cast<long long>(0x8000000000000000ULL));
  // Where element e of triple register c (sphere (8c + e) / 3, component (8c + e) % 3) lies
  // in the eight spheres' records (for the cohesive total's store).
  const __m512i triple_at[3] = {_mm512_setr_epi64(0, 1, 2, 8, 9, 10, 16, 17),
                                _mm512_setr_epi64(18, 24, 25, 26, 32, 33, 34, 40),
                                _mm512_setr_epi64(41, 42, 48, 49, 50, 56, 57, 58)};
  // Element 3 of each half of two registers: Σ|F_n| of four spheres.
  const __m512i fn_of_rows = _mm512_setr_epi64(3, 7, 11, 15, 0, 0, 0, 0);
  static_assert(kSumsStride == 8 && kSumFx == 0 && kSumFn == 3 && kSumAx == 4, "the shuffles assume this record");
  __mmask8 all_finite = 0xFF;
  const bool stream = s.stream && s.motion && line_aligned(s.motion + kMotionStride * begin);
  std::size_t i = begin;
  for (; i + 8 <= end; i += 8) {
    double* S = s.S + kSumsStride * i;
    double* V = s.V + 3 * i;
    double* W = s.W + 3 * i;
    __m512d f[3], t[3], v[3], w[3];
    // The records' halves in rows of two spheres (force x y z Σ|F_n|; arms x y z 0), as the
    // cohesion sums lie, then into triples.
    __m512d lo[4], hi[4];
    for (int k = 0; k < 4; ++k) {
      const __m512d a = _mm512_loadu_pd(S + 16 * k), b = _mm512_loadu_pd(S + 16 * k + 8);
      lo[k] = _mm512_shuffle_f64x2(a, b, 0x44);
      hi[k] = _mm512_shuffle_f64x2(a, b, 0xEE);
    }
    for (int c = 0; c < 3; ++c) f[c] = _mm512_permutex2var_pd(lo[c], rows_to_triples[c], lo[c + 1]);
    if constexpr (Cohesive) {
      const double* C = s.cohesion + 4 * i;
      const __m512d c0 = _mm512_loadu_pd(C), c1 = _mm512_loadu_pd(C + 8), c2 = _mm512_loadu_pd(C + 16),
                    c3 = _mm512_loadu_pd(C + 24);
      f[0] = _mm512_add_pd(f[0], _mm512_permutex2var_pd(c0, rows_to_triples[0], c1));
      f[1] = _mm512_add_pd(f[1], _mm512_permutex2var_pd(c1, rows_to_triples[1], c2));
      f[2] = _mm512_add_pd(f[2], _mm512_permutex2var_pd(c2, rows_to_triples[2], c3));
    }
    const __m512d cv = _mm512_mul_pd(h, _mm512_loadu_pd(s.inv_m + i));
    const __m512d radius = _mm512_loadu_pd(s.R + i);
    const __m512d nr = _mm512_castsi512_pd(_mm512_xor_si512(_mm512_castpd_si512(radius), sign));  // −R
    const __m512d inv_i = _mm512_loadu_pd(s.inv_i + i);
    const __m512d cw = _mm512_mul_pd(h, inv_i);
    for (int c = 0; c < 3; ++c) {
      if constexpr (Cohesive) _mm512_i64scatter_pd(S, triple_at[c], f[c], 8);
      v[c] = _mm512_add_pd(_mm512_loadu_pd(V + 8 * c), _mm512_mul_pd(_mm512_permutexvar_pd(spread[c], cv), f[c]));
      _mm512_storeu_pd(V + 8 * c, v[c]);
      all_finite &= _mm512_cmp_pd_mask(_mm512_abs_pd(v[c]), largest, _CMP_LE_OQ);
      const __m512d arms = _mm512_permutex2var_pd(hi[c], rows_to_triples[c], hi[c + 1]);
      t[c] = _mm512_mul_pd(_mm512_permutexvar_pd(spread[c], nr), arms);
      w[c] = _mm512_loadu_pd(W + 8 * c);
      if constexpr (Tangential)
        w[c] = _mm512_add_pd(w[c], _mm512_mul_pd(_mm512_permutexvar_pd(spread[c], cw), t[c]));
    }
    __m512d roll = zero;
    if constexpr (Rolling) {
      const __m512d fn = _mm512_shuffle_f64x2(_mm512_permutex2var_pd(lo[0], fn_of_rows, lo[1]),
                                              _mm512_permutex2var_pd(lo[2], fn_of_rows, lo[3]), 0x44);
      roll = _mm512_mul_pd(_mm512_mul_pd(mu_r, radius), fn);
      __m512d wc[3];
      triples_to_lanes(w, wc);
      const __m512d wn = _mm512_sqrt_pd(
          _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(wc[0], wc[0]), _mm512_mul_pd(wc[1], wc[1])),
                        _mm512_mul_pd(wc[2], wc[2])));
      const __m512d dw = _mm512_mul_pd(_mm512_mul_pd(h, roll), inv_i);
      const __mmask8 resisted = _mm512_cmp_pd_mask(roll, zero, _CMP_NEQ_UQ);
      const __mmask8 stops = resisted & _mm512_cmp_pd_mask(wn, dw, _CMP_LE_OQ);
      const __m512d keep = _mm512_div_pd(_mm512_sub_pd(wn, dw), _mm512_mask_blend_pd(resisted & ~stops, one, wn));
      // Per-element masks from per-sphere ones, through 1.0 / 0.0 flags.
      const __m512d resisted_flag = _mm512_mask_blend_pd(resisted, zero, one);
      const __m512d stops_flag = _mm512_mask_blend_pd(stops, zero, one);
      for (int c = 0; c < 3; ++c) {
        const __mmask8 r_el = _mm512_cmp_pd_mask(_mm512_permutexvar_pd(spread[c], resisted_flag), zero, _CMP_NEQ_UQ);
        const __mmask8 s_el = _mm512_cmp_pd_mask(_mm512_permutexvar_pd(spread[c], stops_flag), zero, _CMP_NEQ_UQ);
        w[c] = _mm512_mask_mul_pd(w[c], r_el, w[c], _mm512_permutexvar_pd(spread[c], keep));
        w[c] = _mm512_maskz_mov_pd(static_cast<__mmask8>(~s_el), w[c]);
      }
    }
    for (int c = 0; c < 3; ++c) {
      _mm512_storeu_pd(W + 8 * c, w[c]);
      all_finite &= _mm512_cmp_pd_mask(_mm512_abs_pd(w[c]), largest, _CMP_LE_OQ);
    }
    if (s.motion) {  // rows v x y z 1/R | R·ω x y z m: the two halves of each sphere's row
      __m512d rw[3], v_rows[4], rw_rows[4];
      for (int c = 0; c < 3; ++c) rw[c] = _mm512_mul_pd(_mm512_permutexvar_pd(spread[c], radius), w[c]);
      triples_to_rows(v, _mm512_loadu_pd(s.inv_r + i), v_rows);
      triples_to_rows(rw, _mm512_loadu_pd(s.mass + i), rw_rows);
      double* M = s.motion + kMotionStride * i;
      for (int q = 0; q < 4; ++q) {
        store_line(M + kMotionStride * (2 * q), _mm512_shuffle_f64x2(v_rows[q], rw_rows[q], 0x44), stream);
        store_line(M + kMotionStride * (2 * q + 1), _mm512_shuffle_f64x2(v_rows[q], rw_rows[q], 0xEE), stream);
      }
    }
  }
  if (stream) _mm_sfence();
  const bool rest = kick_spheres<Cohesive, Tangential, Rolling>(p, s, i, end);
  return all_finite == 0xFF && rest;
}
#endif

DriftCheck drift_spheres(const DriftParams& p, std::size_t begin, std::size_t end, double* X, const double* V,
                         const double* X_ref, const DriftOutputs& also) {
  const double* R = also.R;
  double* XR = also.XR;
  DriftCheck out;
  for (std::size_t i = begin; i < end; ++i) {
    if (also.S) start_sums_record(also.S + kSumsStride * i, also.M[i], p.gravity);
    double d2 = 0;
    for (int c = 0; c < 3; ++c) {
      const double x = X[3 * i + c] + p.dt * V[3 * i + c];
      X[3 * i + c] = x;
      if (XR) XR[4 * i + c] = x;
      const double d = x - X_ref[3 * i + c];
      d2 = c == 0 ? d * d : d2 + d * d;
    }
    if (XR) XR[4 * i + 3] = R[i];
    out.past_half_skin = out.past_half_skin | (d2 > p.half_skin2);
    out.outside = out.outside | !inside_box(X + 3 * i, p.box);
  }
  return out;
}

#ifdef GRANPACK_HAVE_AVX2_PATH
// drift_spheres, eight spheres a pass on the triples in place.
__attribute__((target("avx512f"))) DriftCheck drift_avx512(const DriftParams& p, std::size_t begin, std::size_t end,
                                                          double* X, const double* V, const double* X_ref,
                                                          const DriftOutputs& also) {
  const double* R = also.R;
  double* XR = also.XR;
  static_assert(kSumsStride == 8 && kSumFx == 0, "a record is one register, the force first");
  const __m512d weight_per_mass = _mm512_setr_pd(p.gravity[0], p.gravity[1], p.gravity[2], 0, 0, 0, 0, 0);
  const __m512d dt = _mm512_set1_pd(p.dt), zero = _mm512_setzero_pd(), half_skin2 = _mm512_set1_pd(p.half_skin2);
  const double lx = p.box[0], ly = p.box[1], lz = p.box[2];
  const __m512d upper[3] = {_mm512_setr_pd(lx, ly, lz, lx, ly, lz, lx, ly), _mm512_setr_pd(lz, lx, ly, lz, lx, ly, lz, lx),
                            _mm512_setr_pd(ly, lz, lx, ly, lz, lx, ly, lz)};
  __mmask8 inside = 0xFF, past = 0;
  const bool stream = also.stream && XR && line_aligned(XR + 4 * begin);
  std::size_t i = begin;
  for (; i + 8 <= end; i += 8) {
    __m512d d[3], x[3];
    for (int c = 0; c < 3; ++c) {
      const std::size_t at = 3 * i + 8 * static_cast<std::size_t>(c);
      x[c] = _mm512_add_pd(_mm512_loadu_pd(X + at), _mm512_mul_pd(dt, _mm512_loadu_pd(V + at)));
      _mm512_storeu_pd(X + at, x[c]);
      d[c] = _mm512_sub_pd(x[c], _mm512_loadu_pd(X_ref + at));
      inside &= _mm512_cmp_pd_mask(x[c], zero, _CMP_GE_OQ) & _mm512_cmp_pd_mask(x[c], upper[c], _CMP_LE_OQ);
    }
    if (also.S) {  // m·g x y z, then zeros: m·(+0) is +0 (m > 0, as in the separate pass)
      const __m512d mass = _mm512_loadu_pd(also.M + i);
      // Plain stores, also where the rows stream: the kick has just read these records, and
      // streaming a line out of the cache it sits in cost ~6 % of the 1e6 step.
      for (int k = 0; k < 8; ++k)
        _mm512_storeu_pd(also.S + kSumsStride * (i + static_cast<std::size_t>(k)),
                         _mm512_mask_mul_pd(_mm512_setzero_pd(), 0x07,
                                            _mm512_permutexvar_pd(_mm512_set1_epi64(k), mass), weight_per_mass));
    }
    if (XR) {
      __m512d rows[4];
      triples_to_rows(x, _mm512_loadu_pd(R + i), rows);
      for (int q = 0; q < 4; ++q) store_line(XR + 4 * i + 8 * static_cast<std::size_t>(q), rows[q], stream);
    }
    __m512d dc[3];
    triples_to_lanes(d, dc);
    const __m512d d2 =
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dc[0], dc[0]), _mm512_mul_pd(dc[1], dc[1])), _mm512_mul_pd(dc[2], dc[2]));
    past |= _mm512_cmp_pd_mask(d2, half_skin2, _CMP_GT_OQ);
  }
  if (stream) _mm_sfence();
  DriftCheck out = drift_spheres(p, i, end, X, V, X_ref, also);
  out.past_half_skin = out.past_half_skin | (past != 0);
  out.outside = out.outside | (inside != 0xFF);
  return out;
}
#endif

template <bool Cohesive, bool Tangential, bool Rolling>
bool kick_on(const KickParams& p, const KickState& s, std::size_t begin, std::size_t end, Isa isa) {
#ifdef GRANPACK_HAVE_AVX2_PATH
  static const bool avx512 = __builtin_cpu_supports("avx512f");
  if (avx512 && isa == Isa::best) return kick_avx512<Cohesive, Tangential, Rolling>(p, s, begin, end);
#endif
  (void)isa;
  return kick_spheres<Cohesive, Tangential, Rolling>(p, s, begin, end);
}

template <bool Cohesive, bool Tangential>
bool kick_by_rolling(const KickParams& p, const KickState& s, std::size_t begin, std::size_t end, Isa isa) {
  return p.rolling ? kick_on<Cohesive, Tangential, true>(p, s, begin, end, isa)
                   : kick_on<Cohesive, Tangential, false>(p, s, begin, end, isa);
}

}  // namespace

DriftCheck drift(const DriftParams& p, std::size_t begin, std::size_t end, double* X, const double* V,
                 const double* X_ref, const DriftOutputs& also, Isa isa) {
#ifdef GRANPACK_HAVE_AVX2_PATH
  static const bool avx512 = __builtin_cpu_supports("avx512f");
  if (avx512 && isa == Isa::best) return drift_avx512(p, begin, end, X, V, X_ref, also);
#endif
  (void)isa;
  return drift_spheres(p, begin, end, X, V, X_ref, also);
}

bool kick(const KickParams& p, const KickState& s, std::size_t begin, std::size_t end, Isa isa) {
  if (s.cohesion) {
    return p.tangential ? kick_by_rolling<true, true>(p, s, begin, end, isa)
                        : kick_by_rolling<true, false>(p, s, begin, end, isa);
  }
  return p.tangential ? kick_by_rolling<false, true>(p, s, begin, end, isa)
                      : kick_by_rolling<false, false>(p, s, begin, end, isa);
}

GRANPACK_VECTOR_CLONES
void cohesion_terms(const CohesionParams& law, const double* xr, std::uint32_t i, const std::uint32_t* partner,
                    std::uint32_t count, double* gx, double* gy, double* gz) {
  if (law.force_shifted) cohesion_terms_on<true>(law, xr, i, partner, count, gx, gy, gz);
  else cohesion_terms_on<false>(law, xr, i, partner, count, gx, gy, gz);
}

template <bool Shared>
GRANPACK_VECTOR_CLONES static void scatter_cohesion_plain(const CohesionParams& law, const double* xr,
                                                          const std::uint32_t* start, const std::uint32_t* partner,
                                                          std::size_t n, SumShare share, double* sum4) {
  if (law.force_shifted) scatter_cohesion_portable<true, Shared>(law, xr, start, partner, n, share, sum4);
  else scatter_cohesion_portable<false, Shared>(law, xr, start, partner, n, share, sum4);
}

template <bool Shared>
static void scatter_cohesion_on(const CohesionParams& law, const double* xr, const std::uint32_t* start,
                                const std::uint32_t* partner, std::size_t n, SumShare share, double* sum4,
                                Isa isa) {
#ifdef GRANPACK_HAVE_AVX2_PATH
  static const bool avx512 = __builtin_cpu_supports("avx512f");
  static const bool avx2 = __builtin_cpu_supports("avx2");
  if (avx512 && isa == Isa::best) {
    if (law.force_shifted) scatter_cohesion_avx512<true, Shared>(law, xr, start, partner, n, share, sum4);
    else scatter_cohesion_avx512<false, Shared>(law, xr, start, partner, n, share, sum4);
    return;
  }
  if (avx2 && (isa == Isa::best || isa == Isa::avx2)) {
    if (law.force_shifted) scatter_cohesion_avx2<true, Shared>(law, xr, start, partner, n, share, sum4);
    else scatter_cohesion_avx2<false, Shared>(law, xr, start, partner, n, share, sum4);
    return;
  }
#endif
  scatter_cohesion_plain<Shared>(law, xr, start, partner, n, share, sum4);
}

void scatter_cohesion(const CohesionParams& law, const double* xr, const std::uint32_t* start,
                      const std::uint32_t* partner, std::size_t n, double* sum4, Isa isa) {
  SumShare all;
  all.hi = static_cast<std::uint32_t>(n);
  scatter_cohesion_on<false>(law, xr, start, partner, n, all, sum4, isa);
}

void runs_into_share(const std::uint32_t* start, const std::uint32_t* partner, std::size_t n, std::size_t lo,
                     std::size_t hi, std::vector<OwnerRun>& runs) {
  runs.clear();
  for (std::size_t i = 0; i < n; ++i) {
    if (i == lo) i = hi;  // the share's own owners take their whole lists
    if (i >= n) break;
    const std::uint32_t* b = partner + start[i];
    const std::uint32_t* e = partner + start[i + 1];
    if (b == e || *b >= hi || e[-1] < lo) continue;  // most owners: none there
    b = std::lower_bound(b, e, static_cast<std::uint32_t>(lo));
    e = std::lower_bound(b, e, static_cast<std::uint32_t>(hi));
    if (b != e)
      runs.push_back({static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(b - partner),
                      static_cast<std::uint32_t>(e - partner)});
  }
}

void scatter_cohesion_share(const CohesionParams& law, const double* xr, const std::uint32_t* start,
                            const std::uint32_t* partner, std::size_t n, std::size_t lo, std::size_t hi,
                            const OwnerRun* runs, std::size_t run_count, double* sum4, Isa isa) {
  SumShare share;
  share.lo = static_cast<std::uint32_t>(lo);
  share.hi = static_cast<std::uint32_t>(hi);
  share.runs = runs;
  share.runs_end = runs + run_count;
  scatter_cohesion_on<true>(law, xr, start, partner, n, share, sum4, isa);
}

}  // namespace granpack::kernels
