#pragma once
// Files a finished run leaves: result.json, series.csv, rdf.csv, final.xyz (extended XYZ for
// OVITO) and final.data (LAMMPS data file, atom_style sphere, SI units).
#include <filesystem>
#include <string>

#include "granpack/simulation.hpp"

namespace granpack::cli {

void write_run_outputs(const std::filesystem::path& dir, const Scene& scene, const RunResult& result);
void write_lammps_data(const std::filesystem::path& file, const Scene& scene, const Packing& p);
void write_xyz(const std::filesystem::path& file, const Scene& scene, const Packing& p, double time);
std::string summary_table(const Scene& scene, const RunResult& result);

}  // namespace granpack::cli
