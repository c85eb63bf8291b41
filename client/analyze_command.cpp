// `granpack analyze CONFIG --scene SCENE.json`: granpack's observables (inner-box φ, z)
// of any packing written as "x y z r" lines or as extended XYZ, so packings from other codes
// are measured with exactly the same definitions; `granpack analyze OUT` those of a run's
// final.xyz, in the scene its result.json holds.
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
// ("initial.path:LINE").
Packing read_config(const std::string& config, const Scene& scene) {
  try {
    return read_configuration_file(config, scene.box, scene.initial.length_unit, 1.0);
  } catch (const InputError& e) {
    std::string field = e.field();
    if (field.rfind("initial.path", 0) == 0) field = config + field.substr(std::string("initial.path").size());
    throw InputError(field, e.detail());
  }
}

}  // namespace

int cmd_analyze(const Args& args) {
  std::string config, scene_path;
  for (std::size_t k = 0; k < args.size(); ++k) {
    if (args[k] == "--help" || args[k] == "-h") {
      std::printf("usage: granpack analyze CONFIG --scene SCENE.json\n"
                  "       granpack analyze OUT [--scene SCENE.json]\n"
                  "  CONFIG: lines \"x y z r [vx vy vz wx wy wz]\" in the scene's units (SI unless\n"
                  "  initial.length_unit says otherwise), or an extended XYZ file (a run's final.xyz).\n"
                  "  OUT: a run's output folder: its final.xyz, in the scene of its result.json.\n"
                  "  Prints phi, z and counts as JSON.\n");
      return 0;
    } else if (args[k] == "--scene") {
      if (k + 1 >= args.size()) {
        spdlog::error("--scene needs a value (a scene file)");
        return 2;
      }
      scene_path = args[++k];
    } else if (args[k].size() > 1 && args[k][0] == '-') {
      spdlog::error("unknown option {}", args[k]);
      return 2;
    } else if (config.empty()) {
      config = args[k];
    } else {
      spdlog::error("unexpected argument {}", args[k]);
      return 2;
    }
  }
  const bool run_folder = !config.empty() && std::filesystem::is_directory(config);
  if (config.empty() || (scene_path.empty() && !run_folder)) {
    spdlog::error("usage: granpack analyze CONFIG --scene SCENE.json, or granpack analyze OUT (a run's folder)");
    return 2;
  }
  try {
    Scene scene;
    if (run_folder) {
      const std::filesystem::path out(config);
      const std::string result = (out / "result.json").string();
      const bool has_result = std::filesystem::exists(result);
      if (scene_path.empty()) {
        if (!has_result)
          throw InputError(config, "'" + config + "' is a directory, and no run's output folder (it holds no "
                                   "result.json); CONFIG is a configuration file or a run's folder");
        nlohmann::json j = read_json_input_file(result, result);
        if (!j.contains("scene") || !j["scene"].is_object())
          throw InputError(result, "holds no \"scene\": not a granpack run's result.json");
        // The scene's box and measuring rules; where its spheres first came from does not
        // matter here (the file it read may be gone).
        nlohmann::json s = j["scene"];
        s["initial"] = {{"type", "placement"}};
        scene = parse_scene(s, out.string());
      }
      config = (out / "final.xyz").string();
      if (!std::filesystem::exists(config))
        throw InputError(config, has_result ? "does not exist: the run wrote no final packing (outputs.configuration "
                                              "was off)"
                                            : "does not exist: '" + out.string() + "' is a directory, and no run's "
                                              "output folder");
    }
    if (!scene_path.empty()) {
      const nlohmann::json j = read_json_input_file(scene_path, "--scene");
      std::string base = std::filesystem::path(scene_path).parent_path().string();
      // The scene's box, margins, tolerances and the length unit of its initial file; the
      // packing is CONFIG's, so the file the scene names (perhaps gone) is not read.
      scene = parse_scene(j, base.empty() ? "." : base, InitialFile::NotRead);
    }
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
                                           {"hi", {inner.hi.x(), inner.hi.y(), inner.hi.z()}},
                                           {"empty", inner.empty()}}},
                          {"warnings", inner_box_warnings(inner, static_cast<std::size_t>(z.particles),
                                                          scene.inner_box_margin)}};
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
