#!/usr/bin/env python3
"""The bound study's table (results/rollover-bound/verdicts.md): per grid, roll set and method
(LL-MPC, every KMPC, the scheduled KMPC, NL-MPC),
passes, wheel lifts and the largest |LTR| of any run with the bound (ocp.ltr_max 0.8) and
without it (--ltr-max 0), and the same method with its planar model (results/rollover, recorded
before the roll-aware model existed); then the bench rows (the cost of the LTR rows)."""
import csv
import json
import os
import sys

out = sys.argv[1] if len(sys.argv) > 1 else "results/rollover-bound"
old = os.path.join(os.path.dirname(out.rstrip("/")) or ".", "rollover")


def rows(path):
    return {(r["method"], r["l_obs1"], r["u0"]): r for r in csv.DictReader(open(path))}


def cells(d, keys):
    p = sum(d[k]["pass"] == "true" for k in keys)
    lifts = sum(d[k]["failure"] == "wheel-lift" for k in keys)
    ltr = max(max(float(d[k]["ltr_front_max"]), float(d[k]["ltr_rear_max"])) for k in keys)
    return [f"{p}/{len(keys)}", str(lifts), f"{ltr:.3f}"]


for grid, size in [("paper", "6x6"), ("frontier", "8x6")]:
    print(f"### {grid} grid ({size})\n")
    print("| set | method | bound 0.8: passes | wheel lifts | largest \\|LTR\\| | no bound: passes | wheel lifts | largest \\|LTR\\| | planar model, no bound: passes | wheel lifts |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for s in ["nominal", "worst"]:
        bound = rows(f"{out}/{grid}-{s}-bound/runs.csv")
        free = rows(f"{out}/{grid}-{s}-free/runs.csv")
        planar_path = f"{old}/{grid}-{s}/runs.csv"
        planar = rows(planar_path) if os.path.exists(planar_path) else {}
        for m in dict.fromkeys(k[0] for k in bound):
            keys = [k for k in bound if k[0] == m]
            row = [s, m] + cells(bound, keys) + cells(free, keys)
            if all(k in planar for k in keys):
                row += cells(planar, keys)[:2]
            else:
                row += ["-", "-"]
            print("| " + " | ".join(row) + " |")
        nl = f"{out}/{grid}-{s}-nl-bound/runs.csv"
        if os.path.exists(nl):
            bound, free = rows(nl), rows(f"{out}/{grid}-{s}-nl-free/runs.csv")
            keys = list(bound)
            row = [s, "nl"] + cells(bound, keys) + cells(free, keys)
            row += cells(planar, keys)[:2] if all(k in planar for k in keys) else ["-", "-"]
            print("| " + " | ".join(row) + " |")
    print()

print("### The margin: smaller bounds (worst case, paper grid)\n")
print("| method | bound | passes | wheel lifts | largest \\|LTR\\| |")
print("| --- | --- | --- | --- | --- |")
base = rows(f"{out}/paper-worst-bound/runs.csv")
base.update(rows(f"{out}/paper-worst-nl-bound/runs.csv"))
margins = [(m, rows(f"{out}/margin-worst-{m}/runs.csv")) for m in ["0.6", "0.5"]
           if os.path.exists(f"{out}/margin-worst-{m}/runs.csv")]
for method in dict.fromkeys(k[0] for _, d in margins for k in d):
    for m, d in [("0.8", base)] + margins:
        keys = [k for k in d if k[0] == method]
        print("| " + " | ".join([method, m] + cells(d, keys)) + " |")
print()

print("### The bound at 0.6 for NL-MPC and LTF-MPC (both grids and sets)\n")
print("| grid | set | method | bound 0.8: passes | wheel lifts | bound 0.6: passes | wheel lifts | largest \\|LTR\\| |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for grid in ["paper", "frontier"]:
    for s in ["nominal", "worst"]:
        path = f"{out}/margin06-{grid}-{s}/runs.csv"
        if not os.path.exists(path):
            continue
        at06 = rows(path)
        at08 = rows(f"{out}/{grid}-{s}-bound/runs.csv")
        at08.update(rows(f"{out}/{grid}-{s}-nl-bound/runs.csv"))
        for method in dict.fromkeys(k[0] for k in at06):
            k08 = [k for k in at08 if k[0] == method]
            k06 = [k for k in at06 if k[0] == method]
            print("| " + " | ".join([grid, s, method] + cells(at08, k08)[:2] + cells(at06, k06)) + " |")
print()

print("### Solve time of the LTR rows (kmpc bench on the roll plant)\n")
print("| set | row | backend | p50 [ms] | p99 [ms] | max [ms] | iterations mean | failed |")
print("| --- | --- | --- | --- | --- | --- | --- | --- |")
for s in ["nominal", "worst", "nominal-nl", "worst-nl"]:
    path = f"{out}/bench-{s}/bench.json"
    if not os.path.exists(path):
        continue
    report = json.load(open(path))
    for r in report["rows"]:
        print(f"| {s} | {r['label']} | {r['backend']} | {r['p50_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.3f} | {r['iterations_mean']:.2f} | {r['failed']} |")
    m = report["machine"]
    print(f"\n{s}: machine {json.dumps(m)}\n")
