#!/usr/bin/env bash
# granpack side by side with LAMMPS and LIGGGHTS on the paper's Gaussian scene (5000 spheres,
# 80×80×100 µm, granpack's placement), ε = 0, Hertz with constant restitution e = 0.5
# (granpack's "damping_model": "restitution", the form LIGGGHTS' `model hertz` uses),
# μ = 0.3, μr = 0.002, ν = 0.3, ρ = 2500/π, skin 0.5 µm, one core each.
#
#  1. granpack's placed packing (one step) is exported as a LAMMPS data file (final.data);
#  2. settling, for φ and z: Y = 1e5 Pa at granpack's automatic dt; granpack runs until its
#     settle criterion, LAMMPS and LIGGGHTS start from the exported data file and run the same
#     number of steps at the same dt; each final configuration is measured by
#     `granpack analyze` with granpack's own inner box and contact definitions;
#  3. speed: all three load granpack's settled Y = 1e5 packing and run STEPS steps at
#     dt = 4.5e-9 s (the paper preset's step at Y = 1e8) with Young's modulus SPEED_YOUNGS.
#     The default keeps Y = 1e5 so that the bed stays settled and its contacts stay closed:
#     the per-step cost of a Hertz contact does not depend on Y. With SPEED_YOUNGS=1e8 the
#     bed, 1000× stiffer than when it settled, springs apart: its overlaps are ~100× the
#     Y = 1e8 ones and open within tens of steps, so most of the timed steps see almost no
#     contacts (z at the end is printed). Codes alternate, ROUNDS rounds (granpack, LAMMPS,
#     LIGGGHTS, granpack, ...); medians are quoted.
#
# Installs what it needs and lacks (lammps, liggghts, jq, python3, time) with apt-get, through
# sudo when not root, after saying so.
#
# usage: bench/peers.sh [WORKDIR]   (WORKDIR and GRANPACK relative to the calling folder)
# env:   GRANPACK (granpack binary, default build/granpack, built by deploy/build.sh if
#        missing), STEPS (timed steps, default 20000), ROUNDS (default 3; 0 skips the
#        speed part), SPEED_YOUNGS (Y of the timed runs, default 1e5), MU and MU_R (sliding and rolling friction of all three codes, default
#        0.3 and 0.002; e.g. MU=0 MU_R=0 ROUNDS=0 compares frictionless beds, where the three
#        contact models coincide)
set -euo pipefail
# WORKDIR and GRANPACK relative to the calling folder, as the other benchmarks take them.
if [ -n "${1:-}" ]; then mkdir -p "$1" && set -- "$(cd "$1" && pwd)"; fi
if [ -n "${GRANPACK:-}" ] && [[ $GRANPACK != /* ]]; then GRANPACK=$PWD/$GRANPACK; fi
cd "$(dirname "$0")/.."
root=$PWD
templates=$root/bench/peers
steps_timed=${STEPS:-20000}
rounds=${ROUNDS:-3}
speed_youngs=${SPEED_YOUNGS:-1e5}
mu=${MU:-0.3}
mu_r=${MU_R:-0.002}
work=${1:-$(mktemp -d)/peers}
mkdir -p "$work"
work=$(cd "$work" && pwd)
cores=$(nproc)
export OMP_NUM_THREADS=1

if [ -z "${GRANPACK:-}" ]; then
  [ -x build/granpack ] || bash deploy/build.sh
  gp=$root/build/granpack
else
  gp=$(cd "$(dirname "$GRANPACK")" && pwd)/$(basename "$GRANPACK")
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if ! command -v lmp >/dev/null || ! command -v liggghts >/dev/null || ! command -v jq >/dev/null || ! command -v python3 >/dev/null || [ ! -x /usr/bin/time ]; then
  export DEBIAN_FRONTEND=noninteractive
  echo "installing lammps liggghts jq python3 time with apt-get${SUDO:+ (sudo)} ..." >&2
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq lammps liggghts jq python3 time >/dev/null
fi

lammps_version=$(lmp -h | sed -n 's/.*Simulator - \(.*\)$/\1/p' | head -1)
liggghts_version=$(echo "" | liggghts -log none 2>/dev/null | sed -n 's/^LIGGGHTS (Version \([^,]*\),.*/\1/p' | head -1)
granpack_version=$("$gp" --version 2>/dev/null | head -1 || true)
[ -n "$granpack_version" ] || granpack_version=unknown

echo "machine: $cores cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "granpack: $gp ($granpack_version); LAMMPS: $lammps_version; LIGGGHTS: $liggghts_version"
echo "command: GRANPACK=$gp STEPS=$steps_timed ROUNDS=$rounds SPEED_YOUNGS=$speed_youngs MU=$mu MU_R=$mu_r bench/peers.sh $work"
echo "work folder: $work"

friction=".material.friction = $mu | .material.rolling_friction = $mu_r"
for scene in settle export; do jq "$friction" "$templates"/$scene.json > "$work"/$scene.json; done
jq "$friction | .run.steps = $steps_timed | .material.youngs_modulus = $speed_youngs" "$templates"/speed.json > "$work"/speed.json
echo "friction mu = $mu, rolling friction mu_r = $mu_r"

# LAMMPS' `damping tsuji` turns its restitution input e into α(e) (Tsuji's polynomial) and
# damps with α √(M̄ k_n) v_n, k_n = (4/3) E* a. granpack and LIGGGHTS damp with
# 2√(5/6)|β| √(S_n M̄) v_n, S_n = 2 E* a, β = ln e/√(ln²e + π²): at e = 0.5 that is
# 0.4818 √(M̄ (4/3)E* a) against LAMMPS' α(0.5) = 0.3407, i.e. 29 % less damping (a head-on
# bounce comes back at 0.646 of the impact speed instead of 0.550). LAMMPS is therefore fed
# the e' with α(e') equal to the LIGGGHTS coefficient, which makes the damping laws identical.
read -r lammps_cor liggghts_coef alpha_half < <(awk 'function alpha(e) { return 1.2728-4.2783*e+11.087*e^2-22.348*e^3+27.467*e^4-18.022*e^5+4.8218*e^6 }
  BEGIN { pi = atan2(0, -1); l = log(0.5); b = l / sqrt(l*l + pi*pi); c = -2*sqrt(5/6)*b*sqrt(1.5);
          lo = 0.01; hi = 0.99; for (k = 0; k < 100; ++k) { m = (lo+hi)/2; if (alpha(m) > c) lo = m; else hi = m }
          printf "%.15g %.6f %.6f\n", m, c, alpha(0.5) }')
echo "damping: LIGGGHTS/granpack coefficient $liggghts_coef; LAMMPS tsuji alpha(0.5) = $alpha_half; LAMMPS gets e' = $lammps_cor"

box_args="-var lx 8e-5 -var ly 8e-5 -var lz 1e-4 -var mu $mu -var mur $mu_r"

cpu_out=""
with_cpu() {  # command...: run it, its user and sys CPU seconds to $cpu_out when set
  if [ -n "$cpu_out" ]; then /usr/bin/time -f "%U %S" -o "$cpu_out" "$@"; else "$@"; fi
}
run_peer() {  # binary template screen args...: one LAMMPS/LIGGGHTS run, its screen kept
  local binary=$1 template=$2 screen=$3
  shift 3
  if ! with_cpu "$binary" -in "$template" -log none -screen "$screen" "$@"; then
    echo "$binary failed; the end of $screen:" >&2
    tail -5 "$screen" >&2
    exit 1
  fi
}

# Last snapshot of a dump "id x y z radius" → "x y z r" lines (full precision kept as text).
dump_to_xyzr() {
  awk '/^ITEM: ATOMS/ { n = 0; delete line; inside = 1; next } /^ITEM:/ { inside = 0; next }
       inside && NF >= 5 { line[++n] = $2 " " $3 " " $4 " " $5 }
       END { for (k = 1; k <= n; ++k) print line[k] }' "$1" > "$2"
}

# granpack's final.data → "x y z r vx vy vz wx wy wz" lines (atoms are written in id order).
data_to_config() {
  awk 'BEGIN { CONVFMT = "%.17g"; OFMT = "%.17g" }
       /^Atoms/ { section = 1; next } /^Velocities/ { section = 2; next }
       section == 1 && NF == 7 { x[$1] = $5 " " $6 " " $7 " " $3 / 2; n = $1 > n ? $1 : n }
       section == 2 && NF == 7 { v[$1] = $2 " " $3 " " $4 " " $5 " " $6 " " $7 }
       END { for (k = 1; k <= n; ++k) print x[k], (k in v ? v[k] : "0 0 0 0 0 0") }' "$1" > "$2"
}

loop_us_per_particle_step() {  # LAMMPS/LIGGGHTS screen file → µs per particle-step of the run
  awk '/^Loop time of/ { t = $4; n = $9; atoms = $12 } END { printf "%.4f", t / (n * atoms) * 1e6 }' "$1"
}
final_ke() {  # thermo "step atoms ke" → last KE per particle
  awk '$1 ~ /^[0-9]+$/ && NF == 3 { ke = $3 / $2 } END { printf "%.3e", ke }' "$1"
}
analyze() {  # config → "phi z"
  "$gp" analyze "$1" --scene "$work"/settle.json | jq -r '"\(.packing_fraction) \(.coordination_number)"'
}

echo
echo "== 1. granpack's placed packing as a LAMMPS data file"
"$gp" run "$work"/export.json --out "$work"/export --force --quiet > /dev/null
atoms=$(awk '$2 == "atoms" { print $1; exit }' "$work"/export/final.data)
echo "$work/export/final.data: $atoms atoms, inner-box phi $(jq .packing_fraction.initial "$work"/export/result.json)"

echo
echo "== 2. settling at Y = 1e5 Pa"
"$gp" run "$work"/settle.json --out "$work"/settle-granpack --force --quiet > /dev/null
res=$work/settle-granpack/result.json
settle_steps=$(jq .cost.steps "$res")
settle_dt=$(jq -r '.dt_s | tostring' "$res")
echo "granpack: $settle_steps steps, dt $settle_dt s, simulated $(jq .simulated_time_s "$res") s, settled $(jq .settled "$res"), wall $(jq .cost.wall_seconds "$res") s"
echo "          initial phi $(jq .packing_fraction.initial "$res") (export: $(jq .packing_fraction.initial "$work"/export/result.json))"
data_to_config "$work"/settle-granpack/final.data "$work"/settled-granpack.txt
# The export is the packing after granpack's first step, so the peers run one step fewer.
peer_steps=$((settle_steps - 1))
settle_args="-var data $work/export/final.data -var youngs 1e5 -var dt $settle_dt -var steps $peer_steps $box_args"
run_peer lmp "$templates"/lammps.in "$work"/settle-lammps.screen $settle_args \
  -var cor "$lammps_cor" -var dump "$work"/settle-lammps.dump
dump_to_xyzr "$work"/settle-lammps.dump "$work"/settled-lammps.txt
echo "LAMMPS:   1 + $peer_steps steps, $(loop_us_per_particle_step "$work"/settle-lammps.screen) us/particle-step while settling"
run_peer liggghts "$templates"/liggghts.in "$work"/settle-liggghts.screen $settle_args \
  -var cor 0.5 -var dump "$work"/settle-liggghts.dump
dump_to_xyzr "$work"/settle-liggghts.dump "$work"/settled-liggghts.txt
echo "LIGGGHTS: 1 + $peer_steps steps, $(loop_us_per_particle_step "$work"/settle-liggghts.screen) us/particle-step while settling"

read -r phi_gp z_gp < <(analyze "$work"/settled-granpack.txt)
read -r phi_lmp z_lmp < <(analyze "$work"/settled-lammps.txt)
read -r phi_lig z_lig < <(analyze "$work"/settled-liggghts.txt)
# The same packings in a fixed slab 5-45 um, blind to the surface (see slab_measure.py).
read -r sphi_gp sz_gp < <(python3 "$templates"/slab_measure.py "$work"/settled-granpack.txt)
read -r sphi_lmp sz_lmp < <(python3 "$templates"/slab_measure.py "$work"/settled-lammps.txt)
read -r sphi_lig sz_lig < <(python3 "$templates"/slab_measure.py "$work"/settled-liggghts.txt)
ke_gp=$(printf %.3e "$(jq '.kinetic_energy_per_particle_J.final_translational' "$res")")
ke_lmp=$(final_ke "$work"/settle-lammps.screen)
ke_lig=$(final_ke "$work"/settle-liggghts.screen)
for code in lammps liggghts; do
  paste "$work"/settled-granpack.txt "$work"/settled-$code.txt | awk -v c="$code" '{ d = sqrt(($1-$11)^2 + ($2-$12)^2 + ($3-$13)^2); s += d; if (d > m) m = d }
    END { printf "final positions, %s against granpack: mean |dx| %.3g m, max %.3g m\n", c, s / NR, m }'
done
echo "granpack result.json: phi $(jq .packing_fraction.final "$res"), z $(jq .coordination_number.final "$res") (analyze: $phi_gp, $z_gp)"

for code in granpack lammps liggghts; do eval "w_$code=-; ws_$code=-; c_$code=-; cs_$code=-"; done
if [ "$rounds" -gt 0 ]; then
  echo
  echo "== 3. speed: $steps_timed steps at Y = $speed_youngs Pa, dt = 4.5e-9 s from granpack's settled packing, $rounds rounds"
  cp "$work"/settled-granpack.txt "$work"/settled.txt
  speed_args="-var data $work/settle-granpack/final.data -var youngs $speed_youngs -var dt 4.5e-9 -var steps $steps_timed $box_args"
  : > "$work"/times.txt
  exec 3>&1  # the round lines, also from timed runs whose own output is discarded
  # One timed run: wall time of the stepping as each code reports it, and the CPU (user+sys)
  # time of the whole process from /usr/bin/time, which includes ~0.1 s of start-up
  # (reading the packing, MPI start, first neighbour list; ~1 % of a 20000-step run) but is
  # less sensitive than wall time to other jobs on a shared machine.
  timed() {  # code label command...
    local code=$1 label=$2
    shift 2
    local load0 wall cpu
    load0=$(cut -d' ' -f1 /proc/loadavg)
    cpu_out=$work/speed-$code-$round.cpu
    "$@"
    cpu_out=""
    case $code in
      granpack) wall=$(jq .cost.us_per_particle_step "$work"/speed-granpack-$round/result.json) ;;
      *) wall=$(loop_us_per_particle_step "$work"/speed-$code-$round.screen) ;;
    esac
    cpu=$(awk -v n="$steps_timed" -v a="$atoms" '{ printf "%.4f", ($1 + $2) / (n * a) * 1e6 }' "$work"/speed-$code-$round.cpu)
    echo "$code $wall $cpu" >> "$work"/times.txt
    printf "round %s %-9s %.4f us/particle-step wall, %s CPU (load %s)\n" "$round" "$label" "$wall" "$cpu" "$load0" >&3
  }
  for round in $(seq 1 "$rounds"); do
    timed granpack granpack with_cpu "$gp" run "$work"/speed.json --out "$work"/speed-granpack-$round --force --quiet > /dev/null
    timed lammps LAMMPS run_peer lmp "$templates"/lammps.in "$work"/speed-lammps-$round.screen $speed_args \
      -var cor "$lammps_cor" -var dump "$work"/speed-lammps-$round.dump
    timed liggghts LIGGGHTS run_peer liggghts "$templates"/liggghts.in "$work"/speed-liggghts-$round.screen $speed_args \
      -var cor 0.5 -var dump "$work"/speed-liggghts-$round.dump
  done
  median() {  # code column
    awk -v c="$1" -v k="$2" '$1 == c { print $k }' "$work"/times.txt | sort -g |
      awk '{ v[NR] = $1 } END { if (NR % 2) printf "%.4f", v[(NR+1)/2]; else printf "%.4f", (v[NR/2] + v[NR/2+1]) / 2 }'
  }
  spread() {  # code column
    awk -v c="$1" -v k="$2" '$1 == c { v = $k + 0; if (n++ == 0 || v < lo) lo = v; if (v > hi) hi = v }
      END { printf "%.4f-%.4f", lo, hi }' "$work"/times.txt
  }
  for code in granpack lammps liggghts; do
    eval "w_$code=\$(median $code 2); ws_$code=\$(spread $code 2); c_$code=\$(median $code 3); cs_$code=\$(spread $code 3)"
  done
  echo "load average after the runs: $(cut -d' ' -f1-3 /proc/loadavg)"
  dump_to_xyzr "$work"/speed-lammps-1.dump "$work"/timed-lammps.txt
  dump_to_xyzr "$work"/speed-liggghts-1.dump "$work"/timed-liggghts.txt
  echo "z (inner box) at the end of the first timed runs: granpack $(jq .coordination_number.final "$work"/speed-granpack-1/result.json)," \
    "LAMMPS $(analyze "$work"/timed-lammps.txt | cut -d' ' -f2), LIGGGHTS $(analyze "$work"/timed-liggghts.txt | cut -d' ' -f2)" \
    "(settled bed: $z_gp)"
fi

ratio() { if [ "$2" = - ]; then echo -; else awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; fi; }
echo
echo "us/particle-step: median of $rounds rounds (min-max); ratio: code / granpack; phi, z: inner box by granpack analyze, and the fixed slab 5-45 um"
echo "| code | version | wall us/particle-step | CPU us/particle-step | ratio wall | ratio CPU | phi inner box | z inner box | phi slab | z slab | KE/particle at end (J) |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
row() {  # label version code phi z slab_phi slab_z ke
  local w c ws cs
  eval "w=\$w_$3; c=\$c_$3; ws=\$ws_$3; cs=\$cs_$3"
  printf "| %s | %s | %s (%s) | %s (%s) | %s | %s | %.4f | %.3f | %.4f | %.3f | %s |\n" "$1" "$2" "$w" "$ws" "$c" "$cs" \
    "$(ratio "$w" "$w_granpack")" "$(ratio "$c" "$c_granpack")" "$4" "$5" "$6" "$7" "$8"
}
row granpack "$granpack_version" granpack "$phi_gp" "$z_gp" "$sphi_gp" "$sz_gp" "$ke_gp"
row LAMMPS "$lammps_version" lammps "$phi_lmp" "$z_lmp" "$sphi_lmp" "$sz_lmp" "$ke_lmp"
row LIGGGHTS "$liggghts_version" liggghts "$phi_lig" "$z_lig" "$sphi_lig" "$sz_lig" "$ke_lig"
