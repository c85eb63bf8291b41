#!/usr/bin/env bash
# Installs the Debian packages granpack needs and builds it (Release) into ./build.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)"
