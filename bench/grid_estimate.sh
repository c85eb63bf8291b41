#!/usr/bin/env bash
# The wall time of the paper's whole grid (4 distributions × 6 ε × 10 realizations, 5000
# spheres) for `paper-fast` and `paper`, from four sample runs (Gaussian, seed 1, one thread):
#   paper-fast, ε = 0 and ε = 10 aJ, until settled;
#   paper, ε = 0 for its first 0.3 ms and ε = 10 aJ for its first 0.1 ms (a whole `paper`
#   run is ~16× longer: days for the grid).
# Extrapolation: every ε > 0 run costs what the 10 aJ sample costs (the grid has 40 runs at
# ε = 0 and 200 at ε > 0); a `paper` run settles after the same simulated time as the
# `paper-fast` run of the same ε (the same restitution by construction), at paper's own dt,
# each of its steps costing the `paper-fast` run's average CPU time a step (the early-fall
# samples are cheaper than an average step of a whole run, so they give the dt only and a
# lower bound). The grid's wall time on C cores runs C runs at a time.
#
# usage: bench/grid_estimate.sh [WORKDIR]
# env:   GRANPACK (the binary; default the repository's build/granpack, built by
#        deploy/build.sh if missing), CORES (runs in parallel for the wall time, default nproc)
set -euo pipefail
if [ -z "${GRANPACK:-}" ]; then
  root=$(cd "$(dirname "$0")/.." && pwd)
  [ -x "$root/build/granpack" ] || bash "$root/deploy/build.sh" >&2
  GRANPACK=$root/build/granpack
fi
work=${1:-$(mktemp -d -t grid_estimate.XXXXXX)}
mkdir -p "$work"
cores=${CORES:-$(nproc)}
[[ $cores =~ ^[1-9][0-9]*$ ]] || { echo "grid_estimate.sh: CORES is a whole number from 1 up, not '$cores'" >&2; exit 2; }

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "command: GRANPACK=$GRANPACK CORES=$cores bench/grid_estimate.sh $work"
samples=(
  'pf0|{"preset":"paper-fast","seed":1,"threads":1,"outputs":{"series":false}}'
  'pf10|{"preset":"paper-fast","seed":1,"threads":1,"cohesion":{"epsilon":"10 aJ"},"outputs":{"series":false}}'
  'p0|{"preset":"paper","seed":1,"threads":1,"run":{"time":"0.3 ms"},"outputs":{"series":false}}'
  'p10|{"preset":"paper","seed":1,"threads":1,"cohesion":{"epsilon":"10 aJ"},"run":{"time":"0.1 ms"},"outputs":{"series":false}}'
)
for s in "${samples[@]}"; do
  key=${s%%|*}
  echo "${s#*|}" > "$work/$key.json"
  echo "running $key: $(cat "$work/$key.json")" >&2
  /usr/bin/time -f "%U %e" -o "$work/$key.time" "$GRANPACK" run "$work/$key.json" --out "$work/$key" --force --quiet \
    < /dev/null > /dev/null
done

python3 - "$work" "$cores" <<'PY'
import json, os, sys
work, cores = sys.argv[1], int(sys.argv[2])
runs = {}
for key in ("pf0", "pf10", "p0", "p10"):
    r = json.load(open(os.path.join(work, key, "result.json")))
    cpu, wall = (float(x) for x in open(os.path.join(work, key + ".time")).read().split())
    runs[key] = dict(steps=r["cost"]["steps"], t=r["simulated_time_s"], dt=r["dt_s"], cpu=cpu, wall=wall,
                     n=r["particles"], settled=r["settled"], phi=r["packing_fraction"]["final"],
                     z=r["coordination_number"]["final"])
names = {"pf0": "paper-fast, ε = 0", "pf10": "paper-fast, ε = 10 aJ",
         "p0": "paper, ε = 0, first 0.3 ms", "p10": "paper, ε = 10 aJ, first 0.1 ms"}
print("\n| sample | steps | simulated | dt | CPU | wall | CPU µs / particle-step | φ final | z final |")
print("|---|---|---|---|---|---|---|---|---|")
for key, r in runs.items():
    settled = ", settled" if r["settled"] else ""
    final = ("%.6f | %.4f" % (r["phi"], r["z"])) if key.startswith("pf") else "– | –"
    print("| %s | %d | %.3g ms%s | %.3g s | %.1f s | %.1f s | %.3g | %s |" % (
        names[key], r["steps"], r["t"] * 1e3, settled, r["dt"], r["cpu"], r["wall"],
        1e6 * r["cpu"] / (r["steps"] * r["n"]), final))
pf0, pf10, p0, p10 = runs["pf0"], runs["pf10"], runs["p0"], runs["p10"]
for key in ("pf0", "pf10"):
    if not runs[key]["settled"]:
        print("\nwarning: %s stopped at its max_time unsettled; the estimate takes its length as a whole run's"
              % names[key])
fast = 40 * pf0["cpu"] + 200 * pf10["cpu"]
steps0, steps10 = pf0["t"] / p0["dt"], pf10["t"] / p10["dt"]
cpu0, cpu10 = steps0 * pf0["cpu"] / pf0["steps"], steps10 * pf10["cpu"] / pf10["steps"]
paper = 40 * cpu0 + 200 * cpu10
print("\n`paper` runs: ε = 0 %.3g ms / %.4g s = %.3g steps at %.0f µs a step ≈ %.0f s; "
      "ε = 10 aJ %.3g ms / %.4g s = %.3g steps at %.0f µs ≈ %.0f s" % (
          pf0["t"] * 1e3, p0["dt"], steps0, 1e6 * pf0["cpu"] / pf0["steps"], cpu0,
          pf10["t"] * 1e3, p10["dt"], steps10, 1e6 * pf10["cpu"] / pf10["steps"], cpu10))
print("\n| preset | grid: 4 distributions × 6 ε × 10 (CPU) | on %d cores (%d runs in parallel) |" % (cores, cores))
print("|---|---|---|")
print("| `paper-fast` | 40 × %.1f s + 200 × %.1f s = %.2g CPU-hours | ≈ %.2g h |" % (
    pf0["cpu"], pf10["cpu"], fast / 3600, fast / 3600 / cores))
print("| `paper` | 40 × %.0f s + 200 × %.0f s ≈ %.3g CPU-hours | ≈ %.3g h |" % (
    cpu0, cpu10, paper / 3600, paper / 3600 / cores))
PY
