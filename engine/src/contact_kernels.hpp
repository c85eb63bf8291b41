#pragma once
// The hot loops of a step, over structure-of-arrays batches so that the compiler evaluates
// several contacts per instruction (SSE2 everywhere; AVX2 / AVX-512 where the CPU has them,
// chosen at run time). The arithmetic is contact_law.hpp's, lane by lane; with
// floating-point contraction off, every instruction set gives the same bits.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "granpack/contact_law.hpp"

namespace granpack::kernels {

// Contact entries a batch (at most that many lanes). About half of them touch, and the lanes'
// last, partial vector runs the plain epilogue: 128 entries measured 4–6 % faster per step
// than 64, 256 no faster (bench/RESULTS.md).
inline constexpr std::size_t kBatch = 128;

// One lane per touching contact, sphere–sphere or sphere–wall. A wall is a sphere of
// infinite radius and mass: d = gap · n̂_wall, Rj = 0, ωj = 0, M̄ = mi, √R̄ = √Ri.
struct ContactBatch {
  // inputs
  alignas(64) double dx[kBatch], dy[kBatch], dz[kBatch];  // xi − xj (wall: gap · n̂)
  alignas(64) double sum_r[kBatch];                        // Ri + Rj
  alignas(64) double inv_r_min[kBatch];                    // 1 / min(Ri, Rj)
  alignas(64) double sqrt_rbar[kBatch];
  alignas(64) double mbar[kBatch];                         // only read by the restitution model
  alignas(64) double vx[kBatch], vy[kBatch], vz[kBatch];   // vi − vj (half-step)
  alignas(64) double wx[kBatch], wy[kBatch], wz[kBatch];   // Ri ωi + Rj ωj
  // in and out: tangential history
  alignas(64) double hx[kBatch], hy[kBatch], hz[kBatch];
  // outputs
  alignas(64) double fx[kBatch], fy[kBatch], fz[kBatch];   // on i
  alignas(64) double ax[kBatch], ay[kBatch], az[kBatch];   // n̂ × F_t
  alignas(64) double fn[kBatch];                           // |F_n|
  alignas(64) double overlap_ratio[kBatch];                // δn / min(Ri, Rj)
};

// A sphere–sphere entry of the contact list (pairs within Ri + Rj + skin).
struct ContactEntry {
  std::uint32_t i, j;
  Vec3 history;      // Mindlin tangential displacement δt, lives from touch to separation
  double sqrt_rbar;  // √(RiRj/(Ri+Rj)), fixed for the pair: saves a division and a sqrt per step
};

// How far up the caches the software prefetches ask for their lines (bench/RESULTS.md,
// "against N"). The touch test's (partners' rows and records) and the force pass's ahead of
// the kick: level 1 (locality 3, prefetcht0). On 24 Dec's AMD EPYC (Zen 5) the 1e6 bed's
// step was ~1.05× cheaper for it than with level 2 (medians; lower in 8 rounds of 8), the 1e5
// bed's the same within the noise; on 13 Dec's Intel Xeon level 2 had been ~1.2× cheaper at
// 1e5. The cohesion scatter's (~38 partners a sphere): level 2 (prefetcht1); with both at
// level 1 the cohesive 1e5 bed's step was ~1.06× dearer than with both at level 2, with this
// split ~1.03× cheaper.
inline constexpr int kPrefetchLocality = 3;
inline constexpr int kCohesionPrefetchLocality = 2;

// Which path a kernel takes (for tests): `best` is the best the CPU runs. The touch test, the
// lane loads, the kick and the drift have an AVX-512 path and a plain one (`avx2` takes the
// plain one there); the cohesion scatter has all three.
enum class Isa { best, avx2, portable };

// Per sphere what a contact's lanes read of it, one 64-byte row (so a partner is one cache
// line): v x y z, 1/R, R·ω x y z, m. The kick writes the rows as it updates v and ω
// (`write_motion_row` where they are set otherwise).
inline constexpr std::size_t kMotionStride = 8;
enum MotionField : std::size_t { kMotionV = 0, kMotionInvR = 3, kMotionRW = 4, kMotionMass = 7 };
inline void write_motion_row(double* row, const double* v, double inv_r, double r, const double* w, double m) {
  for (int c = 0; c < 3; ++c) {
    row[kMotionV + c] = v[c];
    row[kMotionRW + c] = r * w[c];
  }
  row[kMotionInvR] = inv_r;
  row[kMotionMass] = m;
}

// What the lanes are filled from: the motion rows and the entries.
struct LaneSources {
  const double* motion;
  const ContactEntry* C;
};

// Fills lanes [0, count) of the batch, past the positions and ΣR the touch test wrote, for
// contact entries entry[0, count): 1/min(Ri, Rj) (as max(1/Ri, 1/Rj)), √R̄, M̄ (restitution
// only), vi − vj, and with the tangential law Ri ωi + Rj ωj and the history. Elementwise:
// the same lanes on every path (AVX-512: the two rows of each entry loaded whole and the
// eight lanes' rows transposed; elsewhere gathers).
void load_contact_lanes(const LaneSources& s, const std::uint32_t* entry, std::size_t count, bool tangential,
                        bool restitution, ContactBatch& b, Isa isa = Isa::best);


// What the touch test reads (XR: per sphere x y z R, 32-byte rows), and, where the step
// prefetches (`prefetch`: the memory paths chosen in simulation.cpp), what it asks the caches for
// ahead of the later passes: both spheres' rows and motion rows, the entries 4·32 ahead and,
// with `S` given (the engine always gives it), both spheres' sums records.
struct TouchSources {
  const double* XR;
  const ContactEntry* C;
  std::size_t entries = 0;  // size of C
  bool prefetch = false;
  const double *motion = nullptr, *S = nullptr;
};
// Which of contact entries [k0, k1) touch (|xi − xj|² < (Ri + Rj)², the squares summed as
// (dx² + dy²) + dz²), in entry order: the touching ones' xi − xj and Ri + Rj into lanes
// [0, count) of b and their indices into entry[0, count), the others' into miss[0, misses).
// k1 − k0 ≤ kBatch. Returns count. Elementwise: the same lanes on every path.
std::size_t touch_contacts(const TouchSources& s, std::size_t k0, std::size_t k1, ContactBatch& b,
                           std::uint32_t* entry, std::uint32_t* miss, std::size_t& misses, Isa isa = Isa::best);

// The sums of the sphere whose entries are being added (contact entries come in runs of one
// owner i; an owner may have a run among the far entries and another later): held here
// between batches, written to its record when the owner changes and by `put`. lo: force
// x y z, Σ|F_n|; hi: arms x y z, 0 (a record's two halves).
struct OwnerSums {
  std::size_t owner = 0;
  double lo[4] = {0, 0, 0, 0}, hi[4] = {0, 0, 0, 0};
  void take(const double* S, std::size_t i);
  void put(double* S) const;
};

// Adds lanes [0, count) of an evaluated batch onto both spheres' records of S (entry
// lane_entry[q]: i gets the force, j minus it; both the arms and, with `rolling`, |F_n|),
// in lane order, and with `tangential` writes each lane's history back into its entry.
// Returns the largest overlap ratio of the lanes (0 when none).
// With `held`, a lane whose partner j lies below held->below leaves j's record alone: what it
// would add there (a whole record's worth, as the scatter computes it) goes to the next
// record of held->add, and j to held->partner, so that the pass owning j can add it later
// in the same order (`add_held`). held->add must have room for every such lane.
struct HeldPartnerTerms {
  std::size_t below = 0;
  double* add = nullptr;           // kSumsStride doubles a term
  std::uint32_t* partner = nullptr;
  std::size_t count = 0;
};
double scatter_contact_lanes(const ContactBatch& b, const std::uint32_t* lane_entry, std::size_t count,
                             ContactEntry* C, double* S, OwnerSums& owner, bool rolling, bool tangential,
                             HeldPartnerTerms* held = nullptr);
// Adds held terms [0, held.count) to their partners' records of S, in order (the partner's
// record + term: the scatter's own addition, to the bit).
void add_held(const HeldPartnerTerms& held, double* S);

struct ContactLawParams {
  ContactConstants cc;
  double history_dt = 0;    // dt, or 0 when the history is not advanced (the first force pass)
  bool tangential = true;   // false: normal force only (μ = 0 shortcut)
};

// Evaluates lanes [0, count) of the batch: Hertz normal force with its damping, then (when
// tangential) the history rotated into the tangent plane, advanced and turned into the
// Mindlin force.
void evaluate_contacts(const ContactLawParams& law, ContactBatch& b, std::size_t count);

// The LJ cohesion of eq. 10: F(r)/r · (xi − xj) for pairs with Ri + Rj < r < rc,
// rc = cutoff_factor (Ri + Rj). Spheres are packed as x y z R, 4 doubles a sphere (one
// 32-byte load a partner), and sums as x y z 0.
struct CohesionParams {
  double epsilon = 0;
  double cutoff_factor = 3;  // rc = cutoff_factor (Ri + Rj)
  bool force_shifted = false;
  // Not the law: whether the AVX-512 scatter asks for the rows and sums of the partners
  // 32 list entries ahead (worth it only once they outgrow the caches).
  bool prefetch = false;
};

// The LJ force on sphere i from each of partner[0, count): F(r)/r · (xi − xj) into
// (gx, gy, gz)[q]. Symmetric in the pair: the term on j from i is its negative, bit for bit.
void cohesion_terms(const CohesionParams& law, const double* xr, std::uint32_t i, const std::uint32_t* partner,
                    std::uint32_t count, double* gx, double* gy, double* gz);

// Per sphere, the sums a step adds its forces into: one 64-byte record, so that a partner's
// sums are one cache line (force x y z, Σ|F_n|, the summed arms n̂×F_t x y z, unused).
inline constexpr std::size_t kSumsStride = 8;
enum SumsField : std::size_t { kSumFx = 0, kSumFn = 3, kSumAx = 4 };
// A record as each step starts it: the weight m·g, then zeros.
inline void start_sums_record(double* rec, double m, const double* gravity) {
  for (int c = 0; c < 3; ++c) rec[kSumFx + c] = m * gravity[c];
  for (std::size_t c = 3; c < kSumsStride; ++c) rec[c] = 0.0;
}

// The kick of spheres [begin, end) once their sums are in (leapfrog, over h): per sphere the
// record of S (kSumsStride doubles; when `cohesion`, x y z 0 rows, is given its sum is added
// into the record's force, which then holds the total). The torque is −R·arms. Then
// v += h/m·F, ω += h/I·torque, and the rolling resistance μr R ΣF_n takes up to
// h·μr R ΣF_n / I off |ω| without reversing it. Elementwise, so the same bits on every
// instruction set. Returns false on a non-finite velocity or spin.
struct KickParams {
  double h = 0;
  double mu_r = 0;
  bool tangential = true;  // false: the torque does not turn ω (μ = 0 shortcut)
  bool rolling = true;     // false: Σ|F_n| is not read and nothing is taken off ω (μr = 0)
};
struct KickState {
  double *S, *V, *W;
  const double *cohesion, *R, *inv_m, *inv_i;
  // When given, each sphere's motion row is written from the new v and ω (with 1/R, m).
  double* motion = nullptr;
  const double *inv_r = nullptr, *mass = nullptr;
  // Write the motion rows past the caches (non-temporal): for states larger than them,
  // where a plain store first reads each line it overwrites.
  bool stream = false;
};

bool kick(const KickParams& p, const KickState& s, std::size_t begin, std::size_t end, Isa isa = Isa::best);

// The drift of spheres [begin, end): x += dt·v (3 doubles a sphere), and whether any moved
// more than half the skin from X_ref (|x − x_ref|² > half_skin2: the lists need a rebuild)
// or left the box [0, box[c]] (or has a non-finite position). Besides, when given (`also`):
// each sphere's new x y z and its radius from R as a row of XR (4 doubles), and its sums
// record in S started for the next forces at its weight M·gravity and zeros (the same
// products as a separate pass; one pass over the spheres fewer).
struct DriftParams {
  double dt = 0;
  double half_skin2 = 0;
  double box[3] = {0, 0, 0};
  double gravity[3] = {0, 0, 0};  // only with `also.S`
};
struct DriftOutputs {
  const double* R = nullptr;
  double* XR = nullptr;
  const double* M = nullptr;
  double* S = nullptr;
  bool stream = false;  // XR written past the caches, as KickState::stream; S never (drift_avx512)
};
struct DriftCheck {
  bool past_half_skin = false;
  bool outside = false;
};
DriftCheck drift(const DriftParams& p, std::size_t begin, std::size_t end, double* X, const double* V,
                 const double* X_ref, const DriftOutputs& also = {}, Isa isa = Isa::best);

// Whether a position x y z lies in the box [0, box[c]]; NaN fails.
inline bool inside_box(const double* x, const double* box) {
  return (x[0] >= 0.0) & (x[0] <= box[0]) & (x[1] >= 0.0) & (x[1] <= box[1]) & (x[2] >= 0.0) & (x[2] <= box[2]);
}

// Of an owner outside a share of the spheres [lo, hi), the partners in it: partner[begin, end).
struct OwnerRun {
  std::uint32_t owner, begin, end;
};
// The runs of the owners outside [lo, hi) that name partners inside it, by owner (each
// owner's partners must be in index order, as an engine-built list's are). Read once a list
// is built: a share that looked for them at every step would read every owner's list.
void runs_into_share(const std::uint32_t* start, const std::uint32_t* partner, std::size_t n, std::size_t lo,
                     std::size_t hi, std::vector<OwnerRun>& runs);

// The LJ sums of spheres [0, n) over a half list by owner (owner i's partners are
// partner[start[i] .. start[i+1])): each pair's term is computed once, added to its owner's
// sum and subtracted from its partner's. Owners run in order; a partner's sum takes its
// terms in owner order, and an owner its own in eight lanes (the k-th partner into lane
// k mod 8, lanes totalled pairwise, ((0+4)+(2+6))+((1+5)+(3+7)), added to what its slot
// holds): one fixed order, so the same bits with or without AVX-512 or AVX2. An owner's
// partners must be distinct (a half list's are). sum4 starts at zero.
void scatter_cohesion(const CohesionParams& law, const double* xr, const std::uint32_t* start,
                      const std::uint32_t* partner, std::size_t n, double* sum4, Isa isa = Isa::best);

// One thread's share of that scatter: the same, but only the sums of spheres [lo, hi) are
// written (zeroed beforehand by the caller), with the bits the whole scatter gives them.
// Owners in the share take all their terms; owners outside it, only those on partners
// inside it (`runs`, from runs_into_share), so a pair that crosses is evaluated by both
// shares.
void scatter_cohesion_share(const CohesionParams& law, const double* xr, const std::uint32_t* start,
                            const std::uint32_t* partner, std::size_t n, std::size_t lo, std::size_t hi,
                            const OwnerRun* runs, std::size_t run_count, double* sum4, Isa isa = Isa::best);

}  // namespace granpack::kernels
