#pragma once
// SHA-256 (FIPS 180-4), used to name a run by its canonical parameters.
#include <string>
#include <string_view>

namespace granpack::service {

std::string sha256_hex(std::string_view data);  // 64 lower-case hex digits

}  // namespace granpack::service
