#include "output_files.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

namespace granpack::cli {

namespace {

std::ofstream open_for_write(const std::filesystem::path& file) {
  std::ofstream out(file);
  if (!out) throw std::runtime_error("cannot write " + file.string());
  out.precision(17);
  return out;
}

}  // namespace

void write_lammps_data(const std::filesystem::path& file, const Scene& scene, const Packing& p) {
  auto out = open_for_write(file);
  out << "LAMMPS data file from granpack " << engine_version() << " (units si, atom_style sphere)\n\n";
  out << p.size() << " atoms\n1 atom types\n\n";
  out << "0 " << scene.box.lx << " xlo xhi\n0 " << scene.box.ly << " ylo yhi\n0 " << scene.box.lz << " zlo zhi\n\n";
  out << "Atoms # sphere\n\n";
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position[i];
    out << i + 1 << " 1 " << 2.0 * p.radius[i] << ' ' << scene.material.density << ' ' << x.x() << ' ' << x.y() << ' '
        << x.z() << '\n';
  }
  if (!p.velocity.empty()) {
    out << "\nVelocities\n\n";
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Vec3& v = p.velocity[i];
      const Vec3 w = p.spin.empty() ? Vec3::Zero() : p.spin[i];
      out << i + 1 << ' ' << v.x() << ' ' << v.y() << ' ' << v.z() << ' ' << w.x() << ' ' << w.y() << ' ' << w.z()
          << '\n';
    }
  }
}

void write_xyz(const std::filesystem::path& file, const Scene& scene, const Packing& p, double time) {
  auto out = open_for_write(file);
  out << p.size() << '\n';
  out << "Lattice=\"" << scene.box.lx << " 0 0 0 " << scene.box.ly << " 0 0 0 " << scene.box.lz
      << "\" Origin=\"0 0 0\" Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3:omega:R:3 Time=" << time
      << " units=SI(m,m/s,s)\n";
  for (std::size_t i = 0; i < p.size(); ++i) {
    const Vec3& x = p.position[i];
    const Vec3 v = p.velocity.empty() ? Vec3::Zero() : p.velocity[i];
    const Vec3 w = p.spin.empty() ? Vec3::Zero() : p.spin[i];
    out << "S " << x.x() << ' ' << x.y() << ' ' << x.z() << ' ' << p.radius[i] << ' ' << v.x() << ' ' << v.y() << ' '
        << v.z() << ' ' << w.x() << ' ' << w.y() << ' ' << w.z() << '\n';
  }
}

void write_run_outputs(const std::filesystem::path& dir, const Scene& scene, const RunResult& result) {
  {
    auto out = open_for_write(dir / "result.json");
    nlohmann::json j = to_json(result);
    j["scene"] = to_json(scene);
    out << j.dump(2) << '\n';
  }
  {
    auto out = open_for_write(dir / "series.csv");
    out << "t_s,phi,z,ke_translational_J,ke_rotational_J\n";
    for (const SeriesSample& s : result.series)
      out << s.time << ',' << s.packing_fraction << ',' << s.coordination_number << ',' << s.ke_translational << ','
          << s.ke_rotational << '\n';
  }
  if (!result.rdf.r.empty()) {
    auto out = open_for_write(dir / "rdf.csv");
    out << "r_m,g_paper,g_ideal\n";
    for (std::size_t i = 0; i < result.rdf.r.size(); ++i)
      out << result.rdf.r[i] << ',' << result.rdf.g_paper[i] << ',' << result.rdf.g_ideal[i] << '\n';
  }
  if (scene.outputs.configuration) {
    write_xyz(dir / "final.xyz", scene, result.final_packing, result.sim_time);
    write_lammps_data(dir / "final.data", scene, result.final_packing);
  }
}

std::string summary_table(const Scene& scene, const RunResult& r) {
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "%-28s %s\n%-28s %zu\n%-28s %.4f (whole box %.4f)\n%-28s %.4f\n%-28s %.3f\n%-28s %.3e J\n"
                "%-28s %.3f ms (%s)\n%-28s %.3e s (%s-limited)\n%-28s %lld steps, %.1f s, %.4f us/particle-step",
                "scene", scene.name.c_str(), "spheres", r.final_packing.size(), "phi initial (inner box)",
                r.phi_initial, r.phi_initial_box, "phi final (inner box)", r.phi_final, "z final (inner box)",
                r.z_final, "KE per particle final", r.ke_final_translational + r.ke_final_rotational,
                "simulated time", r.sim_time * 1e3, r.settled ? "settled" : "not settled", "dt", r.dt,
                r.limits.limiting.c_str(), "cost", static_cast<long long>(r.steps), r.wall_seconds,
                r.us_per_particle_step);
  return buf;
}

}  // namespace granpack::cli
