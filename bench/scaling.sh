#!/usr/bin/env bash
# Per-step cost and memory against N on settled beds.
#
#   bench/scaling.sh [TILES...]        (default tiles: 1 3 5 7 10 32 → N ≈ 1e3, 9e3, 2.5e4, 4.9e4, 1e5, 1e6;
#                                       5 and 7 are where the state about fills a 32 MiB L3)
#
# One bed of N_BASE spheres (default 1000, `paper-fast`, Gaussian 1–7 µm, the paper's box
# cross-section scaled to N_BASE so that the bed is as deep as the paper's) is settled once;
# it is then tiled k×k side by side (box k·lx × k·ly × lz), every other tile mirrored so that
# each seam is a mirror plane and each tiled bed is stepped
# max(STEPS, PARTICLE_STEPS / N) times (defaults 400 and 4e8: every bed runs a few tens of
# seconds) by `granpack run` with one thread, under GNU time. Printed per
# bed: N, µs per particle-step (stepping only, from result.json), steps/s, peak RSS and
# bytes per sphere. At a seam each sphere that touched the side wall meets its own mirror
# image (overlap twice its wall overlap), so the wall's flat support is replaced by a
# symmetric one; plain translated copies instead put a rough layer against a rough layer, and
# the bed then flows into the seams (measured: inner-box z 4.6 → 2.2 over 1.2 ms, 3×3 tiles).
#
# Environment: GRANPACK (default the repository's build/granpack, built by deploy/build.sh if
# missing), N_BASE (default 1000), STEPS (the fewest steps a tiled run takes, default 400),
# PARTICLE_STEPS (each tiled run takes at least this many particle-steps, default 4e8), WORK
# (default a fresh temporary folder), SCENE_EXTRA (JSON merged into every stepped scene, e.g.
# '{"cohesion":{"epsilon":"5 aJ"}}'), PREPARE_ONLY (1: write the beds and their scenes in
# WORK, run none of them; bench/flatness.sh runs them side by side).
set -euo pipefail

# The repository's own build unless GRANPACK names a binary (relative to the calling folder).
if [ -z "${GRANPACK:-}" ]; then
  root=$(cd "$(dirname "$0")/.." && pwd)
  [ -x "$root/build/granpack" ] || bash "$root/deploy/build.sh" >&2
  GRANPACK=$root/build/granpack
fi
N_BASE=${N_BASE:-1000}
STEPS=${STEPS:-400}
PARTICLE_STEPS=${PARTICLE_STEPS:-400000000}
WORK=${WORK:-$(mktemp -d -t scaling.XXXXXX)}
SCENE_EXTRA=${SCENE_EXTRA:-'{}'}
PREPARE_ONLY=${PREPARE_ONLY:-0}
[[ $PREPARE_ONLY == 0 || $PREPARE_ONLY == 1 ]] || { echo "scaling.sh: PREPARE_ONLY is 0 or 1, not '$PREPARE_ONLY'" >&2; exit 2; }
TILES=("$@")
[[ ${#TILES[@]} -gt 0 ]] || TILES=(1 3 5 7 10 32)
for value in "${TILES[@]}" "$N_BASE"; do
  [[ $value =~ ^[1-9][0-9]*$ ]] || { echo "scaling.sh: tiles and N_BASE are whole numbers from 1 up, not '$value'" >&2; exit 2; }
done
python3 -c "import json, sys; json.loads(sys.argv[1])" "$SCENE_EXTRA" 2>/dev/null ||
  { echo "scaling.sh: SCENE_EXTRA is not JSON: $SCENE_EXTRA" >&2; exit 2; }
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)  # the scenes name files in it by absolute path

side_um=$(python3 -c "import math; print(80 * math.sqrt($N_BASE / 5000))")
# A bed settled earlier in WORK is reused only if it has N_BASE spheres.
if [[ -s "$WORK/base/final.xyz" && "$(head -1 "$WORK/base/final.xyz")" != "$N_BASE" ]]; then
  echo "the bed in $WORK/base has $(head -1 "$WORK/base/final.xyz") spheres, not N_BASE = $N_BASE: settling a new one" >&2
  rm -rf "$WORK/base"
fi
if [[ ! -s "$WORK/base/final.xyz" ]]; then
  echo "settling a bed of $N_BASE spheres (box ${side_um} x ${side_um} x 100 um) ..." >&2
  cat > "$WORK/base.json" <<EOF
{"preset": "paper-fast", "n": $N_BASE, "seed": 1,
 "box": {"lx": "$side_um um", "ly": "$side_um um", "lz": "100 um"},
 "outputs": {"series": false, "rdf": false, "configuration": true}}
EOF
  "$GRANPACK" run "$WORK/base.json" --out "$WORK/base" --force --quiet < /dev/null > /dev/null
fi

[[ $PREPARE_ONLY == 1 ]] || echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
[[ $PREPARE_ONLY == 1 ]] || echo "command: GRANPACK=$GRANPACK N_BASE=$N_BASE STEPS=$STEPS PARTICLE_STEPS=$PARTICLE_STEPS SCENE_EXTRA='$SCENE_EXTRA' bench/scaling.sh ${TILES[*]} (work folder $WORK)"
[[ $PREPARE_ONLY == 1 ]] || printf '%-9s %-26s %-12s %-10s %-12s %-10s %-8s\n' "N" "box (um)" "us/p-step" "steps/s" "peak RSS MB" "B/sphere" "z"
for k in "${TILES[@]}"; do
  dir="$WORK/tile$k"
  mkdir -p "$dir"
  python3 - "$WORK/base/final.xyz" "$k" "$dir/bed.txt" "$dir/scene.json" "$STEPS" "$SCENE_EXTRA" "$PARTICLE_STEPS" <<'PY'
import json, re, sys
src, k, out, scene_path, steps, extra = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], int(sys.argv[5]), sys.argv[6]
particle_steps = float(sys.argv[7])
lines = open(src).read().splitlines()
lattice = [float(v) for v in re.search(r'Lattice="([^"]+)"', lines[1]).group(1).split()]
lx, ly, lz = lattice[0], lattice[4], lattice[8]
rows = [l.split()[1:8] for l in lines[2:] if l.strip()]  # x y z r vx vy vz (the spins are left at zero)
steps = max(steps, int(particle_steps / (len(rows) * k * k)))
with open(out, "w") as f:
    for a in range(k):
        for b in range(k):
            for x, y, z, r, vx, vy, vz in rows:
                x, y, vx, vy = float(x), float(y), float(vx), float(vy)
                if a % 2: x, vx = lx - x, -vx
                if b % 2: y, vy = ly - y, -vy
                f.write(f"{x + a * lx!r} {y + b * ly!r} {z} {r} {vx!r} {vy!r} {vz} 0 0 0\n")
scene = {"preset": "paper-fast", "box": {"lx": k * lx, "ly": k * ly, "lz": lz},
         "initial": {"type": "file", "path": out}, "run": {"steps": steps}, "threads": 1,
         "outputs": {"series": False, "rdf": False, "configuration": False}}
scene.update(json.loads(extra))
json.dump(scene, open(scene_path, "w"))
PY
  [[ $PREPARE_ONLY == 1 ]] && continue
  /usr/bin/time -f '%M %U' -o "$dir/time.txt" \
    "$GRANPACK" run "$dir/scene.json" --out "$dir/run" --force --quiet < /dev/null > /dev/null
  python3 - "$dir" <<'PY'
import json, sys
d = sys.argv[1]
r = json.load(open(f"{d}/run/result.json"))
rss_kb, user = open(f"{d}/time.txt").read().split()
n = r["particles"]
cost = r["cost"]
box = r["scene"]["box"]
us = cost["us_per_particle_step"]
print(f'{n:<9} {box["lx"]*1e6:7.1f} x {box["ly"]*1e6:7.1f} x {box["lz"]*1e6:5.1f} '
      f'{us:<12.4f} {1e6 / (us * n):<10.1f} {int(rss_kb) / 1024:<12.1f} {int(rss_kb) * 1024 / n:<10.0f} {r["coordination_number"]["final"]:<8.2f}')
PY
done
