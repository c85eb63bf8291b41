#!/usr/bin/env python3
"""phi and z of a packing in a fixed slab, the same for every code.

granpack's inner box ends 5 um below the highest sphere top, so one sphere still bouncing
above the bed, or a rough surface, moves it. This measure does not depend on the surface:
phi is the exact volume of the sphere parts with lo <= z <= hi over the whole cross-section
(spherical segments) divided by lx*ly*(hi-lo); z is the mean number of contacts
(r <= Ri + Rj, walls not counted, rattlers included) of the spheres whose centres lie in
[margin, lx-margin] x [margin, ly-margin] x [lo, hi].

usage: slab_measure.py CONFIG [--lo 5e-6] [--hi 45e-6] [--margin 5e-6] [--lx 8e-5] [--ly 8e-5]
CONFIG: lines "x y z r [...]" in m. Prints "phi z".
"""
import argparse
import math
from collections import defaultdict


def segment_volume(zc, r, lo, hi):
    a = max(lo, zc - r) - zc
    b = min(hi, zc + r) - zc
    if b <= a:
        return 0.0
    return math.pi * ((r * r * b - b ** 3 / 3.0) - (r * r * a - a ** 3 / 3.0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("--lo", type=float, default=5e-6)
    ap.add_argument("--hi", type=float, default=45e-6)
    ap.add_argument("--margin", type=float, default=5e-6)
    ap.add_argument("--lx", type=float, default=8e-5)
    ap.add_argument("--ly", type=float, default=8e-5)
    args = ap.parse_args()

    spheres = []
    with open(args.config) as f:
        for line in f:
            t = line.split("#", 1)[0].split()
            if len(t) >= 4:
                spheres.append(tuple(float(v) for v in t[:4]))

    volume = sum(segment_volume(z, r, args.lo, args.hi) for _, _, z, r in spheres)
    phi = volume / (args.lx * args.ly * (args.hi - args.lo))

    cell = 2.0 * max(r for *_, r in spheres)
    grid = defaultdict(list)
    for k, (x, y, z, r) in enumerate(spheres):
        grid[(int(x // cell), int(y // cell), int(z // cell))].append(k)
    contacts = 0
    counted = 0
    for k, (x, y, z, r) in enumerate(spheres):
        if not (args.margin <= x <= args.lx - args.margin and args.margin <= y <= args.ly - args.margin
                and args.lo <= z <= args.hi):
            continue
        counted += 1
        cx, cy, cz = int(x // cell), int(y // cell), int(z // cell)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for j in grid.get((cx + dx, cy + dy, cz + dz), ()):
                        if j == k:
                            continue
                        xj, yj, zj, rj = spheres[j]
                        s = r + rj
                        if (x - xj) ** 2 + (y - yj) ** 2 + (z - zj) ** 2 <= s * s:
                            contacts += 1
    print(f"{phi:.6f} {contacts / counted if counted else 0.0:.4f}")


if __name__ == "__main__":
    main()
