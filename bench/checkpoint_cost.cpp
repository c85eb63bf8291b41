// Times write_checkpoint and from_checkpoint of a scene's state (7 rounds, medians), e.g.
// for the 1e6-sphere tile of bench/scaling.sh: checkpoint_cost /tmp/scal/tile32/scene.json.
// The file goes to /tmp/checkpoint_cost.bin (the page cache, not a disk's speed).
#include <chrono>
#include <filesystem>
#include <cstdio>
#include <fstream>
#include <algorithm>
#include <vector>
#include <nlohmann/json.hpp>
#include "granpack/configuration_file.hpp"
#include "granpack/scene.hpp"
#include "granpack/simulation.hpp"
using namespace granpack;
int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: checkpoint_cost SCENE.json\n");
    return 2;
  }
  nlohmann::json j = nlohmann::json::parse(std::ifstream(argv[1]));
  Scene scene = parse_scene(j, "/");
  Packing p = read_configuration_file(scene.initial.path, scene.box, scene.initial.length_unit, scene.initial.velocity_unit);
  Simulation sim(scene, p);
  sim.step(2);
  std::vector<double> w, r;
  for (int k = 0; k < 7; ++k) {
    auto t0 = std::chrono::steady_clock::now();
    sim.write_checkpoint("/tmp/checkpoint_cost.bin");
    auto t1 = std::chrono::steady_clock::now();
    Simulation back = Simulation::from_checkpoint(scene, "/tmp/checkpoint_cost.bin");
    auto t2 = std::chrono::steady_clock::now();
    w.push_back(std::chrono::duration<double>(t1 - t0).count() * 1e3);
    r.push_back(std::chrono::duration<double>(t2 - t1).count() * 1e3);
  }
  std::sort(w.begin(), w.end()); std::sort(r.begin(), r.end());
  std::filesystem::remove("/tmp/checkpoint_cost.bin");
  std::printf("%zu spheres: write median %.1f ms (%.1f-%.1f), read+restore median %.1f ms\n", sim.size(), w[3], w[0], w[6], r[3]);
}
