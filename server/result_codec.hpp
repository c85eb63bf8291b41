#pragma once
// The figures of a finished run as the service keeps them, and their JSON form on the wire
// (a remote worker posts it; the local pool skips the JSON).
#include <string>
#include <nlohmann/json.hpp>

#include "granpack/simulation.hpp"
#include "store.hpp"

namespace granpack::service {

StoredResult stored_result_from(const RunResult& r, const std::string& host, const std::string& worker);

nlohmann::json to_wire(const StoredResult& r);
// Throws InputError naming the field for a missing or mistyped value, or one check_result_figures refuses.
StoredResult stored_result_from_wire(const nlohmann::json& j);

// Throws InputError naming the field when a figure is one no run reports: not finite, a
// fraction outside [0, 1], a count, time or energy below zero, a dt not above zero, a series
// whose times go back.
void check_result_figures(const StoredResult& r);

}  // namespace granpack::service
