#!/usr/bin/env bash
# End-to-end check of tools/slurm/ on a one-node Slurm cluster that it starts and always stops
# (local-cluster.sh; installs Debian's slurm-wlm and munge when missing; needs root):
#   1. a small sweep unsharded into one directory;
#   2. the same sweep as a 4-task array plus the dependent merge (submit.sh); waits for both
#      jobs, checks their states and outputs; the merged runs.csv must equal the unsharded one
#      after sorting the rows and removing the wall-clock columns (solve_*_ms, solve_times_us);
#   3. kill and rerun: one shard run to the end in one directory, the same shard in another
#      killed (SIGKILL) after some but not all of its rows, rerun there: its runs.csv must equal
#      the undisturbed one's (same filtering).
# Prints PASS/FAIL lines; exits non-zero on any failure.
#
#   bash tools/slurm/test-array.sh [KMPC]     (or KMPC=path/to/kmpc bash tools/slurm/test-array.sh)
#
# Environment: KMPC (the kmpc binary, when not given as the argument); KMPC_SLURM_TEST_DIR (a
# directory to work in and keep, default: a temporary one, removed after a pass);
# KMPC_SLURM_TEST_TIMEOUT (seconds to wait for the jobs, default 300); KMPC_SLURM_TEST_SWEEP
# (the sweep, default the small LL-MPC sweep below) and KMPC_SLURM_TEST_KILL_SWEEP (the
# kill-and-rerun check's).
set -euo pipefail

HERE=$(cd "$(dirname "$0")" && pwd)
case "${1:-}" in
    -h | --help)
        awk 'NR == 1 { next } /^#/ { sub(/^# ?/, ""); print; next } { exit }' "$0"
        exit 0
        ;;
esac
[ $# -le 1 ] || { echo "test-array: at most one argument, the kmpc binary (see --help)" >&2; exit 2; }

KMPC=${1:-${KMPC:-}}
[ -n "$KMPC" ] || { echo "test-array: give the kmpc binary as the argument or in KMPC" >&2; exit 2; }
KMPC=$(command -v "$KMPC") || { echo "test-array: kmpc binary '$KMPC' not found" >&2; exit 2; }
case "$KMPC" in /*) ;; *) KMPC=$PWD/$KMPC ;; esac
SWEEP_ARGS=${KMPC_SLURM_TEST_SWEEP:---methods ll --grid paper --resolution 2x2 --perturb mu=0.6..1.0,delay_ms=0..20 --draws 2 --seed 7 --jobs 1}
# The kill-and-rerun check's sweep: the same with more draws (an LL-MPC run takes some 25 ms, so
# that a shard of 4 runs ends before a poll can catch it between its first and its last row).
KILL_SWEEP_ARGS=${KMPC_SLURM_TEST_KILL_SWEEP:---methods ll --grid paper --resolution 2x2 --perturb mu=0.6..1.0,delay_ms=0..20 --draws 16 --seed 7 --jobs 1}
TIMEOUT=${KMPC_SLURM_TEST_TIMEOUT:-300}
SHARDS=4
# The columns that are wall-clock measurements: they differ between any two runs (kmpc's
# sweep::runs::TIMING_COLUMNS).
WALL_CLOCK=solve_mean_ms,solve_p50_ms,solve_p99_ms,solve_max_ms,solve_total_ms,solve_times_us

if [ -n "${KMPC_SLURM_TEST_DIR:-}" ]; then
    WORK=$KMPC_SLURM_TEST_DIR
    KEEP=1
    mkdir -p "$WORK"
    WORK=$(cd "$WORK" && pwd)
else
    WORK=$(mktemp -d "${TMPDIR:-/tmp}/kmpc-slurm-test.XXXXXX")
    KEEP=0
fi
FAILED=0
CHILD=""

cleanup() {
    local rc=$?
    if [ -n "$CHILD" ]; then
        kill -KILL "$CHILD" 2>/dev/null || true
        wait "$CHILD" 2>/dev/null || true
    fi
    bash "$HERE/local-cluster.sh" stop "$WORK/cluster" || rc=1
    if [ "$rc" -eq 0 ] && [ "$KEEP" -eq 0 ]; then
        rm -rf "$WORK"
    else
        echo "test-array: work directory kept: $WORK"
    fi
    exit "$rc"
}
trap cleanup EXIT

pass() { echo "PASS: $*"; }
fail() {
    echo "FAIL: $*"
    FAILED=1
}
# A failure after which the rest cannot run.
fatal() {
    echo "FAIL: $*"
    exit 1
}
elapsed() { echo "$((SECONDS - START))s"; }
START=$SECONDS

# A runs.csv ($1) with the wall-clock columns removed (chosen by header name; any may be absent),
# the header first and the rows sorted (C locale). Fields may be double-quoted with commas inside.
normalize() {
    [ -s "$1" ] || { echo "test-array: $1 is missing or empty" >&2; return 1; }
    awk -v drop="$WALL_CLOCK" '
        function split_csv(line, f,    n, i, c, q, cur) {
            n = 0; cur = ""; q = 0
            for (i = 1; i <= length(line); i++) {
                c = substr(line, i, 1)
                if (c == "\"") q = !q
                if (c == "," && !q) { f[++n] = cur; cur = "" } else cur = cur c
            }
            f[++n] = cur
            return n
        }
        BEGIN { nd = split(drop, d, ","); for (i = 1; i <= nd; i++) dropped[d[i]] = 1 }
        {
            sub(/\r$/, "")
            n = split_csv($0, f)
            if (NR == 1) for (i = 1; i <= n; i++) skip[i] = (f[i] in dropped)
            out = ""; first = 1
            for (i = 1; i <= n; i++) if (!skip[i]) { out = out (first ? "" : ",") f[i]; first = 0 }
            print out
        }' "$1" >"$1.tmp"
    head -n 1 "$1.tmp"
    tail -n +2 "$1.tmp" | LC_ALL=C sort
    rm -f "$1.tmp"
}

# Data rows of a runs.csv (complete lines after the header; 0 when missing).
rows() {
    if [ -f "$1" ]; then
        local n
        n=$(wc -l <"$1")
        echo $((n > 0 ? n - 1 : 0))
    else
        echo 0
    fi
}

# Compares two runs.csv files ($1 expected, $2 actual) after normalize; $3 names the check.
same_runs() {
    local a b
    a=$(normalize "$1") || { fail "$3: cannot read $1"; return; }
    b=$(normalize "$2") || { fail "$3: cannot read $2"; return; }
    if [ "$a" = "$b" ]; then
        pass "$3 ($(($(printf '%s\n' "$a" | wc -l) - 1)) rows, wall-clock columns removed)"
    else
        fail "$3: $2 differs from $1 (wall-clock columns removed, rows sorted):"
        diff <(printf '%s\n' "$a") <(printf '%s\n' "$b") | head -n 20 || true
    fi
}

echo "test-array: kmpc $KMPC; work directory $WORK"
echo "test-array: sweep $SWEEP_ARGS"
read -r -a ARGS <<<"$SWEEP_ARGS"
read -r -a KILL_ARGS <<<"$KILL_SWEEP_ARGS"

# 1. The cluster and the unsharded sweep.
bash "$HERE/local-cluster.sh" start "$WORK/cluster" || fatal "the local Slurm cluster did not start"
export SLURM_CONF=$WORK/cluster/slurm.conf
pass "local Slurm cluster up ($(elapsed))"

"$KMPC" sweep "${ARGS[@]}" --out "$WORK/unsharded" >"$WORK/unsharded.log" 2>&1 ||
    { cat "$WORK/unsharded.log"; fatal "the unsharded sweep failed"; }
TOTAL=$(rows "$WORK/unsharded/runs.csv")
[ "$TOTAL" -ge 1 ] || fatal "the unsharded sweep wrote no rows to $WORK/unsharded/runs.csv"
pass "unsharded sweep: $TOTAL runs ($(elapsed))"

# 2. The array and the merge.
SUBMIT=$(bash "$HERE/submit.sh" --kmpc "$KMPC" --shards "$SHARDS" --out "$WORK/sharded" \
    --sweep-args "$SWEEP_ARGS") || fatal "submit.sh failed"
echo "$SUBMIT"
ARRAY_JOB=$(awk '/^array job: / { print $3 }' <<<"$SUBMIT")
MERGE_JOB=$(awk '/^merge job: / { print $3 }' <<<"$SUBMIT")
[[ "$ARRAY_JOB" =~ ^[0-9]+$ && "$MERGE_JOB" =~ ^[0-9]+$ ]] ||
    fatal "submit.sh printed no job ids: $SUBMIT"

deadline=$((SECONDS + TIMEOUT))
while [ -n "$(squeue -h -j "$ARRAY_JOB,$MERGE_JOB" -o '%i %T' 2>/dev/null)" ]; do
    if [ $SECONDS -ge $deadline ]; then
        squeue -j "$ARRAY_JOB,$MERGE_JOB" || true
        tail -n 20 "$WORK"/sharded/logs/*.out 2>/dev/null || true
        fatal "jobs $ARRAY_JOB and $MERGE_JOB still queued or running after ${TIMEOUT}s"
    fi
    sleep 0.5
done
pass "array job $ARRAY_JOB and merge job $MERGE_JOB left the queue ($(elapsed))"

# Each job's final state, from slurmctld's records (kept MinJobAge=600 s by local-cluster.sh).
STATES=$(scontrol -o show job "$ARRAY_JOB" 2>/dev/null; scontrol -o show job "$MERGE_JOB" 2>/dev/null) || true
BAD=$(awk '{ id = ""; aj = ""; at = ""; st = ""; ec = ""
    for (i = 1; i <= NF; i++) {
        if ($i ~ /^JobId=/ && id == "") id = substr($i, 7)
        if ($i ~ /^ArrayJobId=/) aj = substr($i, 12)
        if ($i ~ /^ArrayTaskId=/) at = substr($i, 13)
        if ($i ~ /^JobState=/) st = substr($i, 10)
        if ($i ~ /^ExitCode=/) ec = substr($i, 10)
    }
    if (aj != "") id = aj "_" at
    if (st != "COMPLETED" || ec != "0:0") print id, st, ec }' <<<"$STATES")
COUNT=$(grep -c '^JobId=' <<<"$STATES" || true)
if [ -z "$BAD" ] && [ "$COUNT" -eq $((SHARDS + 1)) ]; then
    pass "all $SHARDS array tasks and the merge COMPLETED with exit code 0:0"
else
    fail "job states ($COUNT records, expected $((SHARDS + 1))); not COMPLETED 0:0: ${BAD:-none}"
    tail -n 20 "$WORK"/sharded/logs/*.out 2>/dev/null || true
fi

SUM=0
for k in $(seq 1 "$SHARDS"); do
    d=$WORK/sharded/shard-$k
    if [ -f "$d/runs.csv" ] && [ -f "$d/sweep.json" ]; then
        SUM=$((SUM + $(rows "$d/runs.csv")))
    else
        fail "shard $k: $d/runs.csv or sweep.json missing"
    fi
done
if [ "$SUM" -eq "$TOTAL" ]; then
    pass "the $SHARDS shards hold $SUM runs together, as many as the unsharded sweep"
else
    fail "the $SHARDS shards hold $SUM runs together, the unsharded sweep $TOTAL"
fi
for f in runs.csv summary.json report.html; do
    [ -s "$WORK/sharded/merged/$f" ] || fail "merge: $WORK/sharded/merged/$f missing or empty"
done
# The merge writes every file the unsharded sweep writes; the maps and robustness.csv, which
# hold no wall-clock figure, byte for byte.
MISSING="" DIFFERENT="" SAME=0
for path in "$WORK"/unsharded/*; do
    f=$(basename "$path")
    if [ ! -e "$WORK/sharded/merged/$f" ]; then
        MISSING="$MISSING $f"
    else
        case "$f" in
            map-*.svg | robustness.csv)
                if cmp -s "$path" "$WORK/sharded/merged/$f"; then
                    SAME=$((SAME + 1))
                else
                    DIFFERENT="$DIFFERENT $f"
                fi
                ;;
        esac
    fi
done
if [ -z "$MISSING" ] && [ -z "$DIFFERENT" ]; then
    pass "the merge wrote every file of the unsharded sweep ($SAME maps and tables byte for byte)"
else
    fail "merge: missing:${MISSING:- none}; differing from the unsharded sweep's:${DIFFERENT:- none}"
fi
same_runs "$WORK/unsharded/runs.csv" "$WORK/sharded/merged/runs.csv" \
    "merged runs.csv equals the unsharded one"

# 3. Kill and rerun one shard (shard 1 of 2, outside Slurm).
KILL_SHARD=1/2
"$KMPC" sweep "${KILL_ARGS[@]}" --shard "$KILL_SHARD" --out "$WORK/kill/whole" >"$WORK/kill-whole.log" 2>&1 ||
    { cat "$WORK/kill-whole.log"; fatal "shard $KILL_SHARD failed"; }
WHOLE=$(rows "$WORK/kill/whole/runs.csv")
if [ "$WHOLE" -lt 2 ]; then
    fail "shard $KILL_SHARD has $WHOLE runs: too few to kill it in the middle"
else
    KILLED=""
    for attempt in 1 2 3; do
        d=$WORK/kill/killed-$attempt
        "$KMPC" sweep "${KILL_ARGS[@]}" --shard "$KILL_SHARD" --out "$d" >"$d.log" 2>&1 &
        CHILD=$!
        n=0
        while kill -0 "$CHILD" 2>/dev/null; do
            n=$(rows "$d/runs.csv")
            if [ "$n" -ge 1 ] && [ "$n" -lt "$WHOLE" ]; then
                kill -KILL "$CHILD" 2>/dev/null || true
                break
            fi
            sleep 0.01
        done
        wait "$CHILD" 2>/dev/null || true
        CHILD=""
        n=$(rows "$d/runs.csv")
        if [ "$n" -ge 1 ] && [ "$n" -lt "$WHOLE" ]; then
            KILLED=$d
            pass "shard $KILL_SHARD killed (SIGKILL) after $n of $WHOLE runs (attempt $attempt)"
            break
        fi
        echo "test-array: attempt $attempt ended with $n of $WHOLE runs before the kill; again"
    done
    if [ -z "$KILLED" ]; then
        fail "could not kill shard $KILL_SHARD between its first and its last run in 3 attempts"
    else
        "$KMPC" sweep "${KILL_ARGS[@]}" --shard "$KILL_SHARD" --out "$KILLED" >>"$KILLED.log" 2>&1 ||
            { cat "$KILLED.log"; fail "the rerun of the killed shard failed"; }
        same_runs "$WORK/kill/whole/runs.csv" "$KILLED/runs.csv" \
            "killed and rerun shard equals the undisturbed one"
    fi
fi

echo "test-array: $(elapsed) in all"
if [ "$FAILED" -ne 0 ]; then
    echo "FAIL: test-array"
    exit 1
fi
echo "PASS: test-array"
