#!/usr/bin/env python3
"""For every run of `ll` that lifted a wheel under the bound (paper grid, worst case): did the QP
meet the bound in every solve (LTR slack 0, so the lift is the prediction's error) or not? Reads
the per-solve slack that `controller/examples/ltr_trace.rs` prints (same controller, same
defaults). Usage, from the repository root after
`cargo build --release -p kmpc-controller --example ltr_trace`:
    python3 results/rollover-bound/slack.py [target/release/examples/ltr_trace] > results/rollover-bound/slack.txt"""
import csv
import subprocess
import sys

trace = sys.argv[1] if len(sys.argv) > 1 else "target/release/examples/ltr_trace"
rows = csv.DictReader(open("results/rollover-bound/paper-worst-bound/runs.csv"))
print("| L [m] | U0 [m/s] | solves | solves with LTR slack > 1e-6 | largest slack | verdict |")
print("| --- | --- | --- | --- | --- | --- |")
for r in rows:
    if r["method"] != "ll" or r["failure"] != "wheel-lift":
        continue
    out = subprocess.run([trace, r["l_obs1"], r["u0"]], capture_output=True, text=True, check=True).stdout
    slacks = [float(line.split("slack ")[1]) for line in out.splitlines() if "slack " in line]
    verdict = [line for line in out.splitlines() if line.startswith(("Fail", "Pass"))][0]
    kind = "wheel lift" if "WheelLift" in verdict else verdict[:40]
    print(f"| {r['l_obs1']} | {r['u0']} | {len(slacks)} | {sum(s > 1e-6 for s in slacks)} | {max(slacks):.4f} | {kind} |")
