// Scene specification: units, strict validation, presets, merging, canonical JSON, the
// configuration-file reader and the schema/parser agreement.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "granpack/configuration_file.hpp"
#include "granpack/errors.hpp"
#include "granpack/input_file.hpp"
#include "granpack/scene.hpp"
#include "granpack/units.hpp"

namespace granpack {
namespace {

using json = nlohmann::json;

const std::string kData = GRANPACK_TEST_DATA_DIR;
const std::string kExamples = GRANPACK_EXAMPLES_DIR;
const std::string kSchema = std::string(GRANPACK_SOURCE_DIR) + "/schema/scene.schema.json";

std::string data(const std::string& name) { return kData + "/" + name; }

// A scene of engine defaults with one value set at a JSON pointer ("/material/poisson_ratio").
json with(const std::string& pointer, const json& value, json base = json::object()) {
  base[json::json_pointer(pointer)] = value;
  return base;
}

// The InputError parse_scene throws for `j`, checked to name `field` and to contain every
// fragment (the value given, the allowed range, ...).
InputError expect_rejected(const json& j, const std::string& field, const std::vector<std::string>& fragments,
                           const std::string& base_dir = ".") {
  SCOPED_TRACE(j.dump());
  try {
    parse_scene(j, base_dir);
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), field) << e.what();
    for (const auto& f : fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << "'" << f << "' not in: " << e.what();
    return e;
  }
  ADD_FAILURE() << "parse_scene accepted it";
  return InputError("", "");
}

json file_scene(const std::string& path) {
  return {{"initial", {{"type", "file"}, {"path", path}, {"length_unit", "um"}, {"velocity_unit", "mm/s"}}}};
}

// ---- units --------------------------------------------------------------------------------

TEST(Units, ParsesEveryUnitOfEveryDimension) {
  struct Case {
    const char* text;
    Dimension d;
    double si;
  };
  const Case cases[] = {
      {"7 um", Dimension::Length, 7e-6},          {"7um", Dimension::Length, 7e-6},
      {"7 \xC2\xB5m", Dimension::Length, 7e-6},   {"7 \xCE\xBCm", Dimension::Length, 7e-6},
      {"2 m", Dimension::Length, 2.0},            {"3 mm", Dimension::Length, 3e-3},
      {"  40 nm ", Dimension::Length, 40e-9},     {"1e-3 m", Dimension::Length, 1e-3},
      {"1.5 s", Dimension::Time, 1.5},            {"40 ms", Dimension::Time, 40e-3},
      {"0.05 us", Dimension::Time, 0.05e-6},      {"0.05 \xC2\xB5s", Dimension::Time, 0.05e-6},
      {"2 ns", Dimension::Time, 2e-9},            {"1 J", Dimension::Energy, 1.0},
      {"10 uJ", Dimension::Energy, 10e-6},        {"10 \xC2\xB5J", Dimension::Energy, 10e-6},
      {"3 nJ", Dimension::Energy, 3e-9},          {"3 pJ", Dimension::Energy, 3e-12},
      {"3 fJ", Dimension::Energy, 3e-15},         {"5 aJ", Dimension::Energy, 5e-18},
      {"5 zJ", Dimension::Energy, 5e-21},         {"1e8 Pa", Dimension::Pressure, 1e8},
      {"100 kPa", Dimension::Pressure, 1e5},      {"2 MPa", Dimension::Pressure, 2e6},
      {"70 GPa", Dimension::Pressure, 70e9},      {"1e8 N/m2", Dimension::Pressure, 1e8},
      {"795.8 kg/m3", Dimension::Density, 795.8}, {"2.5 g/cm3", Dimension::Density, 2500.0},
      {"2.5 g/cm^3", Dimension::Density, 2500.0}, {"2.5 g/cm\xC2\xB3", Dimension::Density, 2500.0},
      {"9.81 m/s2", Dimension::Acceleration, 9.81}, {"-9.81 m/s\xC2\xB2", Dimension::Acceleration, -9.81},
      {"0.044 m/s", Dimension::Velocity, 0.044},  {"44 mm/s", Dimension::Velocity, 0.044},
      {"44000 um/s", Dimension::Velocity, 0.044}, {"+3 um", Dimension::Length, 3e-6},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    // Exactly the double of the SI decimal: the unit shifts the decimal exponent, no rounding.
    EXPECT_EQ(parse_quantity_text(c.text, c.d, "f"), c.si);
    EXPECT_EQ(parse_quantity(json(c.text), c.d, "f"), c.si);
  }
  EXPECT_EQ(parse_quantity(json(7e-6), Dimension::Length, "f"), 7e-6);  // numbers are SI
  for (Dimension d : {Dimension::Length, Dimension::Time, Dimension::Energy, Dimension::Pressure,
                      Dimension::Density, Dimension::Acceleration, Dimension::Velocity})
    for (const auto& unit : unit_names(d)) {
      EXPECT_EQ(unit_dimension(unit), d) << unit;
      EXPECT_TRUE(unit_factor(unit, d).has_value()) << unit;
    }
}

void expect_quantity_error(const json& value, Dimension d, const std::vector<std::string>& fragments) {
  SCOPED_TRACE(value.dump());
  try {
    parse_quantity(value, d, "box.lx");
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "box.lx");
    for (const auto& f : fragments) EXPECT_NE(std::string(e.what()).find(f), std::string::npos) << e.what();
  }
}

TEST(Units, RejectsWrongDimensionUnknownUnitsAndNonNumbers) {
  expect_quantity_error("5 s", Dimension::Length, {"'5 s'", "is a time, not a length", "um"});
  expect_quantity_error("5 aJ", Dimension::Time, {"'5 aJ'", "energy"});
  expect_quantity_error("2 m/s", Dimension::Acceleration, {"'2 m/s'", "velocity"});
  expect_quantity_error("5 furlong", Dimension::Length, {"'5 furlong'", "unknown unit"});
  expect_quantity_error("5", Dimension::Length, {"'5'", "no unit"});
  expect_quantity_error("um", Dimension::Length, {"'um'", "does not start with a number"});
  expect_quantity_error("abc um", Dimension::Length, {"'abc um'"});
  expect_quantity_error("nan um", Dimension::Length, {"'nan um'", "not a finite number"});
  expect_quantity_error("inf um", Dimension::Length, {"'inf um'", "not a finite number"});
  expect_quantity_error("-infinity m", Dimension::Length, {"'-infinity m'", "not a finite number"});
  expect_quantity_error("1e400 m", Dimension::Length, {"'1e400 m'", "beyond a double's range"});
  expect_quantity_error("1e-400 um", Dimension::Length, {"'1e-400 um'", "beyond a double's range"});
  expect_quantity_error("5 MM", Dimension::Length, {"unknown unit"});  // units are case-sensitive
  expect_quantity_error(true, Dimension::Length, {"boolean"});
  expect_quantity_error(json::array({1, 2}), Dimension::Length, {"array"});
  expect_quantity_error(std::numeric_limits<double>::quiet_NaN(), Dimension::Length, {"nan", "not a finite number"});
  expect_quantity_error(std::numeric_limits<double>::infinity(), Dimension::Length, {"inf"});
  EXPECT_THROW(parse_number(json("0.3"), "material.friction"), InputError);
  EXPECT_EQ(parse_number(json(0.3), "material.friction"), 0.3);
}

TEST(Units, FormatsNumbersShortestAndDescribesGivenValues) {
  EXPECT_EQ(format_number(0.7), "0.7");
  EXPECT_EQ(format_number(-1), "-1");
  EXPECT_EQ(format_number(1e-05), "1e-05");
  EXPECT_EQ(format_number(std::numeric_limits<double>::infinity()), "inf");
  EXPECT_EQ(describe_quantity(json("10 um"), 1e-5, Dimension::Length), "10 um (= 1e-05 m)");
  EXPECT_EQ(describe_quantity(json(1e-5), 1e-5, Dimension::Length), "1e-05 m");
}

// ---- validation: one test per kind of bad input -----------------------------------------

TEST(SceneValidation, DefaultsAreAValidScene) {
  const Scene s = parse_scene(json::object());
  EXPECT_EQ(s, Scene{});
  EXPECT_EQ(parse_scene(to_json(Scene{})), Scene{});
}

TEST(SceneValidation, UnknownTopLevelField) {
  expect_rejected({{"colour", "red"}}, "colour", {"unknown field", "allowed fields:", "size_distribution", "outputs"});
}

TEST(SceneValidation, UnknownNestedField) {
  expect_rejected(with("/material/stiffness", 1e8), "material.stiffness",
                  {"unknown field", "youngs_modulus, poisson_ratio, density, damping_time, friction, rolling_friction"});
  expect_rejected(with("/run/until_settled/patience", 3), "run.until_settled.patience", {"unknown field", "max_time"});
  expect_rejected(with("/box/lw", 1e-4), "box.lw", {"allowed fields: lx, ly, lz"});
  // Through a preset, too: overrides are checked as strictly as whole scenes.
  expect_rejected({{"preset", "paper-fast"}, {"cohesion", {{"epsilon_aJ", 5}}}}, "cohesion.epsilon_aJ", {"unknown field"});
}

TEST(SceneValidation, WrongTypes) {
  expect_rejected({{"n", "many"}}, "n", {"expected an integer", "\"many\""});
  expect_rejected({{"n", 5000.5}}, "n", {"5000.5", "not an integer"});
  expect_rejected({{"box", 5}}, "box", {"expected an object", "5"});
  expect_rejected(with("/outputs/rdf", "yes"), "outputs.rdf", {"true or false", "\"yes\""});
  expect_rejected({{"gravity", {0, -9.81}}}, "gravity", {"3 accelerations", "[0,-9.81]"});
  expect_rejected({{"name", 12}}, "name", {"a string", "12"});
  expect_rejected(with("/material/poisson_ratio", "0.3"), "material.poisson_ratio", {"plain number", "\"0.3\""});
  expect_rejected({{"dt", true}}, "dt", {"\"auto\" or a time", "true"});
  expect_rejected({{"seed", -3}}, "seed", {"-3"});
  expect_rejected({{"preset", 3}}, "preset", {"preset name", "3"});
  expect_rejected(json::array({1, 2}), "scene", {"a JSON object"});
}

TEST(SceneValidation, NanAndInfinity) {
  expect_rejected(with("/box/lx", "nan um"), "box.lx", {"'nan um'", "not a finite number"});
  expect_rejected(with("/box/lx", "inf um"), "box.lx", {"'inf um'", "not a finite number"});
  expect_rejected(with("/cohesion/epsilon", "inf aJ"), "cohesion.epsilon", {"'inf aJ'"});
  expect_rejected(with("/material/friction", "nan"), "material.friction", {"\"nan\""});
  // JSON text cannot hold NaN, but a json value built in code can.
  expect_rejected(with("/material/friction", std::numeric_limits<double>::quiet_NaN()), "material.friction",
                  {"nan", "not a finite number"});
  expect_rejected(with("/gravity", json::array({0.0, 0.0, -std::numeric_limits<double>::infinity()})), "gravity[2]",
                  {"-inf"});
}

TEST(SceneValidation, ZeroOrNegativeRadius) {
  expect_rejected(with("/size_distribution/r_min", 0), "size_distribution.r_min", {"0 m", "(0, inf) m"});
  expect_rejected(with("/size_distribution/r_min", "-1 um"), "size_distribution.r_min", {"-1 um", "(0, inf)"});
  expect_rejected(with("/size_distribution/r_max", "-7 um"), "size_distribution.r_max", {"-7 um"});
}

TEST(SceneValidation, RminNotBelowRmax) {
  json j = with("/size_distribution/r_min", "7 um");
  expect_rejected(with("/size_distribution/r_max", "7 um", j), "size_distribution.r_min", {"7e-06", "r_max = 7e-06"});
  j = with("/size_distribution/r_min", "8 um");
  expect_rejected(j, "size_distribution.r_min", {"8e-06", "not smaller than r_max"});
}

TEST(SceneValidation, BoxSmallerThanLargestSphere) {
  expect_rejected(with("/box/lx", "10 um"), "box.lx",
                  {"10 um (= 1e-05 m)", "2·r_max = 1.4e-05 m", "box smaller than the largest sphere"});
  expect_rejected(with("/box/lz", 1.4e-5), "box.lz", {"1.4e-05", "box smaller than the largest sphere"});
  expect_rejected(with("/box/ly", "-1 um"), "box.ly", {"-1 um", "(0, inf)"});
  // Raising r_max makes the default box too small.
  expect_rejected(with("/size_distribution/r_max", "45 um"), "box.lx", {"2·r_max = 9e-05 m"});
}

TEST(SceneValidation, NegativeEpsilon) {
  expect_rejected(with("/cohesion/epsilon", "-5 aJ"), "cohesion.epsilon", {"-5 aJ (= -5e-18 J)", "[0, inf) J"});
  EXPECT_EQ(parse_scene(with("/cohesion/epsilon", "5 aJ")).cohesion.epsilon, 5e-18);
}

TEST(SceneValidation, PoissonRatioOutsideRange) {
  expect_rejected(with("/material/poisson_ratio", 0.7), "material.poisson_ratio",
                  {"material.poisson_ratio: 0.7 is outside the allowed range (-1, 0.5)"});
  expect_rejected(with("/material/poisson_ratio", 0.5), "material.poisson_ratio", {"0.5 is outside", "(-1, 0.5)"});
  expect_rejected(with("/material/poisson_ratio", -1.5), "material.poisson_ratio", {"-1.5 is outside", "(-1, 0.5)"});
  expect_rejected(with("/material/poisson_ratio", -1), "material.poisson_ratio", {"-1 is outside"});
  EXPECT_EQ(parse_scene(with("/material/poisson_ratio", -0.99)).material.poisson_ratio, -0.99);
  EXPECT_EQ(parse_scene(with("/material/poisson_ratio", 0.49)).material.poisson_ratio, 0.49);
}

TEST(SceneValidation, OtherRanges) {
  struct Case {
    const char* pointer;
    json value;
    const char* field;
    std::vector<std::string> fragments;
  };
  const std::vector<Case> cases = {
      {"/n", 0, "n", {"0 is outside the allowed range [1, 100000000]"}},
      // Parsed JSON text holds non-negative numbers as unsigned: the lower bound must hold too.
      {"/n", json::parse("0"), "n", {"0 is outside the allowed range [1, 100000000]"}},
      {"/n", -5, "n", {"-5"}},
      {"/n", 200000000, "n", {"200000000", "[1, 100000000]"}},
      {"/n", 1e9, "n", {"1e+09 is outside"}},
      {"/material/youngs_modulus", 0, "material.youngs_modulus", {"0 Pa", "(0, inf) Pa"}},
      {"/material/youngs_modulus", "-1 MPa", "material.youngs_modulus", {"-1 MPa"}},
      {"/material/density", "0 g/cm3", "material.density", {"0 g/cm3", "(0, inf) kg/m3"}},
      {"/material/friction", -0.1, "material.friction", {"-0.1", "[0, inf)"}},
      {"/material/rolling_friction", -0.002, "material.rolling_friction", {"-0.002"}},
      {"/material/damping_time", "-0.05 us", "material.damping_time", {"-0.05 us", "[0, inf) s"}},
      {"/dt", 0, "dt", {"0 s", "(0, inf) s"}},
      {"/dt", "-1 ns", "dt", {"-1 ns"}},
      {"/dt", "automatic", "dt", {"'automatic'"}},
      {"/dt_safety_factor", 0, "dt_safety_factor", {"0 is outside the allowed range (0, 1]"}},
      {"/dt_safety_factor", 1.5, "dt_safety_factor", {"1.5", "(0, 1]"}},
      {"/cohesion/cutoff_factor", 1, "cohesion.cutoff_factor", {"1 is outside", "(1, inf)"}},
      {"/skin", "-0.1 um", "skin", {"-0.1 um", "[0, inf) m"}},
      {"/sample_interval", 0, "sample_interval", {"0 s", "(0, inf)"}},
      {"/inner_box_margin", "-5 um", "inner_box_margin", {"-5 um", "[0, inf)"}},
      {"/inner_box_margin", "40 um", "inner_box_margin", {"4e-05", "no inner measurement box"}},
      {"/contact_tolerance", -0.01, "contact_tolerance", {"-0.01", "[0, 1)"}},
      {"/rdf/shell_width", 0, "rdf.shell_width", {"0 m"}},
      {"/rdf/shells", 0, "rdf.shells", {"0 is outside"}},
      {"/threads", 0, "threads", {"0 is outside", "[1, 4096]"}},
      {"/checkpoint_every", -1, "checkpoint_every", {"-1"}},
      {"/initial/max_tries", 0, "initial.max_tries", {"0 is outside"}},
      {"/size_distribution/std_dev", 0, "size_distribution.std_dev", {"0 m", "(0, inf)"}},
      {"/size_distribution/std_dev", "-1.5 um", "size_distribution.std_dev", {"-1.5 um"}},
      {"/size_distribution/type", "lognormal", "size_distribution.type", {"'lognormal'", "levy-I"}},
      {"/initial/type", "lattice", "initial.type", {"'lattice'", "placement, file"}},
      {"/run/until_settled/phi_change", 0, "run.until_settled.phi_change", {"0 is outside", "(0, 1]"}},
      {"/run/until_settled/kinetic_energy_per_particle", "-1 zJ", "run.until_settled.kinetic_energy_per_particle",
       {"-1 zJ"}},
      {"/run/until_settled/min_time", "50 ms", "run.until_settled.min_time", {"0.05 s", "max_time = 0.04 s"}},
      {"/run/until_settled/max_time", "0.1 ms", "run.until_settled.min_time", {"0.001 s (the default)", "max_time = 1e-04 s"}},
      {"/run/until_settled/window", "50 ms", "run.until_settled.window", {"0.05 s", "longer than max_time"}},
      {"/run/until_settled/max_time", 0, "run.until_settled.max_time", {"0 s"}},
  };
  for (const auto& c : cases) expect_rejected(with(c.pointer, c.value), c.field, c.fragments);

  expect_rejected({{"run", {{"time", "1 ms"}, {"steps", 10}}}}, "run", {"exactly one", "time, steps"});
  expect_rejected({{"run", json::object()}}, "run", {"exactly one", "none"});
  expect_rejected(with("/run/time", "-1 ms"), "run.time", {"-1 ms"});
  expect_rejected(with("/run/steps", -1), "run.steps", {"-1 is outside"});
  EXPECT_EQ(parse_scene(with("/run/steps", 0)).run.steps, 0);  // 0 steps: export the initial packing
}

TEST(SceneValidation, DistributionParameters) {
  const json levy_i = {{"type", "levy-I"}};
  expect_rejected({{"size_distribution", {{"type", "levy-I"}, {"mean", "4 um"}}}}, "size_distribution.mean",
                  {"does not apply to type 'levy-I'", "location, scale"});
  expect_rejected({{"size_distribution", {{"type", "uniform"}, {"scale", "1 um"}}}}, "size_distribution.scale",
                  {"does not apply to type 'uniform'", "none"});
  expect_rejected({{"size_distribution", {{"type", "gaussian"}, {"location", 0}}}}, "size_distribution.location",
                  {"does not apply to type 'gaussian'"});
  expect_rejected({{"size_distribution", {{"type", "levy"}, {"location", 0}}}}, "size_distribution.scale",
                  {"required for type 'levy'"});
  expect_rejected({{"size_distribution", {{"type", "levy"}, {"location", 0}, {"scale", 0}}}},
                  "size_distribution.scale", {"0 m", "(0, inf)"});
  expect_rejected({{"size_distribution", {{"type", "levy"}, {"location", "-2 um"}, {"scale", "-0.5 um"}}}},
                  "size_distribution.scale", {"-0.5 um"});
  expect_rejected({{"size_distribution", {{"type", "levy"}, {"location", "1 um"}, {"scale", "0.5 um"}}}},
                  "size_distribution.location", {"1 um (= 1e-06 m)", "not below r_min = 1e-06 m"});
  expect_rejected({{"size_distribution", {{"type", "levy-II"}, {"location", "3 um"}}}}, "size_distribution.location",
                  {"3 um", "not below r_min"});
  // A Gaussian far from the range leaves no probability in it: caught before any work.
  try {
    parse_scene({{"size_distribution", {{"mean", "1 m"}, {"std_dev", "1 um"}}}});
    ADD_FAILURE() << "accepted a Gaussian with no mass in [r_min, r_max]";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field().rfind("size_distribution.", 0), 0u) << e.what();
  }

  const Scene custom =
      parse_scene({{"size_distribution", {{"type", "levy"}, {"location", "-0.5 um"}, {"scale", "1 um"}}}});
  EXPECT_EQ(custom.size_distribution.kind, DistributionKind::Levy);
  EXPECT_EQ(custom.size_distribution.name, "levy");
  EXPECT_EQ(custom.size_distribution.location, -0.5e-6);
  EXPECT_EQ(custom.size_distribution.scale, 1e-6);
  const Scene named = parse_scene({{"size_distribution", levy_i}});
  EXPECT_EQ(named.size_distribution, named_distribution("levy-I"));
}

TEST(SceneValidation, UnknownPreset) {
  expect_rejected({{"preset", "paper-slow"}}, "preset", {"'paper-slow'", "paper-literal, paper, paper-fast"});
  EXPECT_THROW(preset_json("PAPER"), InputError);
}

// Placement is refused before it starts where the spheres, all at r_min at least, need more
// than the box's volume.
TEST(Scene, MoreSpheresThanTheBoxHoldsAreRefusedAtOnce) {
  const json j = {{"preset", "paper-fast"}, {"n", 100000}, {"box", {{"lx", "30 um"}, {"ly", "30 um"}, {"lz", "40 um"}}}};
  try {
    parse_scene(j);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "n");
    EXPECT_NE(std::string(e.what()).find("times the box's volume"), std::string::npos) << e.what();
  }
  json fits = j;
  fits["n"] = 100;
  EXPECT_NO_THROW(parse_scene(fits));
}

// initial.sha256 pins a file scene to its file's contents: checked where the file is read,
// kept by to_json, refused in a placement scene or when not a SHA-256.
TEST(Scene, AFilePinnedBySha256IsCheckedWhereItIsRead) {
  const auto path = std::filesystem::temp_directory_path() / "granpack_test_scene_pinned.txt";
  std::ofstream(path) << "10 10 10 2\n";  // µm (file_scene's unit)
  const std::string abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";  // SHA-256 of "abc"
  json j = file_scene(path.string());
  j["initial"]["sha256"] = abc;
  EXPECT_THROW(parse_scene(j), InputError);
  std::ofstream(path, std::ios::trunc) << "abc";  // not a packing: the digest is checked first
  try {
    parse_scene(j);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(e.field(), "initial.sha256") << e.what();  // the digest matched; the contents are no packing
  }
  std::ofstream(path, std::ios::trunc) << "10 10 10 2\n";
  try {
    parse_scene(j);
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "initial.sha256");
    EXPECT_NE(std::string(e.what()).find("has changed since this scene was written"), std::string::npos) << e.what();
  }
  j["initial"].erase("sha256");
  const Scene plain = parse_scene(j);
  EXPECT_TRUE(plain.initial.sha256.empty());
  EXPECT_FALSE(to_json(plain)["initial"].contains("sha256"));
  for (const std::string& bad : {std::string("ABC"), std::string(64, 'g'), std::string(63, 'a')}) {
    j["initial"]["sha256"] = bad;
    try {
      parse_scene(j);
      ADD_FAILURE() << bad;
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), "initial.sha256") << e.what();
    }
  }
  const json placement = {{"preset", "paper-fast"}, {"initial", {{"type", "placement"}, {"sha256", abc}}}};
  EXPECT_THROW(parse_scene(placement), InputError);
  std::filesystem::remove(path);
}

// ---- configuration files -----------------------------------------------------------------

TEST(ConfigurationFile, ReadsPositionsRadiiVelocitiesAndSpinsInTheirUnits) {
  const Packing p = read_configuration_file(data("config_valid.txt"), Box{}, 1e-6, 1e-3);
  ASSERT_EQ(p.size(), 5u);
  EXPECT_NEAR(p.position[1].x(), 20e-6, 1e-20);
  EXPECT_NEAR(p.radius[1], 3e-6, 1e-20);
  EXPECT_NEAR(p.radius[2], 1.5e-6, 1e-20);
  ASSERT_EQ(p.velocity.size(), 5u);
  ASSERT_EQ(p.spin.size(), 5u);
  EXPECT_EQ(p.velocity[0], Vec3::Zero());  // 4-number lines in a file with velocities
  EXPECT_NEAR(p.velocity[3].y(), 2e-3, 1e-18);
  EXPECT_NEAR(p.velocity[4].x(), -4e-3, 1e-18);
  EXPECT_EQ(p.spin[3], Vec3(100, 200, 300));  // rad/s, not scaled
  EXPECT_EQ(p.spin[4].z(), -10);

  const Scene s = parse_scene(file_scene(data("config_valid.txt")));
  EXPECT_EQ(s.n, 5);  // n left out: taken from the file
  EXPECT_EQ(s.initial.kind, InitialConfiguration::Kind::File);
  EXPECT_EQ(s.initial.length_unit, 1e-6);
  EXPECT_EQ(s.initial.velocity_unit, 1e-3);
  EXPECT_TRUE(std::filesystem::path(s.initial.path).is_absolute());
}

TEST(ConfigurationFile, RelativePathsResolveAgainstTheBaseDirectory) {
  const Scene s = parse_scene(file_scene("config_valid.txt"), kData);
  EXPECT_EQ(std::filesystem::path(s.initial.path),
            std::filesystem::weakly_canonical(std::filesystem::path(kData) / "config_valid.txt"));
  expect_rejected(file_scene("config_valid.txt"), "initial.path", {"cannot open"}, "/nonexistent-dir");
}

// Scene files: too deep a nesting and numbers beyond a double are errors naming the file,
// without the JSON library's tags; a name that would reach a terminal as control characters,
// an empty run merged into a preset's and a path holding NUL are refused.
TEST(SceneFiles, MalformedDocumentsAndValuesAreInputErrors) {
  const std::string path = (std::filesystem::temp_directory_path() / ("granpack-deep-" + std::to_string(::getpid()))).string();
  for (const auto& [text, fragment] : std::vector<std::pair<std::string, std::string>>{
           {std::string(200000, '[') + std::string(200000, ']'), "deeper than 64 levels"},
           {"{\"preset\": \"paper-fast\", \"name\": " + std::string(100, '[') + std::string(100, ']') + "}", "deeper than 64 levels"},
           {R"({"n": 1e400})", "is not valid JSON: number overflow"},
           {"{\"n\": ", "is not valid JSON: "},
           {R"({"n": 100, "box": {"lx": 1, "ly": 2, "lx": 3}})", "gives \"box.lx\" twice"},
           {R"({"n": 100, "grid": [{"a": 1}, {"a": 2}], "n": 5000})", "gives \"n\" twice"},
           {R"({"grid": {"d": [1, [2], {"label": "a"}, {"type": "x", "label": "b", "label": "c"}]}})",
            "gives \"grid.d[3].label\" twice"}}) {
    std::ofstream(path) << text;
    try {
      read_json_input_file(path, "scene");
      ADD_FAILURE() << fragment << ": accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), "scene");
      EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).find("[json.exception"), std::string::npos) << e.what();
    }
  }
  std::ofstream(path) << std::string(64, '[') + std::string(64, ']');
  EXPECT_NO_THROW(read_json_input_file(path, "scene")) << "64 levels are read";
  std::filesystem::remove(path);
  expect_rejected({{"preset", "paper-fast"}, {"name", "a\nb\x1b[31mred"}}, "name", {"control characters"});
  expect_rejected({{"preset", "paper-fast"}, {"run", json::object()}}, "run", {"got none"});
  expect_rejected(file_scene(std::string("a\0b", 3)), "initial.path", {"NUL"});
}

// "../bed.txt" from a folder reached through a symbolic link is the file beside the link's
// target, as the shell opens it; by the letters ("link/.." dropped) it would be another.
TEST(ConfigurationFile, RelativePathsResolveThroughSymbolicLinks) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("granpack-links-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "real" / "scenes");
  fs::create_directory_symlink(dir / "real" / "scenes", dir / "link");
  fs::copy_file(data("config_valid.txt"), dir / "real" / "config_valid.txt");
  const Scene s = parse_scene(file_scene("../config_valid.txt"), (dir / "link").string());
  EXPECT_EQ(fs::path(s.initial.path), fs::weakly_canonical(dir / "real" / "config_valid.txt"));
  EXPECT_EQ(s.n, 5);
  fs::remove_all(dir);
}

TEST(ConfigurationFile, OverlappingSpheresNameBothLines) {
  expect_rejected(file_scene(data("config_overlap.txt")), "initial.path:7",
                  {"sphere at (3.3e-05, 1e-05, 1e-05) m", "overlaps the sphere of line 3 at (3e-05, 1e-05, 1e-05) m",
                   "radii sum 4e-06 m"});
}

TEST(ConfigurationFile, SphereOutsideTheBox) {
  expect_rejected(file_scene(data("config_outside.txt")), "initial.path:4",
                  {"outside the box", "x = [7.3e-05, 8.1e-05] m", "[0, 8e-05] m"});
}

TEST(ConfigurationFile, MalformedLineGivesItsLineNumber) {
  expect_rejected(file_scene(data("config_malformed.txt")), "initial.path:5", {"has 3 numbers", "expected 4"});
  expect_rejected(file_scene(data("config_not_a_number.txt")), "initial.path:2", {"'1O' is not a number"});
  {
    // A token is quoted short and as ASCII: a file's bytes need not be text.
    const std::string path = (std::filesystem::temp_directory_path() / ("granpack-tokens-" + std::to_string(::getpid()))).string();
    std::ofstream(path) << "10 10 10 2\n" << std::string(5000, 'x') << " 10 10 2\n";
    const InputError e = expect_rejected(file_scene(path), "initial.path:2", {"'xxxxxxxxxx", "...' is not a number"});
    EXPECT_LT(std::string(e.what()).size(), 200u) << e.what();
    std::ofstream(path) << "10 10 10 2\n\xff\xfe 10 10 2\n20 20 20 1e-400\n";
    expect_rejected(file_scene(path), "initial.path:2", {"'?\?' is not a number"});
    std::ofstream(path) << "10 10 10 2\n20 20 20 1e-400\n";
    expect_rejected(file_scene(path), "initial.path:2", {"'1e-400' is beyond a double's range"});
    std::filesystem::remove(path);
  }
  expect_rejected(file_scene(data("config_nan.txt")), "initial.path:3", {"'nan' is not finite"});
  expect_rejected(file_scene(data("config_bad_radius.txt")), "initial.path:2", {"radius -1.5 is not positive"});
  expect_rejected(file_scene(data("config_empty.txt")), "initial.path", {"holds no spheres"});
  expect_rejected(file_scene(data("no_such_file.txt")), "initial.path", {"cannot open", "no_such_file.txt"});
}

TEST(ConfigurationFile, CountMustMatchNWhenGiven) {
  json j = file_scene(data("config_valid.txt"));
  j["n"] = 5000;
  expect_rejected(j, "n", {"5000 does not match the 5 spheres"});
  j["n"] = 5;
  EXPECT_EQ(parse_scene(j).n, 5);
  // A preset's n does not count as given: the file decides.
  json p = file_scene(data("config_valid.txt"));
  p["preset"] = "paper-fast";
  EXPECT_EQ(parse_scene(p).n, 5);
}

TEST(ConfigurationFile, RadiiMustLieInTheDistributionRange) {
  json j = file_scene(data("config_valid.txt"));
  j["size_distribution"] = {{"r_max", "6 um"}};
  expect_rejected(j, "size_distribution.r_max", {"6e-06 m", "largest radius in initial.path, 7e-06 m"});
  j["size_distribution"] = {{"r_min", "2 um"}};
  expect_rejected(j, "size_distribution.r_min", {"2e-06 m", "smallest radius in initial.path, 1.5e-06 m"});
}

TEST(ConfigurationFile, FileKeysDoNotMixWithPlacement) {
  expect_rejected(with("/initial/path", "x.txt"), "initial.path", {"applies only to type 'file'"});
  expect_rejected({{"initial", {{"type", "file"}}}}, "initial.path", {"required for type 'file'"});
  json j = file_scene(data("config_valid.txt"));
  j["initial"]["max_tries"] = 10;
  expect_rejected(j, "initial.max_tries", {"applies only to type 'placement'"});
  j = file_scene(data("config_valid.txt"));
  j["initial"]["length_unit"] = "1 s";
  expect_rejected(j, "initial.length_unit", {"'1 s'", "time"});
}

// Random non-overlapping spheres, then a check of the grid search against all pairs.
struct RandomBed {
  Box box{200e-6, 200e-6, 200e-6};
  Packing p;
};

RandomBed random_bed(std::size_t count, std::uint32_t seed) {
  RandomBed bed;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> radius(1e-6, 7e-6), unit(0.0, 1.0);
  while (bed.p.size() < count) {
    const double r = radius(rng);
    const Vec3 x(r + (bed.box.lx - 2 * r) * unit(rng), r + (bed.box.ly - 2 * r) * unit(rng),
                 r + (bed.box.lz - 2 * r) * unit(rng));
    bool free = true;
    for (std::size_t j = 0; j < bed.p.size() && free; ++j)
      free = (x - bed.p.position[j]).norm() >= r + bed.p.radius[j];
    if (!free) continue;
    bed.p.position.push_back(x);
    bed.p.radius.push_back(r);
  }
  return bed;
}

std::string write_bed(const Packing& p, const std::string& name) {
  const auto path = std::filesystem::temp_directory_path() / name;
  std::ofstream out(path);
  out.precision(17);
  for (std::size_t i = 0; i < p.size(); ++i)
    out << p.position[i].x() << ' ' << p.position[i].y() << ' ' << p.position[i].z() << ' ' << p.radius[i] << '\n';
  return path.string();
}

TEST(ConfigurationFile, GridFindsTheSameOverlapsAsAllPairs) {
  RandomBed bed = random_bed(1500, 7);
  const std::string clean = write_bed(bed.p, "granpack_test_scene_clean.txt");
  const Packing read = read_configuration_file(clean, bed.box);
  ASSERT_EQ(read.size(), bed.p.size());
  EXPECT_TRUE(read.velocity.empty());
  EXPECT_TRUE(read.spin.empty());
  for (std::size_t i = 0; i < read.size(); ++i) EXPECT_EQ(read.position[i], bed.p.position[i]);

  // Move single spheres onto others (small onto large, large onto small) and check that the
  // reported lines are the pair that all-pairs finds.
  std::mt19937_64 rng(11);
  for (int trial = 0; trial < 20; ++trial) {
    Packing p = bed.p;
    const std::size_t a = rng() % p.size(), b = rng() % p.size();
    if (a == b) continue;
    const Vec3 dir = Vec3(1, 2, 2).normalized();
    p.position[b] = p.position[a] + 0.5 * (p.radius[a] + p.radius[b]) * dir;
    for (int k = 0; k < 3; ++k) {
      const double side = k == 0 ? bed.box.lx : k == 1 ? bed.box.ly : bed.box.lz;
      p.position[b][k] = std::clamp(p.position[b][k], p.radius[b], side - p.radius[b]);
    }
    std::set<std::size_t> expected_lines;
    for (std::size_t i = 0; i < p.size(); ++i)
      for (std::size_t j = i + 1; j < p.size(); ++j)
        if ((p.position[i] - p.position[j]).norm() < (1 - kConfigurationOverlapTolerance) * (p.radius[i] + p.radius[j])) {
          expected_lines.insert(j + 1);
        }
    const std::string path = write_bed(p, "granpack_test_scene_overlap.txt");
    try {
      read_configuration_file(path, bed.box);
      ADD_FAILURE() << "overlap of lines " << a + 1 << " and " << b + 1 << " not found";
    } catch (const InputError& e) {
      const std::string line = e.field().substr(std::string("initial.path:").size());
      EXPECT_TRUE(expected_lines.count(std::stoul(line))) << e.what();
    }
    std::filesystem::remove(path);
  }
  std::filesystem::remove(clean);
}

TEST(ConfigurationFile, ContactsCompressedBelowTheToleranceAreAccepted) {
  Packing p;
  const double r = 2e-6, squeeze = 0.5 * kConfigurationOverlapTolerance * r;
  p.position = {Vec3(10e-6, 10e-6, r - squeeze), Vec3(10e-6, 10e-6, 3 * r - 2 * squeeze)};
  p.radius = {r, r};
  const std::string path = write_bed(p, "granpack_test_scene_compressed.txt");
  EXPECT_EQ(read_configuration_file(path, Box{}).size(), 2u);
  p.position[1].z() = 3 * r - 4 * squeeze;  // twice the tolerance
  write_bed(p, "granpack_test_scene_compressed.txt");
  EXPECT_THROW(read_configuration_file(path, Box{}), InputError);
  std::filesystem::remove(path);
}

// An extended XYZ file (granpack's final.xyz, OVITO's, ASE's): columns by Properties, in m
// where units=SI(...) says so whatever the length unit asked for plain files; velocities from
// velo, spins from omega (zero where a file has velo alone).
std::string write_text(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() / name;
  std::ofstream(path) << text;
  return path.string();
}

TEST(ConfigurationFile, ReadsExtendedXyzByItsProperties) {
  const std::string lattice = "Lattice=\"2e-05 0 0 0 2e-05 0 0 0 3e-05\" ";
  const std::string path = write_text(
      "granpack_test_scene.xyz",
      "2\n" + lattice +
          "Properties=species:S:1:pos:R:3:radius:R:1:velo:R:3:omega:R:3 Time=0 units=SI(m,m/s,s)\n"
          "S 5e-06 6e-06 7e-06 2e-06 0.001 -0.002 0.003 10 20 30\n"
          "S 1.2e-05 1.3e-05 1.4e-05 1.5e-06 0 0 0 0 0 -5\n");
  const Box box{20e-6, 20e-6, 30e-6};
  for (double length_unit : {1.0, 1e-6}) {  // units=SI: the scene's unit for plain files is not applied
    const Packing p = read_configuration_file(path, box, length_unit, length_unit);
    ASSERT_EQ(p.size(), 2u);
    EXPECT_EQ(p.position[0], Vec3(5e-6, 6e-6, 7e-6));
    EXPECT_EQ(p.radius[1], 1.5e-6);
    ASSERT_EQ(p.velocity.size(), 2u);
    EXPECT_EQ(p.velocity[0], Vec3(0.001, -0.002, 0.003));
    EXPECT_EQ(p.spin[0], Vec3(10, 20, 30));
    EXPECT_EQ(p.spin[1], Vec3(0, 0, -5));
  }
  // Columns in another order, no species, no velocities, no units: the plain files' unit.
  const std::string bare = write_text("granpack_test_scene_bare.xyz",
                                      "1\nProperties=radius:R:1:pos:R:3\n2 5 6 7\n");
  const Packing q = read_configuration_file(bare, box, 1e-6);
  ASSERT_EQ(q.size(), 1u);
  EXPECT_EQ(q.position[0], Vec3(5e-6, 6e-6, 7e-6));
  EXPECT_EQ(q.radius[0], 2e-6);
  EXPECT_TRUE(q.velocity.empty());
  // Velocities without spins: spins zero.
  const std::string velo = write_text("granpack_test_scene_velo.xyz",
                                      "1\nProperties=pos:R:3:velo:R:3:radius:R:1 units=SI\n5e-6 6e-6 7e-6 1 2 3 2e-6\n");
  const Packing v = read_configuration_file(velo, box);
  ASSERT_EQ(v.spin.size(), 1u);
  EXPECT_EQ(v.velocity[0], Vec3(1, 2, 3));
  EXPECT_EQ(v.spin[0], Vec3::Zero());
  // The comment line as key=value pairs: a key inside another's quoted value is not a key;
  // blanks around '=', {...} and '...' values, any case of the keys; Origin taken off.
  const std::string pairs = write_text(
      "granpack_test_scene_pairs.xyz",
      "1\nnote=\"converted; Properties=radius:R:1:pos:R:3 units=SI\" properties = pos:R:3:radius:R:1 "
      "LATTICE={2e-5 0 0 0 2e-5 0 0 0 3e-5} origin='-1e-5 -1e-5 0' units=SI(m)\n-5e-6 -4e-6 7e-6 2e-6\n");
  const Packing c = read_configuration_file(pairs, box, 1e-6);
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c.position[0], Vec3(-5e-6 - -1e-5, -4e-6 - -1e-5, 7e-6));  // in m (units=SI), the origin taken off
  EXPECT_EQ(c.radius[0], 2e-6);
  for (const std::string& f : {path, bare, velo, pairs}) std::filesystem::remove(f);
}

TEST(ConfigurationFile, BadExtendedXyzNamesTheLineAndWhy) {
  const Box box{20e-6, 20e-6, 30e-6};
  const std::string atom = "S 5e-06 6e-06 7e-06 2e-06\n";
  const std::string props = "Properties=species:S:1:pos:R:3:radius:R:1";
  const struct {
    std::string text, field, words;
  } cases[] = {
      {"1\nTime=0\n" + atom, "initial.path:2", "no Properties="},
      {"1\nProperties=species:S:1:pos:R:3\n" + atom, "initial.path:2", "names no radius:R:1"},
      {"1\nProperties=pos:R:2:radius:R:1\n1 2 3\n", "initial.path:2", "pos should be R:3"},
      {"1\nProperties=pos:R:3:radius\n" + atom, "initial.path:2", "not a list of name:type:columns"},
      {"2\n" + props + "\n" + atom, "initial.path", "counts 2 atoms on its first line and holds 1"},
      {"1\n" + props + "\n" + atom + atom, "initial.path:4", "past the 1 atoms"},
      {"1\n" + props + "\nS 5e-06 6e-06 7e-06\n", "initial.path:3", "has 4 columns; the XYZ file's Properties name 5"},
      {"1\nLattice=\"1e-05 0 0 0 2e-05 0 0 0 3e-05\" " + props + "\n" + atom, "initial.path:2", "not the scene's"},
      {"1\n" + props + "\nS 5e-06 6e-06 7e-06 -2e-06\n", "initial.path:3", "not positive"},
      {"1\n" + props + "\nS 5e-06 abc 7e-06 2e-06\n", "initial.path:3", "number 3 'abc' is not a number"},
      {"1\nlattice = \"1 0 0 0 1 0 0 0 1\" " + props + "\n" + atom, "initial.path:2", "not the scene's"},
      {"1\nLattice=\"2e-05 0 0 0 2e-05\" " + props + "\n" + atom, "initial.path:2", "is not 9 numbers"},
      {"1\nnote=\"Properties=pos:R:3:radius:R:1\"\n" + atom, "initial.path:2", "no Properties="},
      {"1\nProperties=pos:R:3:radius:R:1 units=SIlly\n5 6 7 2\n", "initial.path:3", "outside the box"},
      {"2\n5e-6 5e-6 5e-6 1e-6\n1e-5 1e-5 1e-5 1e-6\n", "initial.path:2", "lone count, so the file is read as extended XYZ"},
      {"1\n", "initial.path:1", "ends before an XYZ file's comment line"},
      {"1\n" + props + "\n" + atom + "1\n" + props + "\n" + atom, "initial.path:4", "only one frame"},
  };
  for (const auto& c : cases) {
    const std::string path = write_text("granpack_test_scene_bad.xyz", c.text);
    try {
      read_configuration_file(path, box);
      ADD_FAILURE() << "accepted: " << c.text;
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), c.field) << c.text << "\n" << e.what();
      EXPECT_NE(std::string(e.what()).find(c.words), std::string::npos) << c.text << "\n" << e.what();
    }
    std::filesystem::remove(path);
  }
}

// ---- presets ------------------------------------------------------------------------------

TEST(Presets, NamesAndSharedValues) {
  ASSERT_EQ(preset_names(), (std::vector<std::string>{"paper-literal", "paper", "paper-fast"}));
  for (const auto& name : preset_names()) {
    SCOPED_TRACE(name);
    const Scene s = parse_scene({{"preset", name}});
    EXPECT_EQ(s.name, name);
    EXPECT_EQ(s.n, 5000);  // Table 1
    EXPECT_EQ(s.box, (Box{80e-6, 80e-6, 100e-6}));
    EXPECT_EQ(s.size_distribution, named_distribution("gaussian", 1e-6, 7e-6));
    EXPECT_EQ(s.material.poisson_ratio, 0.3);
    EXPECT_EQ(s.material.density, 2500.0 / 3.14159265358979323846);
    EXPECT_EQ(s.material.friction, 0.3);
    EXPECT_EQ(s.material.rolling_friction, 0.002);
    EXPECT_EQ(s.cohesion.epsilon, 0.0);
    EXPECT_EQ(s.cohesion.cutoff_factor, 3.0);
    EXPECT_EQ(s.gravity, Vec3(0, 0, -9.81));
    EXPECT_EQ(s.run.kind, RunLength::Kind::UntilSettled);
    EXPECT_EQ(s.run.time, 40e-3);
    EXPECT_EQ(s.sample_interval, 2e-5);
    EXPECT_EQ(s.skin, 0.5e-6);
    EXPECT_EQ(s.inner_box_margin, 5e-6);
    EXPECT_EQ(s.rdf_shell_width, 0.1e-6);
    EXPECT_EQ(s.rdf_shells, 150);
    EXPECT_EQ(s.initial.kind, InitialConfiguration::Kind::Placement);
    EXPECT_FALSE(s.dt.allow_unstable);
    EXPECT_EQ(s.dt.safety_factor, TimeStep{}.safety_factor);
  }
}

TEST(Presets, TheThreeReadingsOfTableOne) {
  const Scene literal = parse_scene({{"preset", "paper-literal"}});
  EXPECT_EQ(literal.material.youngs_modulus, 1e8);
  EXPECT_EQ(literal.material.damping_time, 0.05);
  EXPECT_FALSE(literal.dt.automatic);
  EXPECT_EQ(literal.dt.value, 1e-6);

  const Scene paper = parse_scene({{"preset", "paper"}});
  EXPECT_EQ(paper.material.youngs_modulus, 1e8);
  EXPECT_EQ(paper.material.damping_time, 0.05e-6);
  EXPECT_TRUE(paper.dt.automatic);

  const Scene fast = parse_scene({{"preset", "paper-fast"}});
  EXPECT_EQ(fast.material.youngs_modulus, 1e5);
  EXPECT_EQ(fast.material.damping_time, 0.05e-6 * std::pow(1e8 / 1e5, 0.4));
  EXPECT_NEAR(fast.material.damping_time, 0.7924e-6, 0.0001e-6);  // design.md §4: ≈ 0.79 µs
  EXPECT_TRUE(fast.dt.automatic);
}

// Restitution of a head-on collision of two equal spheres under eq. 3 (normal force clipped at
// zero), by RK4 on the overlap with ~1e5 steps per contact.
double restitution(const Material& m, double radius, double speed) {
  const double pi = 3.14159265358979323846;
  const double e_star = m.youngs_modulus / (1 - m.poisson_ratio * m.poisson_ratio);
  const double r_eff = radius / 2;
  const double mass_eff = m.density * 4.0 / 3.0 * pi * radius * radius * radius / 2;
  const double k = 2.0 / 3.0 * e_star * std::sqrt(r_eff) / mass_eff;
  const double c = m.damping_time * e_star * std::sqrt(r_eff) / mass_eff;
  const double contact_time = 3.218 * std::pow(k, -0.4) * std::pow(speed, -0.2);  // design.md §5.2
  const double h = contact_time / 1e5;
  const auto accel = [&](double d, double u) {
    return d <= 0 ? 0.0 : -std::max(0.0, k * d * std::sqrt(d) + c * std::sqrt(d) * u);
  };
  double d = 0, u = speed;
  for (long step = 0; step < 10'000'000; ++step) {
    const double k1d = u, k1u = accel(d, u);
    const double k2d = u + h / 2 * k1u, k2u = accel(d + h / 2 * k1d, u + h / 2 * k1u);
    const double k3d = u + h / 2 * k2u, k3u = accel(d + h / 2 * k2d, u + h / 2 * k2u);
    const double k4d = u + h * k3u, k4u = accel(d + h * k3d, u + h * k3u);
    d += h / 6 * (k1d + 2 * k2d + 2 * k3d + k4d);
    u += h / 6 * (k1u + 2 * k2u + 2 * k3u + k4u);
    if (d <= 0) return -u / speed;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

TEST(Presets, PaperFastKeepsTheRestitutionOfPaper) {
  const Material paper = parse_scene({{"preset", "paper"}}).material;
  const Material fast = parse_scene({{"preset", "paper-fast"}}).material;
  // design.md §4: restitution ≈ 0.16 / 0.53 / 0.68 for 1 / 4 / 7 µm pairs at 0.044 m/s.
  const double expected[] = {0.16, 0.53, 0.68};
  const double radii[] = {1e-6, 4e-6, 7e-6};
  for (int i = 0; i < 3; ++i) {
    const double e_paper = restitution(paper, radii[i], 0.044);
    const double e_fast = restitution(fast, radii[i], 0.044);
    EXPECT_NEAR(e_paper, expected[i], 0.01) << radii[i];
    // γn ∝ Y^(-2/5) leaves the dimensionless collision unchanged: equal up to rounding.
    EXPECT_NEAR(e_fast, e_paper, 1e-9) << radii[i];
  }
  // And at another speed, where a wrong exponent would show.
  EXPECT_NEAR(restitution(fast, 2e-6, 0.2), restitution(paper, 2e-6, 0.2), 1e-9);
}

// ---- merging -----------------------------------------------------------------------------

TEST(PresetMerging, ObjectsMergeKeyByKey) {
  const Scene s = parse_scene({{"preset", "paper-fast"}, {"material", {{"friction", 0.5}}}, {"seed", 42}});
  const Scene base = parse_scene({{"preset", "paper-fast"}});
  EXPECT_EQ(s.material.friction, 0.5);
  EXPECT_EQ(s.material.youngs_modulus, 1e5);
  EXPECT_EQ(s.material.damping_time, base.material.damping_time);
  EXPECT_EQ(s.material.rolling_friction, 0.002);
  EXPECT_EQ(s.seed, 42u);
  EXPECT_EQ(s.box, base.box);

  const Scene g = parse_scene({{"preset", "paper"}, {"size_distribution", {{"std_dev", "2 um"}}}});
  EXPECT_EQ(g.size_distribution.name, "gaussian");
  EXPECT_EQ(g.size_distribution.std_dev, 2e-6);
  EXPECT_EQ(g.size_distribution.mean, 4e-6);
}

TEST(PresetMerging, NewDistributionTypeResetsItsParameters) {
  // The preset's Gaussian mean/std_dev must not leak into a Lévy (they would be rejected).
  const Scene s = parse_scene({{"preset", "paper-fast"}, {"size_distribution", {{"type", "levy-I"}}}});
  EXPECT_EQ(s.size_distribution, named_distribution("levy-I", 1e-6, 7e-6));
  const Scene custom = parse_scene({{"preset", "paper"},
                                    {"size_distribution", {{"type", "levy"}, {"location", 0}, {"scale", "1 um"}}}});
  EXPECT_EQ(custom.size_distribution.kind, DistributionKind::Levy);
  EXPECT_EQ(custom.size_distribution.scale, 1e-6);
  EXPECT_EQ(custom.size_distribution.r_max, 7e-6);
}

TEST(PresetMerging, DifferentRunKindReplacesTheRun) {
  const Scene t = parse_scene({{"preset", "paper-fast"}, {"run", {{"time", "1 ms"}}}});
  EXPECT_EQ(t.run.kind, RunLength::Kind::Time);
  EXPECT_EQ(t.run.time, 1e-3);
  const Scene n = parse_scene({{"preset", "paper-fast"}, {"run", {{"steps", 100}}}});
  EXPECT_EQ(n.run.kind, RunLength::Kind::Steps);
  EXPECT_EQ(n.run.steps, 100);
  const Scene u = parse_scene({{"preset", "paper-fast"}, {"run", {{"until_settled", {{"max_time", "10 ms"}}}}}});
  EXPECT_EQ(u.run.kind, RunLength::Kind::UntilSettled);
  EXPECT_EQ(u.run.time, 10e-3);
  EXPECT_EQ(u.run.settle, (SettleCriterion{1e-20, 1e-3, 2e-4, 1e-3}));
}

TEST(PresetMerging, FixedAndAutomaticTimeStep) {
  const Scene literal_auto = parse_scene({{"preset", "paper-literal"}, {"dt", "auto"}});
  EXPECT_TRUE(literal_auto.dt.automatic);
  const Scene fixed = parse_scene({{"preset", "paper-fast"}, {"dt", "20 ns"}, {"allow_unstable", true}});
  EXPECT_FALSE(fixed.dt.automatic);
  EXPECT_EQ(fixed.dt.value, 20e-9);
  EXPECT_TRUE(fixed.dt.allow_unstable);
}

// ---- examples, canonical JSON, schema ------------------------------------------------------

TEST(Examples, EveryExampleSceneParses) {
  const std::vector<std::string> names = {
      "paper-literal-gaussian", "paper-gaussian",       "paper-levy-I",        "paper-levy-II",
      "paper-uniform",          "paper-fast-gaussian",  "paper-fast-levy-I",   "paper-fast-levy-II",
      "paper-fast-uniform"};
  for (const auto& name : names) {
    SCOPED_TRACE(name);
    std::ifstream in(kExamples + "/" + name + ".json");
    ASSERT_TRUE(in.good());
    const json j = json::parse(in);
    const Scene s = parse_scene(j, kExamples);
    EXPECT_EQ(s.name, name);
    const std::string preset = j.at("preset").get<std::string>();
    const std::string type = name.substr(preset.size() + 1);
    EXPECT_EQ(s.size_distribution, named_distribution(type, 1e-6, 7e-6));
    EXPECT_EQ(s.material, parse_scene({{"preset", preset}}).material);
  }
}

TEST(CanonicalJson, RoundTripsExactly) {
  std::vector<Scene> scenes;
  for (const auto& name : preset_names()) scenes.push_back(parse_scene({{"preset", name}}));
  scenes.push_back(parse_scene(json::object()));
  scenes.push_back(parse_scene({{"preset", "paper-fast"},
                                {"size_distribution", {{"type", "levy"}, {"location", "-0.25 um"}, {"scale", "1.5 um"}}},
                                {"cohesion", {{"epsilon", "12.5 aJ"}, {"force_shifted", true}, {"cutoff_factor", 2}}},
                                {"run", {{"steps", 12345}}},
                                {"dt", "3 ns"},
                                {"seed", 18446744073709551615ull},
                                {"gravity", {"1 m/s2", 0, -9.81}},
                                {"outputs", {{"rdf", false}}}}));
  scenes.push_back(parse_scene({{"size_distribution", {{"type", "uniform"}}}, {"run", {{"time", "2.5 ms"}}}}));
  json file = file_scene(data("config_valid.txt"));
  file["preset"] = "paper";
  scenes.push_back(parse_scene(file));
  for (const Scene& s : scenes) {
    SCOPED_TRACE(to_json(s).dump());
    const json canonical = to_json(s);
    const Scene again = parse_scene(canonical);
    EXPECT_EQ(again, s);
    EXPECT_EQ(to_json(again), canonical);
    EXPECT_EQ(parse_scene(json::parse(canonical.dump())), s);  // through text, as stored
    EXPECT_FALSE(canonical.contains("preset"));
  }
}

// Keys parse_scene accepts at a path, read from the list its unknown-field error gives.
std::set<std::string> parser_keys(const std::string& pointer) {
  const std::string probe = "zz_not_a_field";
  json j = json::object();
  if (pointer == "/size_distribution") j["size_distribution"] = {{"type", "gaussian"}};
  if (pointer == "/run" || pointer == "/run/until_settled") j["run"] = {{"until_settled", json::object()}};
  if (pointer == "/initial") j["initial"] = {{"type", "placement"}};
  j[json::json_pointer(pointer + "/" + probe)] = 1;
  try {
    parse_scene(j);
  } catch (const InputError& e) {
    const std::string marker = "allowed fields: ";
    const std::string detail = e.detail();
    const auto at = detail.find(marker);
    if (at == std::string::npos) {
      ADD_FAILURE() << "no key list in: " << e.what();
      return {};
    }
    std::set<std::string> keys;
    std::stringstream list(detail.substr(at + marker.size()));
    for (std::string key; std::getline(list, key, ',');) keys.insert(key.substr(key.find_first_not_of(' ')));
    return keys;
  }
  ADD_FAILURE() << "the probe key was accepted at " << pointer;
  return {};
}

std::set<std::string> schema_keys(const json& schema, const std::string& pointer) {
  const json* node = &schema;
  std::stringstream parts(pointer);
  for (std::string part; std::getline(parts, part, '/');) {
    if (part.empty()) continue;
    node = &node->at("properties").at(part);
  }
  EXPECT_EQ(node->value("additionalProperties", true), false) << pointer;
  std::set<std::string> keys;
  for (const auto& item : node->at("properties").items()) keys.insert(item.key());
  return keys;
}

TEST(Schema, ListsExactlyTheKeysTheParserAccepts) {
  std::ifstream in(kSchema);
  ASSERT_TRUE(in.good()) << kSchema;
  const json schema = json::parse(in);
  EXPECT_EQ(schema.at("$schema"), "https://json-schema.org/draft/2020-12/schema");
  const std::vector<std::string> objects = {"",         "/box",    "/size_distribution", "/material",
                                            "/cohesion", "/initial", "/run",              "/run/until_settled",
                                            "/rdf",     "/outputs"};
  for (const auto& pointer : objects) {
    SCOPED_TRACE(pointer.empty() ? "(top level)" : pointer);
    const auto parser = parser_keys(pointer);
    EXPECT_FALSE(parser.empty());
    EXPECT_EQ(schema_keys(schema, pointer), parser);
  }
  // The canonical JSON is explicit: every key but "preset", and every object checked above.
  std::set<std::string> top = parser_keys("");
  top.erase("preset");
  const json canonical = to_json(parse_scene({{"preset", "paper"}}));
  std::set<std::string> canonical_top;
  for (const auto& item : canonical.items()) canonical_top.insert(item.key());
  EXPECT_EQ(canonical_top, top);
  std::set<std::string> object_keys;
  for (const auto& item : canonical.items())
    if (item.value().is_object()) object_keys.insert("/" + item.key());
  for (const auto& k : object_keys)
    EXPECT_NE(std::find(objects.begin(), objects.end(), k), objects.end()) << k << " is not checked";
  EXPECT_EQ(schema.at("properties").at("preset").at("enum"), json(preset_names()));
}

}  // namespace
}  // namespace granpack
