#!/usr/bin/env bash
# The recorded chaos soaks of results/chaos/ (docs/chaos.md): run from the repository root with
# the release build, nothing else running. Logs the load average and the host's steal jiffies
# per CPU before and after each soak into results/chaos/machine.log, then keeps the soak's
# summaries (the large per-cycle records stay in runs/).
#   bash results/chaos/measure.sh 50hz   # 10 minutes at T_update 0.02 s, a fault every 30 s
#   bash results/chaos/measure.sh 1h     # one hour at T_update 0.1 s, a fault every 2 min
set -euo pipefail
kmpc=${KMPC:-target/release/kmpc}
log=results/chaos/machine.log
machine() {
    echo "$1 $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)" \
        "steal(cpu0,cpu1) $(awk '/^cpu[01] /{printf "%s ", $9}' /proc/stat)" >> "$log"
}
soak() {
    local id=$1; shift
    machine "before $id"
    "$kmpc" soak --chaos --fifo 80 --mlock --keep-awake --wake hybrid --out runs --run-id "$id" "$@" || true
    machine "after $id"
    mkdir -p "results/chaos/$id"
    for f in runs/"$id"/*; do
        case "$(basename "$f")" in
            trajectory.csv|controller-cycles*.csv|plant-plans.csv) ;;
            *) cp "$f" "results/chaos/$id/" ;;
        esac
    done
}
case "${1:-}" in
    50hz) soak chaos-10min-50hz --duration 10m --chaos-every 30s --t-update 0.02 ;;
    1h) soak chaos-1h --duration 1h ;;
    *) echo "usage: $0 50hz|1h" >&2; exit 2 ;;
esac
