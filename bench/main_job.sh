#!/usr/bin/env bash
# The main job of the engine: the paper's Gaussian scene (5000 spheres, paper-fast, ε = 0)
# from placement until settled. Prints φ, z and the cost with the machine it ran on.
# usage: bench/main_job.sh [SCENE.json] [OUTDIR]
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-examples/paper-fast-gaussian.json}
out=${2:-$(mktemp -d)/main-job}
[ -x build/granpack ] || bash deploy/build.sh
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "command: build/granpack run $scene --out $out --force"
/usr/bin/time -f "cpu user %U s, wall %e s, peak RSS %M KB" build/granpack run "$scene" --out "$out" --force --progress-every 30
