// `granpack analyze CONFIG --scene SCENE.json`: granpack's observables (inner-box φ, z, RDF)
// of any packing written as "x y z r" lines, so packings from other codes are measured with
// exactly the same definitions.
#include <spdlog/spdlog.h>

#include <cstdio>
#include <filesystem>

#include "commands.hpp"
#include "granpack/configuration_file.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/observables.hpp"

namespace granpack::cli {

namespace {

// The configuration's errors name CONFIG, not the scene key a run's file would have
// ("initial.path:LINE"), and say what to do with granpack's own outputs, which are for OVITO
// and LAMMPS.
Packing read_config(const std::string& config, const Scene& scene) {
  try {
    return read_configuration_file(config, scene.box, scene.initial.length_unit, 1.0);
  } catch (const InputError& e) {
    std::string field = e.field(), detail = e.detail();
    if (field.rfind("initial.path", 0) == 0) field = config + field.substr(std::string("initial.path").size());
    const std::string ext = std::filesystem::path(config).extension().string();
    if (detail.find("numbers; expected") != std::string::npos || detail.find("is not a number") != std::string::npos) {
      if (ext == ".xyz")
        detail += " (granpack's final.xyz is for OVITO; its spheres as x y z r lines in m, read with the "
                  "scene's initial.length_unit left at m: awk 'NR > 2 {print $2, $3, $4, $5}' final.xyz)";
      else if (ext == ".data")
        detail += " (granpack's final.data is for LAMMPS; its Atoms lines are id type diameter density x y z)";
    }
    throw InputError(field, detail);
  }
}

}  // namespace

int cmd_analyze(const Args& args) {
  std::string config, scene_path;
  for (std::size_t k = 0; k < args.size(); ++k) {
    if (args[k] == "--help" || args[k] == "-h") {
      std::printf("usage: granpack analyze CONFIG --scene SCENE.json\n"
                  "  CONFIG: lines \"x y z r [vx vy vz wx wy wz]\" in the scene's units (SI unless\n"
                  "  initial.length_unit says otherwise). Prints phi, z and counts as JSON.\n");
      return 0;
    } else if (args[k] == "--scene" && k + 1 < args.size()) {
      scene_path = args[++k];
    } else if (config.empty()) {
      config = args[k];
    } else {
      spdlog::error("unexpected argument {}", args[k]);
      return 2;
    }
  }
  if (config.empty() || scene_path.empty()) {
    spdlog::error("usage: granpack analyze CONFIG --scene SCENE.json");
    return 2;
  }
  try {
    const nlohmann::json j = read_json_input_file(scene_path, "--scene");
    std::string base = std::filesystem::path(scene_path).parent_path().string();
    const Scene scene = parse_scene(j, base.empty() ? "." : base);
    const Packing p = read_config(config, scene);
    const InnerBox inner = inner_measurement_box(scene.box, p.position, p.radius, scene.inner_box_margin);
    const Coordination z = coordination_number(p.position, p.radius, scene.box, inner, scene.contact_tolerance);
    nlohmann::json out = {{"particles", p.size()},
                          {"packing_fraction", packing_fraction(p.position, p.radius, inner)},
                          {"coordination_number", z.mean},
                          {"coordination_number_without_rattlers", z.mean_without_rattlers},
                          {"inner_box_particles", z.particles},
                          {"rattlers", z.rattlers},
                          {"wall_contacts_per_particle", z.wall_contacts_per_particle},
                          {"inner_box_m", {{"lo", {inner.lo.x(), inner.lo.y(), inner.lo.z()}},
                                           {"hi", {inner.hi.x(), inner.hi.y(), inner.hi.z()}}}}};
    std::printf("%s\n", out.dump(2).c_str());
    return 0;
  } catch (const InputError& e) {
    spdlog::error("{}: {}", e.field(), e.detail());
    return 2;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
}

}  // namespace granpack::cli
