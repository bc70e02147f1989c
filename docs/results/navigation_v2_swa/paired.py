#!/usr/bin/env python3
"""Position error of two `sononav evaluate` runs on the same starts, paired by (view, volume, start).

    python3 paired.py A_DIR B_DIR               # every method both have: A, B, B − A (SE)
    python3 paired.py A_DIR B_DIR rl:rl+asr ...  # A's method rl against B's rl+asr
"""
import csv, math, sys


def cases(d):
    out = {}
    for r in csv.DictReader(open(f"{d}/cases.csv")):
        out.setdefault(r["method"], {})[(r["view"], r["volume"], r["start"])] = float(r["position_mm"])
    return out


a, b = cases(sys.argv[1]), cases(sys.argv[2])
pairs = [tuple(p.split(":")) for p in sys.argv[3:]] or [
    (m, m) for m in sorted(set(a) & set(b)) if m not in ("random", "supervised")]
for ma, mb in pairs:
    keys = sorted(set(a[ma]) & set(b[mb]))
    d = [b[mb][k] - a[ma][k] for k in keys]
    n = len(d)
    mu = sum(d) / n
    se = math.sqrt(sum((x - mu) ** 2 for x in d) / (n - 1) / n)
    xa = sum(a[ma][k] for k in keys) / n
    xb = sum(b[mb][k] for k in keys) / n
    print(f"{ma:>18s} → {mb:<20s} n={n:3d}  A {xa:6.2f}  B {xb:6.2f}  B−A {mu:+6.2f} ({se:.2f})")
