#!/usr/bin/env python3
"""The rollover study's table (results/rollover/verdicts.md) from the six sweep directories:
per grid and method, the passes on the planar plant, and on each roll set the passes, the wheel
lifts, the planar passes lost (and how many of them to wheel lift) and the largest |LTR| of a
pass (how close the passes come to lifting a wheel; a lift is |LTR| = 1)."""
import csv
import sys

out = sys.argv[1] if len(sys.argv) > 1 else "results/rollover"
SETS = [("nominal", "nominal (Chrono-calibrated, dynamic)"), ("worst", "worst case (VehicleModels.jl, quasi-static)")]


def rows(path):
    return {(r["method"], r["l_obs1"], r["u0"]): r for r in csv.DictReader(open(path))}


for grid, size in [("paper", "6x6"), ("frontier", "8x6")]:
    planar = rows(f"{out}/{grid}-planar/runs.csv")
    roll = {s: rows(f"{out}/{grid}-{s}/runs.csv") for s, _ in SETS}
    methods = list(dict.fromkeys(k[0] for k in planar))
    print(f"### {grid} grid ({size})\n")
    print("| method | planar passes | " + " | ".join(
        f"{label}: passes | wheel lifts | planar passes lost (to wheel lift) | largest \\|LTR\\| of a pass"
        for _, label in SETS) + " |")
    print("| --- | --- | " + " | ".join(["--- | --- | --- | ---"] * len(SETS)) + " |")
    for m in methods:
        keys = [k for k in planar if k[0] == m]
        passed = {k for k in keys if planar[k]["pass"] == "true"}
        cells = [m, f"{len(passed)}/{len(keys)}"]
        for s, _ in SETS:
            d = roll[s]
            p = sum(d[k]["pass"] == "true" for k in keys)
            lifts = sum(d[k]["failure"] == "wheel-lift" for k in keys)
            lost = [k for k in passed if d[k]["pass"] != "true"]
            to_lift = sum(d[k]["failure"] == "wheel-lift" for k in lost)
            passes = [k for k in keys if d[k]["pass"] == "true"]
            ltr = max((max(float(d[k]["ltr_front_max"]), float(d[k]["ltr_rear_max"])) for k in passes), default=None)
            shown = "-" if ltr is None else f"{ltr:.3f}"
            cells += [f"{p}/{len(keys)}", str(lifts), f"{len(lost)} ({to_lift})", shown]
        print("| " + " | ".join(cells) + " |")
    print()
