#!/usr/bin/env python3
"""Table III over the three views from the cases.csv files of `sononav evaluate` (one folder
per setting and view, `<setting>_<view>/cases.csv`, each with the random policy's row on the
same starts).

    python3 docs/results/table3.py DIR [--view psap=OTHER_DIR ...] > DIR/table3.md

`--view v=OTHER` takes that view's folders from OTHER instead (OTHER/<setting>_<v>/);
`--view v@setting=PATH[,PATH...]` names the folders of one view and setting, each holding a
cases.csv (methods merge over them, the first folder's rows first; the random policy's
starts must be the same in each).

The averages are over the three views; their SE is the three SEs combined (√Σ SE² / 3);
× random is each view's mean over the random policy's, averaged; reached is pooled.
"""
import csv, math, pathlib, sys

VIEWS = ["psl", "psap", "tsp"]
SETTINGS = ["intra", "inter", "population"]


def stats(xs):
    n = len(xs)
    m = sum(xs) / n
    # The SD over the cases (÷ n), as `sononav evaluate` writes it; SE = SD / √n.
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / n)
    return m, sd, sd / math.sqrt(n)


def load(path):
    out = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            out.setdefault(r["method"], []).append(r)
    return out


def main(argv):
    if not argv or argv[0].startswith("-"):
        sys.exit(__doc__)
    root = pathlib.Path(argv[0])
    over = {}
    it = iter(argv[1:])
    for a in it:
        if a != "--view":
            sys.exit(f"unknown argument {a!r}\n{__doc__}")
        key, path = next(it).split("=", 1)
        over[key] = path

    def folders(s, v):
        if f"{v}@{s}" in over:
            return [pathlib.Path(p) for p in over[f"{v}@{s}"].split(",")]
        return [pathlib.Path(over.get(v, root)) / f"{s}_{v}"]

    def folder(s, v):
        return ",".join(map(str, folders(s, v)))

    for s in SETTINGS:
        data = {}
        for v in VIEWS:
            data[v] = {}
            for d in folders(s, v):
                p = d / "cases.csv"
                if not p.exists():
                    sys.exit(f"{p}: missing")
                for m, rows in load(p).items():
                    if m == "random" and "random" in data[v]:
                        key = lambda r: (r["volume"], r["start"], r["start_position_mm"])
                        if sorted(map(key, rows)) != sorted(map(key, data[v]["random"])):
                            sys.exit(f"{p}: other starts than {folder(s, v)}'s first folder")
                    data[v].setdefault(m, rows)
        methods = [m for m in data[VIEWS[0]] if m not in ("supervised", "random")]
        methods += ["supervised", "random"]
        print(f"{s}:\n")
        print("| method | view | position (mm) ± SD | SE | × random | orientation (°) ± SD | SE | reached | cases |")
        print("|---|---|---|---|---|---|---|---|---|")
        for m in methods:
            per = []
            for v in VIEWS:
                rows = data[v].get(m)
                if rows is None:
                    sys.exit(f"{folder(s, v)}: no {m} rows")
                pm, psd, pse = stats([float(r["position_mm"]) for r in rows])
                om, osd, ose = stats([float(r["orientation_deg"]) for r in rows])
                rnd, _, _ = stats([float(r["position_mm"]) for r in data[v]["random"]])
                reached = sum(r["class"] == "reached" for r in rows)
                per.append((pm, pse, pm / rnd, om, ose, reached, len(rows)))
                print(f"| {m} | {v.upper()} | {pm:.2f} ± {psd:.2f} | {pse:.2f} | {pm / rnd:.2f} | "
                      f"{om:.2f} ± {osd:.2f} | {ose:.2f} | {100 * reached / len(rows):.0f} % | {len(rows)} |")
            k = len(per)
            pm = sum(p[0] for p in per) / k
            pse = math.sqrt(sum(p[1] ** 2 for p in per)) / k
            xr = sum(p[2] for p in per) / k
            om = sum(p[3] for p in per) / k
            ose = math.sqrt(sum(p[4] ** 2 for p in per)) / k
            reached = sum(p[5] for p in per)
            n = sum(p[6] for p in per)
            print(f"| **{m}** | **average** | **{pm:.2f}** | {pse:.2f} | {xr:.2f} | **{om:.2f}** | {ose:.2f} | "
                  f"{100 * reached / n:.0f} % | {n} |")
        print()


if __name__ == "__main__":
    main(sys.argv[1:])
