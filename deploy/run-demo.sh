#!/usr/bin/env bash
# Installs, builds and runs the main job on the embedded defaults: a local server with a local
# SQLite database and worker pool, the demo sweep, a progress line and the φ/z table.
set -euo pipefail
cd "$(dirname "$0")/.."
bash deploy/build.sh
exec ./build/granpack demo "$@"
