#!/bin/bash
# The rollover study with the load-transfer bound (issue #21): every formulation on the roll
# plant, each with its roll-aware model and the bound (ocp.ltr_max 0.8) and without the bound
# (--ltr-max 0), on the paper 6x6 and frontier 8x6 grids, both roll sets:
# - LL-MPC (`ll`, `ll-u`: the 8-state roll model linearised at every solve);
# - every KMPC (`ol1-*`, `ol2-*`, `lhs-cr40..100`, `ltf`: their models retrained on the roll
#   plant with the LTR read-out) and the scheduled KMPC (`lhs-sched`, the LHS family's roll
#   models interpolated);
# - NL-MPC (the quasi-static model on the worst case, the dynamic one with the roll states on
#   the nominal set);
# then a margin study (smaller bounds on the worst-case paper grid), the roll models' multi-step
# LTR error (kmpc analyze --roll-only) and `kmpc bench` runs per set for the solve-time cost of
# the LTR rows.
# The sweeps are unbounded in time (plans take effect at once), so their verdicts do not depend
# on the machine; the bench is timed on core 1 with the machine's load and steal recorded.
# Usage: results/rollover-bound/measure.sh [KMPC_BINARY] (from the repository root).
# BOUND_ONLY=1 reruns only what the bound's settings and the LTR read-outs' calibration can
# change (the bounded sweeps, the margin, the roll models' analysis and the benches), keeping
# the recorded sweeps without the bound (no LTR rows, so the read-out does not enter them).
set -euo pipefail
K=${1:-target/release/kmpc}
OUT=results/rollover-bound
M=ll,ll-u,ol1-cr40,ol1-cr70,ol1-cr100,ol2-cr40,ol2-cr70,ol2-cr100,lhs-cr40,lhs-cr50,lhs-cr60,lhs-cr70,lhs-cr80,lhs-cr90,lhs-cr100,ltf,lhs-sched
W=shared/vehicle/params/hmmwv-roll-worst.toml
steal() { awk '/^cpu /{print $9}' /proc/stat; }
echo "start $(date -u +%FT%TZ) BOUND_ONLY=${BOUND_ONLY:-0} commit $(git rev-parse --short HEAD) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" > $OUT/machine.log
for grid in paper:6x6 frontier:8x6; do
  g=${grid%%:*}; r=${grid##*:}
  for set in nominal worst; do
    P=(); [ $set = worst ] && P=(--params $W)
    $K sweep --methods $M --grid $g --resolution $r --plant roll "${P[@]}" --restart --out $OUT/$g-$set-bound
    [ "${BOUND_ONLY:-0}" = 1 ] || $K sweep --methods $M --grid $g --resolution $r --plant roll "${P[@]}" --ltr-max 0 --restart --out $OUT/$g-$set-free
  done
done
# NL-MPC (slow on the dynamic model: its own sweeps), both sets, both grids, both ways.
for grid in paper:6x6 frontier:8x6; do
  g=${grid%%:*}; r=${grid##*:}
  for set in nominal worst; do
    P=(); [ $set = worst ] && P=(--params $W)
    for b in bound free; do
      X=(); [ $b = free ] && X=(--ltr-max 0)
      [ $b = free ] && [ "${BOUND_ONLY:-0}" = 1 ] && continue
      $K sweep --methods nl --grid $g --resolution $r --plant roll "${P[@]}" "${X[@]}" --restart --out $OUT/$g-$set-nl-$b
    done
  done
done
# The margin: smaller bounds on the worst-case paper grid (NL-MPC and two KMPCs).
for m in 0.6 0.5; do
  $K sweep --methods nl,lhs-cr40,lhs-cr70 --grid paper --resolution 6x6 --plant roll --params $W --ltr-max $m --restart --out $OUT/margin-worst-$m
done
# The bound at 0.6 for NL-MPC and LTF-MPC on both grids and both sets (the setting that keeps
# their wheels down).
for grid in paper:6x6 frontier:8x6; do
  g=${grid%%:*}; r=${grid##*:}
  for set in nominal worst; do
    P=(); [ $set = worst ] && P=(--params $W)
    $K sweep --methods nl,ltf --grid $g --resolution $r --plant roll "${P[@]}" --ltr-max 0.6 --restart --out $OUT/margin06-$g-$set
  done
done
echo "sweeps done $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
mkdir -p $OUT/analyze-roll
$K analyze --roll-only --out-dir $OUT/analyze-roll > $OUT/analyze-roll/stdout.txt
echo "analyze done $(date -u +%FT%TZ)" >> $OUT/machine.log
echo "benches start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
$K bench --plant roll --params $W --methods ll,lhs-cr40,lhs-cr100,ol2-cr100,lhs-sched --reference ll --repeats 5 --core 1 --out $OUT/bench-worst
$K bench --plant roll --methods ll,lhs-cr40,lhs-cr100,ol2-cr100,lhs-sched --reference ll --repeats 5 --core 1 --out $OUT/bench-nominal
# NL-MPC on both subproblem solvers (Clarabel on the shooting QP, the condensed active-set QP).
$K bench --plant roll --params $W --methods nl --reference ll --repeats 3 --core 1 --out $OUT/bench-worst-nl
$K bench --plant roll --methods nl --reference ll --repeats 3 --core 1 --out $OUT/bench-nominal-nl
echo "end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
python3 $OUT/tabulate.py $OUT > $OUT/verdicts.md
