#pragma once
// Shared pieces of the service tests: temporary folders, a results-producing executor that
// does not simulate, and polling with a deadline.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <string>
#include <thread>

#include "granpack/errors.hpp"
#include "granpack/simulation.hpp"

namespace granpack::service::testing {

class TempDir {
 public:
  explicit TempDir(const std::string& tag) {
    static int counter = 0;
    path_ = std::filesystem::temp_directory_path() /
            ("granpack-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// φ(ε) = 0.62 − 0.2·exp(−ε / 3 aJ), plus a small offset per seed so realizations differ.
inline double synthetic_phi(double epsilon, std::uint64_t seed) {
  const double jitter = 1e-3 * (static_cast<double>(seed % 7) - 3.0);
  return 0.62 - 0.2 * std::exp(-epsilon / 3e-18) + jitter;
}

// A RunResult with every figure filled in, as run_scene would return it.
inline RunResult synthetic_result(const Scene& scene, std::uint64_t seed, int series_points = 50) {
  RunResult r;
  r.engine_version = engine_version();
  r.seed = seed;
  r.dt = 2.5e-8;
  r.phi_initial = 0.36;
  r.phi_initial_box = 0.3;
  r.phi_final = synthetic_phi(scene.cohesion.epsilon, seed);
  r.z_final = 4.0 + scene.cohesion.epsilon / 1e-18 * 0.1;
  r.ke_final_translational = 1e-21;
  r.ke_final_rotational = 2e-22;
  r.sim_time = 1e-3;
  r.settled = true;
  r.inner_final.lo = Vec3(5e-6, 5e-6, 5e-6);
  r.inner_final.hi = Vec3(25e-6, 25e-6, 20e-6);
  r.inner_box_particles = 40;
  r.steps = 40000;
  r.wall_seconds = 0.01;
  r.us_per_particle_step = 0.5;
  r.radii.mean = 2e-6;
  r.radii.std_dev = 0.7e-6;
  r.radii.min = 1e-6;
  r.radii.max = 6e-6;
  r.limits.lj_limit = std::numeric_limits<double>::infinity();
  r.limits.dt_chosen = r.dt;
  r.limits.limiting = "damping";
  for (int i = 0; i < series_points; ++i) {
    const double t = 1e-3 * i / std::max(1, series_points - 1);
    r.series.push_back(SeriesSample{t, 0.36 + (r.phi_final - 0.36) * t / 1e-3, 4.0 * t / 1e-3, 1e-18, 1e-19});
  }
  for (int i = 0; i < (scene.outputs.rdf ? 150 : 0); ++i) {
    r.rdf.r.push_back((i + 0.5) * 0.1e-6);
    r.rdf.g_paper.push_back(1.0 / 150);
    r.rdf.g_ideal.push_back(1.0);
  }
  return r;
}

inline bool wait_until(const std::function<bool()>& condition, double seconds) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < deadline) {
    if (condition()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return condition();
}

}  // namespace granpack::service::testing
