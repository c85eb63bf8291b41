#!/usr/bin/env bash
# The per-step cost against N, side by side: rotated rounds on bench/scaling.sh's tiled beds.
#
#   bench/flatness.sh ROUNDS BINARY...
#
# Each round runs every bed of TILES (default 1 3 10 32: N = 1000, 9000, 1e5, 1 024 000) once
# with each BINARY (a granpack executable), the binaries' order turned by one from round to
# round, one run at a time. Printed: each round's µs per particle-step (stepping only, from
# result.json), then per binary the median over the rounds at each N, dearest / cheapest of
# those medians (issue 5's target: within ±25 %, i.e. at most 1.25 / 0.75 ≈ 1.67), and the same
# ratio within each round. On a machine shared with other jobs the beds larger than the caches
# cost more or less from one hour to the next: compare binaries within one run of this script,
# and quote medians.
#
# Environment: WORK (the beds' folder, default /tmp/granpack-scaling; beds missing there are
# written by `PREPARE_ONLY=1 bench/scaling.sh`, which settles the 1000-sphere base bed first,
# ~10 s here; beds already there are taken as they are, so a WORK whose beds came from
# another N_BASE or SCENE_EXTRA keeps them), TILES (as above), and scaling.sh's N_BASE, STEPS,
# PARTICLE_STEPS and SCENE_EXTRA for the beds it writes. Each run's figure is kept, as it
# comes, in WORK/flatness-DATE.txt (round, tile, binary's index, N, µs), whose path is printed.
set -euo pipefail
export LC_ALL=C
[[ $# -ge 2 ]] || { echo "usage: bench/flatness.sh ROUNDS BINARY..." >&2; exit 2; }
rounds=$1
shift
[[ $rounds =~ ^[1-9][0-9]*$ ]] || { echo "flatness.sh: ROUNDS is a whole number from 1 up, not '$rounds'" >&2; exit 2; }
binaries=()
for b in "$@"; do
  [[ -x $b && -f $b ]] || { echo "flatness.sh: $b is not an executable file" >&2; exit 2; }
  binaries+=("$(cd "$(dirname "$b")" && pwd)/$(basename "$b")")
done
read -r -a tiles <<< "${TILES-1 3 10 32}"
[[ ${#tiles[@]} -gt 0 ]] || { echo "flatness.sh: TILES is empty" >&2; exit 2; }
for k in "${tiles[@]}"; do
  [[ $k =~ ^[1-9][0-9]*$ ]] || { echo "flatness.sh: tiles are whole numbers from 1 up, not '$k'" >&2; exit 2; }
done
WORK=${WORK:-/tmp/granpack-scaling}
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)
missing=()
for k in "${tiles[@]}"; do [[ -s $WORK/tile$k/scene.json && -s $WORK/tile$k/bed.txt ]] || missing+=("$k"); done
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "writing the beds of tiles ${missing[*]} in $WORK ..." >&2
  GRANPACK=${binaries[0]} WORK=$WORK PREPARE_ONLY=1 bash "$(dirname "$0")/scaling.sh" "${missing[@]}"
fi

out=$WORK/flatness-$(date -u +%Y%m%dT%H%M%SZ).txt
: > "$out"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "command: WORK=$WORK TILES='${tiles[*]}' bench/flatness.sh $rounds $*"
nb=${#binaries[@]}
for r in $(seq "$rounds"); do
  for k in "${tiles[@]}"; do
    dir=$WORK/tile$k
    line="round $r $(date -u +%H:%M:%S) tile $k"
    for o in $(seq 0 $((nb - 1))); do
      b=$(( (o + r) % nb ))
      "${binaries[$b]}" run "$dir/scene.json" --out "$dir/run_flatness" --force --quiet < /dev/null > /dev/null
      us=$(python3 -c "import json, sys; r = json.load(open(sys.argv[1])); print(r['particles'], r['cost']['us_per_particle_step'])" \
        "$dir/run_flatness/result.json")
      echo "$r $k $b $us" >> "$out"
      line="$line  [$b] $(printf '%.5f' "${us#* }")"
    done
    echo "$line"
  done
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg); the runs' figures: $out"
python3 - "$out" "${binaries[@]}" <<'PY'
import collections, statistics, sys
runs = collections.defaultdict(list)            # (binary, tile) -> [us]
by_round = collections.defaultdict(dict)        # (binary, round) -> {tile: us}
particles = {}
for line in open(sys.argv[1]):
    r, k, b, n, us = line.split()
    runs[(int(b), int(k))].append(float(us))
    by_round[(int(b), int(r))][int(k)] = float(us)
    particles[int(k)] = int(n)
tiles = sorted(particles)
print("median us per particle-step, one thread:")
print(f"{'binary':<40}" + "".join(f"{particles[k]:>11}" for k in tiles) + "   dearest/cheapest")
for b, name in enumerate(sys.argv[2:]):
    medians = [statistics.median(runs[(b, k)]) for k in tiles]
    rounds = [v for (bb, _), v in sorted(by_round.items()) if bb == b]
    per_round = [max(v.values()) / min(v.values()) for v in rounds if len(v) == len(tiles)]
    print(f"[{b}] {name[-36:]:<36}" + "".join(f"{m:>11.4f}" for m in medians) + f"   {max(medians) / min(medians):.3f}")
    print(f"    in each round: " + ", ".join(f"{x:.3f}" for x in per_round))
PY
