#!/usr/bin/env python3
"""paired.py A_DIR B_DIR [methods]: mean position error of A and B per method, and B − A paired by (volume, start)."""
import csv, math, sys
def cases(d):
    out = {}
    for r in csv.DictReader(open(f"{d}/cases.csv")):
        out.setdefault(r["method"], {})[(r["view"], r["volume"], r["start"])] = float(r["position_mm"])
    return out
a, b = cases(sys.argv[1]), cases(sys.argv[2])
for m in sorted(set(a) & set(b)):
    if m in ("random", "supervised"): continue
    keys = sorted(set(a[m]) & set(b[m]))
    d = [b[m][k] - a[m][k] for k in keys]
    n = len(d); mu = sum(d) / n; se = math.sqrt(sum((x - mu) ** 2 for x in d) / (n - 1) / n)
    ma = sum(a[m][k] for k in keys) / n; mb = sum(b[m][k] for k in keys) / n
    print(f"{m:24s} n={n:3d}  A {ma:6.2f}  B {mb:6.2f}  B-A {mu:+6.2f} ({se:.2f})")
