#!/usr/bin/env bash
# The main job of the engine: the paper's Gaussian scene (5000 spheres, paper-fast, ε = 0)
# from placement until settled. Prints φ, z and the cost with the machine it ran on.
# usage: bench/main_job.sh [SCENE.json] [OUTDIR]
# env:   GRANPACK (the binary; default build/granpack, built by deploy/build.sh if missing).
#        Paths given are taken from the calling folder.
set -euo pipefail
absolute() { case $1 in /*) echo "$1" ;; *) echo "$PWD/$1" ;; esac; }
# A binary given by name alone is looked up on PATH, as the other scripts do.
binary() {
  case $1 in
    */*) absolute "$1" ;;
    *) if command -v "$1" > /dev/null; then command -v "$1"; elif [ -x "$1" ]; then absolute "$1"; else echo "$1"; fi ;;
  esac
}
scene=$(absolute "${1:-$(dirname "$0")/../examples/paper-fast-gaussian.json}")
out=$(absolute "${2:-$(mktemp -d)/main-job}")
gp=${GRANPACK:+$(binary "$GRANPACK")}
cd "$(dirname "$0")/.."
if [ -z "$gp" ]; then
  [ -x build/granpack ] || bash deploy/build.sh
  gp=build/granpack
fi
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "command: $gp run $scene --out $out --force --progress-every 30"
/usr/bin/time -f "cpu user %U s, wall %e s, peak RSS %M KB" "$gp" run "$scene" --out "$out" --force --progress-every 30
