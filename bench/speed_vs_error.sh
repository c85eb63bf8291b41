#!/usr/bin/env bash
# Speed against error on a reduced scene (paper-fast, 1000 Gaussian spheres, 40×40×100 µm).
#
#   bench/speed_vs_error.sh [dt] [settle] [cutoff] [skin] [youngs]     (no argument: all five)
#
# Each sweep is run against its own reference, its first setting (the finest one):
#   dt      dt_safety_factor 0.025 (reference), 0.05, 0.1 (the default), 0.2: auto dt × 0.25 … 2
#   settle  "run": {"time": "40 ms"} (reference) against the default until_settled, the
#           criterion before the z band ("z_change": 1e3) and a fixed 6 ms
#   cutoff  ε = 5 aJ, LJ cutoff_factor 3 (reference), 2.5, 2, 1.5   (about 10× dearer per run)
#   skin    neighbour-list skin 0.25 µm (reference), 0.5 (the default), 1, 2 µm
#   youngs  preset paper, Y = 1e8 Pa (reference; ~16× the steps), Y = 1e7 and 1e6 Pa with
#           paper-fast's rule damping_time = 0.05 µs × (1e8 Pa / Y)^0.4, and paper-fast (1e5 Pa)
# For every setting and seed: speed-up = reference / setting (wall seconds and steps, median
# over seeds), Δφ and Δz = final value − the reference's final value for the same seed
# (mean ± standard error over seeds), and the KE(t) error: RMS over the reference's sample
# times inside both runs' time spans, where both KE > 0, of log10(KE_setting / KE_ref), the
# setting's KE (translational + rotational) linearly interpolated; averaged over seeds.
# Speed-ups are also given in user CPU seconds (GNU time), less disturbed by other jobs.
# Every sweep also writes WORK/summary-SWEEP.csv (one row per setting, the table's numbers
# unrounded), which bench/plot_speed_vs_error.py draws.
#
# Environment: GRANPACK (default the repository's build/granpack, built by deploy/build.sh if
# missing), SEEDS (default "1 2 3"), CUTOFF_SEEDS and
# YOUNGS_SEEDS (default $SEEDS), WORK (the runs' folder; default a fresh temporary one). Runs
# are stored by the SHA-1 of their scene under WORK/runs, so a scene that appears in several
# sweeps (e.g. the default settings) runs once, and a sweep can be resumed or re-tabulated.
# Runs go one at a time, one thread each.
set -euo pipefail

# The repository's own build unless GRANPACK names a binary (relative to the calling folder).
if [ -z "${GRANPACK:-}" ]; then
  root=$(cd "$(dirname "$0")/.." && pwd)
  [ -x "$root/build/granpack" ] || bash "$root/deploy/build.sh" >&2
  GRANPACK=$root/build/granpack
fi
SEEDS=${SEEDS:-"1 2 3"}
CUTOFF_SEEDS=${CUTOFF_SEEDS:-$SEEDS}
YOUNGS_SEEDS=${YOUNGS_SEEDS:-$SEEDS}
WORK=${WORK:-$(mktemp -d -t speed_vs_error.XXXXXX)}
mkdir -p "$WORK"
WORK=$(cd "$WORK" && pwd)  # the scenes name files in it by absolute path

BASE='{"preset":"paper-fast","n":1000,"box":{"lx":"40 um","ly":"40 um","lz":"100 um"},"outputs":{"series":true,"rdf":false,"configuration":false}}'

# label|overrides (top-level keys merged onto BASE); the first line of a sweep is its reference
settings_of() {
  case "$1" in
    dt) cat <<'S'
sf=0.025|{"dt_safety_factor":0.025}
sf=0.05|{"dt_safety_factor":0.05}
sf=0.1|{"dt_safety_factor":0.1}
sf=0.2|{"dt_safety_factor":0.2}
S
    ;;
    settle) cat <<'S'
time=40ms|{"run":{"time":"40 ms"}}
until_settled|{}
until_settled,no_z|{"run":{"until_settled":{"z_change":1e3}}}
time=6ms|{"run":{"time":"6 ms"}}
S
    ;;
    cutoff) cat <<'S'
cutoff=3|{"cohesion":{"epsilon":"5 aJ","cutoff_factor":3}}
cutoff=2.5|{"cohesion":{"epsilon":"5 aJ","cutoff_factor":2.5}}
cutoff=2|{"cohesion":{"epsilon":"5 aJ","cutoff_factor":2}}
cutoff=1.5|{"cohesion":{"epsilon":"5 aJ","cutoff_factor":1.5}}
S
    ;;
    skin) cat <<'S'
skin=0.25um|{"skin":"0.25 um"}
skin=0.5um|{"skin":"0.5 um"}
skin=1um|{"skin":"1 um"}
skin=2um|{"skin":"2 um"}
S
    ;;
    youngs) cat <<'S'
paper_Y=1e8|{"preset":"paper"}
Y=1e7|{"material":{"youngs_modulus":1e7,"damping_time":1.25594321575479e-7}}
Y=1e6|{"material":{"youngs_modulus":1e6,"damping_time":3.15478672240097e-7}}
paper-fast_Y=1e5|{}
S
    ;;
    *) echo "unknown sweep '$1' (dt, settle, cutoff, skin, youngs)" >&2; exit 2 ;;
  esac
}

run_one() {  # sweep label overrides seed
  local link="$WORK/$1/$2/seed$4"
  mkdir -p "$WORK/$1/$2" "$WORK/runs"
  local scene
  scene=$(python3 -c 'import json,sys
s = json.loads(sys.argv[1]); s.update(json.loads(sys.argv[2])); s["seed"] = int(sys.argv[3])
print(json.dumps(s, sort_keys=True))' "$BASE" "$3" "$4")
  local key
  key=$(printf '%s' "$scene" | sha1sum | cut -c1-16)
  local run="$WORK/runs/$key"
  ln -sfn "../../runs/$key" "$link"
  if [[ -s "$run/result.json" ]]; then
    echo "  reuse $1 $2 seed $4 ($key)" >&2
    return
  fi
  mkdir -p "$run.tmp"
  printf '%s\n' "$scene" > "$run.tmp/scene.json"
  echo "  run $1 $2 seed $4 ($key) $(date +%T)" >&2
  # GNU time's user CPU seconds beside the result's wall time: the machine is shared
  /usr/bin/time -f %U -o "$run.tmp/cpu.txt" \
    "$GRANPACK" run "$run.tmp/scene.json" --out "$run.tmp/out" --force --quiet --json < /dev/null > "$run.tmp/result.json"
  mv "$run.tmp/out/series.csv" "$run.tmp/series.csv"
  rm -rf "$run.tmp/out"
  mv "$run.tmp" "$run"
}

tabulate() {  # sweep seeds labels...
  python3 - "$WORK" "$@" <<'PY'
import csv, json, math, os, statistics, sys

work, sweep, seeds = sys.argv[1], sys.argv[2], [int(s) for s in sys.argv[3].split()]
labels = sys.argv[4:]

def load(label, seed):
    d = os.path.join(work, sweep, label, "seed%d" % seed)
    with open(os.path.join(d, "result.json")) as f:
        r = json.load(f)
    with open(os.path.join(d, "cpu.txt")) as f:
        r["cpu_seconds"] = float(f.read().split()[-1])
    t, ke = [], []
    with open(os.path.join(d, "series.csv")) as f:
        for row in csv.DictReader(f):
            t.append(float(row["t_s"]))
            ke.append(float(row["ke_translational_J"]) + float(row["ke_rotational_J"]))
    return r, t, ke

def interp(t, y, x):
    # t ascending; x within [t[0], t[-1]]
    lo, hi = 0, len(t) - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if t[mid] <= x: lo = mid
        else: hi = mid
    if t[hi] == t[lo]: return y[lo]
    w = (x - t[lo]) / (t[hi] - t[lo])
    return y[lo] * (1 - w) + y[hi] * w

def ke_log_rms(ref, other):
    (tr, kr), (to, ko) = ref, other
    lo, hi = max(tr[0], to[0]), min(tr[-1], to[-1])
    acc, n = 0.0, 0
    for x, k in zip(tr, kr):
        if x < lo or x > hi: continue
        v = interp(to, ko, x)
        if k > 0 and v > 0:
            acc += math.log10(v / k) ** 2
            n += 1
    return (math.sqrt(acc / n), n) if n else (float("nan"), 0)

def mean_se(xs):
    m = statistics.fmean(xs)
    if len(xs) < 2: return m, None
    return m, statistics.stdev(xs) / math.sqrt(len(xs))

def pm(xs, fmt):
    m, se = mean_se(xs)
    return (fmt % m) + (" ± " + fmt.replace("+", "") % se if se is not None else " (1 seed)")

data = {(l, s): load(l, s) for l in labels for s in seeds}
ref = labels[0]
print("Sweep %s, reference %s, seeds %s" % (sweep, ref, " ".join(map(str, seeds))))
print()
print("| setting | dt (s) | simulated (ms) | steps | wall (s) | CPU (s) | µs/particle-step | speed-up, wall | speed-up, CPU | speed-up, steps | φ final | Δφ vs ref | z final | Δz vs ref | KE(t) RMS log10 ratio (samples) |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for l in labels:
    rs = [data[(l, s)][0] for s in seeds]
    rr = [data[(ref, s)][0] for s in seeds]
    dts = [r["dt_s"] for r in rs]
    sim = [data[(l, s)][1][-1] * 1e3 for s in seeds]
    steps = [r["cost"]["steps"] for r in rs]
    wall = [r["cost"]["wall_seconds"] for r in rs]
    cpu = [r["cpu_seconds"] for r in rs]
    us = [r["cost"]["us_per_particle_step"] for r in rs]
    su_wall = [b["cost"]["wall_seconds"] / a["cost"]["wall_seconds"] for a, b in zip(rs, rr)]
    su_cpu = [b["cpu_seconds"] / a["cpu_seconds"] for a, b in zip(rs, rr)]
    su_steps = [b["cost"]["steps"] / a["cost"]["steps"] for a, b in zip(rs, rr)]
    phi = [r["packing_fraction"]["final"] for r in rs]
    z = [r["coordination_number"]["final"] for r in rs]
    dphi = [a["packing_fraction"]["final"] - b["packing_fraction"]["final"] for a, b in zip(rs, rr)]
    dz = [a["coordination_number"]["final"] - b["coordination_number"]["final"] for a, b in zip(rs, rr)]
    kes = [ke_log_rms(data[(ref, s)][1:], data[(l, s)][1:]) for s in seeds]
    ke = "%.3f (%d)" % (statistics.fmean(k for k, _ in kes), round(statistics.fmean(n for _, n in kes)))
    print("| %s%s | %.3g | %.2f | %d | %.1f | %.1f | %.3f | %.2f | %.2f | %.2f | %s | %s | %s | %s | %s |" % (
        l, " (ref)" if l == ref else "", statistics.median(dts), statistics.median(sim),
        round(statistics.median(steps)), statistics.median(wall), statistics.median(cpu),
        statistics.median(us), statistics.median(su_wall), statistics.median(su_cpu),
        statistics.median(su_steps),
        pm(phi, "%.4f"), pm(dphi, "%+.4f"), pm(z, "%.3f"), pm(dz, "%+.3f"), ke))
print()
with open(os.path.join(work, "summary-%s.csv" % sweep), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["sweep", "setting", "reference", "seeds", "speedup_wall", "speedup_cpu", "speedup_steps",
                "dphi_mean", "dphi_se", "dz_mean", "dz_se", "ke_log10_rms", "phi_mean", "z_mean", "cpu_s_median"])
    for l in labels:
        rs = [data[(l, s)][0] for s in seeds]
        rr = [data[(ref, s)][0] for s in seeds]
        dphi = mean_se([a["packing_fraction"]["final"] - b["packing_fraction"]["final"] for a, b in zip(rs, rr)])
        dz = mean_se([a["coordination_number"]["final"] - b["coordination_number"]["final"] for a, b in zip(rs, rr)])
        w.writerow([sweep, l, ref, len(seeds),
                    statistics.median(b["cost"]["wall_seconds"] / a["cost"]["wall_seconds"] for a, b in zip(rs, rr)),
                    statistics.median(b["cpu_seconds"] / a["cpu_seconds"] for a, b in zip(rs, rr)),
                    statistics.median(b["cost"]["steps"] / a["cost"]["steps"] for a, b in zip(rs, rr)),
                    dphi[0], dphi[1] if dphi[1] is not None else "", dz[0], dz[1] if dz[1] is not None else "",
                    statistics.fmean(ke_log_rms(data[(ref, s)][1:], data[(l, s)][1:])[0] for s in seeds),
                    statistics.fmean(r["packing_fraction"]["final"] for r in rs),
                    statistics.fmean(r["coordination_number"]["final"] for r in rs),
                    statistics.median(r["cpu_seconds"] for r in rs)])
print("Per seed (φ, z, steps, wall s):")
for l in labels:
    print("  %-14s " % l + "   ".join("s%d: %.4f %.3f %d %.1f" % (
        s, data[(l, s)][0]["packing_fraction"]["final"], data[(l, s)][0]["coordination_number"]["final"],
        data[(l, s)][0]["cost"]["steps"], data[(l, s)][0]["cost"]["wall_seconds"]) for s in seeds))
same = [l for l in labels[1:] if all(
    data[(l, s)][0]["packing_fraction"]["final"] == data[(ref, s)][0]["packing_fraction"]["final"] and
    data[(l, s)][0]["coordination_number"]["final"] == data[(ref, s)][0]["coordination_number"]["final"] and
    data[(l, s)][0]["cost"]["steps"] == data[(ref, s)][0]["cost"]["steps"] for s in seeds)]
if same:
    print("Same final φ, z and steps as the reference, to the last bit, for every seed: " + ", ".join(same))
print()
PY
}

sweeps=("$@")
[[ ${#sweeps[@]} -gt 0 ]] || sweeps=(dt settle cutoff skin youngs)
for sweep in "${sweeps[@]}"; do  # every name checked before any run
  case $sweep in
    dt | settle | cutoff | skin | youngs) ;;
    *) echo "usage: bench/speed_vs_error.sh [SWEEP...], SWEEP one of dt, settle, cutoff, skin, youngs (not '$sweep')" >&2; exit 2 ;;
  esac
done
echo "granpack: $GRANPACK; runs in $WORK; nproc $(nproc); load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
for sweep in "${sweeps[@]}"; do
  seeds=$SEEDS
  [[ $sweep == cutoff ]] && seeds=$CUTOFF_SEEDS
  [[ $sweep == youngs ]] && seeds=$YOUNGS_SEEDS
  labels=()
  while IFS='|' read -r label overrides; do
    labels+=("$label")
    for seed in $seeds; do run_one "$sweep" "$label" "$overrides" "$seed"; done
  done < <(settings_of "$sweep")
  tabulate "$sweep" "$seeds" "${labels[@]}"
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)" >&2
