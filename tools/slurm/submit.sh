#!/usr/bin/env bash
# Submits a sharded `kmpc sweep` to Slurm: a job array of SHARDS tasks (sweep-array.sbatch, task
# K runs shard K/SHARDS into OUT/shard-K) and the merge (merge.sbatch, into OUT/merged), which
# starts only when every task of the array has succeeded (--dependency=afterok). Prints both job
# ids. Rerunning the same command after a kill resumes: each shard skips the runs it finished.
#
#   bash tools/slurm/submit.sh --kmpc PATH --shards N --out DIR --sweep-args "OPTIONS" [-- SBATCH_OPTIONS...]
#
#   --kmpc PATH          the kmpc binary (default: $KMPC, else kmpc on PATH); made absolute
#   --shards N           the number of shards (default: $SHARDS)
#   --out DIR            the output directory (default: $OUT); made absolute; logs in DIR/logs
#   --sweep-args STRING  the sweep's options without --shard/--out (default: $SWEEP_ARGS),
#                        split on whitespace, e.g. "--methods ll --grid paper --resolution 6x6"
#   -- SBATCH_OPTIONS    passed to both sbatch calls, e.g. -- --partition=short --time=1:00:00
#                        (keep sbatch's default --export=ALL: the jobs read KMPC, SWEEP_ARGS,
#                        SHARDS and OUT from the environment)
#   -h, --help           this text
#
# Output (stdout): "array job: ID" and "merge job: ID". Slurm's own output: DIR/logs/shard-K.out
# and DIR/logs/merge.out (appended to on resubmission).
set -euo pipefail

HERE=$(cd "$(dirname "$0")" && pwd)

usage() {
    awk 'NR == 1 || /^#SBATCH/ { next } /^#/ { sub(/^# ?/, ""); print; next } { exit }' "$0"
}

die() {
    echo "submit: $*" >&2
    exit 2
}

KMPC=${KMPC:-kmpc}
SHARDS=${SHARDS:-}
OUT=${OUT:-}
SWEEP_ARGS_SET=${SWEEP_ARGS+set}
SWEEP_ARGS=${SWEEP_ARGS:-}
EXTRA=()
while [ $# -gt 0 ]; do
    case "$1" in
        -h | --help)
            usage
            exit 0
            ;;
        --kmpc | --shards | --out | --sweep-args)
            [ $# -ge 2 ] || die "$1 needs a value (see --help)"
            case "$1" in
                --kmpc) KMPC=$2 ;;
                --shards) SHARDS=$2 ;;
                --out) OUT=$2 ;;
                --sweep-args)
                    SWEEP_ARGS=$2
                    SWEEP_ARGS_SET="set"
                    ;;
            esac
            shift 2
            ;;
        --)
            shift
            EXTRA=("$@")
            break
            ;;
        *) die "unknown argument '$1' (see --help)" ;;
    esac
done

command -v sbatch >/dev/null 2>&1 || die "sbatch not found: is this a Slurm submission host?"
KMPC_PATH=$(command -v "$KMPC") || die "kmpc binary '$KMPC' not found (give --kmpc PATH or set KMPC)"
case "$KMPC_PATH" in
    /*) ;;
    *) KMPC_PATH=$(cd "$(dirname "$KMPC_PATH")" && pwd)/$(basename "$KMPC_PATH") ;;
esac
[ -n "$SHARDS" ] || die "the number of shards is missing (give --shards N or set SHARDS)"
[[ "$SHARDS" =~ ^[1-9][0-9]*$ ]] || die "--shards $SHARDS is not a positive whole number"
[ -n "$OUT" ] || die "the output directory is missing (give --out DIR or set OUT)"
[ -n "$SWEEP_ARGS_SET" ] ||
    die "the sweep's options are missing (give --sweep-args \"...\" or set SWEEP_ARGS; \"\" for the defaults)"
mkdir -p "$OUT/logs"
OUT=$(cd "$OUT" && pwd)

export KMPC=$KMPC_PATH SHARDS OUT SWEEP_ARGS

# --parsable prints "jobid" or "jobid;cluster".
ARRAY_JOB=$(sbatch --parsable --array="1-$SHARDS" --output="$OUT/logs/shard-%a.out" \
    "${EXTRA[@]}" "$HERE/sweep-array.sbatch") || die "sbatch of the array failed"
ARRAY_JOB=${ARRAY_JOB%%;*}
MERGE_JOB=$(sbatch --parsable --dependency="afterok:$ARRAY_JOB" --kill-on-invalid-dep=yes \
    --output="$OUT/logs/merge.out" "${EXTRA[@]}" "$HERE/merge.sbatch") ||
    die "sbatch of the merge failed (the array is job $ARRAY_JOB)"
MERGE_JOB=${MERGE_JOB%%;*}

echo "array job: $ARRAY_JOB"
echo "merge job: $MERGE_JOB"
