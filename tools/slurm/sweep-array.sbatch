#!/usr/bin/env bash
#SBATCH --job-name=kmpc-sweep
#SBATCH --cpus-per-task=1
#SBATCH --open-mode=append
# One shard of a sharded `kmpc sweep`, as one task of a Slurm job array (task ids 1..SHARDS).
# Task K runs
#   $KMPC sweep $SWEEP_ARGS --shard K/$SHARDS --out $OUT/shard-K
# which writes OUT/shard-K/runs.csv (one row appended and flushed per run) and sweep.json.
# Resubmitting after a kill, a timeout or a node failure resumes: the sweep skips the runs that
# OUT/shard-K/runs.csv already holds. tools/slurm/submit.sh submits this array and the merge.
#
# Environment (sbatch passes the submitting shell's environment on by default):
#   KMPC        the kmpc binary (a path, or a name on PATH; default: kmpc)
#   SWEEP_ARGS  the sweep's options, split on whitespace (no quoting inside), without --shard
#               and --out, e.g. "--methods ll --grid paper --resolution 6x6"; when it has no
#               --jobs, the task adds --jobs $SLURM_CPUS_PER_TASK (1 when unset)
#   SHARDS      the number of shards N (the array must be --array=1-N, or a subset of it)
#   OUT         the output directory; the shards land in OUT/shard-1 .. OUT/shard-N
#
#   sbatch --array=1-4 tools/slurm/sweep-array.sbatch     (with the variables exported)
#   bash tools/slurm/sweep-array.sbatch --help
set -euo pipefail

if [ "${1:-}" = --help ] || [ "${1:-}" = -h ]; then
    awk 'NR == 1 || /^#SBATCH/ { next } /^#/ { sub(/^# ?/, ""); print; next } { exit }' "$0"
    exit 0
fi

die() {
    echo "sweep-array: $*" >&2
    exit 2
}

KMPC=${KMPC:-kmpc}
command -v "$KMPC" >/dev/null 2>&1 ||
    die "KMPC=$KMPC is not an executable (set KMPC to the kmpc binary's path)"
[ -n "${SWEEP_ARGS+set}" ] ||
    die "SWEEP_ARGS is not set (the sweep's options, e.g. SWEEP_ARGS='--methods ll --grid paper'; may be empty for the defaults)"
[ -n "${SHARDS:-}" ] || die "SHARDS is not set (the number of shards, the N of --array=1-N)"
[[ "$SHARDS" =~ ^[1-9][0-9]*$ ]] || die "SHARDS=$SHARDS is not a positive whole number"
[ -n "${OUT:-}" ] || die "OUT is not set (the output directory; shard K writes OUT/shard-K)"
[ -n "${SLURM_ARRAY_TASK_ID:-}" ] ||
    die "SLURM_ARRAY_TASK_ID is not set: run this as a job array, sbatch --array=1-$SHARDS $0"
TASK=$SLURM_ARRAY_TASK_ID
if ! [[ "$TASK" =~ ^[0-9]+$ ]] || [ "$TASK" -lt 1 ] || [ "$TASK" -gt "$SHARDS" ]; then
    die "array task id $TASK is outside 1..$SHARDS (submit with --array=1-$SHARDS)"
fi

read -r -a ARGS <<<"$SWEEP_ARGS"
JOBS_GIVEN=0
for a in "${ARGS[@]}"; do
    case "$a" in
        --shard | --shard=* | --out | --out=*)
            die "SWEEP_ARGS must not hold $a: the array sets --shard and --out" ;;
        --jobs | --jobs=*) JOBS_GIVEN=1 ;;
    esac
done
if [ "$JOBS_GIVEN" -eq 0 ]; then
    ARGS+=(--jobs "${SLURM_CPUS_PER_TASK:-1}")
fi

DIR=$OUT/shard-$TASK
mkdir -p "$DIR"
echo "sweep-array: job ${SLURM_ARRAY_JOB_ID:-?}_$TASK on $(hostname -s) at $(date -u +%FT%TZ):" \
    "$KMPC sweep ${ARGS[*]} --shard $TASK/$SHARDS --out $DIR"
exec "$KMPC" sweep "${ARGS[@]}" --shard "$TASK/$SHARDS" --out "$DIR"
