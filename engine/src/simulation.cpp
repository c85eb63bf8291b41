#include "granpack/simulation.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <omp.h>

#include "granpack/configuration_file.hpp"
#include "granpack/contact_law.hpp"
#include "granpack/cores.hpp"
#include "granpack/display_text.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/memory_paths.hpp"
#include "granpack/neighbor_list.hpp"
#include "granpack/units.hpp"
#include "contact_kernels.hpp"

namespace granpack {

namespace {

constexpr double kPi = 3.14159265358979323846;
// A run stops with an error when an overlap exceeds this fraction of the smaller radius:
// Hertz theory is meaningless there and it only happens when dt is far too large. Whatever a
// run writes out, a configuration file may hold.
constexpr double kMaxOverlapRatio = 0.10;
static_assert(kMaxOverlapRatio == kConfigurationOverlapTolerance, "a run's own beds must read back");

using kernels::ContactEntry;

struct WallEntry {
  std::uint32_t i;
  std::uint32_t wall;  // 0: x=0, 1: x=lx, 2: y=0, 3: y=ly, 4: z=0, 5: z=lz
  Vec3 history;
};

double sphere_mass(double density, double r) { return density * (4.0 / 3.0) * kPi * r * r * r; }

}  // namespace

StabilityLimits stability_limits(const Scene& scene, const Packing& initial) {
  StabilityLimits lim;
  const Material& mat = scene.material;
  const double E = mat.youngs_modulus / (1.0 - mat.poisson_ratio * mat.poisson_ratio);
  double r_min = std::numeric_limits<double>::infinity();
  for (double r : initial.radius) r_min = std::min(r_min, r);
  if (!std::isfinite(r_min)) r_min = scene.size_distribution.r_min;
  double v0 = 0;
  for (const Vec3& v : initial.velocity) v0 = std::max(v0, v.norm());
  const double m = sphere_mass(mat.density, r_min);

  lim.damping_limit = std::numeric_limits<double>::infinity();
  double hertz_limit = std::numeric_limits<double>::infinity();
  const auto hertz_k = [E](double rbar) { return (2.0 / 3.0) * E * std::sqrt(rbar); };  // F = k δ^{3/2}
  // The Hertz and damping limits of a contact (M̄, R̄) at overlap δ. Leapfrog is stable for
  // ω dt < 2, with ω² = (dF/dδ)/M̄ at the deepest overlap.
  const auto limit_at_depth = [&](double mbar, double rbar, double delta) {
    const double k = hertz_k(rbar);
    const double omega = std::sqrt(1.5 * k * std::sqrt(delta) / mbar);
    hertz_limit = std::min(hertz_limit, 2.0 / omega);
    double damping = 0;
    if (mat.damping_model == Material::Damping::Restitution) {
      damping = restitution_damping_factor(mat.restitution) * std::sqrt(E * std::sqrt(rbar) * std::sqrt(delta) * mbar);
    } else {
      damping = mat.damping_time * E * std::sqrt(rbar) * std::sqrt(delta);
    }
    if (damping > 0) lim.damping_limit = std::min(lim.damping_limit, 2.0 * mbar / damping);
  };
  // Overlaps the initial packing already holds (a file may, up to 10 % of the smaller radius):
  // each is a contact at that depth, and its elastic energy (2/5) k δ^{5/2} is released as
  // speed, up to √(4 k δ^{5/2} / (5 M̄)) between the two, which the fall then adds to.
  double release2 = 0;
  const auto initial_overlap = [&](double mbar, double rbar, double delta) {
    limit_at_depth(mbar, rbar, delta);
    const double k = hertz_k(rbar);
    release2 = std::max(release2, 0.8 * k * std::pow(delta, 2.5) / mbar);
  };
  for_each_overlapping_pair(initial, scene.box, [&](std::size_t i, std::size_t j, double dist) {
    const double ri = initial.radius[i], rj = initial.radius[j];
    const double mi = sphere_mass(mat.density, ri), mj = sphere_mass(mat.density, rj);
    initial_overlap(mi * mj / (mi + mj), ri * rj / (ri + rj), ri + rj - dist);
  });
  for (std::size_t i = 0; i < initial.size(); ++i) {
    const Vec3& x = initial.position[i];
    const double r = initial.radius[i];
    const double gap = std::min({x.x(), scene.box.lx - x.x(), x.y(), scene.box.ly - x.y(), x.z(), scene.box.lz - x.z()});
    if (gap < r) initial_overlap(sphere_mass(mat.density, r), r, r - gap);
  }

  // Free fall across the box along gravity on top of the fastest initial speed and what the
  // initial overlaps release (gravity's work over the longest path in the box, Σ|g_i| L_i:
  // |g| lz for a box's height); two such spheres can meet head-on, so a pair's relative speed
  // is twice that.
  const Vec3& g = scene.gravity;
  const double fall_work = std::abs(g.x()) * scene.box.lx + std::abs(g.y()) * scene.box.ly + std::abs(g.z()) * scene.box.lz;
  const double v_fall = std::sqrt(v0 * v0 + release2 + 2.0 * fall_work);

  struct Case {
    double mbar, rbar, v;
  };
  // The stiffest contacts are those of the smallest spheres (M̄/k ∝ R^{5/2}): a pair of
  // them, and one against a wall.
  Case pair{m / 2.0, r_min / 2.0, 2.0 * v_fall};
  Case wall{m, r_min, v_fall};
  const bool cohesive = scene.cohesion.epsilon > 0.0;
  if (cohesive) pair.v = std::sqrt(pair.v * pair.v + 2.0 * scene.cohesion.epsilon / pair.mbar);
  lim.max_impact_speed = pair.v;

  lim.hertz_collision_time = std::numeric_limits<double>::infinity();
  for (const Case& c : {pair, wall}) {
    const double k = hertz_k(c.rbar);
    const double v = std::max(c.v, 1e-12);
    const double delta_max = std::pow(5.0 * c.mbar * v * v / (4.0 * k), 0.4);
    lim.impact_overlap_ratio = std::max(lim.impact_overlap_ratio, delta_max / r_min);
    const double tc = 3.218 * std::pow(c.mbar / k, 0.4) * std::pow(v, -0.2);
    lim.hertz_collision_time = std::min(lim.hertz_collision_time, tc);
    limit_at_depth(c.mbar, c.rbar, delta_max);
  }
  lim.lj_limit = std::numeric_limits<double>::infinity();
  if (cohesive) {
    // The LJ well is stiffest at its minimum (contact): −dF/dr = 72 ε / (Ri+Rj)².
    const double k_lj = 72.0 * scene.cohesion.epsilon / (4.0 * r_min * r_min);
    lim.lj_limit = 2.0 / std::sqrt(k_lj / pair.mbar);
  }
  lim.dt_max = hertz_limit;
  lim.limiting = "hertz";
  if (lim.damping_limit < lim.dt_max) {
    lim.dt_max = lim.damping_limit;
    lim.limiting = "damping";
  }
  if (lim.lj_limit < lim.dt_max) {
    lim.dt_max = lim.lj_limit;
    lim.limiting = "lj";
  }
  lim.dt_chosen = scene.dt.automatic ? scene.dt.safety_factor * lim.dt_max : scene.dt.value;
  // Keep the Hertz limit itself for messages (collision time is the diagnostic of eq. 9).
  return lim;
}

namespace {

// Refuses a requested dt above any stability limit of `subject`, naming each and the factor.
void check_requested_dt(const Scene& scene, const StabilityLimits& lim, double hertz_limit,
                        const std::string& subject = "this scene", const std::string& auto_for = "") {
  // Gravity or initial speeds near a double's range make the fastest impact infinite and the
  // limits zero: there is no step to take.
  // (A dt given by hand is measured against these limits too, so they are what is tested.)
  if (!(lim.dt_max > 0) || !std::isfinite(lim.dt_max) || !(lim.dt_chosen > 0) || !std::isfinite(lim.dt_chosen))
    throw InputError("dt", "this scene gives no usable time step (its stability limit is " + format_rounded(lim.dt_max) +
                               " s): its fastest impact, from gravity over the box's height and the initial "
                               "speeds" +
                               (scene.cohesion.epsilon > 0
                                    ? ", and the cohesion's pull into contact (2ε/M̄, ε = " +
                                          format_rounded(scene.cohesion.epsilon) + " J)"
                                    : std::string()) +
                               ", is " + format_rounded(lim.max_impact_speed) + " m/s");
  if (scene.dt.automatic || scene.dt.allow_unstable) return;
  const double dt = scene.dt.value;
  std::string violated;
  auto check = [&](const char* name, double limit) {
    if (std::isfinite(limit) && dt > limit) {
      if (!violated.empty()) violated += "; ";
      violated += std::string(name) + " " + format_rounded(limit) + " s (dt is " + format_rounded(dt / limit) + "x over)";
    }
  };
  check("Hertz contact stability limit 2/omega", hertz_limit);
  check("viscous damping limit 2*Mbar/c", lim.damping_limit);
  check("LJ well stability limit", lim.lj_limit);
  if (!violated.empty()) {
    throw InputError("dt", "requested dt " + format_rounded(dt) + " s exceeds the stability limits of " + subject + ": " +
                               violated + ". \"dt\": \"auto\" would use " +
                               format_rounded(scene.dt.safety_factor * lim.dt_max) + " s" + auto_for + " (safety factor " +
                               format_rounded(scene.dt.safety_factor) + "); set \"allow_unstable\": true to run it anyway");
  }
}

double hertz_stability_limit(const Scene& scene, const Packing& initial) {
  // Recomputed without damping or LJ so that messages can name the Hertz limit alone.
  Scene s = scene;
  s.material.damping_time = 0;
  s.material.damping_model = Material::Damping::Viscoelastic;
  s.cohesion.epsilon = 0;
  return stability_limits(s, initial).dt_max;
}

}  // namespace

namespace {
// One sphere at rest at the box's centre, clear of the walls (an overlap with one would count
// as a contact): the stiffest case a placement whose smallest sphere has `radius` holds.
Packing one_sphere(const Scene& scene, double radius) {
  Packing probe;
  probe.radius = {radius};
  probe.position = {Vec3(scene.box.lx, scene.box.ly, scene.box.lz) / 2.0};
  return probe;
}
}  // namespace

StabilityLimits stability_limits_before_placement(const Scene& scene, double smallest_radius) {
  return stability_limits(scene, one_sphere(scene, smallest_radius));
}

StabilityLimits check_time_step_before_placement(const Scene& scene) {
  const Packing probe = one_sphere(scene, scene.size_distribution.r_min);
  const StabilityLimits lim = stability_limits(scene, probe);
  check_requested_dt(scene, lim, hertz_stability_limit(scene, probe),
                     "the smallest sphere the size distribution allows (r_min = " +
                         format_rounded(scene.size_distribution.r_min) + " m), which a realization may place",
                     " for such a sphere");
  return lim;
}

StabilityLimits check_time_step(const Scene& scene, const Packing& initial) {
  const StabilityLimits lim = stability_limits(scene, initial);
  check_requested_dt(scene, lim, hertz_stability_limit(scene, initial));
  return lim;
}

class SimulationImpl {
 public:
  Scene scene;
  ContactConstants cc;
  StabilityLimits lim;
  double dt = 0;
  bool tangential = false, rolling = false, cohesive = false;
  double cutoff_factor = 1.0;

  Vec3List x, v, w;  // v, w: half-step values v_{n+1/2}
  BulkVector<double> r, m, inv_m, inv_i, inv_r;
  // Per sphere the step's sums, one record each (kernels::kSumsStride): force, Σ|F_n| (for
  // the rolling resistance) and the arms Σ n̂×F_t, at t_n once the kick has run (the force
  // then includes the cohesion; the torque is −R·arms).
  BulkVector<double> sums;
  bool sums_started = false;  // the drift has started this step's records
  // Per sphere the row a contact's lanes read (kernels::kMotionStride: v, 1/R, R·ω, m), kept
  // by the kick.
  BulkVector<double> motion;
  BulkVector<std::uint32_t> id;
  Vec3List x_ref;
  BulkVector<ContactEntry> contacts;
  HalfList cohesion;
  BulkVector<WallEntry> walls;
  CellGrid grid;
  HalfList scratch;

  std::int64_t steps = 0;
  std::int64_t rebuilds = 0;
  double max_overlap = 0;
  std::size_t touching = 0, wall_touching = 0;

  SimulationImpl() = default;

  SimulationImpl(const Scene& s, const Packing& p) : scene(s) {
    const std::size_t n = p.size();
    if (n == 0) throw InputError("n", "a scene needs at least one sphere");
    lim = stability_limits(s, p);
    check_time_step(s, p);
    dt = lim.dt_chosen;
    setup_constants();
    x = p.position;
    r.assign(p.radius.begin(), p.radius.end());
    v = p.velocity.empty() ? Vec3List(n, Vec3::Zero()) : p.velocity;
    w = p.spin.empty() ? Vec3List(n, Vec3::Zero()) : p.spin;
    id.resize(n);
    for (std::size_t i = 0; i < n; ++i) id[i] = static_cast<std::uint32_t>(i);
    setup_masses();
    sums.assign(kernels::kSumsStride * n, 0.0);
    rebuild();
    // Proper leapfrog start: a half kick takes v_0 to v_{1/2}.
    compute_forces_and_kick(false, 0.5 * dt);
    check_forces();
  }

  void setup_constants() {
    const Material& mat = scene.material;
    cc = make_contact_constants(mat.youngs_modulus, mat.poisson_ratio, mat.damping_time, mat.friction,
                                mat.rolling_friction);
    if (mat.damping_model == Material::Damping::Restitution) {
      cc.constant_restitution = true;
      cc.restitution_factor = restitution_damping_factor(mat.restitution);
    }
    // −0 components become +0, so that a scene whose gravity was written with −0 gives the
    // bits of one written with 0 (a sphere's sums start at its weight).
    scene.gravity += Vec3::Zero();
    const bool full = !scene.skip_unused_terms;
    tangential = full || mat.friction > 0;  // μ = 0: no history, no torque, no spin
    rolling = full || mat.rolling_friction > 0;
    cohesive = full || scene.cohesion.epsilon > 0;  // ε = 0: no cohesion list at all
    cutoff_factor = scene.cohesion.cutoff_factor;
  }

  void setup_masses() {
    const std::size_t n = r.size();
    m.resize(n);
    inv_m.resize(n);
    inv_i.resize(n);
    inv_r.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      m[i] = sphere_mass(scene.material.density, r[i]);
      inv_m[i] = 1.0 / m[i];
      inv_i[i] = 1.0 / (0.4 * m[i] * r[i] * r[i]);
      inv_r[i] = 1.0 / r[i];
    }
  }

  static std::uint64_t pair_key(std::uint32_t a, std::uint32_t b) {
    if (a > b) std::swap(a, b);
    return (static_cast<std::uint64_t>(a) << 32) | b;
  }

  static std::uint64_t wall_key(std::uint32_t sphere, std::uint32_t wall) {
    return (static_cast<std::uint64_t>(sphere) << 3) | wall;  // walls 0–5
  }

  // A history h of entry e (i's displacement relative to j) as seen from the pair's lower id,
  // and back: the map is its own inverse. Negation is exact, so an entry that keeps its
  // orientation gets its history back bit for bit.
  Vec3 seen_from_lower_id(const ContactEntry& e, const Vec3& h) const { return id[e.i] < id[e.j] ? h : Vec3(-h); }

  template <class Array>
  static void permute(Array& a, const std::vector<std::uint32_t>& order) {
    Array out(a.size());
    for (std::size_t k = 0; k < order.size(); ++k) out[k] = a[order[k]];
    a.swap(out);
  }
  static void permute_records(BulkVector<double>& a, std::size_t stride, const std::vector<std::uint32_t>& order) {
    BulkVector<double> out(a.size());
    for (std::size_t k = 0; k < order.size(); ++k)
      std::copy_n(a.begin() + static_cast<std::ptrdiff_t>(stride * order[k]), stride,
                  out.begin() + static_cast<std::ptrdiff_t>(stride * k));
    a.swap(out);
  }

  void rebuild() {
    // Histories survive the rebuild keyed by the spheres' permanent ids, each as seen from
    // the pair's lower id: an entry's history is i's displacement relative to j, and an
    // entry is owned by its pair's higher index (own_by_higher_index), which the renumbering
    // below can give to the other sphere of any pair (the entry then turns around, and its
    // history with it).
    // Wall contacts in a map of their own: no key of theirs can then be a pair's.
    std::unordered_map<std::uint64_t, Vec3> kept, kept_walls;
    if (tangential) {
      for (const ContactEntry& e : contacts)
        if (e.history.squaredNorm() > 0) kept.emplace(pair_key(id[e.i], id[e.j]), seen_from_lower_id(e, e.history));
      for (const WallEntry& e : walls)
        if (e.history.squaredNorm() > 0) kept_walls.emplace(wall_key(id[e.i], e.wall), e.history);
    }
    // Order the spheres by cell so that neighbours sit close in memory.
    const double r_min = *std::min_element(r.begin(), r.end());
    const auto order = cell_order(x, scene.box, 2.0 * r_min + scene.skin);
    permute(x, order);
    permute(v, order);
    permute(w, order);
    permute_records(sums, kernels::kSumsStride, order);
    permute(r, order);
    permute(m, order);
    permute(inv_m, order);
    permute(inv_i, order);
    permute(inv_r, order);
    permute(id, order);

    const double skin = scene.skin;
    contacts.clear();
    const std::uint32_t n = static_cast<std::uint32_t>(x.size());
    if (cohesive) {
      build_half_list(x, r, scene.box, cutoff_factor, skin, grid, cohesion, thread_count());
      // The list grows by doubling; at ~38 pairs per sphere the slack would be ~150 bytes a sphere.
      if (cohesion.partner.capacity() > cohesion.size() + cohesion.size() / 4) cohesion.partner.shrink_to_fit();
      // The contact list is the short end of the cohesion list.
      for (std::uint32_t i = 0; i < n; ++i)
        for (std::uint32_t k = cohesion.start[i]; k < cohesion.start[i + 1]; ++k) {
          const std::uint32_t j = cohesion.partner[k];
          const double cut = r[i] + r[j] + skin;
          if ((x[i] - x[j]).squaredNorm() < cut * cut) contacts.push_back({i, j, Vec3::Zero(), 0.0});
        }
    } else {
      build_half_list(x, r, scene.box, 1.0, skin, grid, scratch, thread_count());
      contacts.reserve(scratch.size());
      for (std::uint32_t i = 0; i < n; ++i)
        for (std::uint32_t k = scratch.start[i]; k < scratch.start[i + 1]; ++k)
          contacts.push_back({i, scratch.partner[k], Vec3::Zero(), 0.0});
    }
    own_by_higher_index();
    far_entries = put_far_entries_first();
    walls.clear();
    const double len[3] = {scene.box.lx, scene.box.ly, scene.box.lz};
    for (std::uint32_t i = 0; i < x.size(); ++i) {
      const double reach = r[i] + skin;
      for (int d = 0; d < 3; ++d) {
        if (x[i][d] < reach) walls.push_back({i, static_cast<std::uint32_t>(2 * d), Vec3::Zero()});
        if (len[d] - x[i][d] < reach) walls.push_back({i, static_cast<std::uint32_t>(2 * d + 1), Vec3::Zero()});
      }
    }
    for (ContactEntry& e : contacts) e.sqrt_rbar = std::sqrt(r[e.i] * r[e.j] / (r[e.i] + r[e.j]));
    if (!kept.empty())
      for (ContactEntry& e : contacts) {
        const auto it = kept.find(pair_key(id[e.i], id[e.j]));
        if (it != kept.end()) e.history = seen_from_lower_id(e, it->second);
      }
    if (!kept_walls.empty())
      for (WallEntry& e : walls) {
        const auto it = kept_walls.find(wall_key(id[e.i], e.wall));
        if (it != kept_walls.end()) e.history = it->second;
      }
    x_ref = x;
    ++rebuilds;
    cohesion_shared = false;
    choose_memory_paths();
    pack_positions();
    pack_motion();
  }

  // The one-thread force pass kicks (and, when another step follows, drifts) each block of
  // spheres as soon as no entry left touches it, while its sums, motion rows and packed rows
  // are still in the caches, instead of in passes of their own over the whole state. Owners
  // run in order, so once the entries of owners below o are done, a sphere p is complete if
  // every entry naming it has an owner below o: entries whose two spheres lie fewer than
  // kKickLag apart in index are done for every p ≤ o − kKickLag. The rest (far apart across
  // the cell order's seams: ~3 % of a 1e6-sphere bed's) go first in the list. Below kKickLag
  // spheres no entry is far, and the list keeps the order own_by_higher_index gives it.
  static constexpr std::int64_t kKickLag = 8192;  // spheres
  static constexpr std::int64_t kKickBlock = 512;  // spheres, a multiple of 8 (the kernels' lines)
  std::size_t far_entries = 0;
  // Every contact entry owned by its pair's higher index (i > j), the entries by owner, an
  // owner's partners in index order. A partner then lies below its owner: its rows were read
  // a little earlier in the pass (as an owner's or another partner's) and are still in the
  // caches, and each sphere's rows are first read as an owner's, in index order, which the
  // hardware prefetcher follows. Owned by the larger sphere (the half list's order), a sphere
  // was first read as the partner of whichever larger neighbour came first: the 1e5 and 1e6
  // beds' steps were 1.03–1.09× dearer (bench/RESULTS.md). At a rebuild the histories are
  // still zero here; a restore turns the entries (and histories) around before.
  void own_by_higher_index() {
    const std::size_t n = x.size();
    std::vector<std::uint32_t> end(n + 1, 0);
    for (ContactEntry& e : contacts) {
      if (e.i < e.j) std::swap(e.i, e.j);
      ++end[e.i + 1];
    }
    for (std::size_t i = 0; i < n; ++i) end[i + 1] += end[i];
    BulkVector<ContactEntry> owned(contacts.size());
    for (const ContactEntry& e : contacts) owned[end[e.i]++] = e;  // end[i]: the end of owner i's run
    auto run = owned.begin();
    for (std::size_t i = 0; i < n; ++i) {
      const auto run_end = owned.begin() + end[i];
      std::sort(run, run_end, [](const ContactEntry& a, const ContactEntry& b) { return a.j < b.j; });
      run = run_end;
    }
    contacts.swap(owned);
  }
  // Checkpoints of the same format written before entries were owned by the higher index
  // (8683d4a) list each pair by its larger sphere. The two-thread split needs every entry's
  // partner below its owner (compute_forces_split), so such entries are turned around, their
  // history with them (i's displacement relative to j: negated, exactly), and the list is
  // sorted as a rebuild sorts it. A checkpoint this engine wrote is left as it is.
  void own_restored_by_higher_index() {
    bool turned = false;
    for (ContactEntry& e : contacts)
      if (e.i < e.j) {
        std::swap(e.i, e.j);
        e.history = -e.history;
        turned = true;
      }
    if (turned) own_by_higher_index();
  }
  static bool far_apart(const ContactEntry& e) {
    const std::int64_t d = static_cast<std::int64_t>(e.i) - static_cast<std::int64_t>(e.j);
    return d >= kKickLag || d <= -kKickLag;
  }
  std::size_t put_far_entries_first() {
    if (static_cast<std::int64_t>(x.size()) <= kKickLag) return 0;
    const auto near = std::stable_partition(contacts.begin(), contacts.end(), far_apart);
    return static_cast<std::size_t>(near - contacts.begin());
  }
  bool drifted_ahead = false;     // the last step drifted this step's positions
  kernels::DriftCheck ahead;      // what that drift found

  BulkVector<double> cohesion_sum;  // per sphere, the LJ force summed over its pairs: x y z 0
  BulkVector<double> packed_xr;     // per sphere x y z R (the drift writes it): touch test, cohesion

  int thread_count() const { return std::max(1, scene.threads); }

  // Distance from a sphere's centre to the wall of a wall entry.
  // Selects, no branch: a sphere's entries name walls in no predictable order.
  double wall_gap(const WallEntry& e) const {
    const std::uint32_t axis = e.wall / 2;
    const double far_side[3] = {scene.box.lx, scene.box.ly, scene.box.lz};
    const double xa = x[e.i][axis];
    return (e.wall & 1u) != 0 ? far_side[axis] - xa : xa;
  }

  kernels::ContactLawParams contact_law_params(bool advance) const {
    kernels::ContactLawParams law;
    law.cc = cc;
    law.history_dt = advance ? dt : 0.0;
    law.tangential = tangential;
    return law;
  }

  // Entry k takes the next lane, which is kept only if it touches; an entry that does not
  // touch goes on the miss list instead: it has no force and loses its tangential spring
  // (the pair separated).
  struct Lanes {
    std::uint32_t entry[kernels::kBatch];
    std::uint32_t miss[kernels::kBatch];
    std::size_t count = 0, misses = 0;
  };
  static void admit(bool touch, std::uint32_t k, Lanes& lanes) {
    lanes.entry[lanes.count] = k;
    lanes.miss[lanes.misses] = k;
    lanes.count += touch ? 1 : 0;
    lanes.misses += touch ? 0 : 1;
  }
  template <class Entry>
  void forget_misses(const Lanes& lanes, Entry* entries) const {
    if (tangential)
      for (std::size_t q = 0; q < lanes.misses; ++q) entries[lanes.miss[q]].history.setZero();
  }

  // Lane q's advanced tangential history back into its entry.
  static void keep_history(const kernels::ContactBatch& b, std::size_t q, Vec3& history) {
    double* h = history.data();
    h[0] = b.hx[q];
    h[1] = b.hy[q];
    h[2] = b.hz[q];
  }

  // How a step meets memory: first a guess from the bytes of the arrays it passes over (set
  // where the lists are (re)built: the sizes change only there), then, where the state is
  // between a quarter of the cache and four times it, a trial of its steps (MemoryPathTrial).
  // Streaming stores, guessed where those outgrow the last-level cache: the rows that the
  // drift and the kick write whole (packed rows, motion rows) go past the caches, and a store
  // no longer first reads the line it overwrites. Where the state fits, the next pass finds
  // those lines in the cache and streaming them out costs. The started sums records never
  // stream: the kick has just read them, and streaming lines out of the cache that holds
  // them made the 1e6 step ~6 % dearer.
  // Measured (bench/RESULTS.md), with the records streamed as well: on an Intel machine 8 %
  // off the step at 1e6 spheres, 1.2× dearer at 1e5 and 2× on 5000 spheres; on an AMD one
  // with a 32 MiB L3 10 % off at 1e6, ~5 % at 2.9e5, nothing either way at 1e5 (~45 MB
  // counted). Without the records, on the AMD one: ~2 % off at 1e5 and 81 000 spheres
  // (~35 MB), hence the guess at the cache's size instead of four times it.
  // Software prefetch (partners' and owners' rows ahead of the touch test, the kick's arrays
  // ahead of the kick; the cohesion scatter's partners), guessed where they outgrow a quarter
  // of it. Measured on the AMD machine: 5–8 % dearer at 1000 and 9000 spheres (~0.5 and ~4 MB
  // counted), ~1.3× cheaper at 25 000 (~11 MB, where the step without it cost as much as at
  // 1e5), ~1.3× at 1e5 and 1e6; on another, 1.10× dearer at 25 000, 1.07× dearer or 1.08×
  // cheaper at 49 000 from one set to the next, and (with the streaming stores) 1.17× cheaper
  // at 1e5. Nothing is tried below a quarter of the cache (neither path gained there
  // on any machine measured) nor from four times it up (both gained on all of them).
  // (Prefetch distances: contact_kernels.cpp.)
  void choose_memory_paths() {
    const std::size_t bytes = state_bytes(), cache = scene.cache_bytes > 0 ? scene.cache_bytes : last_level_cache();
    const bool automatic = scene.streaming_stores == Scene::StreamingStores::automatic;
    guessed_paths.stream = automatic ? bytes > cache : scene.streaming_stores == Scene::StreamingStores::always;
    guessed_paths.prefetch = bytes > cache / 4;
    // Far past the cache both paths pay on every machine measured (the 1e6 bed's step 1.28×
    // cheaper on a trial's medians), and there the trial's other choices would cost
    // most: from four times the cache the guess stands.
    near_cache = guessed_paths.prefetch && bytes <= 4 * cache;
    if (near_cache && (!memory_trial || (memory_trial->done() && outgrew_its_trial(bytes, trial_bytes)))) {
      memory_trial.emplace(automatic);
      trial_bytes = bytes;
      ++memory_trials;
    }
    take_memory_paths();
  }
  // The trial's choice while the state is in its band, else the guess; a stream the scene
  // forces stays.
  void take_memory_paths() {
    const std::optional<MemoryPaths> tried = near_cache && memory_trial ? memory_trial->next() : std::nullopt;
    MemoryPaths paths = tried ? *tried : guessed_paths;
    if (scene.streaming_stores != Scene::StreamingStores::automatic) paths.stream = guessed_paths.stream;
    prefetch_ahead = paths.prefetch;
    stream_stores = paths.stream;
  }
  MemoryPaths guessed_paths;
  bool near_cache = false;  // the state is between a quarter of the cache and four times it
  std::optional<MemoryPathTrial> memory_trial;
  std::size_t trial_bytes = 0;  // the state the trial was started on
  int memory_trials = 0;         // trials started
  bool stream_stores = false;
  bool prefetch_ahead = false;

  static std::size_t last_level_cache() {
    static const std::size_t cache = last_level_cache_bytes();
    return cache;
  }
  // The bytes of the arrays a step passes over, counted from their sizes.
  std::size_t state_bytes() const {
    constexpr std::size_t kPerSphere = 4 * sizeof(Vec3) + 5 * sizeof(double) + sizeof(std::uint32_t) +
                                       (kernels::kSumsStride + kernels::kMotionStride + 4) * sizeof(double);
    const std::size_t cohesion_sums = cohesive ? 4 * x.size() * sizeof(double) : 0;
    const std::size_t bytes = x.size() * kPerSphere + contacts.size() * sizeof(ContactEntry) +
                              walls.size() * sizeof(WallEntry) + cohesion.partner.size() * sizeof(std::uint32_t) +
                              cohesion_sums;
    return bytes;
  }

  // Raw pointers for the force loops: the compiler cannot prove that stores through them
  // leave the vectors' own pointers alone, and would reload those for every entry.
  struct StateView {
    const double *X, *V, *W, *R, *IR, *M;
    double* S;  // the sums the scatter adds into (records of kernels::kSumsStride)
    ContactEntry* C;
    WallEntry* WE;
    std::int64_t n, nc, nw;
    bool prefetch;
  };
  StateView view() {
    return {x.data()->data(), v.data()->data(), w.data()->data(), r.data(), inv_r.data(), m.data(),
            sums.data(), contacts.data(), walls.data(), static_cast<std::int64_t>(x.size()),
            static_cast<std::int64_t>(contacts.size()), static_cast<std::int64_t>(walls.size()),
            prefetch_ahead};
  }

  // Contact entries [k0, k1) into the batch's lanes. First which entries touch, branch-free
  // (about half do, in no predictable order, so a branch would mispredict about every other
  // entry); entries that do not touch get no force and lose their history. Then only the
  // touching ones are loaded. Returns the lane count.
  std::size_t load_contacts(const StateView& s, std::int64_t k0, std::int64_t k1, kernels::ContactBatch& b,
                            Lanes& lanes) const {
    ContactEntry* C = s.C;
    kernels::TouchSources touch{packed_xr.data(), C, static_cast<std::size_t>(s.nc)};
    touch.prefetch = s.prefetch;
    touch.motion = motion.data();
    touch.S = s.S;
    lanes.count = kernels::touch_contacts(touch, static_cast<std::size_t>(k0), static_cast<std::size_t>(k1), b,
                                          lanes.entry, lanes.miss, lanes.misses);
    forget_misses(lanes, C);
    // While the spheres fall most batches touch nowhere: no call then (it costs ~8 % of an
    // early-fall step otherwise).
    if (lanes.count > 0) {
      const kernels::LaneSources src{motion.data(), C};
      kernels::load_contact_lanes(src, lanes.entry, lanes.count, tangential, cc.constant_restitution, b);
    }
    return lanes.count;
  }

  // Wall entries [k0, k1) into the lanes, through the same law: a wall is a sphere of
  // infinite radius and mass. Two passes, as for the contacts.
  std::size_t load_walls(const StateView& s, std::int64_t k0, std::int64_t k1, kernels::ContactBatch& b,
                         Lanes& lanes) const {
    const double *V = s.V, *W = s.W, *R = s.R, *IR = s.IR, *M = s.M;
    WallEntry* WE = s.WE;
    lanes.count = lanes.misses = 0;
    for (std::int64_t k = k0; k < k1; ++k) {
      const WallEntry& e = WE[k];
      const std::size_t i = e.i;
      const std::uint32_t axis = e.wall / 2;
      const double gap = wall_gap(e);
      // d = gap · n̂; n̂ points into the box: up the axis from the wall at 0, down from the other.
      const double signed_gap = (e.wall & 1u) != 0 ? -gap : gap;
      const std::size_t q = lanes.count;
      b.dx[q] = axis == 0 ? signed_gap : 0.0;
      b.dy[q] = axis == 1 ? signed_gap : 0.0;
      b.dz[q] = axis == 2 ? signed_gap : 0.0;
      b.sum_r[q] = R[i];
      admit(gap < R[i], static_cast<std::uint32_t>(k), lanes);
    }
    forget_misses(lanes, WE);
    for (std::size_t q = 0; q < lanes.count; ++q) {
      const WallEntry& e = WE[lanes.entry[q]];
      const std::size_t i = e.i;
      b.inv_r_min[q] = IR[i];
      b.sqrt_rbar[q] = std::sqrt(R[i]);
      b.mbar[q] = M[i];
      b.vx[q] = V[3 * i];
      b.vy[q] = V[3 * i + 1];
      b.vz[q] = V[3 * i + 2];
      if (tangential) {
        b.wx[q] = R[i] * W[3 * i];
        b.wy[q] = R[i] * W[3 * i + 1];
        b.wz[q] = R[i] * W[3 * i + 2];
        b.hx[q] = e.history.x();
        b.hy[q] = e.history.y();
        b.hz[q] = e.history.z();
      }
    }
    return lanes.count;
  }

  kernels::CohesionParams cohesion_params() const {
    kernels::CohesionParams lj;
    lj.epsilon = scene.cohesion.epsilon;
    lj.cutoff_factor = cutoff_factor;
    lj.force_shifted = scene.cohesion.force_shifted;
    lj.prefetch = prefetch_ahead;
    return lj;
  }

  // The kick over h of spheres [begin, end) once their records in `sums` hold the step's
  // sums; afterwards the records keep the force (cohesion included) and the arms for the
  // synchronised velocities. Returns false on a non-finite velocity or spin.
  bool kick(std::int64_t begin, std::int64_t end, double h) {
    kernels::KickParams p;
    p.h = h;
    p.mu_r = cc.mu_r;
    p.tangential = tangential;
    p.rolling = rolling;
    kernels::KickState k{sums.data(), v.data()->data(), w.data()->data(),
                         cohesive ? cohesion_sum.data() : nullptr, r.data(), inv_m.data(), inv_i.data()};
    k.motion = motion.data();
    k.inv_r = inv_r.data();
    k.mass = m.data();
    k.stream = stream_stores;
    return kernels::kick(p, k, static_cast<std::size_t>(begin), static_cast<std::size_t>(end));
  }

  // Forces at t_n. Every sphere's sums run over the same terms in the same order on one
  // thread and on two, so the results do not depend on the thread count: gravity, then its
  // contact entries in entry order, then its wall entries, then its cohesion sum (the
  // scatter's order, contact_kernels.hpp), added in the kick. The kick over h follows
  // (`kick`: the records keep the force and the arms for the synchronised velocities).
  // Returns false on a non-finite velocity or spin.
  // With `drift_next` the pass also drifts every sphere once it is kicked: the next step's
  // drift, whose findings it keeps in `ahead`.
  bool compute_forces_and_kick(bool advance, double h, const kernels::DriftParams* drift_next = nullptr) {
    return thread_count() > 1 ? compute_forces_split(advance, h, drift_next)
                              : compute_forces_scattered(advance, h, drift_next);
  }

  // A pass of the scattering path over a run of the contact entries: each contact's result
  // goes straight onto its two spheres (Newton's third law). Entries come in runs of one
  // owner i (the far ones first, then the rest by owner): the owner's sums stay in registers
  // while its run lasts (same order of additions as sums in memory: no other entry touches
  // them meanwhile). Spheres [kicked, end) are finished (their wall entries, in sphere
  // order, the kick and, with `drift_next`, the next step's drift) once no entry left names
  // them.
  // Cache-line aligned, as are the two threads' other shared words in compute_forces_split: each
  // thread writes its pass's counters every batch, and lines shared by the two would bounce.
  struct alignas(64) ScatterPass {
    SimulationImpl& sim;
    const StateView& s;
    const kernels::ContactLawParams& law;
    double h;
    const kernels::DriftParams* drift_next;
    kernels::DriftOutputs also;
    std::int64_t k0, k_end;           // entries [k0, k_end) left
    std::int64_t kicked, next_wall;   // spheres below `kicked` are finished; their walls below `next_wall`
    kernels::HeldPartnerTerms* held = nullptr;
    kernels::ContactBatch b;
    Lanes lanes;
    kernels::OwnerSums owner;
    bool owner_taken = false;
    std::int64_t asked = 0;  // spheres [kicked, asked) are prefetched for their kick
    bool finite = true;
    kernels::DriftCheck drifted;
    double worst = 0;
    std::int64_t touching_pairs = 0, touching_walls = 0;

    ScatterPass(SimulationImpl& sim_, const StateView& s_, const kernels::ContactLawParams& law_, double h_,
                const kernels::DriftParams* drift_next_, const kernels::DriftOutputs& also_, std::int64_t k0_,
                std::int64_t k_end_, std::int64_t kicked_, std::int64_t next_wall_)
        : sim(sim_), s(s_), law(law_), h(h_), drift_next(drift_next_), also(also_), k0(k0_), k_end(k_end_),
          kicked(kicked_), next_wall(next_wall_) {}

    void finish(std::int64_t end) {
      constexpr std::size_t kS = kernels::kSumsStride, kF = kernels::kSumFx, kN = kernels::kSumFn, kA = kernels::kSumAx;
      const std::int64_t batch = static_cast<std::int64_t>(kernels::kBatch);
      double* S = s.S;
      std::int64_t walls_end = next_wall;
      while (walls_end < s.nw && static_cast<std::int64_t>(s.WE[walls_end].i) < end) ++walls_end;
      for (std::int64_t w0 = next_wall; w0 < walls_end; w0 += batch) {
        const std::size_t count = sim.load_walls(s, w0, std::min(walls_end, w0 + batch), b, lanes);
        kernels::evaluate_contacts(law, b, count);
        for (std::size_t q = 0; q < count; ++q) {
          WallEntry& e = s.WE[lanes.entry[q]];
          double* ri = S + kS * e.i;
          ri[kF] += b.fx[q];
          ri[kF + 1] += b.fy[q];
          ri[kF + 2] += b.fz[q];
          if (sim.rolling) ri[kN] += b.fn[q];
          if (sim.tangential) {
            ri[kA] += b.ax[q];
            ri[kA + 1] += b.ay[q];
            ri[kA + 2] += b.az[q];
            keep_history(b, q, e.history);
          }
          worst = std::max(worst, b.overlap_ratio[q]);
        }
        touching_walls += static_cast<std::int64_t>(count);
      }
      next_wall = walls_end;
      const bool ok = sim.kick(kicked, end, h);
      finite = finite && ok;
      if (drift_next) {
        const kernels::DriftCheck c =
            kernels::drift(*drift_next, static_cast<std::size_t>(kicked), static_cast<std::size_t>(end),
                           sim.x.data()->data(), sim.v.data()->data(), sim.x_ref.data()->data(), also);
        note(c);
      }
      kicked = end;
    }

    // The entries up to `stop` (or all that are left), finishing each block of spheres once
    // no entry left names it, never past `finish_below`.
    void run(std::int64_t stop, std::int64_t finish_below) {
      const std::int64_t far = static_cast<std::int64_t>(sim.far_entries);
      const std::int64_t batch = static_cast<std::int64_t>(kernels::kBatch);
      double* S = s.S;
      stop = std::min(stop, k_end);
      while (k0 < stop) {
        const std::int64_t k1 = std::min(stop, k0 + batch);
        if (!owner_taken) {
          owner.take(S, s.C[k0].i);
          owner_taken = true;
        }
        const std::size_t count = sim.load_contacts(s, k0, k1, b, lanes);
        kernels::evaluate_contacts(law, b, count);
        worst = std::max(worst, kernels::scatter_contact_lanes(b, lanes.entry, count, s.C, S, owner, sim.rolling,
                                                               sim.tangential, held));
        touching_pairs += static_cast<std::int64_t>(count);
        k0 = k1;
        if (s.prefetch && k1 >= far) {
          // A batch of entries advances the front ~40 spheres; 48 keeps the prefetch ahead of
          // the kicks, 1024 bounds what it holds in the cache.
          const std::int64_t a = std::max(asked, kicked);
          asked = std::min({finish_below, a + 48, kicked + 1024});
          if (asked > a) sim.prefetch_for_kick(a, asked);
        }
        if (k1 < k_end && k1 >= far) {
          const std::int64_t next_owner = s.C[k1].i;
          const std::int64_t ready = std::min(finish_below, (next_owner - kKickLag) / kKickBlock * kKickBlock);
          if (ready - kicked >= kKickBlock) {
            // The owner in registers may be one of the finished spheres (an owner whose last
            // entry ended the batch): its sums go to memory first; the next batch takes the
            // next owner's.
            owner.put(S);
            owner_taken = false;
            finish(ready);
          }
        }
      }
    }
    void put_owner() {
      if (owner_taken) owner.put(s.S);
      owner_taken = false;
    }
    void note(const kernels::DriftCheck& c) {
      drifted.past_half_skin = drifted.past_half_skin || c.past_half_skin;
      drifted.outside = drifted.outside || c.outside;
    }
    void merge(const ScatterPass& o) {
      finite = finite && o.finite;
      note(o.drifted);
      worst = std::max(worst, o.worst);
      touching_pairs += o.touching_pairs;
      touching_walls += o.touching_walls;
    }
  };

  // Each record starts at the weight and zeros (the drift's job, when one ran just before).
  void start_sums() {
    if (!sums_started)
      for (std::size_t i = 0; i < x.size(); ++i)
        kernels::start_sums_record(sums.data() + kernels::kSumsStride * i, m[i], scene.gravity.data());
    sums_started = false;
  }
  bool finish_forces(const ScatterPass& pass, const kernels::DriftParams* drift_next) {
    if (drift_next) {
      ahead = pass.drifted;
      drifted_ahead = true;
    }
    max_overlap = pass.worst;
    touching = static_cast<std::size_t>(pass.touching_pairs);
    wall_touching = static_cast<std::size_t>(pass.touching_walls);
    return pass.finite;
  }

  // One thread: one pass over the entries, each cohesion pair evaluated once beforehand.
  bool compute_forces_scattered(bool advance, double h, const kernels::DriftParams* drift_next) {
    const StateView s = view();
    const kernels::ContactLawParams law = contact_law_params(advance);
    start_sums();
    // First, as the kicks below add its sums.
    if (cohesive) scatter_cohesion();
    ScatterPass pass{*this, s, law, h, drift_next, drift_outputs(), 0, s.nc, 0, 0};
    pass.run(s.nc, s.n);
    pass.put_owner();
    pass.finish(s.n);
    return finish_forces(pass, drift_next);
  }

  // Two threads: the one-thread pass in two halves, with the one-thread order of terms in
  // every sum, so the same bits. With cohesion each thread first scatters the LJ sums of its
  // share of the spheres (kernels::scatter_cohesion_share: the pairs across the shares'
  // boundary are evaluated on both), the shares cut where the list's pairs are halved; both
  // shares are done before either thread goes on, as the drifts below rewrite the packed
  // rows the other share reads. The far entries go first, on one thread.
  // Then thread 0 takes the owners below H and thread 1 the rest. An entry of thread 1's
  // whose partner lies below H (an owner within the kick's lag above H: its partner lies
  // within the lag below) adds its owner's side as usual and holds its partner's side.
  // Thread 0 adds those held terms once its own entries are done, in entry order (the terms
  // that come last in those spheres' sums on one thread), and only then finishes the
  // spheres in [H − lag, H), which thread 1's held entries read.
  bool compute_forces_split(bool advance, double h, const kernels::DriftParams* drift_next) {
    const StateView s = view();
    const kernels::ContactLawParams law = contact_law_params(advance);
    start_sums();
    const std::int64_t far = static_cast<std::int64_t>(far_entries);
    const kernels::DriftOutputs also = drift_outputs();
    ScatterPass first{*this, s, law, h, drift_next, also, 0, s.nc, 0, 0};
    first.run(far, 0);
    first.put_owner();
    // H: the block boundary nearest the owner of the middle near entry.
    const std::int64_t middle = far + (s.nc - far) / 2;
    const std::int64_t split =
        s.nc > far ? std::min(s.n, (static_cast<std::int64_t>(s.C[middle].i) + kKickBlock / 2) / kKickBlock * kKickBlock)
                   : s.n;
    auto first_owner_at_least = [&](std::int64_t o) {
      return std::partition_point(s.C + far, s.C + s.nc, [o](const ContactEntry& e) { return e.i < o; }) - s.C;
    };
    const std::int64_t k_split = first_owner_at_least(split);
    const std::int64_t k_held_end = first_owner_at_least(split + kKickLag);
    const std::int64_t wall_split =
        std::partition_point(s.WE, s.WE + s.nw, [split](const WallEntry& e) { return e.i < split; }) - s.WE;
    held_terms.resize(kernels::kSumsStride * static_cast<std::size_t>(k_held_end - k_split));
    held_partner.resize(static_cast<std::size_t>(k_held_end - k_split));
    alignas(64) kernels::HeldPartnerTerms held{static_cast<std::size_t>(split), held_terms.data(), held_partner.data(), 0};
    if (cohesive) share_cohesion();
    alignas(64) std::atomic<int> cohesion_shares_left{2};
    auto cohesion_share = [&](int t) {
      if (!cohesive) return;
      const std::int64_t lo = t == 0 ? 0 : cohesion_split, hi = t == 0 ? cohesion_split : s.n;
      std::fill(cohesion_sum.begin() + 4 * lo, cohesion_sum.begin() + 4 * hi, 0.0);
      kernels::scatter_cohesion_share(cohesion_params(), packed_xr.data(), cohesion.start.data(),
                                      cohesion.partner.data(), x.size(), static_cast<std::size_t>(lo),
                                      static_cast<std::size_t>(hi), cohesion_runs[t].data(), cohesion_runs[t].size(),
                                      cohesion_sum.data());
      cohesion_shares_left.fetch_sub(1, std::memory_order_acq_rel);
      while (cohesion_shares_left.load(std::memory_order_acquire) > 0) std::this_thread::yield();
    };
    ScatterPass low{*this, s, law, h, drift_next, also, far, k_split, 0, 0};
    ScatterPass high{*this, s, law, h, drift_next, also, k_split, s.nc, split, wall_split};
    high.held = &held;
    alignas(64) std::atomic<bool> held_done{false};
    auto held_part = [&] {
      high.run(k_held_end, s.n);
      held_done.store(true, std::memory_order_release);
      high.held = nullptr;
    };
    auto high_rest = [&] {
      high.run(s.nc, s.n);
      high.put_owner();
      high.finish(s.n);
    };
    auto low_part = [&] {
      low.run(k_split, split);
      low.put_owner();
      while (!held_done.load(std::memory_order_acquire)) std::this_thread::yield();
      kernels::add_held(held, s.S);
      low.finish(split);
    };
#pragma omp parallel num_threads(2)
    {
      if (omp_get_num_threads() < 2) {  // no second thread to be had (nested region, limits)
        if (cohesive) scatter_cohesion();
        held_part();
        low_part();
        high_rest();
      } else if (omp_get_thread_num() == 1) {
        cohesion_share(1);
        held_part();
        high_rest();
      } else if (omp_get_thread_num() == 0) {
        cohesion_share(0);
        low_part();
      }
    }
    first.merge(low);
    first.merge(high);
    return finish_forces(first, drift_next);
  }
  BulkVector<double> held_terms;
  BulkVector<std::uint32_t> held_partner;

  // The two threads' shares of the cohesion scatter: spheres [0, cohesion_split) and
  // [cohesion_split, n), cut where the list's pairs are halved, and per share the runs of the
  // other share's owners that name its spheres. Set for the list they were found for.
  std::int64_t cohesion_split = 0;
  std::vector<kernels::OwnerRun> cohesion_runs[2];
  bool cohesion_shared = false;  // for the present list: cleared by each rebuild
  void share_cohesion() {
    if (cohesion_shared) return;
    const std::size_t n = x.size();
    const std::uint32_t* start = cohesion.start.data();
    cohesion_split = std::upper_bound(start, start + n, start[n] / 2) - start - 1;
    const std::size_t split = static_cast<std::size_t>(cohesion_split);
    kernels::runs_into_share(start, cohesion.partner.data(), n, 0, split, cohesion_runs[0]);
    kernels::runs_into_share(start, cohesion.partner.data(), n, split, n, cohesion_runs[1]);
    cohesion_sum.resize(4 * n);
    cohesion_shared = true;
  }

  // What the kick and the drift of spheres [a, e) read, asked for into the caches
  // while the force pass runs ahead of them: they read each array in bursts of a block, a
  // step apart, so the lines come from memory and the hardware prefetcher meets each burst
  // anew. On the 1e5-sphere bed the step was ~1.1× cheaper for it (bench/RESULTS.md).
  void prefetch_for_kick(std::int64_t a, std::int64_t e) const {
    auto ask = [a, e](const void* base, std::size_t bytes_per_sphere) {
      const auto* p = static_cast<const char*>(base);
      // From the line holding sphere a's first byte to the one holding sphere e − 1's last.
      const std::size_t first = bytes_per_sphere * static_cast<std::size_t>(a);
      const std::size_t end = bytes_per_sphere * static_cast<std::size_t>(e);
      const std::size_t skew = reinterpret_cast<std::uintptr_t>(p + first) % 64;
      for (std::size_t at = first - skew; at < end; at += 64) {
        __builtin_prefetch(p + at, 1, kernels::kPrefetchLocality);
        asm volatile("" : : "r"(p + at));  // GCC 12 drops a loop that only prefetches (measured)
      }
    };
    ask(v.data(), sizeof(Vec3));
    ask(w.data(), sizeof(Vec3));
    ask(x.data(), sizeof(Vec3));
    ask(x_ref.data(), sizeof(Vec3));
    for (const auto* per_sphere : {&r, &inv_m, &inv_i, &inv_r, &m}) ask(per_sphere->data(), sizeof(double));
    ask(sums.data(), sizeof(double) * kernels::kSumsStride);
    if (cohesive) ask(cohesion_sum.data(), 4 * sizeof(double));
  }

  // The motion rows from v and ω, where these are set other than by the kick (start,
  // rebuild's reordering, restore).
  void pack_motion() {
    const std::size_t n = x.size();
    motion.resize(kernels::kMotionStride * n);
    for (std::size_t i = 0; i < n; ++i)
      kernels::write_motion_row(motion.data() + kernels::kMotionStride * i, v[i].data(), inv_r[i], r[i], w[i].data(),
                                m[i]);
  }

  // Positions and radii packed as x y z R rows for the touch test and the cohesion kernel:
  // a partner's row is one 32-byte load. The drift keeps them current; this is for the
  // positions set otherwise (start, rebuild's reordering, restore).
  void pack_positions() {
    const std::size_t n = x.size();
    packed_xr.resize(4 * n);
    double* XR = packed_xr.data();
    const double* X = x.data()->data();
    const double* R = r.data();
    for (std::size_t i = 0; i < n; ++i) {
      XR[4 * i] = X[3 * i];
      XR[4 * i + 1] = X[3 * i + 1];
      XR[4 * i + 2] = X[3 * i + 2];
      XR[4 * i + 3] = R[i];
    }
  }

  // LJ sums per sphere over the half list (kernels::scatter_cohesion), from the packed rows.
  void scatter_cohesion() {
    const std::size_t n = x.size();
    cohesion_sum.assign(4 * n, 0.0);
    kernels::scatter_cohesion(cohesion_params(), packed_xr.data(), cohesion.start.data(), cohesion.partner.data(), n,
                              cohesion_sum.data());
  }

  // The fastest impact the governor foresees presses the smallest spheres past the stop at
  // kMaxOverlapRatio whatever dt: Y too small for the fall (or the initial speeds).
  // Only within the governor's limits: above them (allow_unstable) dt is the likelier cause.
  bool too_soft() const { return lim.impact_overlap_ratio > kMaxOverlapRatio && dt <= lim.dt_max; }
  std::string soft_material_text() const {
    return "the fastest impact foreseen (" + format_rounded(lim.max_impact_speed) + " m/s, from the fall across the box" +
           (cohesive ? ", the initial speeds and the cohesion's pull, ε = " + format_rounded(scene.cohesion.epsilon) +
                           " J: a bare number is in J, 1 aJ = 1e-18 J"
                     : " and the initial speeds") +
           ") would press the smallest spheres up to ~" + format_rounded(100 * lim.impact_overlap_ratio) +
           "% into each other: Young's modulus " + format_rounded(scene.material.youngs_modulus) +
           " Pa is likely too small for this scene, and a smaller dt then gives the same blow-up";
  }

  void check_forces() const {
    if (max_overlap > kMaxOverlapRatio) {
      throw SimulationError("blow-up at step " + std::to_string(steps) + " (t = " + format_rounded(steps * dt) +
                            " s): an overlap reached " + format_rounded(100 * max_overlap) + "% of the smaller radius (limit 10%): " +
                            (too_soft() ? soft_material_text()
                                        : "dt " + format_rounded(dt) + " s is too large for this scene") +
                            (cohesive && scene.cohesion.epsilon > 0 && !too_soft()
                                 ? ", or the cohesion (ε = " + format_rounded(scene.cohesion.epsilon) +
                                       " J) pulls the spheres deeper than the material's stiffness (Y = " +
                                       format_rounded(scene.material.youngs_modulus) +
                                       " Pa) allows; a smaller dt gives the same blow-up then (a unit slip: a bare "
                                       "number is in J, 1 aJ = 1e-18 J)"
                                 : std::string()));
    }
  }

  kernels::DriftParams drift_params() const {
    kernels::DriftParams drift;
    drift.dt = dt;
    drift.half_skin2 = 0.25 * scene.skin * scene.skin;
    drift.box[0] = scene.box.lx;
    drift.box[1] = scene.box.ly;
    drift.box[2] = scene.box.lz;
    for (int c = 0; c < 3; ++c) drift.gravity[c] = scene.gravity[c];
    return drift;
  }
  // The drift also writes the packed x y z R rows the touch test and the cohesion read, and
  // starts the sums records.
  kernels::DriftOutputs drift_outputs() {
    kernels::DriftOutputs also;
    also.R = r.data();
    also.XR = packed_xr.data();
    also.stream = stream_stores;
    also.M = m.data();
    also.S = sums.data();
    return also;
  }

  // One step; `another_follows` lets the force pass drift for the next step in this
  // step's pass.
  void step_once(bool another_follows) {
    const std::int64_t n = static_cast<std::int64_t>(x.size());
    const kernels::DriftParams drift = drift_params();
    const int threads = thread_count();
    kernels::DriftCheck found = ahead;
    const bool was_drifted_ahead = drifted_ahead;
    if (drifted_ahead) {
      drifted_ahead = false;
    } else {
      double* X = x.data()->data();
      const double* V = v.data()->data();
      const double* XR = x_ref.data()->data();
      const kernels::DriftOutputs also = drift_outputs();
      bool need_rebuild = false, outside = false;
      constexpr std::int64_t kBlock = 4096;
#pragma omp parallel for num_threads(threads) if (threads > 1) schedule(static) \
    reduction(|| : need_rebuild, outside)
      for (std::int64_t b0 = 0; b0 < n; b0 += kBlock) {
        const kernels::DriftCheck c = kernels::drift(
            drift, static_cast<std::size_t>(b0), static_cast<std::size_t>(std::min(n, b0 + kBlock)), X, V, XR, also);
        need_rebuild = need_rebuild || c.past_half_skin;
        outside = outside || c.outside;
      }
      found.past_half_skin = need_rebuild;
      found.outside = outside;
    }
    if (found.outside) {
      // The lowest index of a sphere outside the box (or non-finite): the kernel's test, so
      // the loop stops at one.
      std::int64_t escaped = 0;
      while (escaped + 1 < n && kernels::inside_box(x[escaped].data(), drift.box)) ++escaped;
      throw SimulationError("blow-up at step " + std::to_string(steps + 1) + " (t = " + format_rounded((steps + 1) * dt) +
                            " s): sphere " + std::to_string(id[escaped]) +
                            (x[escaped].allFinite() ? " left the box" : " has a non-finite position") +
                            (too_soft() ? ": " + soft_material_text() : std::string()));
    }
    sums_started = true;
    if (found.past_half_skin) rebuild();
    const bool trial = near_cache && memory_trial && !memory_trial->done();
    const auto start = trial ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point{};
    const bool finite = compute_forces_and_kick(true, dt, another_follows ? &drift : nullptr);
    if (trial) {
      // Timed only where the step did what most do: its drift in the step before's pass, the
      // next one's in its own, no rebuild (a chunk of Simulation::step ends without the drift
      // ahead, and the next begins with a drift of its own).
      if (was_drifted_ahead && another_follows && !found.past_half_skin)
        memory_trial->record(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      else
        memory_trial->skip();
      take_memory_paths();
    }
    check_forces();
    ++steps;
    if (!finite) throw SimulationError("blow-up at step " + std::to_string(steps) + ": a non-finite velocity or spin");
  }

  // A restored state must fit together and fit the scene it continues: the lists index
  // spheres that exist, and a scene with cohesion needs the checkpoint's cohesion list.
  void check_restored(const std::string& path) const {
    const std::size_t n = x.size();
    auto refuse = [&](const std::string& why) { throw InputError("checkpoint", path + ": " + why); };
    if (n == 0) refuse("holds no spheres");
    if (steps < 0 || rebuilds < 0) refuse("negative step or rebuild count (corrupt)");
    for (std::size_t len : {v.size(), w.size(), sums.size() / kernels::kSumsStride, r.size(), id.size(), x_ref.size()})
      if (len != n) refuse("per-sphere arrays of different lengths (corrupt)");
    if (sums.size() % kernels::kSumsStride != 0) refuse("per-sphere arrays of different lengths (corrupt)");
    if (!(dt > 0) || !std::isfinite(dt)) refuse("its time step is not a positive number (corrupt)");
    // The state's order is that of the ids (state(), slot_of_id): each of 0..n-1 once.
    std::vector<bool> seen(n, false);
    for (std::uint32_t k : id) {
      if (k >= n || seen[k]) refuse("its sphere ids are not each of 0..n-1 once (corrupt)");
      seen[k] = true;
    }
    const double sides[3] = {scene.box.lx, scene.box.ly, scene.box.lz};
    for (std::size_t k = 0; k < n; ++k) {
      if (!(r[k] > 0) || !std::isfinite(r[k])) refuse("a sphere's radius is not a positive number (corrupt)");
      if (!x[k].allFinite() || !v[k].allFinite() || !w[k].allFinite() || !x_ref[k].allFinite())
        refuse("a sphere's position or velocity is not finite (corrupt)");
      for (int a = 0; a < 3; ++a)
        if (x[k][a] < 0 || x[k][a] > sides[a])
          refuse("a sphere's centre lies outside this scene's box: resume with the scene that wrote it");
    }
    for (double value : sums)
      if (!std::isfinite(value)) refuse("a sphere's force is not finite (corrupt)");
    for (const ContactEntry& e : contacts)
      if (!e.history.allFinite() || !(e.sqrt_rbar > 0) || !std::isfinite(e.sqrt_rbar))
        refuse("a contact's history is not finite (corrupt)");
    for (const ContactEntry& e : contacts)
      if (e.i >= n || e.j >= n) refuse("a contact names a sphere that does not exist (corrupt)");
    for (const WallEntry& e : walls)
      if (e.i >= n || e.wall > 5) refuse("a wall contact names a sphere or wall that does not exist (corrupt)");
    // The scattering passes kick a sphere once the entries that name it are done
    // (put_far_entries_first): the near entries by owner, the wall entries by sphere. (An
    // entry owned by its lower index is turned around after this check.)
    std::uint32_t last_owner = 0;
    for (const ContactEntry& e : contacts) {
      if (far_apart(e)) continue;
      if (e.i < last_owner) refuse("its contact list is out of owner order (corrupt)");
      last_owner = e.i;
    }
    if (!std::is_sorted(walls.begin(), walls.end(), [](const WallEntry& a, const WallEntry& b) { return a.i < b.i; }))
      refuse("its wall contacts are out of sphere order (corrupt)");
    if (cohesive) {
      if (cohesion.start.size() != n + 1)
        refuse("it was written without a cohesion list (ε = 0), and this scene has cohesion; "
               "resume with the scene that wrote it");
      if (cohesion.start.front() != 0 || cohesion.start.back() != cohesion.partner.size() ||
          !std::is_sorted(cohesion.start.begin(), cohesion.start.end()))
        refuse("its cohesion list is corrupt");
      for (std::uint32_t j : cohesion.partner)
        if (j >= n) refuse("its cohesion list names a sphere that does not exist (corrupt)");
      // Two threads' cohesion shares find an owner's partners in a share by bisection.
      for (std::size_t i = 0; i < n; ++i)
        for (std::uint32_t k = cohesion.start[i] + 1; k < cohesion.start[i + 1]; ++k)
          if (cohesion.partner[k - 1] >= cohesion.partner[k]) refuse("its cohesion list is out of index order (corrupt)");
    }
  }

  // The force and torque at t_n, from the sphere's record once the kick has run.
  Vec3 force_of(std::size_t k) const {
    const double* rec = sums.data() + kernels::kSumsStride * k + kernels::kSumFx;
    return {rec[0], rec[1], rec[2]};
  }
  Vec3 torque_of(std::size_t k) const {
    const double* arms = sums.data() + kernels::kSumsStride * k + kernels::kSumAx;
    const double nr = -r[k];
    return {nr * arms[0], nr * arms[1], nr * arms[2]};
  }
  Vec3 sync_velocity(std::size_t k) const { return v[k] - (0.5 * dt * inv_m[k]) * force_of(k); }
  // The kick shrinks |ω| by the rolling resistance after the torque's push: the second half
  // of that shrinking is undone (where ω did not stop), then the torque's half kick, so that
  // the half kick that starts a run is undone exactly and a packing written with no step
  // taken has the spins it was given.
  Vec3 sync_spin(std::size_t k) const {
    Vec3 s = w[k];
    if (rolling) {
      const double fn = sums[kernels::kSumsStride * k + kernels::kSumFn];
      const double dw = 0.5 * dt * rolling_resistance_torque(cc.mu_r, r[k], fn) * inv_i[k];
      const double wn = s.norm();
      if (wn > 0.0) s *= (wn + dw) / wn;
    }
    return tangential ? Vec3(s - (0.5 * dt * inv_i[k]) * torque_of(k)) : s;
  }

  std::vector<std::size_t> slot_of_id() const {
    std::vector<std::size_t> slot(id.size());
    for (std::size_t k = 0; k < id.size(); ++k) slot[id[k]] = k;
    return slot;
  }
};

// ---------------------------------------------------------------- Simulation

Simulation::Simulation(const Scene& scene, const Packing& initial)
    : impl_(std::make_unique<SimulationImpl>(scene, initial)) {}
Simulation::Simulation(std::unique_ptr<SimulationImpl> impl) : impl_(std::move(impl)) {}
Simulation::~Simulation() = default;
Simulation::Simulation(Simulation&&) noexcept = default;
Simulation& Simulation::operator=(Simulation&&) noexcept = default;

void Simulation::step(std::int64_t n) {
  for (std::int64_t k = 0; k < n; ++k) impl_->step_once(k + 1 < n);
}

double Simulation::time() const { return static_cast<double>(impl_->steps) * impl_->dt; }
std::int64_t Simulation::step_count() const { return impl_->steps; }
MemoryPaths Simulation::memory_paths() const { return {impl_->prefetch_ahead, impl_->stream_stores}; }
int Simulation::memory_path_trials() const { return impl_->memory_trials; }
bool Simulation::memory_paths_tried() const {
  return impl_->near_cache && impl_->memory_trial && impl_->memory_trial->done() && impl_->memory_trial->best() >= 0;
}
double Simulation::dt() const { return impl_->dt; }
const StabilityLimits& Simulation::limits() const { return impl_->lim; }
std::size_t Simulation::size() const { return impl_->x.size(); }

Packing Simulation::state() const {
  const SimulationImpl& s = *impl_;
  Packing p;
  const std::size_t n = s.x.size();
  p.position.resize(n);
  p.radius.resize(n);
  p.velocity.resize(n);
  p.spin.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const std::uint32_t i = s.id[k];
    p.position[i] = s.x[k];
    p.radius[i] = s.r[k];
    p.velocity[i] = s.sync_velocity(k);
    p.spin[i] = s.sync_spin(k);
  }
  return p;
}

const Vec3List& Simulation::positions() const { return impl_->x; }
std::vector<double> Simulation::radii() const { return {impl_->r.begin(), impl_->r.end()}; }
std::vector<double> Simulation::masses() const { return {impl_->m.begin(), impl_->m.end()}; }
Vec3 Simulation::velocity(std::size_t i) const { return impl_->sync_velocity(impl_->slot_of_id()[i]); }
Vec3 Simulation::spin(std::size_t i) const { return impl_->sync_spin(impl_->slot_of_id()[i]); }
Vec3 Simulation::force(std::size_t i) const { return impl_->force_of(impl_->slot_of_id()[i]); }
std::size_t Simulation::contact_count() const { return impl_->touching; }
std::size_t Simulation::wall_contact_count() const { return impl_->wall_touching; }
std::int64_t Simulation::neighbor_rebuilds() const { return impl_->rebuilds; }
double Simulation::max_overlap_ratio() const { return impl_->max_overlap; }

EnergyBreakdown Simulation::energy() const {
  const SimulationImpl& s = *impl_;
  EnergyBreakdown e;
  for (std::size_t k = 0; k < s.x.size(); ++k) {
    e.kinetic_translational += 0.5 * s.m[k] * s.sync_velocity(k).squaredNorm();
    e.kinetic_rotational += 0.5 * (1.0 / s.inv_i[k]) * s.sync_spin(k).squaredNorm();
    e.gravitational -= s.m[k] * s.scene.gravity.dot(s.x[k]);
  }
  for (const ContactEntry& c : s.contacts) {
    const double sum_r = s.r[c.i] + s.r[c.j];
    const double dist = (s.x[c.i] - s.x[c.j]).norm();
    if (dist < sum_r) {
      e.elastic += hertz_elastic_energy(s.cc.E, std::sqrt(s.r[c.i] * s.r[c.j] / sum_r), sum_r - dist);
    }
  }
  for (const WallEntry& c : s.walls) {
    const double gap = s.wall_gap(c);
    if (gap < s.r[c.i]) e.elastic += hertz_elastic_energy(s.cc.E, std::sqrt(s.r[c.i]), s.r[c.i] - gap);
  }
  if (s.cohesive) {
    for (std::size_t i = 0; i < s.x.size(); ++i)
      for (std::uint32_t k = s.cohesion.start[i]; k < s.cohesion.start[i + 1]; ++k) {
        const std::size_t j = s.cohesion.partner[k];
        const double sum_r = s.r[i] + s.r[j];
        const double dist = (s.x[i] - s.x[j]).norm();
        e.cohesive += cohesion_energy(s.scene.cohesion.epsilon, sum_r, dist, s.cutoff_factor * sum_r,
                                      s.scene.cohesion.force_shifted);
      }
  }
  return e;
}

// ---------------------------------------------------------------- checkpoints
// Binary, native endianness (a checkpoint continues a run on the same kind of machine).
namespace {

// Format 04 is 03 followed by the checksum of every byte before it; 03 is still read.
constexpr char kMagic[8] = {'G', 'P', 'C', 'K', 'P', 'T', '0', '4'};
constexpr char kUncheckedFormat[2] = {'0', '3'};

// checkpoint_checksum over bytes given in pieces of any size. Four lanes of native 8-byte
// words, 32-byte blocks (a piece's bytes past its last whole block wait in `carry`), each word
// taken in by XXH64's round (multiply, rotate, multiply: a change in any bit of a word spreads
// over the lane, so that no few-bit change cancels in the next block); then the lanes, the
// length and the tail words and bytes are merged and the result avalanched as XXH64 does.
// Not XXH64's values (the tail is taken differently); fast enough to keep up with a disk.
class ChecksumStream {
 public:
  void update(const char* p, std::size_t n) {
    if (n == 0) return;  // (an empty array's data() may be null)
    total_ += n;
    if (carried_ > 0) {
      const std::size_t take = std::min(n, kBlock - carried_);
      std::memcpy(carry_ + carried_, p, take);
      carried_ += take;
      p += take;
      n -= take;
      if (carried_ < kBlock) return;
      block(carry_);
      carried_ = 0;
    }
    for (; n >= kBlock; p += kBlock, n -= kBlock) block(p);
    if (n > 0) std::memcpy(carry_, p, n);
    carried_ = n;
  }
  std::uint64_t digest() const {
    std::uint64_t h = std::rotl(lane_[0], 1) + std::rotl(lane_[1], 7) + std::rotl(lane_[2], 12) + std::rotl(lane_[3], 18);
    for (std::uint64_t l : lane_) h = (h ^ round(0, l)) * kP1 + kP4;
    h += total_;
    std::size_t k = 0;
    for (; k + 8 <= carried_; k += 8) {
      std::uint64_t word;
      std::memcpy(&word, carry_ + k, 8);
      h = std::rotl(h ^ round(0, word), 27) * kP1 + kP4;
    }
    for (; k < carried_; ++k) h = std::rotl(h ^ (static_cast<unsigned char>(carry_[k]) * kP5), 11) * kP1;
    h ^= h >> 33;
    h *= kP2;
    h ^= h >> 29;
    h *= kP3;
    h ^= h >> 32;
    return h;
  }

 private:
  static constexpr std::size_t kBlock = 32;
  static constexpr std::uint64_t kP1 = 0x9E3779B185EBCA87ULL, kP2 = 0xC2B2AE3D27D4EB4FULL, kP3 = 0x165667B19E3779F9ULL,
                                 kP4 = 0x85EBCA77C2B2AE63ULL, kP5 = 0x27D4EB2F165667C5ULL;
  static std::uint64_t round(std::uint64_t acc, std::uint64_t word) { return std::rotl(acc + word * kP2, 31) * kP1; }
  void block(const char* p) {
    for (int l = 0; l < 4; ++l) {
      std::uint64_t word;
      std::memcpy(&word, p + 8 * l, 8);
      lane_[l] = round(lane_[l], word);
    }
  }
  std::uint64_t lane_[4] = {kP1 + kP2, kP2, 0, 0 - kP1};
  char carry_[kBlock] = {};
  std::size_t carried_ = 0;
  std::uint64_t total_ = 0;
};

struct Writer {
  std::ofstream out;
  ChecksumStream sum;
  void bytes(const char* p, std::size_t n) {
    out.write(p, static_cast<std::streamsize>(n));
    sum.update(p, n);
  }
  template <class T>
  void pod(const T& value) {
    bytes(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  template <class T, class A>
  void vec(const std::vector<T, A>& a) {
    pod<std::uint64_t>(a.size());
    bytes(reinterpret_cast<const char*>(a.data()), a.size() * sizeof(T));
  }
};

struct Reader {
  std::ifstream in;
  std::string path;
  ChecksumStream sum;
  void bytes(char* p, std::size_t n, const char* unless) {
    in.read(p, static_cast<std::streamsize>(n));
    if (!in) throw InputError("checkpoint", path + unless);
    sum.update(p, n);
  }
  template <class T>
  T pod() {
    T value;
    bytes(reinterpret_cast<char*>(&value), sizeof(T), " is truncated or unreadable");
    return value;
  }
  std::uint64_t bytes_left() {
    const auto here = in.tellg();
    in.seekg(0, std::ios::end);
    const auto end = in.tellg();
    in.seekg(here);
    return here < 0 || end < here ? 0 : static_cast<std::uint64_t>(end - here);
  }
  template <class T, class A>
  void vec(std::vector<T, A>& a) {
    const auto size = pod<std::uint64_t>();
    // A length the file cannot hold is refused before memory is asked for it.
    if (size > bytes_left() / sizeof(T)) throw InputError("checkpoint", path + " is truncated or corrupt");
    a.resize(size);
    bytes(reinterpret_cast<char*>(a.data()), size * sizeof(T), " is truncated");
  }
};

}  // namespace

std::uint64_t checkpoint_checksum(const char* bytes, std::size_t size) {
  ChecksumStream sum;
  sum.update(bytes, size);
  return sum.digest();
}

void Simulation::write_checkpoint(const std::string& path) const {
  const SimulationImpl& s = *impl_;
  const std::string tmp = path + ".tmp";
  {
    Writer w{std::ofstream(tmp, std::ios::binary | std::ios::trunc), ChecksumStream{}};
    if (!w.out) throw SimulationError("cannot write checkpoint " + tmp);
    w.bytes(kMagic, sizeof kMagic);
    w.pod(s.steps);
    w.pod(s.rebuilds);
    w.pod(s.dt);
    for (double value : {s.lim.hertz_collision_time, s.lim.damping_limit, s.lim.lj_limit, s.lim.max_impact_speed,
                         s.lim.dt_max, s.lim.dt_chosen})
      w.pod(value);
    w.pod<std::uint64_t>(s.lim.limiting.size());
    w.bytes(s.lim.limiting.data(), s.lim.limiting.size());
    w.vec(s.x);
    w.vec(s.v);
    w.vec(s.w);
    w.vec(s.sums);
    w.vec(s.r);
    w.vec(s.id);
    w.vec(s.x_ref);
    w.vec(s.contacts);
    w.vec(s.cohesion.start);
    w.vec(s.cohesion.partner);
    w.vec(s.walls);
    const std::uint64_t checksum = w.sum.digest();
    w.out.write(reinterpret_cast<const char*>(&checksum), sizeof checksum);
    w.out.close();  // the last buffered bytes too: a full disk shows here
    if (!w.out) throw SimulationError("cannot write checkpoint " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw SimulationError("cannot move checkpoint into " + path);
}

Simulation Simulation::from_checkpoint(const Scene& scene, const std::string& path) {
  Reader rd{open_input_file(path, "checkpoint", std::ios::binary), path, ChecksumStream{}};
  char magic[8];
  rd.in.read(magic, sizeof magic);
  if (!rd.in || std::memcmp(magic, kMagic, 6) != 0)
    throw InputError("checkpoint", path + " is not a granpack checkpoint");
  const bool checked = std::memcmp(magic + 6, kMagic + 6, 2) == 0;
  if (!checked && std::memcmp(magic + 6, kUncheckedFormat, 2) != 0)
    throw InputError("checkpoint", path + " has checkpoint format " + printable_ascii(std::string_view(magic + 6, 2)) +
                                       "; this engine reads formats " + std::string(kUncheckedFormat, 2) + " and " +
                                       std::string(kMagic + 6, 2) +
                                       " (rerun from the start, or resume with the engine that wrote it)");
  rd.sum.update(magic, sizeof magic);
  auto impl = std::make_unique<SimulationImpl>();
  SimulationImpl& s = *impl;
  s.scene = scene;
  s.setup_constants();
  s.steps = rd.pod<std::int64_t>();
  s.rebuilds = rd.pod<std::int64_t>();
  s.dt = rd.pod<double>();
  for (double* value : {&s.lim.hertz_collision_time, &s.lim.damping_limit, &s.lim.lj_limit, &s.lim.max_impact_speed,
                        &s.lim.dt_max, &s.lim.dt_chosen})
    *value = rd.pod<double>();
  const auto limiting_size = rd.pod<std::uint64_t>();
  if (limiting_size > 64) throw InputError("checkpoint", path + " is corrupt");
  s.lim.limiting.resize(limiting_size);
  rd.bytes(s.lim.limiting.data(), s.lim.limiting.size(), " is truncated or unreadable");
  rd.vec(s.x);
  rd.vec(s.v);
  rd.vec(s.w);
  rd.vec(s.sums);
  rd.vec(s.r);
  rd.vec(s.id);
  rd.vec(s.x_ref);
  rd.vec(s.contacts);
  rd.vec(s.cohesion.start);
  rd.vec(s.cohesion.partner);
  rd.vec(s.walls);
  if (checked) {
    // Before the state's values are checked: a changed byte is corruption, whatever it changed.
    const std::uint64_t computed = rd.sum.digest();
    std::uint64_t stored = 0;
    rd.in.read(reinterpret_cast<char*>(&stored), sizeof stored);
    if (!rd.in) throw InputError("checkpoint", path + " is truncated (no checksum at its end)");
    if (stored != computed)
      throw InputError("checkpoint", path + " is corrupt: its checksum does not match its contents");
  }
  if (rd.in.peek() != std::char_traits<char>::eof())
    throw InputError("checkpoint", path + " is corrupt: bytes follow its " + (checked ? "checksum" : "data"));
  s.check_restored(path);
  s.own_restored_by_higher_index();
  s.far_entries = s.put_far_entries_first();  // a no-op for a checkpoint this engine wrote
  s.setup_masses();
  s.choose_memory_paths();
  s.pack_positions();
  s.pack_motion();
  return Simulation(std::move(impl));
}

}  // namespace granpack
