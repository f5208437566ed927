#!/bin/bash
# The rollover study without an LTR bound (issue #21): every method's verdicts on the paper 6x6
# and frontier 8x6 grids, on the planar plant and on the roll plant with both shipped sets.
# The controllers are today's (planar models, `--planar-models` since the roll-aware models exist);
# only the plant changes. Verdicts do not depend on
# timing (no --budget-ms: plans take effect at once), so they are exact; the solve times in the
# sweep directories are wall clock, recorded with the machine's load and steal in machine.log.
# Usage: results/rollover/measure.sh [KMPC_BINARY] (from the repository root).
set -euo pipefail
K=${1:-target/release/kmpc}
OUT=results/rollover
M=ll,ll-u,nl,ltf,ol1-cr100,ol2-cr100,lhs-cr100,lhs-sched
W=shared/vehicle/params/hmmwv-roll-worst.toml
steal() { awk '/^cpu /{print $9}' /proc/stat; }
{
  echo "start $(date -u +%FT%TZ) commit $(git rev-parse --short HEAD) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)"
} > $OUT/machine.log
for grid in paper:6x6 frontier:8x6; do
  g=${grid%%:*}; r=${grid##*:}
  $K sweep --methods $M --grid $g --resolution $r --plant planar --restart --out $OUT/$g-planar
  $K sweep --methods $M --grid $g --resolution $r --plant roll --planar-models --restart --out $OUT/$g-nominal
  $K sweep --methods $M --grid $g --resolution $r --plant roll --planar-models --params $W --restart --out $OUT/$g-worst
done
echo "end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg) steal_jiffies $(steal)" >> $OUT/machine.log
python3 $OUT/tabulate.py $OUT > $OUT/verdicts.md
