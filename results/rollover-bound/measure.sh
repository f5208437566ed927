#!/bin/bash
# The rollover study with the load-transfer bound (issue #21): the roll-aware LL-MPC (`ll`,
# `ll-u`: the 8-state roll model linearised at every solve, its LTRs bounded by ocp.ltr_max)
# and the roll-aware KMPC (`lhs-cr40`, `lhs-cr70`, `lhs-cr100`: their models retrained on the
# roll plant, with the LTR read-out) on the paper 6x6 and frontier 8x6 grids, both roll sets,
# with the default bound (0.8) and without it (--ltr-max 0); NL-MPC on the worst case; then the
# roll models' multi-step LTR error (kmpc analyze --roll-only) and one `kmpc bench` run per set
# for the solve-time cost of the LTR rows.
# The sweeps are unbounded in time (plans take effect at once), so their verdicts do not depend
# on the machine; the bench is timed on core 1 with the machine's load and steal recorded.
# Usage: results/rollover-bound/measure.sh [KMPC_BINARY] (from the repository root).
set -euo pipefail
K=${1:-target/release/kmpc}
OUT=results/rollover-bound
M=ll,ll-u,lhs-cr40,lhs-cr70,lhs-cr100
W=shared/vehicle/params/hmmwv-roll-worst.toml
steal() { awk '/^cpu /{print $9}' /proc/stat; }
echo "start $(date -u +%FT%TZ) commit $(git rev-parse --short HEAD) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" > $OUT/machine.log
for grid in paper:6x6 frontier:8x6; do
  g=${grid%%:*}; r=${grid##*:}
  for set in nominal worst; do
    P=(); [ $set = worst ] && P=(--params $W)
    $K sweep --methods $M --grid $g --resolution $r --plant roll "${P[@]}" --restart --out $OUT/$g-$set-bound
    $K sweep --methods $M --grid $g --resolution $r --plant roll "${P[@]}" --ltr-max 0 --restart --out $OUT/$g-$set-free
  done
done
# NL-MPC is roll-aware on the quasi-static (worst-case) model only: both grids, both ways.
for grid in paper:6x6 frontier:8x6; do
  g=${grid%%:*}; r=${grid##*:}
  for b in bound free; do
    X=(); [ $b = free ] && X=(--ltr-max 0)
    $K sweep --methods nl --grid $g --resolution $r --plant roll --params $W "${X[@]}" --restart --out $OUT/$g-worst-nl-$b
  done
done
echo "sweeps done $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
mkdir -p $OUT/analyze-roll
$K analyze --roll-only --out-dir $OUT/analyze-roll > $OUT/analyze-roll/stdout.txt
echo "analyze done $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
$K bench --plant roll --params $W --methods ll,lhs-cr40,lhs-cr100 --reference ll --repeats 5 --core 1 --out $OUT/bench-worst
$K bench --plant roll --methods ll,lhs-cr40,lhs-cr100 --reference ll --repeats 5 --core 1 --out $OUT/bench-nominal
# NL-MPC on both subproblem solvers (Clarabel on the shooting QP, the condensed active-set QP).
$K bench --plant roll --params $W --methods nl --reference ll --repeats 3 --core 1 --out $OUT/bench-worst-nl
echo "end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
python3 $OUT/tabulate.py $OUT > $OUT/verdicts.md
