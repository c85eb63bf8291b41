#!/usr/bin/python3
"""Speed against error, drawn from bench/speed_vs_error.sh's per-sweep summaries.

    /usr/bin/python3 bench/plot_speed_vs_error.py WORK/summary-*.csv [-o bench/speed_vs_error.svg]
    /usr/bin/python3 bench/plot_speed_vs_error.py bench/speed_vs_error.csv

Reads one or more summary CSVs (several sweeps may share a file), draws one column per
sweep: the CPU speed-up against that sweep's reference on x (log scale) and, in three rows,
Δφ and Δz (mean ± standard error over the seeds, signed, so that a bias shows its direction)
and the KE(t) error (RMS of log10 KE ratio); one labelled marker per setting, the reference
hollow at (1, 0). Needs Debian's python3-matplotlib (hence /usr/bin/python3).
"""
import argparse
import csv
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import FixedLocator, FormatStrFormatter, NullFormatter, NullLocator  # noqa: E402

matplotlib.rcParams["svg.hashsalt"] = "granpack-speed-vs-error"  # stable ids: a rerun diffs cleanly


def read_rows(paths):
    rows = []
    for path in paths:
        with open(path, newline="") as f:
            rows.extend(csv.DictReader(f))
    return rows


def number(text):
    return float(text) if text not in ("", None) else 0.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("summaries", nargs="+", help="summary CSV files from bench/speed_vs_error.sh")
    ap.add_argument("-o", "--output", default=os.path.join(os.path.dirname(__file__), "speed_vs_error.svg"))
    ap.add_argument("--title", help="default: the 1000-sphere reduced scene's title, with the seeds per setting "
                    "counted in the summaries")
    args = ap.parse_args()

    rows = read_rows(args.summaries)
    if args.title is None:
        seeds = sorted({int(r["seeds"]) for r in rows})
        counted = str(seeds[0]) if len(seeds) == 1 else "%d–%d" % (seeds[0], seeds[-1])
        args.title = "Speed against error, 1000-sphere reduced scene, %s seeds per setting" % counted
    sweeps = list(dict.fromkeys(r["sweep"] for r in rows))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "osD^vP*X"

    fig, axes = plt.subplots(3, len(sweeps), figsize=(3.4 * len(sweeps) + 0.6, 9.5), squeeze=False)
    panels = [("dphi_mean", "dphi_se", "Δφ (final, inner box)"),
              ("dz_mean", "dz_se", "Δz (final, inner box)"),
              ("ke_log10_rms", None, "KE(t): RMS log10(KE / KE_ref)")]
    for si, sweep in enumerate(sweeps):
        colour = colours[si % len(colours)]
        mine = [r for r in rows if r["sweep"] == sweep]
        column = axes[:, si]
        for ri, r in enumerate(mine):
            x = number(r["speedup_cpu"])
            is_ref = r["setting"] == r["reference"]
            for ax, (key, err, _) in zip(column, panels):
                y = number(r[key])
                ax.errorbar([x], [y], yerr=[number(r[err])] if err else None, color=colour,
                            marker=markers[ri % len(markers)], markerfacecolor="white" if is_ref else colour,
                            markersize=6, capsize=3, linestyle="none")
                ax.annotate(r["setting"], (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7, color=colour)
        column[0].set_title("%s (reference %s)" % (sweep, mine[0]["reference"]), fontsize=9)
        for ax, (_, _, label) in zip(column, panels):
            ax.axhline(0.0, color="0.6", linewidth=0.8)
            ax.grid(True, which="both", color="0.9", linewidth=0.6)
            ax.set_xscale("log")
            xs = [number(r["speedup_cpu"]) for r in mine]
            wide = max(xs) / min(xs) > 4
            ax.xaxis.set_major_locator(FixedLocator([1, 2, 4, 8, 16, 32] if wide else [0.5, 0.75, 1, 1.25, 1.5, 2]))
            ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
            ax.xaxis.set_minor_locator(NullLocator())
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.margins(x=0.35, y=0.15)
            if si == 0:
                ax.set_ylabel(label)
        column[-1].set_xlabel("CPU speed-up vs reference")
    fig.suptitle(args.title + "; error bars: ± standard error over seeds", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.output, metadata={"Date": None})
    print("wrote", args.output)


if __name__ == "__main__":
    main()
