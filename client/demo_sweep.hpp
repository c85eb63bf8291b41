#pragma once
// The demo sweep built into the binary, so `granpack demo` works from any directory.
// examples/demo-sweep.json holds the same sweep (a test checks they agree).
namespace granpack::cli {
const char* embedded_demo_sweep();
}
