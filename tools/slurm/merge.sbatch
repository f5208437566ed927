#!/usr/bin/env bash
#SBATCH --job-name=kmpc-merge
#SBATCH --cpus-per-task=1
#SBATCH --open-mode=append
# The merge of a sharded `kmpc sweep`, run after its array (tools/slurm/submit.sh submits it
# with --dependency=afterok:<array job>):
#   $KMPC sweep merge $OUT/merged $OUT/shard-1 .. $OUT/shard-$SHARDS
# which writes OUT/merged/runs.csv (sorted by run index), summary.json, the maps, the plots and
# report.html. kmpc refuses shards of different sweeps.
#
# Environment: KMPC (the kmpc binary; default: kmpc), OUT (the directory holding the shards),
# SHARDS (the number of shards: every OUT/shard-K for K in 1..SHARDS must exist; when unset,
# every OUT/shard-* is merged).
#
#   sbatch --dependency=afterok:<array job> tools/slurm/merge.sbatch
#   bash tools/slurm/merge.sbatch --help
set -euo pipefail

if [ "${1:-}" = --help ] || [ "${1:-}" = -h ]; then
    awk 'NR == 1 || /^#SBATCH/ { next } /^#/ { sub(/^# ?/, ""); print; next } { exit }' "$0"
    exit 0
fi

die() {
    echo "merge: $*" >&2
    exit 2
}

KMPC=${KMPC:-kmpc}
command -v "$KMPC" >/dev/null 2>&1 ||
    die "KMPC=$KMPC is not an executable (set KMPC to the kmpc binary's path)"
[ -n "${OUT:-}" ] || die "OUT is not set (the directory holding shard-1 .. shard-N)"
[ -d "$OUT" ] || die "OUT=$OUT is not a directory"

SHARD_DIRS=()
if [ -n "${SHARDS:-}" ]; then
    [[ "$SHARDS" =~ ^[1-9][0-9]*$ ]] || die "SHARDS=$SHARDS is not a positive whole number"
    for k in $(seq 1 "$SHARDS"); do
        [ -d "$OUT/shard-$k" ] || die "$OUT/shard-$k is missing (did array task $k run?)"
        SHARD_DIRS+=("$OUT/shard-$k")
    done
else
    for d in "$OUT"/shard-*; do
        [ -d "$d" ] && SHARD_DIRS+=("$d")
    done
    [ ${#SHARD_DIRS[@]} -gt 0 ] || die "no $OUT/shard-* directories to merge"
fi

echo "merge: job ${SLURM_JOB_ID:-?} at $(date -u +%FT%TZ): $KMPC sweep merge $OUT/merged ${SHARD_DIRS[*]}"
exec "$KMPC" sweep merge "$OUT/merged" "${SHARD_DIRS[@]}"
