// The SIMD contact kernels against the scalar laws of contact_law.hpp.
//
// evaluate_contacts promises the arithmetic of contact_law.hpp lane by lane, and the build
// turns floating-point contraction off so that every instruction-set clone gives the same
// bits. The reference below is assembled from the Vec3 functions of contact_law.hpp in the
// order the lane code evaluates them (Eigen's dot and squaredNorm of a 3-vector sum left to
// right, (x0·y0 + x1·y1) + x2·y2, as the lane code does), so any contraction into FMA or any
// reassociation in a clone shows up as a bit difference: outputs are compared bit for bit.
//
// cohesion_terms gives each pair's LJ term; the terms are checked bit for bit against the
// scalar law (and their serial sums against the scalar terms' serial sums), and the term from
// a partner's side against the negative of the owner's.
//
// The kick and the drift are checked bit for bit against sphere-by-sphere Vec3 forms of them.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "../engine/src/contact_kernels.hpp"
#include "granpack/contact_law.hpp"
#include "granpack/vec.hpp"

namespace granpack {
namespace {

using kernels::ContactBatch;
using kernels::ContactLawParams;
using kernels::kBatch;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDensity = 2500.0;  // glass-like; only enters M̄ of the restitution model

// Material of the tests: Y = 1e8 Pa, ν = 0.3, damping time 0.05 µs, μ = 0.3, μr = 0.002.
ContactConstants test_constants(bool restitution) {
  ContactConstants cc = make_contact_constants(1e8, 0.3, 0.05e-6, 0.3, 0.002);
  if (restitution) {
    cc.constant_restitution = true;
    cc.restitution_factor = restitution_damping_factor(0.5);
  }
  return cc;
}

const Vec3 kZero = Vec3::Zero();

std::uint64_t bits_of(double x) { return std::bit_cast<std::uint64_t>(x); }

// Distance in units in the last place, on the ordered integer line of doubles.
std::uint64_t ulps_between(double a, double b) {
  auto ordered = [](double x) {
    const std::int64_t i = std::bit_cast<std::int64_t>(x);
    return i < 0 ? std::numeric_limits<std::int64_t>::min() - i : i;
  };
  const std::int64_t ia = ordered(a), ib = ordered(b);
  return ia > ib ? static_cast<std::uint64_t>(ia) - static_cast<std::uint64_t>(ib)
                 : static_cast<std::uint64_t>(ib) - static_cast<std::uint64_t>(ia);
}

// ---------------------------------------------------------------------------------------
// Contact lanes

enum class HistoryKind { zero, sticking, sliding, along_normal };

struct LaneInput {
  Vec3 d;  // xi − xj (wall: gap · n̂_wall)
  double ri = 0, rj = 0;  // rj = 0 for a wall
  double sum_r = 0, inv_r_min = 0, sqrt_rbar = 0, mbar = 0;
  Vec3 v;            // vi − vj
  Vec3 wi, wj;       // spins (wall: wj = 0)
  Vec3 h;            // tangential history before the step
  HistoryKind kind = HistoryKind::zero;
  bool wall = false;
};

struct LaneOutput {
  Vec3 f, arm, h;
  double fn = 0, overlap_ratio = 0;
};

std::string describe(const LaneInput& in) {
  std::ostringstream s;
  s.precision(17);
  s << (in.wall ? "wall" : "pair") << " lane: d = (" << in.d.x() << ", " << in.d.y() << ", " << in.d.z()
    << "), Ri = " << in.ri << ", Rj = " << in.rj << ", sum_r = " << in.sum_r << ", inv_r_min = " << in.inv_r_min
    << ", sqrt_rbar = " << in.sqrt_rbar << ", mbar = " << in.mbar << ", v = (" << in.v.x() << ", " << in.v.y()
    << ", " << in.v.z() << "), wi = (" << in.wi.x() << ", " << in.wi.y() << ", " << in.wi.z() << "), wj = ("
    << in.wj.x() << ", " << in.wj.y() << ", " << in.wj.z() << "), h = (" << in.h.x() << ", " << in.h.y() << ", "
    << in.h.z() << "), history kind " << static_cast<int>(in.kind);
  return s.str();
}

Vec3 random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Vec3 u;
  do u = Vec3(g(rng), g(rng), g(rng));
  while (u.squaredNorm() < 1e-6);
  return u.normalized();
}

Vec3 random_tangent(std::mt19937_64& rng, const Vec3& n) {
  Vec3 t;
  do {
    const Vec3 u = random_unit(rng);
    t = u - u.dot(n) * n;
  } while (t.squaredNorm() < 1e-6);
  return t.normalized();
}

double sphere_mass(double r) { return kDensity * 4.0 / 3.0 * kPi * r * r * r; }

// A touching contact with radii 1–7 µm, overlap 1e-4…5e-2 of the smaller radius, |v| ≤ 0.1 m/s,
// |ω| ≤ 1e5 rad/s and a history of the given kind; one in four is a wall lane.
LaneInput random_lane(std::mt19937_64& rng, HistoryKind kind, double mu, double slip_ratio) {
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  std::uniform_real_distribution<double> log_ratio(std::log(1e-4), std::log(5e-2));
  LaneInput in;
  in.kind = kind;
  in.wall = unit(rng) < 0.25;
  in.ri = radius(rng);
  const double mi = sphere_mass(in.ri);
  Vec3 n;
  double delta;
  if (in.wall) {
    const int axis = static_cast<int>(unit(rng) * 3.0) % 3;
    n = Vec3::Zero();
    n[axis] = unit(rng) < 0.5 ? 1.0 : -1.0;
    delta = std::exp(log_ratio(rng)) * in.ri;
    in.rj = 0.0;
    in.d = (in.ri - delta) * n;
    in.sum_r = in.ri;
    in.inv_r_min = 1.0 / in.ri;
    in.sqrt_rbar = std::sqrt(in.ri);
    in.mbar = mi;
    in.wj = Vec3::Zero();
  } else {
    n = random_unit(rng);
    in.rj = radius(rng);
    delta = std::exp(log_ratio(rng)) * std::min(in.ri, in.rj);
    in.d = (in.ri + in.rj - delta) * n;
    in.sum_r = in.ri + in.rj;
    in.inv_r_min = 1.0 / std::min(in.ri, in.rj);
    in.sqrt_rbar = std::sqrt(effective_radius(in.ri, in.rj));
    in.mbar = effective_mass(mi, sphere_mass(in.rj));
    in.wj = 1e5 * unit(rng) * random_unit(rng);
  }
  in.v = 0.1 * unit(rng) * random_unit(rng);
  in.wi = 1e5 * unit(rng) * random_unit(rng);
  const double dmax = mu * slip_ratio * delta;
  const Vec3 t = random_tangent(rng, n);
  switch (kind) {
    case HistoryKind::zero: in.h = Vec3::Zero(); break;
    case HistoryKind::sticking: {
      // Slightly out of the plane, as a history left from the previous step's normal.
      const double len = (0.01 + 0.89 * unit(rng)) * dmax;
      in.h = len * t + 0.05 * len * n;
      break;
    }
    case HistoryKind::sliding: {
      const double len = (1.5 + 8.5 * unit(rng)) * dmax;
      in.h = len * t + 0.05 * len * n;
      break;
    }
    case HistoryKind::along_normal: in.h = (0.1 + 0.9 * unit(rng)) * dmax * n; break;
  }
  return in;
}

void load_lane(ContactBatch& b, std::size_t q, const LaneInput& in) {
  b.dx[q] = in.d.x();
  b.dy[q] = in.d.y();
  b.dz[q] = in.d.z();
  b.sum_r[q] = in.sum_r;
  b.inv_r_min[q] = in.inv_r_min;
  b.sqrt_rbar[q] = in.sqrt_rbar;
  b.mbar[q] = in.mbar;
  b.vx[q] = in.v.x();
  b.vy[q] = in.v.y();
  b.vz[q] = in.v.z();
  // The same expression contact_point_velocity evaluates, so the lane sees the same bits.
  const Vec3 w = in.ri * in.wi + in.rj * in.wj;
  b.wx[q] = w.x();
  b.wy[q] = w.y();
  b.wz[q] = w.z();
  b.hx[q] = in.h.x();
  b.hy[q] = in.h.y();
  b.hz[q] = in.h.z();
}

LaneOutput read_lane(const ContactBatch& b, std::size_t q) {
  LaneOutput out;
  out.f = Vec3(b.fx[q], b.fy[q], b.fz[q]);
  out.arm = Vec3(b.ax[q], b.ay[q], b.az[q]);
  out.h = Vec3(b.hx[q], b.hy[q], b.hz[q]);
  out.fn = b.fn[q];
  out.overlap_ratio = b.overlap_ratio[q];
  return out;
}

// A recognisable value in every slot, so that writes outside [0, count) are seen.
constexpr double kUntouched = -1234.5;
std::unique_ptr<ContactBatch> filled_batch() {
  auto b = std::make_unique<ContactBatch>();
  double* p = reinterpret_cast<double*>(b.get());
  std::fill(p, p + sizeof(ContactBatch) / sizeof(double), kUntouched);
  return b;
}

// The scalar law, step by step as the kernel's lane: n̂ = d · (1/|d|), δ = ΣR − |d|, the normal
// force, then the history rotated, advanced by the tangential contact velocity × dt, and the
// Mindlin force.
LaneOutput reference_lane(const ContactLawParams& law, const LaneInput& in) {
  const ContactConstants& cc = law.cc;
  LaneOutput out;
  const double dist = std::sqrt(in.d.squaredNorm());
  const double inv_dist = 1.0 / dist;
  const Vec3 n = in.d * inv_dist;
  const double delta = in.sum_r - dist;
  out.overlap_ratio = delta * in.inv_r_min;
  const double vn = in.v.dot(n);
  out.fn = cc.constant_restitution
               ? hertz_restitution_normal_force(cc.E, in.sqrt_rbar, delta, vn, in.mbar, cc.restitution_factor)
               : hertz_normal_force(cc.E, in.sqrt_rbar, delta, vn, cc.gamma_n);
  out.f = out.fn * n;
  out.h = in.h;
  out.arm = Vec3::Zero();
  if (law.tangential) {
    rotate_into_tangent_plane(out.h, n);
    const Vec3 c = contact_point_velocity(in.v, n, in.ri, in.wi, in.rj, in.wj);
    out.h += (c - c.dot(n) * n) * law.history_dt;
    const Vec3 ft = mindlin_tangential_force(out.h, out.fn, delta, cc.mu, cc.slip_ratio);
    out.f += ft;
    out.arm = n.cross(ft);
  }
  return out;
}

// Bit-for-bit comparison of one output; on a difference the message names the field, the
// lane, both values and their distance in ulps.
void expect_same_bits(const char* field, std::size_t lane, double got, double want, const LaneInput& in) {
  EXPECT_EQ(bits_of(got), bits_of(want)) << field << " of lane " << lane << ": kernel " << got << ", reference "
                                         << want << ", " << ulps_between(got, want) << " ulp apart; "
                                         << describe(in);
}

struct Coverage {
  int clipped = 0, sticking = 0, sliding = 0, walls = 0;
};

void check_batch(const ContactLawParams& law, std::size_t count, std::uint64_t seed, Coverage& cov) {
  std::mt19937_64 rng(seed);
  auto b = filled_batch();
  std::vector<LaneInput> lanes;
  for (std::size_t q = 0; q < count; ++q) {
    const auto kind = static_cast<HistoryKind>(q % 4);
    lanes.push_back(random_lane(rng, kind, law.cc.mu, law.cc.slip_ratio));
    load_lane(*b, q, lanes.back());
  }
  const auto before = std::make_unique<ContactBatch>(*b);
  kernels::evaluate_contacts(law, *b, count);
  for (std::size_t q = 0; q < count; ++q) {
    const LaneInput& in = lanes[q];
    const LaneOutput want = reference_lane(law, in);
    const LaneOutput got = read_lane(*b, q);
    for (int k = 0; k < 3; ++k) {
      static const char* const f_name[3] = {"fx", "fy", "fz"};
      static const char* const a_name[3] = {"ax", "ay", "az"};
      static const char* const h_name[3] = {"hx", "hy", "hz"};
      expect_same_bits(f_name[k], q, got.f[k], want.f[k], in);
      expect_same_bits(a_name[k], q, got.arm[k], want.arm[k], in);
      // Without the tangential law the history is neither read nor written.
      expect_same_bits(h_name[k], q, got.h[k], law.tangential ? want.h[k] : in.h[k], in);
    }
    expect_same_bits("fn", q, got.fn, want.fn, in);
    expect_same_bits("overlap_ratio", q, got.overlap_ratio, want.overlap_ratio, in);
    cov.clipped += want.fn == 0.0 ? 1 : 0;
    cov.walls += in.wall ? 1 : 0;
    if (law.tangential && law.cc.mu > 0 && want.fn > 0) {
      const double delta = in.sum_r - std::sqrt(in.d.squaredNorm());
      const double dmax = law.cc.mu * law.cc.slip_ratio * delta;
      (want.h.norm() < dmax * (1 - 1e-12) ? cov.sticking : cov.sliding) += 1;
    }
  }
  // Lanes at and beyond count are neither read into nor written.
  const double* got = reinterpret_cast<const double*>(b.get());
  const double* was = reinterpret_cast<const double*>(before.get());
  constexpr std::size_t kArrays = sizeof(ContactBatch) / sizeof(double) / kBatch;
  for (std::size_t a = 0; a < kArrays; ++a)
    for (std::size_t q = count; q < kBatch; ++q)
      EXPECT_EQ(bits_of(got[a * kBatch + q]), bits_of(was[a * kBatch + q]))
          << "array " << a << " lane " << q << " written though count = " << count;
}

struct LawCase {
  bool tangential;
  double history_dt;
  bool restitution;
};

void PrintTo(const LawCase& c, std::ostream* os) {
  *os << "tangential = " << c.tangential << ", history_dt = " << c.history_dt << ", restitution = " << c.restitution;
}

class ContactKernelBitwise : public ::testing::TestWithParam<LawCase> {};

TEST_P(ContactKernelBitwise, MatchesScalarLawBitForBit) {
  const LawCase c = GetParam();
  ContactLawParams law;
  law.cc = test_constants(c.restitution);
  law.history_dt = c.history_dt;
  law.tangential = c.tangential;
  Coverage cov;
  // 1 lane: a tail only; 7: shorter than any vector body; kBatch (128): full vectors; 13 and
  // 37: bodies with tails.
  std::uint64_t seed = 1;
  for (std::size_t count : {std::size_t{1}, std::size_t{7}, std::size_t{13}, std::size_t{37}, kBatch})
    for (int rep = 0; rep < 40; ++rep) check_batch(law, count, 1000 * count + seed++, cov);
  // The random lanes must actually reach every branch of the law.
  EXPECT_GT(cov.clipped, 0) << "no lane had its normal force clipped at zero";
  EXPECT_GT(cov.walls, 0);
  if (c.tangential) {
    EXPECT_GT(cov.sticking, 0);
    EXPECT_GT(cov.sliding, 0);
  }
}

INSTANTIATE_TEST_SUITE_P(AllLaws, ContactKernelBitwise,
                         ::testing::Values(LawCase{true, 1e-9, false}, LawCase{true, 0.0, false},
                                           LawCase{false, 1e-9, false}, LawCase{false, 0.0, false},
                                           LawCase{true, 1e-9, true}, LawCase{true, 0.0, true},
                                           LawCase{false, 1e-9, true}, LawCase{false, 0.0, true}),
                         [](const ::testing::TestParamInfo<LawCase>& info) {
                           std::string name = info.param.tangential ? "tangential" : "normal_only";
                           name += info.param.history_dt > 0 ? "_advance" : "_first_pass";
                           name += info.param.restitution ? "_restitution" : "_hertz";
                           return name;
                         });

// ---------------------------------------------------------------------------------------
// Physics through the kernel

// One lane evaluated alone.
LaneOutput run_one(const ContactLawParams& law, const LaneInput& in) {
  auto b = filled_batch();
  load_lane(*b, 0, in);
  kernels::evaluate_contacts(law, *b, 1);
  return read_lane(*b, 0);
}

LaneInput pair_lane(const Vec3& n, double ri, double rj, double delta) {
  LaneInput in;
  in.ri = ri;
  in.rj = rj;
  in.d = (ri + rj - delta) * n;
  in.sum_r = ri + rj;
  in.inv_r_min = 1.0 / std::min(ri, rj);
  in.sqrt_rbar = std::sqrt(effective_radius(ri, rj));
  in.mbar = effective_mass(sphere_mass(ri), sphere_mass(rj));
  in.v = in.wi = in.wj = in.h = Vec3::Zero();
  return in;
}

// Eq. 3 written independently: (2/3) E √R̄ δ^{3/2} − γn E √R̄ √δ vn.
double hertz_analytic(double E, double rbar, double delta, double vn, double gamma_n) {
  return std::max(0.0, 2.0 / 3.0 * E * std::sqrt(rbar) * std::pow(delta, 1.5) -
                           gamma_n * E * std::sqrt(rbar) * std::sqrt(delta) * vn);
}

TEST(ContactKernelPhysics, HeadOnAlongAnAxisIsPureHertz) {
  ContactLawParams law;
  law.cc = test_constants(false);
  law.history_dt = 1e-9;
  // |d| = 2^-17 m, so that n̂ = d · (1/|d|) is exactly ẑ and every product below is exact.
  const double ri = 3.86e-6, rj = 3.86e-6, dist = std::ldexp(1.0, -17);
  LaneInput in = pair_lane(Vec3::UnitZ(), ri, rj, 0.0);
  in.d = Vec3(0, 0, dist);
  in.v = Vec3(0, 0, -0.05);  // approaching: i moves towards j
  const LaneOutput out = run_one(law, in);
  const double delta = in.sum_r - dist;
  ASSERT_GT(delta, 1e-2 * ri);
  ASSERT_LT(delta, 5e-2 * ri);
  const double want = hertz_normal_force(law.cc.E, in.sqrt_rbar, delta, -0.05, law.cc.gamma_n);
  EXPECT_EQ(out.fn, want);
  EXPECT_EQ(out.f.x(), 0.0);
  EXPECT_EQ(out.f.y(), 0.0);
  EXPECT_EQ(out.f.z(), want);  // repulsive: pushes i away from j, along +n̂
  EXPECT_EQ(out.arm, kZero);
  EXPECT_EQ(out.h, kZero);
  EXPECT_NEAR(out.fn, hertz_analytic(law.cc.E, effective_radius(ri, rj), delta, -0.05, law.cc.gamma_n),
              1e-13 * out.fn);
  EXPECT_NEAR(out.overlap_ratio, delta / ri, 1e-15);
}

TEST(ContactKernelPhysics, HeadOnInAnyDirectionIsParallelToTheNormal) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  for (bool restitution : {false, true}) {
    ContactLawParams law;
    law.cc = test_constants(restitution);
    law.history_dt = 1e-9;
    for (int k = 0; k < 200; ++k) {
      const Vec3 n = random_unit(rng);
      const double ri = radius(rng), rj = radius(rng);
      LaneInput in = pair_lane(n, ri, rj, (1e-4 + 4e-2 * unit(rng)) * std::min(ri, rj));
      const double speed = -0.1 * unit(rng);
      in.v = speed * n;
      const LaneOutput out = run_one(law, in);
      const double dist = std::sqrt(in.d.squaredNorm());
      const double delta = in.sum_r - dist;
      const double vn = in.v.dot(in.d / dist);
      const double want = restitution ? hertz_restitution_normal_force(law.cc.E, in.sqrt_rbar, delta, vn, in.mbar,
                                                                       law.cc.restitution_factor)
                                      : hertz_normal_force(law.cc.E, in.sqrt_rbar, delta, vn, law.cc.gamma_n);
      ASSERT_GT(want, 0.0);
      EXPECT_NEAR(out.f.norm(), want, 1e-12 * want) << describe(in);
      EXPECT_NEAR(out.f.dot(n), want, 1e-12 * want) << describe(in);
      EXPECT_LE(out.f.cross(n).norm(), 1e-12 * want) << describe(in);
      EXPECT_LE(out.arm.norm(), 1e-12 * want) << describe(in);
      if (!restitution) {
        EXPECT_NEAR(out.fn, hertz_analytic(law.cc.E, effective_radius(ri, rj), delta, vn, law.cc.gamma_n),
                    1e-12 * want);
      }
    }
  }
}

TEST(ContactKernelPhysics, WallLanePushesTheSphereIntoTheBox) {
  ContactLawParams law;
  law.cc = test_constants(false);
  const double r = 4e-6, gap = r * (1 - 5e-3);
  for (int axis = 0; axis < 3; ++axis)
    for (double side : {1.0, -1.0}) {
      Vec3 n = Vec3::Zero();
      n[axis] = side;  // the wall normal, pointing into the box
      LaneInput in;
      in.ri = r;
      in.d = gap * n;
      in.sum_r = r;
      in.inv_r_min = 1.0 / r;
      in.sqrt_rbar = std::sqrt(r);
      in.mbar = sphere_mass(r);
      in.v = in.wi = in.wj = in.h = Vec3::Zero();
      const LaneOutput out = run_one(law, in);
      const double delta = r - gap;
      // A wall is a sphere of infinite radius: R̄ = R.
      const double want = 2.0 / 3.0 * law.cc.E * std::sqrt(r) * std::pow(delta, 1.5);
      EXPECT_NEAR(out.f[axis] * side, want, 1e-13 * want);
      EXPECT_EQ(out.f[(axis + 1) % 3], 0.0);
      EXPECT_EQ(out.f[(axis + 2) % 3], 0.0);
      EXPECT_NEAR(out.overlap_ratio, 5e-3, 1e-12);
    }
}

TEST(ContactKernelPhysics, NoFrictionGivesNoTangentialForceAndClearsTheHistory) {
  std::mt19937_64 rng(11);
  ContactLawParams law;
  law.cc = test_constants(false);
  law.cc.mu = 0.0;
  law.history_dt = 1e-9;
  auto b = filled_batch();
  std::vector<LaneInput> lanes;
  for (std::size_t q = 0; q < kBatch; ++q) {
    // Histories drawn with μ = 0.3 so that they are not zero.
    lanes.push_back(random_lane(rng, static_cast<HistoryKind>(1 + q % 3), 0.3, law.cc.slip_ratio));
    load_lane(*b, q, lanes.back());
  }
  kernels::evaluate_contacts(law, *b, kBatch);
  for (std::size_t q = 0; q < kBatch; ++q) {
    const LaneOutput out = read_lane(*b, q);
    const Vec3 n = lanes[q].d * (1.0 / std::sqrt(lanes[q].d.squaredNorm()));  // as the lane forms n̂
    ASSERT_GT(lanes[q].h.norm(), 0.0);
    EXPECT_EQ(out.h, kZero) << describe(lanes[q]);
    EXPECT_EQ(out.arm, kZero) << describe(lanes[q]);
    // F_t is 0 · δt, so F is the normal force alone, to the bit.
    EXPECT_EQ(out.f, Vec3(out.fn * n)) << describe(lanes[q]);
  }
}

TEST(ContactKernelPhysics, SlidingContactIsAtTheCoulombLimitAndTruncatesTheHistory) {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  ContactLawParams law;
  law.cc = test_constants(false);
  law.history_dt = 0.0;  // the history is not advanced: what goes in is what slides
  int checked = 0;
  for (int k = 0; k < 300; ++k) {
    const Vec3 n = random_unit(rng);
    const double ri = radius(rng), rj = radius(rng);
    LaneInput in = pair_lane(n, ri, rj, (1e-4 + 4e-2 * unit(rng)) * std::min(ri, rj));
    in.v = -0.05 * unit(rng) * n;
    const double delta = in.sum_r - std::sqrt(in.d.squaredNorm());
    const double dmax = law.cc.mu * law.cc.slip_ratio * delta;
    const Vec3 t = random_tangent(rng, n);
    in.h = (1.01 + 9.0 * unit(rng)) * dmax * t;
    const LaneOutput out = run_one(law, in);
    ASSERT_GT(out.fn, 0.0);
    const Vec3 ft = out.f - out.fn * (in.d / std::sqrt(in.d.squaredNorm()));
    EXPECT_NEAR(ft.norm(), law.cc.mu * out.fn, 1e-12 * law.cc.mu * out.fn) << describe(in);
    EXPECT_NEAR(out.arm.norm(), law.cc.mu * out.fn, 1e-12 * law.cc.mu * out.fn) << describe(in);
    EXPECT_LT(ft.dot(t), 0.0);  // opposes the displacement
    EXPECT_NEAR(out.h.norm(), dmax, 1e-12 * dmax) << describe(in);
    EXPECT_NEAR(out.h.dot(t), dmax, 1e-12 * dmax);  // direction kept
    ++checked;
  }
  EXPECT_EQ(checked, 300);
}

TEST(ContactKernelPhysics, GrazingContactsAndTinyHistoriesGiveFiniteForcesAndTheScalarLawsBits) {
  // Lanes the loader admits (|d|² < (Ri+Rj)²) at the last representable overlaps, with
  // histories from 1 m down to 1e-300 m (squares underflowing to subnormals and to zero), in
  // whole batches so that the vector body runs, not only the tail.
  std::mt19937_64 rng(19);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  for (bool restitution : {false, true}) {
    ContactLawParams law;
    law.cc = test_constants(restitution);
    law.history_dt = 1e-9;
    for (int batch = 0; batch < 6; ++batch) {
      auto b = filled_batch();
      std::vector<LaneInput> lanes;
      while (lanes.size() < kBatch) {
        const Vec3 n = random_unit(rng);
        const double ri = radius(rng), rj = radius(rng);
        LaneInput in = pair_lane(n, ri, rj, 0.0);
        in.d = (in.sum_r * (1.0 - std::ldexp(1.0, -53 + static_cast<int>(lanes.size() % 4)))) * n;
        if (!(in.d.squaredNorm() < in.sum_r * in.sum_r)) continue;
        in.v = 0.1 * unit(rng) * random_unit(rng);
        in.wi = 1e5 * unit(rng) * random_unit(rng);
        in.h = std::pow(10.0, -300.0 * unit(rng)) * random_tangent(rng, n);
        load_lane(*b, lanes.size(), in);
        lanes.push_back(in);
      }
      kernels::evaluate_contacts(law, *b, kBatch);
      for (std::size_t q = 0; q < kBatch; ++q) {
        const LaneInput& in = lanes[q];
        const LaneOutput out = read_lane(*b, q);
        const LaneOutput want = reference_lane(law, in);
        EXPECT_TRUE(out.f.allFinite() && out.arm.allFinite() && out.h.allFinite()) << describe(in);
        EXPECT_TRUE(std::isfinite(out.fn) && out.fn >= 0.0) << describe(in);
        EXPECT_GE(out.overlap_ratio, 0.0) << describe(in);
        EXPECT_LT(out.overlap_ratio, 1e-14) << describe(in);
        for (int k = 0; k < 3; ++k) {
          expect_same_bits("f", q, out.f[k], want.f[k], in);
          expect_same_bits("arm", q, out.arm[k], want.arm[k], in);
          expect_same_bits("h", q, out.h[k], want.h[k], in);
        }
        expect_same_bits("fn", q, out.fn, want.fn, in);
      }
    }
  }
}

TEST(ContactKernelPhysics, StickingContactFollowsMindlin) {
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  ContactLawParams law;
  law.cc = test_constants(false);
  law.history_dt = 0.0;
  for (int k = 0; k < 300; ++k) {
    const Vec3 n = random_unit(rng);
    const double ri = radius(rng), rj = radius(rng);
    LaneInput in = pair_lane(n, ri, rj, (1e-4 + 4e-2 * unit(rng)) * std::min(ri, rj));
    const double delta = in.sum_r - std::sqrt(in.d.squaredNorm());
    const double dmax = law.cc.mu * law.cc.slip_ratio * delta;
    const double ratio = 0.02 + 0.95 * unit(rng);
    in.h = ratio * dmax * random_tangent(rng, n);
    const LaneOutput out = run_one(law, in);
    // Eq. 8: |F_t| = μ|F_n| [1 − (1 − |δt|/δmax)^{3/2}], the history kept as it is.
    const double want = law.cc.mu * out.fn * (1.0 - std::pow(1.0 - in.h.norm() / dmax, 1.5));
    EXPECT_NEAR(out.arm.norm(), want, 1e-11 * want) << describe(in);
    EXPECT_NEAR((out.h - in.h).norm(), 0.0, 1e-13 * dmax);
  }
}

// ---------------------------------------------------------------------------------------
// Cohesion

struct CohesionCase {
  std::vector<double> xyz, r;
  std::vector<std::uint32_t> nbr;
  std::uint32_t i = 0, begin = 0, end = 0;
  // x y z R per sphere, the kernels' layout
  std::vector<double> packed() const {
    std::vector<double> xr(4 * r.size());
    for (std::size_t k = 0; k < r.size(); ++k) {
      for (int d = 0; d < 3; ++d) xr[4 * k + d] = xyz[3 * k + d];
      xr[4 * k + 3] = r[k];
    }
    return xr;
  }
};

enum class PartnerPlacement { mixed, all_outside };

// Sphere i among `partners` neighbours, listed in nbr[begin, end) between unrelated entries
// so that begin and end are honoured. Mixed: most partners between contact and rc, some
// inside contact, some beyond rc (never within 1e-3 relative of either boundary).
CohesionCase make_cohesion_case(std::uint32_t partners, double cutoff_factor, PartnerPlacement placement,
                                std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  CohesionCase c;
  const std::uint32_t n = partners + 1;
  c.i = partners / 2;
  c.r.resize(n);
  c.xyz.resize(3 * n);
  for (double& ri : c.r) ri = radius(rng);
  const Vec3 xi(1.3e-4, 2.2e-4, 0.7e-4);
  for (int k = 0; k < 3; ++k) c.xyz[3 * c.i + k] = xi[k];
  std::vector<std::uint32_t> order;
  for (std::uint32_t j = 0; j < n; ++j) {
    if (j == c.i) continue;
    const double sum_r = c.r[c.i] + c.r[j];
    const double u = unit(rng);
    enum { inside, in_range, beyond } zone;
    if (placement == PartnerPlacement::all_outside) zone = u < 0.5 ? inside : beyond;
    else zone = u < 0.1 ? inside : (u < 0.2 ? beyond : in_range);
    double ratio;  // r / (Ri + Rj)
    switch (zone) {
      case inside: ratio = 0.9 + 0.099 * unit(rng); break;
      case beyond: ratio = cutoff_factor * (1.001 + 0.5 * unit(rng)); break;
      default: ratio = 1.001 + (cutoff_factor - 1.002) * unit(rng); break;
    }
    const Vec3 xj = xi + ratio * sum_r * random_unit(rng);
    for (int k = 0; k < 3; ++k) c.xyz[3 * j + k] = xj[k];
    order.push_back(j);
  }
  std::shuffle(order.begin(), order.end(), rng);
  c.nbr = {c.i, 0u, 0u};  // entries before begin, not to be read
  c.begin = static_cast<std::uint32_t>(c.nbr.size());
  c.nbr.insert(c.nbr.end(), order.begin(), order.end());
  c.end = static_cast<std::uint32_t>(c.nbr.size());
  c.nbr.push_back(0u);  // and one after end
  return c;
}

// The pair term F(r)/r · (xi − xj), the range tested on r itself, as eq. 10 states it.
Vec3 cohesion_term(const kernels::CohesionParams& law, const CohesionCase& c, std::uint32_t j) {
  const double dx = c.xyz[3 * c.i] - c.xyz[3 * j], dy = c.xyz[3 * c.i + 1] - c.xyz[3 * j + 1],
               dz = c.xyz[3 * c.i + 2] - c.xyz[3 * j + 2];
  const double r2 = dx * dx + dy * dy + dz * dz;
  const double dist = std::sqrt(r2);
  const double sum_r = c.r[c.i] + c.r[j];
  const double rc = law.cutoff_factor * sum_r;
  if (!(dist > sum_r && dist < rc)) return Vec3::Zero();
  const double sigma = lj_sigma_factor() * sum_r;
  const double f_over_r = law.force_shifted
                              ? (lj_force(law.epsilon, sigma, dist) - lj_force(law.epsilon, sigma, rc)) / dist
                              : lj_force_over_r(law.epsilon, sigma * sigma, r2);
  return f_over_r * Vec3(dx, dy, dz);
}

// The kernel's terms on sphere c.i, summed one by one in list order from 0.
Vec3 run_cohesion(const kernels::CohesionParams& law, const CohesionCase& c) {
  const std::uint32_t count = c.end - c.begin;
  std::vector<double> gx(count, kUntouched), gy(count, kUntouched), gz(count, kUntouched);
  const std::vector<double> xr = c.packed();
  kernels::cohesion_terms(law, xr.data(), c.i, c.nbr.data() + c.begin, count, gx.data(), gy.data(), gz.data());
  Vec3 sum = Vec3::Zero();
  for (std::uint32_t q = 0; q < count; ++q) sum += Vec3(gx[q], gy[q], gz[q]);
  return sum;
}

struct CohesionLaw {
  double cutoff_factor;
  bool force_shifted;
};

void PrintTo(const CohesionLaw& c, std::ostream* os) {
  *os << "cutoff_factor = " << c.cutoff_factor << ", force_shifted = " << c.force_shifted;
}

class CohesionKernel : public ::testing::TestWithParam<CohesionLaw> {
 protected:
  // ε = 5 aJ, as in the demo sweep, with the case's cutoff and force shift.
  static kernels::CohesionParams param_law() {
    kernels::CohesionParams law;
    law.epsilon = 5e-18;
    law.cutoff_factor = GetParam().cutoff_factor;
    law.force_shifted = GetParam().force_shifted;
    return law;
  }
};

// 400 spheres in a 60 µm cube, each owner listing the smaller spheres within 1.1 rc (the
// engine's rule: partners of lower and of higher index; some beyond rc, some overlapping),
// in index order (as the engine's lists) or shuffled. One big sphere in the middle lists more
// than a 256-partner chunk of the plain path; owners of every partner count mod 8 occur (the
// AVX-512 groups).
enum class PartnerOrder { by_index, shuffled };
void half_list_case(double cutoff_factor, PartnerOrder order, CohesionCase& c, std::vector<std::uint32_t>& start) {
  std::mt19937_64 rng(41);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), coord(0.0, 60e-6);
  const std::uint32_t n = 400;
  for (std::uint32_t k = 0; k < n; ++k) {
    c.r.push_back(radius(rng));
    for (int d = 0; d < 3; ++d) c.xyz.push_back(coord(rng));
  }
  c.r[0] = 9e-6;
  for (int d = 0; d < 3; ++d) c.xyz[d] = 30e-6;
  start.assign(1, 0);
  std::set<std::uint32_t> counts_mod8;
  for (std::uint32_t i = 0; i < n; ++i) {
    std::vector<std::uint32_t> mine;
    for (std::uint32_t j = 0; j < n; ++j) {
      if (!(c.r[j] < c.r[i] || (c.r[j] == c.r[i] && j < i))) continue;
      const Vec3 d(c.xyz[3 * i] - c.xyz[3 * j], c.xyz[3 * i + 1] - c.xyz[3 * j + 1], c.xyz[3 * i + 2] - c.xyz[3 * j + 2]);
      if (d.norm() < 1.1 * cutoff_factor * (c.r[i] + c.r[j])) mine.push_back(j);
    }
    if (order == PartnerOrder::shuffled) std::shuffle(mine.begin(), mine.end(), rng);
    counts_mod8.insert(static_cast<std::uint32_t>(mine.size() % 8));
    c.nbr.insert(c.nbr.end(), mine.begin(), mine.end());
    start.push_back(static_cast<std::uint32_t>(c.nbr.size()));
  }
  ASSERT_EQ(counts_mod8.size(), 8u) << "owners of every partner count mod 8 (the AVX-512 groups)";
  ASSERT_GT(start[1] - start[0], 256u) << "an owner with more partners than the plain path's chunk";
}

const char* isa_name(kernels::Isa isa) {
  return isa == kernels::Isa::best ? "best" : (isa == kernels::Isa::avx2 ? "avx2" : "portable");
}


TEST_P(CohesionKernel, MatchesSerialSumOfPairForces) {
  kernels::CohesionParams law = param_law();
  int active_total = 0;
  // 0: no work; 1, 5: tail only; 8: one full lane row; 9: a row and a tail; 77: several rows;
  // 300: more than one 256-partner chunk.
  for (std::uint32_t partners : {0u, 1u, 5u, 8u, 9u, 77u, 300u})
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      const CohesionCase c = make_cohesion_case(partners, law.cutoff_factor, PartnerPlacement::mixed,
                                                100 * partners + seed);
      Vec3 serial = Vec3::Zero();
      Vec3 largest = Vec3::Zero();
      for (std::uint32_t q = c.begin; q < c.end; ++q) {
        const Vec3 term = cohesion_term(law, c, c.nbr[q]);
        serial += term;
        largest = largest.cwiseMax(term.cwiseAbs());
        active_total += term != Vec3::Zero() ? 1 : 0;
      }
      // Terms summed one by one in list order, as the reference does: the same bits on every
      // instruction set.
      const Vec3 got = run_cohesion(law, c);
      for (int k = 0; k < 3; ++k)
        EXPECT_EQ(bits_of(got[k]), bits_of(serial[k]))
            << "component " << k << ", " << partners << " partners, seed " << seed << ": kernel " << got[k]
            << ", serial sum " << serial[k] << ", " << ulps_between(got[k], serial[k]) << " ulp apart";
      if (partners == 0) {
        EXPECT_EQ(got, kZero);
      }
    }
  EXPECT_GT(active_total, 1000);  // the ranges above were mostly inside (ΣR, rc)
}

TEST_P(CohesionKernel, PairTermsAreThePerSphereTermsAndTheirNegatives) {
  // The scatter evaluates each half-list pair once and gives the partner the negative; a
  // sphere's own terms, evaluated from its side, must be those negatives to the bit.
  kernels::CohesionParams law = param_law();
  int active = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const CohesionCase c = make_cohesion_case(300, law.cutoff_factor, PartnerPlacement::mixed, 7000 + seed);
    const std::uint32_t np = c.end - c.begin;
    std::vector<double> fx(np), fy(np), fz(np), bx(np), by(np), bz(np);
    const std::vector<double> xr = c.packed();
    kernels::cohesion_terms(law, xr.data(), c.i, c.nbr.data() + c.begin, np, fx.data(), fy.data(), fz.data());
    // From each partner's side, i as its only partner.
    for (std::uint32_t q = 0; q < np; ++q)
      kernels::cohesion_terms(law, xr.data(), c.nbr[c.begin + q], &c.i, 1, &bx[q], &by[q], &bz[q]);
    // Values against the reference (out of range it returns +0 where the kernel's 0·d may
    // be −0), bits between the two directions.
    for (std::size_t q = 0; q < np; ++q) {
      const Vec3 want = cohesion_term(law, c, c.nbr[c.begin + q]);
      active += want != Vec3::Zero() ? 1 : 0;
      EXPECT_EQ(fx[q], want.x()) << "pair " << q << ", seed " << seed;
      EXPECT_EQ(fy[q], want.y()) << "pair " << q << ", seed " << seed;
      EXPECT_EQ(fz[q], want.z()) << "pair " << q << ", seed " << seed;
      EXPECT_EQ(bits_of(bx[q]), bits_of(-fx[q])) << "pair " << q << ", seed " << seed;
      EXPECT_EQ(bits_of(by[q]), bits_of(-fy[q])) << "pair " << q << ", seed " << seed;
      EXPECT_EQ(bits_of(bz[q]), bits_of(-fz[q])) << "pair " << q << ", seed " << seed;
    }
  }
  EXPECT_GT(active, 500);
}

TEST_P(CohesionKernel, PartnersInsideContactOrBeyondTheCutoffContributeNothing) {
  kernels::CohesionParams law = param_law();
  for (std::uint32_t partners : {1u, 9u, 300u}) {
    const CohesionCase c = make_cohesion_case(partners, law.cutoff_factor, PartnerPlacement::all_outside, partners);
    const Vec3 got = run_cohesion(law, c);
    EXPECT_EQ(got.x(), 0.0) << partners << " partners";
    EXPECT_EQ(got.y(), 0.0) << partners << " partners";
    EXPECT_EQ(got.z(), 0.0) << partners << " partners";
  }
  // Exactly at contact (r² = (ΣR)²) and exactly at the cutoff (r² = rc²): both excluded.
  CohesionCase c;
  c.r = {2e-6, 3e-6, 3e-6};
  const double sum_r = c.r[0] + c.r[1];  // the kernel's Ri + Rj, to the bit
  c.xyz = {0, 0, 0, sum_r, 0, 0, 0, -law.cutoff_factor * sum_r, 0};
  c.nbr = {1, 2};
  c.i = 0;
  c.begin = 0;
  c.end = 2;
  const Vec3 got = run_cohesion(law, c);
  EXPECT_EQ(got, kZero);
}

TEST_P(CohesionKernel, SinglePartnerAttractsWithEq10) {
  kernels::CohesionParams law = param_law();
  CohesionCase c;
  c.r = {2e-6, 3e-6};
  const double sum_r = 5e-6, dist = 1.3 * sum_r;
  c.xyz = {0, 0, 0, 0, dist, 0};  // j above i along y
  c.nbr = {1};
  c.i = 0;
  c.begin = 0;
  c.end = 1;
  const Vec3 got = run_cohesion(law, c);
  // Eq. 10 with σ = 2^{−1/6} ΣR, written out: F = 24ε/σ [2(σ/r)^13 − (σ/r)^7], shifted by F(rc).
  const double sigma = std::pow(2.0, -1.0 / 6.0) * sum_r;
  auto eq10 = [&](double r) { return 24.0 * law.epsilon / sigma * (2.0 * std::pow(sigma / r, 13) - std::pow(sigma / r, 7)); };
  const double f = eq10(dist) - (law.force_shifted ? eq10(law.cutoff_factor * sum_r) : 0.0);
  ASSERT_LT(f, 0.0);  // attractive beyond contact
  EXPECT_NEAR(got.y(), -f, 1e-12 * std::abs(f));  // (xi − xj)/r = −ŷ: pulls i up, towards j
  EXPECT_EQ(got.x(), 0.0);
  EXPECT_EQ(got.z(), 0.0);
}

// The whole-list scatter (one term a pair, + to the owner, − to the partner) against the
// same done serially with the reference term, in the order contact_kernels.hpp states:
// owners in order, a partner's sum taking −term as each owner comes; an owner's own terms
// in eight lane sums (its k-th partner into lane k mod 8, the list padded with +0 terms to
// a multiple of 8), totalled ((0+4)+(2+6))+((1+5)+(3+7)) and added to its slot. Every path
// (AVX-512 and AVX2 where the CPU has them, the plain one) must give the reference's bits,
// with owners of every partner count mod 8 (the vector paths take partners in groups of
// eight).
TEST_P(CohesionKernel, ScatterOverAHalfListMatchesTheSerialReference) {
  kernels::CohesionParams law = param_law();
  CohesionCase c;
  std::vector<std::uint32_t> start;
  half_list_case(law.cutoff_factor, PartnerOrder::shuffled, c, start);
  const std::uint32_t n = static_cast<std::uint32_t>(c.r.size());
  // Isa::best and Isa::avx2 fall back to the plain path where the CPU lacks the instructions:
  // say which paths this run really compared.
  std::printf("[measured] paths compared on this CPU: AVX-512 %s, AVX2 %s, plain yes\n",
              __builtin_cpu_supports("avx512f") ? "yes" : "no (best = AVX2 or plain)",
              __builtin_cpu_supports("avx2") ? "yes" : "no (plain)");
  std::vector<double> want(4 * n, 0.0);
  int active = 0;
  for (std::uint32_t i = 0; i < n; ++i) {
    c.i = i;
    double lane[8][3] = {};
    const std::uint32_t count = start[i + 1] - start[i];
    for (std::uint32_t q = 0; q < (count + 7) / 8 * 8; ++q) {
      if (q >= count) {  // padding: a +0 term
        for (int d = 0; d < 3; ++d) lane[q % 8][d] += 0.0;
        continue;
      }
      const std::uint32_t j = c.nbr[start[i] + q];
      const Vec3 term = cohesion_term(law, c, j);
      active += term != Vec3::Zero() ? 1 : 0;
      for (int d = 0; d < 3; ++d) {
        lane[q % 8][d] += term[d];
        want[4 * j + d] -= term[d];
      }
    }
    for (int d = 0; d < 3; ++d)
      want[4 * i + d] += ((lane[0][d] + lane[4][d]) + (lane[2][d] + lane[6][d])) +
                         ((lane[1][d] + lane[5][d]) + (lane[3][d] + lane[7][d]));
  }
  EXPECT_GT(active, 2000);
  const std::vector<double> xr = c.packed();
  for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::avx2, kernels::Isa::portable}) {
    std::vector<double> got(4 * n, 0.0);
    kernels::scatter_cohesion(law, xr.data(), start.data(), c.nbr.data(), n, got.data(), isa);
    int bad = 0;
    for (std::size_t k = 0; k < got.size(); ++k) bad += bits_of(got[k]) != bits_of(want[k]) ? 1 : 0;
    EXPECT_EQ(bad, 0) << isa_name(isa) << " path: components off the reference";
  }
}

// Two threads' shares of the scatter (spheres [0, H) and [H, n)): each writes only the sums
// of its spheres, and those get the whole scatter's bits, on every path and for splits at
// the ends, through the big owner's list and elsewhere. Rows outside a share must keep what
// they held (another thread's sums), here a signalling NaN: any arithmetic on it, even
// taking away +0, changes its bits.
TEST_P(CohesionKernel, SharesOfTheScatterGiveTheWholeScattersBits) {
  kernels::CohesionParams law = param_law();
  CohesionCase c;
  std::vector<std::uint32_t> start;
  half_list_case(law.cutoff_factor, PartnerOrder::by_index, c, start);
  const std::size_t n = c.r.size();
  const std::vector<double> xr = c.packed();
  const double kMarker = std::numeric_limits<double>::signaling_NaN();
  for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::avx2, kernels::Isa::portable}) {
    std::vector<double> whole(4 * n, 0.0);
    kernels::scatter_cohesion(law, xr.data(), start.data(), c.nbr.data(), n, whole.data(), isa);
    std::size_t crossing = 0;
    for (std::size_t split : {std::size_t{0}, std::size_t{1}, std::size_t{137}, n / 2, n - 1, n}) {
      std::vector<double> joined(4 * n, 0.0);
      for (const auto& [lo, hi] : {std::pair{std::size_t{0}, split}, std::pair{split, n}}) {
        std::vector<double> part(4 * n, kMarker);
        std::fill(part.begin() + 4 * lo, part.begin() + 4 * hi, 0.0);
        std::vector<kernels::OwnerRun> runs;
        kernels::runs_into_share(start.data(), c.nbr.data(), n, lo, hi, runs);
        kernels::scatter_cohesion_share(law, xr.data(), start.data(), c.nbr.data(), n, lo, hi, runs.data(),
                                        runs.size(), part.data(), isa);
        int touched = 0;
        for (std::size_t k = 0; k < 4 * n; ++k) {
          const bool inside = k >= 4 * lo && k < 4 * hi;
          if (inside) joined[k] = part[k];
          else touched += bits_of(part[k]) != bits_of(kMarker) ? 1 : 0;
        }
        EXPECT_EQ(touched, 0) << isa_name(isa) << " path, share [" << lo << ", " << hi
                              << "): components written outside it";
      }
      int bad = 0;
      for (std::size_t k = 0; k < 4 * n; ++k) bad += bits_of(joined[k]) != bits_of(whole[k]) ? 1 : 0;
      EXPECT_EQ(bad, 0) << isa_name(isa) << " path, split at " << split << ": components off the whole scatter";
      for (std::size_t i = 0; i < n; ++i)
        for (std::uint32_t k = start[i]; k < start[i + 1]; ++k) crossing += (i < split) != (c.nbr[k] < split) ? 1 : 0;
    }
    EXPECT_GT(crossing, 1000u) << "pairs across the splits";
  }
}

INSTANTIATE_TEST_SUITE_P(Cutoffs, CohesionKernel,
                         ::testing::Values(CohesionLaw{3.0, false}, CohesionLaw{3.0, true}, CohesionLaw{2.5, false},
                                           CohesionLaw{2.5, true}),
                         [](const ::testing::TestParamInfo<CohesionLaw>& info) {
                           return std::string(info.param.cutoff_factor == 3.0 ? "rc3" : "rc2_5") +
                                  (info.param.force_shifted ? "_shifted" : "_plain");
                         });

// ---------------------------------------------------------------------------------------
// Determinism

TEST(ContactKernelDeterminism, SameInputSameBits) {
  std::mt19937_64 rng(23);
  for (bool restitution : {false, true}) {
    ContactLawParams law;
    law.cc = test_constants(restitution);
    law.history_dt = 1e-9;
    auto first = filled_batch();
    for (std::size_t q = 0; q < kBatch; ++q)
      load_lane(*first, q, random_lane(rng, static_cast<HistoryKind>(q % 4), law.cc.mu, law.cc.slip_ratio));
    auto second = std::make_unique<ContactBatch>(*first);
    kernels::evaluate_contacts(law, *first, 45);
    kernels::evaluate_contacts(law, *second, 45);
    EXPECT_EQ(std::memcmp(first.get(), second.get(), sizeof(ContactBatch)), 0);
  }
  kernels::CohesionParams lj;
  lj.epsilon = 5e-18;
  for (bool shifted : {false, true}) {
    lj.force_shifted = shifted;
    const CohesionCase c = make_cohesion_case(300, lj.cutoff_factor, PartnerPlacement::mixed, 29);
    const Vec3 a = run_cohesion(lj, c), b = run_cohesion(lj, c);
    for (int k = 0; k < 3; ++k) EXPECT_EQ(bits_of(a[k]), bits_of(b[k]));
  }
}

TEST(ContactKernelDeterminism, LaneResultDoesNotDependOnItsSlot) {
  // The same contact in slot 0 of a one-lane call (a scalar tail) and in every slot of a
  // full batch (vector bodies): the same bits.
  std::mt19937_64 rng(31);
  ContactLawParams law;
  law.cc = test_constants(false);
  law.history_dt = 1e-9;
  for (int k = 0; k < 8; ++k) {
    const LaneInput in = random_lane(rng, static_cast<HistoryKind>(k % 4), law.cc.mu, law.cc.slip_ratio);
    const LaneOutput alone = run_one(law, in);
    auto b = filled_batch();
    for (std::size_t q = 0; q < kBatch; ++q) load_lane(*b, q, in);
    kernels::evaluate_contacts(law, *b, kBatch);
    for (std::size_t q = 0; q < kBatch; ++q) {
      const LaneOutput out = read_lane(*b, q);
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(bits_of(out.f[c]), bits_of(alone.f[c])) << "slot " << q;
        EXPECT_EQ(bits_of(out.arm[c]), bits_of(alone.arm[c])) << "slot " << q;
        EXPECT_EQ(bits_of(out.h[c]), bits_of(alone.h[c])) << "slot " << q;
      }
      EXPECT_EQ(bits_of(out.fn), bits_of(alone.fn)) << "slot " << q;
    }
  }
}

// ---------------------------------------------------------------------------------------
// The touch test

// Contact entries whose pairs are well apart, well inside, exactly at contact (|d| = Ri + Rj:
// not touching, the test is strict) and one ulp inside it, along an axis or not, and lists of
// every length up to a batch: every path must keep the same entries, in entry order, with
// the same lanes, as the test written out per entry.
TEST(TouchKernel, EveryPathKeepsTheTouchingEntriesInOrderWithTheirLanes) {
  std::mt19937_64 rng(71);
  std::uniform_real_distribution<double> unit(0.0, 1.0), u(-1.0, 1.0);
  int touching = 0, apart = 0, at_contact = 0;
  for (int trial = 0; trial < 120; ++trial) {
    const std::size_t pairs = 1 + (trial * 37) % kernels::kBatch;
    // Sphere 2q displaced from sphere 2q + 1; for the cases at contact j sits at the origin, so
    // that xi − xj is the displacement exactly, elsewhere anywhere in the box.
    std::vector<double> XR(8 * pairs), motion(kernels::kMotionStride * 2 * pairs, 0.0),
        S(kernels::kSumsStride * 2 * pairs, 0.0);
    std::vector<kernels::ContactEntry> C(pairs);
    for (std::size_t q = 0; q < pairs; ++q) {
      const double ri = 1e-6 + 6e-6 * unit(rng), rj = 1e-6 + 6e-6 * unit(rng);
      const double sum_r = ri + rj;
      const int kind = static_cast<int>(rng() % 4);
      double d[3] = {0, 0, 0};
      if (kind == 0 || kind == 1) {  // at contact along an axis, or one ulp inside
        d[rng() % 3] = (rng() % 2 ? 1.0 : -1.0) * (kind == 0 ? sum_r : std::nextafter(sum_r, 0.0));
      } else {  // anywhere from deep inside to a skin apart
        const double scale = sum_r * (0.5 + unit(rng)) / std::sqrt(3.0);
        for (double& c : d) c = scale * u(rng);
      }
      double* a = XR.data() + 8 * q;
      double* b = a + 4;
      for (int c = 0; c < 3; ++c) {
        b[c] = kind < 2 ? 0.0 : 1e-4 * unit(rng);
        a[c] = b[c] + d[c];
      }
      a[3] = ri;
      b[3] = rj;
      C[q].i = static_cast<std::uint32_t>(2 * q);
      C[q].j = static_cast<std::uint32_t>(2 * q + 1);
    }
    // Start inside the list (lists are batched from any entry) and leave a tail.
    const std::size_t k0 = pairs > 3 ? static_cast<std::size_t>(trial % 3) : 0;
    std::vector<std::uint32_t> want_entry, want_miss;
    for (std::size_t k = k0; k < pairs; ++k) {
      const double* a = XR.data() + 4 * C[k].i;
      const double* b = XR.data() + 4 * C[k].j;
      const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2], sum_r = a[3] + b[3];
      const bool touch = (dx * dx + dy * dy) + dz * dz < sum_r * sum_r;
      (touch ? want_entry : want_miss).push_back(static_cast<std::uint32_t>(k));
      if (dx * dx + dy * dy + dz * dz == sum_r * sum_r) ++at_contact;
      touch ? ++touching : ++apart;
    }
    for (bool prefetch : {false, true})
      for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable}) {
        kernels::TouchSources src{XR.data(), C.data(), C.size()};
        src.prefetch = prefetch;
        src.motion = motion.data();
        src.S = S.data();
        auto b = std::make_unique<kernels::ContactBatch>();
        std::vector<std::uint32_t> entry(kernels::kBatch, 9999), miss(kernels::kBatch, 9999);
        std::size_t misses = 0;
        const std::size_t count = kernels::touch_contacts(src, k0, pairs, *b, entry.data(), miss.data(), misses, isa);
        const char* path = isa == kernels::Isa::best ? "best" : "portable";
        ASSERT_EQ(count, want_entry.size()) << path << ", trial " << trial;
        ASSERT_EQ(misses, want_miss.size()) << path << ", trial " << trial;
        for (std::size_t q = 0; q < count; ++q) {
          ASSERT_EQ(entry[q], want_entry[q]) << path << ", trial " << trial << ", lane " << q;
          const double* a = XR.data() + 4 * C[entry[q]].i;
          const double* o = XR.data() + 4 * C[entry[q]].j;
          EXPECT_EQ(bits_of(b->dx[q]), bits_of(a[0] - o[0])) << path << ", trial " << trial;
          EXPECT_EQ(bits_of(b->dy[q]), bits_of(a[1] - o[1])) << path << ", trial " << trial;
          EXPECT_EQ(bits_of(b->dz[q]), bits_of(a[2] - o[2])) << path << ", trial " << trial;
          EXPECT_EQ(bits_of(b->sum_r[q]), bits_of(a[3] + o[3])) << path << ", trial " << trial;
        }
        for (std::size_t q = 0; q < misses; ++q) EXPECT_EQ(miss[q], want_miss[q]) << path << ", trial " << trial;
        // Nothing written past the kept lanes' and misses' ends but the one slot the
        // branch-free loop writes before it knows which list an entry belongs to.
        for (std::size_t q = count + 1; q < kernels::kBatch; ++q)
          ASSERT_EQ(entry[q], 9999u) << path << ", trial " << trial;
        for (std::size_t q = misses + 1; q < kernels::kBatch; ++q)
          ASSERT_EQ(miss[q], 9999u) << path << ", trial " << trial;
      }
  }
  EXPECT_GT(touching, 500);
  EXPECT_GT(apart, 500);
  EXPECT_GT(at_contact, 100);
}

// ---------------------------------------------------------------------------------------
// The lane loads

// Entries in no particular order (as the touch test leaves them), lane counts of every
// length up to a batch, each law variant: every path fills the lanes with the arithmetic
// written out per lane on the spheres' own arrays (v, ω, R, m), to the bit.
TEST(LaneLoads, EveryPathFillsTheLanesFromTheMotionRowsAsFromTheSpheresArrays) {
  std::mt19937_64 rng(73);
  std::uniform_real_distribution<double> unit(0.0, 1.0), u(-1.0, 1.0);
  const std::size_t n = 300;
  std::vector<double> V(3 * n), W(3 * n), R(n), IR(n), M(n), motion(kernels::kMotionStride * n);
  for (std::size_t i = 0; i < n; ++i) {
    R[i] = 1e-6 + 6e-6 * unit(rng);
    IR[i] = 1.0 / R[i];
    M[i] = 2500.0 * 4.19 * R[i] * R[i] * R[i];
    for (int c = 0; c < 3; ++c) {
      V[3 * i + c] = (i % 7 == 0) ? 0.0 : 1e-3 * u(rng);
      W[3 * i + c] = (i % 11 == 0) ? -0.0 : 1e2 * u(rng);
    }
    kernels::write_motion_row(motion.data() + kernels::kMotionStride * i, V.data() + 3 * i, IR[i], R[i],
                              W.data() + 3 * i, M[i]);
  }
  std::vector<kernels::ContactEntry> C(2 * kernels::kBatch);
  for (kernels::ContactEntry& e : C) {
    e.i = static_cast<std::uint32_t>(rng() % n);
    e.j = static_cast<std::uint32_t>((e.i + 1 + rng() % (n - 1)) % n);
    e.history = Vec3(1e-9 * u(rng), 1e-9 * u(rng), 1e-9 * u(rng));
    e.sqrt_rbar = std::sqrt(R[e.i] * R[e.j] / (R[e.i] + R[e.j]));
  }
  for (int flags = 0; flags < 4; ++flags) {
    const bool tangential = (flags & 1) != 0, restitution = (flags & 2) != 0;
    for (std::size_t count = 1; count <= kernels::kBatch; count += 1 + count / 9) {
      std::vector<std::uint32_t> entry(count);
      for (std::uint32_t& k : entry) k = static_cast<std::uint32_t>(rng() % C.size());
      for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable}) {
        auto b = std::make_unique<kernels::ContactBatch>();
        kernels::load_contact_lanes({motion.data(), C.data()}, entry.data(), count, tangential, restitution, *b, isa);
        const char* path = isa == kernels::Isa::best ? "best" : "portable";
        for (std::size_t q = 0; q < count; ++q) {
          const kernels::ContactEntry& e = C[entry[q]];
          const std::size_t i = e.i, j = e.j;
          EXPECT_EQ(bits_of(b->inv_r_min[q]), bits_of(std::max(IR[i], IR[j]))) << path << ", lane " << q;
          EXPECT_EQ(bits_of(b->sqrt_rbar[q]), bits_of(e.sqrt_rbar)) << path << ", lane " << q;
          if (restitution) {
            EXPECT_EQ(bits_of(b->mbar[q]), bits_of(M[i] * M[j] / (M[i] + M[j]))) << path;
          }
          const double* vd[3] = {b->vx, b->vy, b->vz};
          const double* wd[3] = {b->wx, b->wy, b->wz};
          const double* hd[3] = {b->hx, b->hy, b->hz};
          for (int c = 0; c < 3; ++c) {
            EXPECT_EQ(bits_of(vd[c][q]), bits_of(V[3 * i + c] - V[3 * j + c])) << path << ", lane " << q;
            if (tangential) {
              EXPECT_EQ(bits_of(wd[c][q]), bits_of(R[i] * W[3 * i + c] + R[j] * W[3 * j + c])) << path << ", lane " << q;
              EXPECT_EQ(bits_of(hd[c][q]), bits_of(e.history[c])) << path << ", lane " << q;
            }
          }
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------
// The contact scatter

// Lanes of ±0, subnormal, ordinary and huge values, entries grouped by owner with owners
// carried across batches, each (rolling, tangential) variant: the records and histories
// are those of adding each lane straight into both spheres' sums in lane order.
TEST(ContactScatter, RecordsAreTheLaneByLaneSumsToTheBit) {
  std::mt19937_64 rng(79);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double kinds[] = {0.0, -0.0, 4.9e-324, -2.2e-308, 1e-9, 1e300, -1e300};
  auto value = [&] { return rng() % 3 == 0 ? kinds[rng() % 7] : 1e-9 * u(rng); };
  constexpr std::size_t kS = kernels::kSumsStride;
  const std::size_t n = 150;
  for (int flags = 0; flags < 4; ++flags) {
    const bool rolling = (flags & 1) != 0, tangential = (flags & 2) != 0;
    // Entries grouped by owner, in owner order, with partners anywhere.
    std::vector<kernels::ContactEntry> C;
    for (std::uint32_t i = 0; i < n; ++i)
      for (std::size_t k = rng() % 6; k > 0; --k) {
        kernels::ContactEntry e{};
        e.history = Vec3::Zero();
        e.sqrt_rbar = 0.0;
        e.i = i;
        e.j = static_cast<std::uint32_t>((i + 1 + rng() % (n - 1)) % n);
        C.push_back(e);
      }
    std::vector<double> start(kS * n);
    for (double& x : start) x = value();
    std::vector<double> got(start), want(start);
    std::vector<kernels::ContactEntry> got_c(C), want_c(C);
    kernels::OwnerSums owner;
    owner.take(got.data(), C[0].i);
    for (std::size_t k0 = 0; k0 < C.size(); k0 += kernels::kBatch) {
      const std::size_t avail = std::min(kernels::kBatch, C.size() - k0);
      const std::size_t count = avail - std::min(avail - 1, (k0 / kernels::kBatch) % 3);  // some entries miss
      auto b = std::make_unique<kernels::ContactBatch>();
      std::vector<std::uint32_t> lane_entry;
      for (std::size_t q = 0; q < count; ++q) {
        lane_entry.push_back(static_cast<std::uint32_t>(k0 + q));
        b->fx[q] = value(), b->fy[q] = value(), b->fz[q] = value(), b->fn[q] = std::fabs(value());
        b->ax[q] = value(), b->ay[q] = value(), b->az[q] = value();
        b->hx[q] = value(), b->hy[q] = value(), b->hz[q] = value();
        b->overlap_ratio[q] = std::fabs(1e-3 * u(rng));
      }
      double want_worst = 0;
      for (std::size_t q = 0; q < count; ++q) {
        kernels::ContactEntry& e = want_c[lane_entry[q]];
        double* ri = want.data() + kS * e.i;
        double* rj = want.data() + kS * e.j;
        const double f[3] = {b->fx[q], b->fy[q], b->fz[q]}, a[3] = {b->ax[q], b->ay[q], b->az[q]};
        for (int c = 0; c < 3; ++c) {
          ri[kernels::kSumFx + c] += f[c];
          rj[kernels::kSumFx + c] -= f[c];
          if (tangential) {
            ri[kernels::kSumAx + c] += a[c];
            rj[kernels::kSumAx + c] += a[c];
          }
        }
        if (rolling) {
          ri[kernels::kSumFn] += b->fn[q];
          rj[kernels::kSumFn] += b->fn[q];
        }
        if (tangential) e.history = Vec3(b->hx[q], b->hy[q], b->hz[q]);
        want_worst = std::max(want_worst, b->overlap_ratio[q]);
      }
      const double worst = kernels::scatter_contact_lanes(*b, lane_entry.data(), count, got_c.data(), got.data(), owner,
                                                          rolling, tangential);
      EXPECT_EQ(worst, want_worst) << "flags " << flags << ", batch at " << k0;
    }
    owner.put(got.data());
    for (std::size_t k = 0; k < kS * n; ++k)
      EXPECT_EQ(bits_of(got[k]), bits_of(want[k])) << "flags " << flags << ", sphere " << k / kS << " slot " << k % kS;
    for (std::size_t k = 0; k < C.size(); ++k)
      for (int c = 0; c < 3; ++c)
        EXPECT_EQ(bits_of(got_c[k].history[c]), bits_of(want_c[k].history[c])) << "flags " << flags << ", entry " << k;
  }
}

// ---------------------------------------------------------------------------------------
// The kick

// The leapfrog kick of one sphere written with Vec3 (the engine's sphere-by-sphere form
// before the kick became a kernel): the kernel must give its bits on every path.
struct KickSphere {
  Vec3 f, arms, v, w, cohesion;
  double fn, r, inv_m, inv_i;
};

bool reference_kick(const kernels::KickParams& p, bool cohesive, KickSphere& s, double& roll, Vec3& torque) {
  if (cohesive) s.f += s.cohesion;
  torque = -s.r * s.arms;
  roll = p.rolling ? rolling_resistance_torque(p.mu_r, s.r, s.fn) : 0.0;
  s.v += (p.h * s.inv_m) * s.f;
  if (p.tangential) s.w += (p.h * s.inv_i) * torque;
  if (p.rolling && roll != 0.0) {
    const double wn = s.w.norm();
    const double dw = p.h * roll * s.inv_i;
    if (wn <= dw) s.w.setZero();
    else s.w *= (wn - dw) / wn;
  }
  return s.v.allFinite() && s.w.allFinite();
}

// Spins that the rolling resistance stops, slows, or (no contact: ΣF_n = 0) leaves alone,
// spins of exactly 0, and −0 components.
KickSphere random_sphere(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), unit(0.0, 1.0);
  auto vec = [&](double scale) { return Vec3(scale * u(rng), scale * u(rng), scale * u(rng)); };
  KickSphere s;
  s.r = 1e-6 + 6e-6 * unit(rng);
  const double m = 2500.0 * 4.19 * s.r * s.r * s.r;
  s.inv_m = 1.0 / m;
  s.inv_i = 1.0 / (0.4 * m * s.r * s.r);
  s.f = vec(1e-9);
  s.cohesion = vec(1e-11);
  const double kind = unit(rng);
  // |ω| after the torque's kick spans the rolling resistance's h·μr R ΣF_n / I (~1e-2 rad/s).
  s.arms = vec(kind < 0.5 ? 1e-17 : 1e-10);
  s.v = vec(1e-3);
  s.fn = kind < 0.2 ? 0.0 : 1e-9 * unit(rng);
  s.w = kind > 0.9 ? Vec3::Zero() : vec(kind < 0.5 ? 1e-3 : 1e2);
  if (kind > 0.95) s.w = Vec3(-0.0, 0.0, -0.0);
  return s;
}

TEST(KickKernel, EveryPathGivesTheSphereBySphereKickBitForBit) {
  std::mt19937_64 rng(57);
  int stopped = 0, slowed = 0, free_spin = 0;
  for (int flags = 0; flags < 8; ++flags) {
    kernels::KickParams p;
    p.h = 2.7e-8;
    p.mu_r = 0.002;
    p.tangential = (flags & 1) != 0;
    p.rolling = (flags & 2) != 0;
    const bool cohesive = (flags & 4) != 0;
    // Ranges that start off a multiple of eight and leave tails of every length.
    for (std::size_t n : {1u, 7u, 8u, 9u, 16u, 23u, 64u}) {
      const std::size_t begin = n % 3;
      const std::size_t total = begin + n;
      std::vector<KickSphere> spheres;
      for (std::size_t k = 0; k < total; ++k) spheres.push_back(random_sphere(rng));
      std::vector<double> want_f(3 * total), want_v(3 * total), want_w(3 * total);
      for (std::size_t k = begin; k < total; ++k) {
        KickSphere s = spheres[k];
        double roll = 0;
        Vec3 torque;
        EXPECT_TRUE(reference_kick(p, cohesive, s, roll, torque));
        for (int c = 0; c < 3; ++c) {
          want_f[3 * k + c] = s.f[c];
          want_v[3 * k + c] = s.v[c];
          want_w[3 * k + c] = s.w[c];
        }
        if (p.rolling && p.tangential && roll != 0.0) {
          if (s.w == Vec3::Zero()) ++stopped;
          else ++slowed;
        }
        if (p.rolling && roll == 0.0 && s.w != Vec3::Zero()) ++free_spin;
      }
      for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable}) {
        constexpr std::size_t kS = kernels::kSumsStride;
        // The records' unused slot holds a marker that must survive.
        std::vector<double> S(kS * total, 0.125), V(3 * total), W(3 * total), C(4 * total), R(total), IM(total),
            II(total);
        for (std::size_t k = 0; k < total; ++k) {
          for (int c = 0; c < 3; ++c) {
            S[kS * k + kernels::kSumFx + c] = spheres[k].f[c];
            S[kS * k + kernels::kSumAx + c] = spheres[k].arms[c];
            V[3 * k + c] = spheres[k].v[c];
            W[3 * k + c] = spheres[k].w[c];
            C[4 * k + c] = spheres[k].cohesion[c];
          }
          S[kS * k + kernels::kSumFn] = spheres[k].fn;
          R[k] = spheres[k].r;
          IM[k] = spheres[k].inv_m;
          II[k] = spheres[k].inv_i;
        }
        std::vector<double> IRad(total), Mass(total);
        for (std::size_t k = 0; k < total; ++k) {
          IRad[k] = 1.0 / spheres[k].r;
          Mass[k] = 1.0 / spheres[k].inv_m;
        }
        // The motion rows on cache lines (as the engine's arrays), so that the streaming
        // stores are taken where asked for; odd sizes ask for them (of those, the sizes
        // with a vector pass, 9 and 23, take them; 1 and 7 are tails only).
        const bool stream = n % 2 == 1;
        BulkVector<double> motion(kernels::kMotionStride * total, -1.0);
        kernels::KickState st{S.data(), V.data(), W.data(), cohesive ? C.data() : nullptr,
                              R.data(), IM.data(), II.data()};
        st.motion = motion.data();
        st.inv_r = IRad.data();
        st.mass = Mass.data();
        st.stream = stream;
        EXPECT_TRUE(kernels::kick(p, st, begin, total, isa));
        const char* path = isa == kernels::Isa::best ? (stream ? "best, streamed" : "best") : "portable";
        for (std::size_t k = begin; k < total; ++k) {
          const double* rec = S.data() + kS * k;
          for (int c = 0; c < 3; ++c) {
            EXPECT_EQ(bits_of(rec[kernels::kSumFx + c]), bits_of(want_f[3 * k + c]))
                << path << " force, sphere " << k << ", flags " << flags;
            EXPECT_EQ(bits_of(rec[kernels::kSumAx + c]), bits_of(spheres[k].arms[c]))
                << path << " arms (read only), sphere " << k << ", flags " << flags;
            EXPECT_EQ(bits_of(V[3 * k + c]), bits_of(want_v[3 * k + c])) << path << " V, sphere " << k << ", flags " << flags;
            EXPECT_EQ(bits_of(W[3 * k + c]), bits_of(want_w[3 * k + c])) << path << " W, sphere " << k << ", flags " << flags;
          }
          EXPECT_EQ(bits_of(rec[kernels::kSumFn]), bits_of(spheres[k].fn)) << path << " ΣF_n (read only), sphere " << k;
          EXPECT_EQ(rec[kS - 1], 0.125) << path << " unused slot, sphere " << k;
          // The motion row from the new v and ω.
          double want_row[kernels::kMotionStride];
          kernels::write_motion_row(want_row, want_v.data() + 3 * k, IRad[k], R[k], want_w.data() + 3 * k, Mass[k]);
          for (std::size_t c = 0; c < kernels::kMotionStride; ++c)
            EXPECT_EQ(bits_of(motion[kernels::kMotionStride * k + c]), bits_of(want_row[c]))
                << path << " motion row, sphere " << k << ", slot " << c << ", flags " << flags;
        }
        for (std::size_t k = 0; k < begin; ++k)  // outside the range: no row
          EXPECT_EQ(motion[kernels::kMotionStride * k], -1.0) << path;
        for (std::size_t k = 0; k < begin; ++k)  // outside the range: untouched
          EXPECT_EQ(V[3 * k], spheres[k].v[0]) << path;
      }
    }
  }
  // The cases the selects must get right all occurred.
  EXPECT_GT(stopped, 20);
  EXPECT_GT(slowed, 20);
  EXPECT_GT(free_spin, 20);
  std::printf("[measured] kick paths compared on this CPU: AVX-512 %s, plain yes\n",
              __builtin_cpu_supports("avx512f") ? "yes" : "no (best = plain)");
}

TEST(KickKernel, ANonFiniteVelocityOrSpinIsReported) {
  // NaN and ±inf, in each component, through the force, the cohesion sum, the velocity and
  // the spin, in the vector body and in the tail.
  kernels::KickParams p;
  p.h = 1e-8;
  p.mu_r = 0.002;
  const double bad_values[3] = {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                                -std::numeric_limits<double>::infinity()};
  const char* where_name[4] = {"force", "cohesion sum", "velocity", "spin"};
  for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable})
    for (std::size_t bad = 0; bad < 11; ++bad)
      for (int where = 0; where < 4; ++where)
        for (int c = 0; c < 3; ++c)
          for (double value : bad_values) {
            const std::size_t n = 11;
            std::vector<double> S(kernels::kSumsStride * n, 0.0), V(3 * n, 0.0), W(3 * n, 0.0), C(4 * n, 0.0),
                R(n, 2e-6), IM(n, 1e10), II(n, 1e20);
            for (std::size_t k = 0; k < n; ++k)
              for (int d = 0; d < 3; ++d) S[kernels::kSumsStride * k + kernels::kSumFx + d] = 1e-9;
            std::vector<double>& target = where == 0 ? S : (where == 1 ? C : (where == 2 ? V : W));
            const std::size_t stride = where == 0 ? kernels::kSumsStride : (where == 1 ? 4 : 3);
            target[stride * bad + c] = value;
            const kernels::KickState st{S.data(), V.data(),  W.data(), C.data(), R.data(), IM.data(), II.data()};
            EXPECT_FALSE(kernels::kick(p, st, 0, n, isa))
                << "sphere " << bad << ", " << where_name[where] << " component " << c << " = " << value;
          }
}

TEST(KickKernel, ASpinExactlyAtTheRollingLimitStops) {
  // |ω| = h·μr R ΣF_n / I to the bit: ω stops (+0), where a strict comparison would leave
  // ω·0 = −0 in a negative component.
  kernels::KickParams p;
  p.h = 2.7e-8;
  p.mu_r = 0.002;
  p.tangential = false;
  for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable}) {
    const std::size_t n = 9;
    std::vector<double> S(kernels::kSumsStride * n, 0.0), V(3 * n, 0.0), W(3 * n, 0.0), R(n, 3e-6), IM(n, 1e12),
        II(n, 2.3e23);
    for (std::size_t k = 0; k < n; ++k) S[kernels::kSumsStride * k + kernels::kSumFn] = 1e-9;
    for (std::size_t k = 0; k < n; ++k) {
      const double dw = p.h * rolling_resistance_torque(p.mu_r, R[k], S[kernels::kSumsStride * k + kernels::kSumFn]) * II[k];
      W[3 * k] = -dw;
      W[3 * k + 2] = -0.0;
    }
    const kernels::KickState st{S.data(), V.data(), W.data(), nullptr, R.data(), IM.data(), II.data()};
    ASSERT_TRUE(kernels::kick(p, st, 0, n, isa));
    for (std::size_t k = 0; k < n; ++k)
      for (int c = 0; c < 3; ++c) EXPECT_EQ(bits_of(W[3 * k + c]), bits_of(0.0)) << "sphere " << k << ", component " << c;
  }
}

TEST(DriftKernel, TheRebuildThresholdIsTheVec3SquaredNormToTheLastBit) {
  // half_skin2 set to |x − x_ref|² as (dx² + dy²) + dz² gives it, and one ulp below: the
  // flag must follow that sum exactly (another association can differ in the last bit).
  std::mt19937_64 rng(67);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int differs = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const std::size_t n = 1 + trial % 17;
    std::vector<double> X(3 * n), V(3 * n, 0.0), XR(3 * n);
    for (std::size_t k = 0; k < 3 * n; ++k) {
      XR[k] = 40e-6 + 10e-6 * u(rng);
      X[k] = XR[k] + 0.2e-6 * u(rng);
    }
    const std::size_t pick = static_cast<std::size_t>(trial) % n;
    const Vec3 d(X[3 * pick] - XR[3 * pick], X[3 * pick + 1] - XR[3 * pick + 1], X[3 * pick + 2] - XR[3 * pick + 2]);
    const double d2 = d.squaredNorm();
    differs += (d.x() * d.x() + (d.y() * d.y() + d.z() * d.z())) != d2 ? 1 : 0;
    double largest_other = 0;
    for (std::size_t k = 0; k < n; ++k)
      if (k != pick) {
        const Vec3 e(X[3 * k] - XR[3 * k], X[3 * k + 1] - XR[3 * k + 1], X[3 * k + 2] - XR[3 * k + 2]);
        largest_other = std::max(largest_other, e.squaredNorm());
      }
    if (largest_other >= std::nextafter(d2, 0.0)) continue;  // the picked sphere must decide it
    kernels::DriftParams p;
    p.dt = 1e-9;  // v = 0: x stays
    p.box[0] = p.box[1] = p.box[2] = 100e-6;
    for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable}) {
      p.half_skin2 = d2;
      std::vector<double> x1(X);
      EXPECT_FALSE(kernels::drift(p, 0, n, x1.data(), V.data(), XR.data(), {}, isa).past_half_skin)
          << "trial " << trial;
      p.half_skin2 = std::nextafter(d2, 0.0);
      std::vector<double> x2(X);
      EXPECT_TRUE(kernels::drift(p, 0, n, x2.data(), V.data(), XR.data(), {}, isa).past_half_skin)
          << "trial " << trial;
    }
  }
  EXPECT_GT(differs, 10);  // cases where another association would have shown
}

// ---------------------------------------------------------------------------------------
// The drift

TEST(DriftKernel, EveryPathMovesTheSpheresAndFlagsRebuildsAndEscapesAsTheVec3Form) {
  // Odd trials also ask for the packed x y z R rows and the started sums records, which must
  // hold the new positions and the radii, and the weights M·g and +0, to the bit, and
  // nothing outside the range.
  std::mt19937_64 rng(61);
  std::uniform_real_distribution<double> unit(0.0, 1.0), u(-1.0, 1.0);
  kernels::DriftParams p;
  p.dt = 4.5e-9;
  p.half_skin2 = 0.25 * 0.5e-6 * 0.5e-6;
  p.box[0] = 80e-6;
  p.box[1] = 70e-6;
  p.box[2] = 100e-6;
  p.gravity[0] = 0.0;
  p.gravity[1] = 1.5;
  p.gravity[2] = -9.81;
  int rebuilds = 0, escapes = 0, quiet = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const std::size_t n = 1 + trial % 29, begin = trial % 5, total = begin + n;
    std::vector<double> X(3 * total), V(3 * total), XR(3 * total), R(total), M(total);
    for (std::size_t k = 0; k < total; ++k) {
      R[k] = 1e-6 + 6e-6 * unit(rng);
      M[k] = 2500.0 * 4.19 * R[k] * R[k] * R[k];
    }
    for (std::size_t k = 0; k < total; ++k)
      for (int c = 0; c < 3; ++c) {
        XR[3 * k + c] = p.box[c] * (0.01 + 0.98 * unit(rng));
        // Displacements well inside, near and past half the skin (0.25 µm).
        X[3 * k + c] = XR[3 * k + c] + 0.2e-6 * u(rng) * (trial % 3 == 0 ? 1.0 : 0.4);
        V[3 * k + c] = 1e-3 * u(rng);
      }
    const std::size_t odd = begin + (trial * 7) % n;  // a sphere placed at an edge or set NaN
    if (trial % 4 == 1) X[3 * odd + trial % 3] = (trial % 8 == 1) ? std::numeric_limits<double>::quiet_NaN()
                                                                   : (trial % 2 ? p.box[trial % 3] : 0.0) + 1e-7 * u(rng);
    // The Vec3 form (the engine's drift loop before it became a kernel).
    bool want_rebuild = false, want_outside = false;
    std::vector<double> want(X);
    for (std::size_t k = begin; k < total; ++k) {
      Vec3 x(X[3 * k], X[3 * k + 1], X[3 * k + 2]);
      x += p.dt * Vec3(V[3 * k], V[3 * k + 1], V[3 * k + 2]);
      for (int c = 0; c < 3; ++c) want[3 * k + c] = x[c];
      want_rebuild = want_rebuild || (x - Vec3(XR[3 * k], XR[3 * k + 1], XR[3 * k + 2])).squaredNorm() > p.half_skin2;
      if (!(x.x() >= 0.0 && x.x() <= p.box[0] && x.y() >= 0.0 && x.y() <= p.box[1] && x.z() >= 0.0 &&
            x.z() <= p.box[2]))
        want_outside = true;
    }
    rebuilds += want_rebuild;
    escapes += want_outside;
    quiet += !want_rebuild && !want_outside;
    for (kernels::Isa isa : {kernels::Isa::best, kernels::Isa::portable}) {
      // Rows and records on cache lines (as the engine's arrays); every other packed trial
      // streams them (taken where the range starts on a line: even `begin`).
      std::vector<double> got(X);
      BulkVector<double> rows(4 * total, -1.0), sums(kernels::kSumsStride * total, -1.0);
      const bool packed = trial % 2 == 1;
      kernels::DriftOutputs also;
      if (packed) also = {R.data(), rows.data(), M.data(), sums.data(), trial % 4 == 3};
      const kernels::DriftCheck c = kernels::drift(p, begin, total, got.data(), V.data(), XR.data(), also, isa);
      const char* path = isa == kernels::Isa::best ? (also.stream ? "best, streamed" : "best") : "portable";
      EXPECT_EQ(c.past_half_skin, want_rebuild) << path << ", trial " << trial;
      EXPECT_EQ(c.outside, want_outside) << path << ", trial " << trial;
      for (std::size_t k = 0; k < 3 * total; ++k)
        EXPECT_EQ(bits_of(got[k]), bits_of(want[k])) << path << ", trial " << trial << ", element " << k;
      for (std::size_t k = 0; k < total; ++k) {
        const bool moved = packed && k >= begin;
        for (int col = 0; col < 4; ++col) {
          const double expect = !moved ? -1.0 : (col < 3 ? want[3 * k + col] : R[k]);
          EXPECT_EQ(bits_of(rows[4 * k + col]), bits_of(expect))
              << path << ", trial " << trial << ", row " << k << " column " << col;
        }
        for (std::size_t col = 0; col < kernels::kSumsStride; ++col) {
          const double expect = !moved ? -1.0 : (col < 3 ? M[k] * p.gravity[col] : 0.0);
          EXPECT_EQ(bits_of(sums[kernels::kSumsStride * k + col]), bits_of(expect))
              << path << ", trial " << trial << ", record " << k << " slot " << col;
        }
      }
    }
  }
  EXPECT_GT(rebuilds, 30);
  EXPECT_GT(escapes, 20);
  EXPECT_GT(quiet, 30);
}

}  // namespace
}  // namespace granpack
