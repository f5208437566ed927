#!/usr/bin/env bash
# The measurements of docs/scheduled-kmpc.md (issue #18), as run on 2026-12-17 08:24-08:45 UTC,
# each with the machine's state before and after: the load average and the steal jiffies of both
# cores (/proc/stat, column 9), in machine.log.
# Run from the repository root with the release binary built: bash results/scheduled-kmpc/measure.sh
set -u
K=${K:-$CARGO_TARGET_DIR/release/kmpc}
R=results/scheduled-kmpc
LOG=$R/machine.log
stamp() { echo "== $(date -u +%FT%TZ) $1: load $(cut -d' ' -f1-3 /proc/loadavg) steal $(awk '/^cpu[01] /{print $1":"$9}' /proc/stat | tr '\n' ' ')" >> $LOG; }
run() { local name=$1; shift; stamp "start $name"; nice "$@" > $R/$name.log 2>&1; stamp "end $name"; }
: > $LOG
SCHED=lhs-sched,lhs-sched-now
LHS=lhs-cr40,lhs-cr50,lhs-cr60,lhs-cr70,lhs-cr80,lhs-cr90,lhs-cr100
# Solve times: lhs-sched against lhs-cr100 in one bench run, pinned to core 1 (--core 0 is the
# first core of the taskset). The pair alternates 8 times after a warm-up method, since this VM's
# speed drifts by 10-30 % between consecutive blocks of a bench run: compare each pair's medians.
M=lhs-cr70; for i in 1 2 3 4 5 6 7 8; do M=$M,lhs-cr100,lhs-sched; done
run bench taskset -c 1 $K bench --backends active-set --methods $M --repeats 3 --core 0 --out $R/bench
# The CR x T_update study and the scheduled variants, frontier 8 x 6.
run frontier-8x6 $K sweep --methods $SCHED,$LHS --grid frontier --resolution 8x6 --t-update 0.1,0.2,0.3,0.4,0.5 --out $R/frontier-8x6
# Frontier 11 x 11 and the paper grid 6 x 6.
run frontier-11x11 $K sweep --methods $SCHED,$LHS --grid frontier --resolution 11x11 --t-update 0.1,0.2 --out $R/frontier-11x11
run paper-6x6 $K sweep --methods $SCHED,$LHS --grid paper --resolution 6x6 --t-update 0.1,0.2 --out $R/paper-6x6
# NL-MPC on the same grids.
run frontier-8x6-nl $K sweep --methods nl --grid frontier --resolution 8x6 --t-update 0.1,0.2 --out $R/frontier-8x6-nl
run paper-6x6-nl $K sweep --methods nl --grid paper --resolution 6x6 --t-update 0.1,0.2 --out $R/paper-6x6-nl
run frontier-11x11-nl $K sweep --methods nl --grid frontier --resolution 11x11 --t-update 0.1,0.2 --out $R/frontier-11x11-nl
# Fig. 2D for the schedule, and the exact-vs-blended map error.
run analyze $K analyze --out-dir $R/analyze
stamp "start sched-grid"; cargo run --release -p kmpc-controller --example sched_grid > $R/sched-grid.log 2>&1; stamp "end sched-grid"
echo DONE >> $LOG
