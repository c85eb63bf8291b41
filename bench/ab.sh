#!/usr/bin/env bash
# Side-by-side Google Benchmark figures for several builds of bench_engine on a noisy machine.
#
#   bench/ab.sh FILTER ROUNDS BINARY...
#
# Runs each BINARY in turn, ROUNDS rounds, each run `BINARY --benchmark_filter=FILTER
# --benchmark_min_time=MIN_TIME` on the settled bed GRANPACK_BENCH_BED, and prints per
# benchmark and binary the minimum and the median of its us_per_particle_step figures.
# Interference from other jobs only ever adds time, so the minimum is the steadier figure;
# alternating the binaries spreads slow spells over all of them.
# Environment: GRANPACK_BENCH_BED (default /tmp/bed2000.txt: written by bench_engine on its
# first run), MIN_TIME (seconds per run, default 0.2).
set -euo pipefail
[[ $# -ge 3 ]] || { echo "usage: bench/ab.sh FILTER ROUNDS BINARY..." >&2; exit 2; }
filter=$1
rounds=$2
shift 2
[[ $rounds =~ ^[1-9][0-9]*$ ]] || { echo "ab.sh: ROUNDS is a whole number from 1 up, not '$rounds'" >&2; exit 2; }
for b in "$@"; do [[ -x $b ]] || { echo "ab.sh: $b is not an executable benchmark binary" >&2; exit 2; }; done
export GRANPACK_BENCH_BED=${GRANPACK_BENCH_BED:-/tmp/bed2000.txt}
min_time=${MIN_TIME:-0.2}
out=$(mktemp)
trap 'rm -f "$out"' EXIT
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "command: MIN_TIME=$min_time GRANPACK_BENCH_BED=$GRANPACK_BENCH_BED bench/ab.sh '$filter' $rounds $*"
for _ in $(seq "$rounds"); do
  for b in "$@"; do
    "$b" --benchmark_filter="$filter" --benchmark_min_time="$min_time" 2>/dev/null |
      awk -v b="$b" '/^BM_/ { for (i = 1; i <= NF; i++) if ($i ~ /^us_per_particle_step=/) {
        split($i, a, "="); v = a[2]; sub("s$", "", v); print b, $1, v } }' >> "$out"
  done
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$out" <<'PY'
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in open(sys.argv[1]):
    binary, name, value = line.split()
    runs[(name, binary)].append(float(value))
if not runs:
    sys.exit("ab.sh: no benchmark matched the filter with a us_per_particle_step figure")
for (name, binary), v in sorted(runs.items()):
    print(f"{name:34s} {binary:32s} min {min(v):.4f} median {statistics.median(v):.4f} n={len(v)}")
PY
