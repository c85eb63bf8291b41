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
// Throws InputError naming the field for a missing, mistyped or non-finite value.
StoredResult stored_result_from_wire(const nlohmann::json& j);

// Throws InputError when a figure the store needs is not finite.
void check_finite(const StoredResult& r);

}  // namespace granpack::service
