#pragma once
// SHA-256 (FIPS 180-4): names a run by its canonical parameters (the service) and pins a
// scene's initial file by its contents (initial.sha256).
#include <string>
#include <string_view>

namespace granpack {

std::string sha256_hex(std::string_view data);  // 64 lower-case hex digits

}  // namespace granpack
