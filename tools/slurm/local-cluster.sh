#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests of tools/slurm/ (test-array.sh).
#
#   bash tools/slurm/local-cluster.sh start  STATE_DIR   # install if missing, configure, start, wait for idle
#   bash tools/slurm/local-cluster.sh status STATE_DIR   # the daemons' pids and `sinfo`
#   bash tools/slurm/local-cluster.sh stop   STATE_DIR   # cancel its jobs, stop the daemons it started
#   bash tools/slurm/local-cluster.sh env    STATE_DIR   # prints `export SLURM_CONF=...` for a shell
#
# Everything lives under STATE_DIR: slurm.conf, a munge key, munged's socket, the daemons' state,
# spool, logs and pid files. No systemd and no system configuration are touched: munged runs with
# its own socket (slurm.conf's AuthInfo=socket=... points the daemons and the clients at it), and
# the daemons and clients read STATE_DIR/slurm.conf through SLURM_CONF. Needs root (slurmd starts
# jobs as their submitting user; SlurmUser=root). Installs Debian's slurm-wlm and munge with
# apt-get when they are missing (tools/scripts/install-test-deps.sh does the same).
#
# Environment: KMPC_SLURMCTLD_PORT and KMPC_SLURMD_PORT (default: the first pair of free ports
# from 16817/16818 on, in steps of 2, away from a system Slurm's 6817/6818, so that two such
# clusters can run side by side); KMPC_SLURM_WAIT (seconds to wait for the node, default 60).
set -euo pipefail

usage() {
    awk 'NR == 1 || /^#SBATCH/ { next } /^#/ { sub(/^# ?/, ""); print; next } { exit }' "$0"
}

die() {
    echo "local-cluster: $*" >&2
    exit 1
}

case "${1:-}" in
    -h | --help | help)
        usage
        exit 0
        ;;
    start | stop | status | env) ;;
    "")
        usage >&2
        exit 2
        ;;
    *) die "unknown command '$1' (expected start, stop, status or env; see --help)" ;;
esac
CMD=$1
[ $# -eq 2 ] || die "$CMD needs exactly one STATE_DIR argument (see --help)"
mkdir -p "$2"
STATE=$(cd "$2" && pwd)

CONF=$STATE/slurm.conf
MUNGE_DIR=$STATE/munge
MUNGE_SOCKET=$MUNGE_DIR/munge.socket
MUNGE_PID=$MUNGE_DIR/munged.pid
CTLD_PID=$STATE/run/slurmctld.pid
SLURMD_PID=$STATE/run/slurmd.pid
LOG=$STATE/log
WAIT=${KMPC_SLURM_WAIT:-60}
export SLURM_CONF=$CONF

# The pid in pid file $2 if that process is alive and is daemon $1 (not another process that got
# the pid of a daemon gone without removing its pid file), else nothing and false.
live_pid() {
    local pid
    [ -s "$2" ] || return 1
    pid=$(tr -dc '0-9' <"$2")
    [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null || return 1
    [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$1" ] || return 1
    echo "$pid"
}

install_packages() {
    local missing=()
    command -v munged >/dev/null 2>&1 || missing+=(munge)
    for tool in slurmctld slurmd sbatch; do
        command -v "$tool" >/dev/null 2>&1 || { missing+=(slurm-wlm); break; }
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    [ "$(id -u)" -eq 0 ] || die "${missing[*]} missing and not root: install Debian's slurm-wlm and munge"
    echo "local-cluster: installing ${missing[*]} with apt-get"
    export DEBIAN_FRONTEND=noninteractive
    # A fresh image has no package lists: update them first (once), and once more when stale
    # lists name versions the mirror no longer has.
    if ! apt-cache show "${missing[@]}" >/dev/null 2>&1; then
        apt-get update
    fi
    # The daemons, the clients and the basic plugins, not the recommended extra plugins.
    if ! apt-get install -y --no-install-recommends "${missing[@]}"; then
        apt-get update
        apt-get install -y --no-install-recommends "${missing[@]}"
    fi
}

# True when something listens on 127.0.0.1 port $1.
port_busy() {
    timeout 1 bash -c "exec 3<>/dev/tcp/127.0.0.1/$1" 2>/dev/null
}

# Sets CTLD_PORT and SLURMD_PORT: the environment's, else the first free pair from 16817/16818.
choose_ports() {
    if [ -n "${KMPC_SLURMCTLD_PORT:-}" ] || [ -n "${KMPC_SLURMD_PORT:-}" ]; then
        CTLD_PORT=${KMPC_SLURMCTLD_PORT:-16817}
        SLURMD_PORT=${KMPC_SLURMD_PORT:-16818}
        return 0
    fi
    local p
    for p in $(seq 16817 2 16915); do
        if ! port_busy "$p" && ! port_busy $((p + 1)); then
            CTLD_PORT=$p
            SLURMD_PORT=$((p + 1))
            return 0
        fi
    done
    die "no free pair of ports in 16817..16916 (set KMPC_SLURMCTLD_PORT and KMPC_SLURMD_PORT)"
}

write_config() {
    local host node
    choose_ports
    host=$(hostname -s)
    # `slurmd -C` prints this machine's NodeName line (CPUs, sockets, cores, RealMemory).
    node=$(slurmd -C | grep '^NodeName=') || die "slurmd -C printed no NodeName line"
    case "$node" in
        "NodeName=$host "*) ;;
        *) die "slurmd -C names another node than $(hostname -s): $node" ;;
    esac
    # Daemons and clients reach each other on the loopback address: no name lookup of the host.
    mkdir -p "$STATE/ctld" "$STATE/spool" "$STATE/run" "$LOG"
    cat >"$CONF" <<CONF
# Written by tools/slurm/local-cluster.sh: a one-node cluster under $STATE.
ClusterName=kmpc-local
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$CTLD_PORT
SlurmdPort=$SLURMD_PORT
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$MUNGE_SOCKET
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$CTLD_PID
SlurmdPidFile=$SLURMD_PID
SlurmctldLogFile=$LOG/slurmctld.log
SlurmdLogFile=$LOG/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MinJobAge=600
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
}

start_munge() {
    if live_pid munged "$MUNGE_PID" >/dev/null; then
        return 0
    fi
    mkdir -p "$MUNGE_DIR"
    chmod 0700 "$MUNGE_DIR"
    if [ ! -s "$MUNGE_DIR/munge.key" ]; then
        dd if=/dev/urandom of="$MUNGE_DIR/munge.key" bs=1024 count=1 status=none
    fi
    chmod 0400 "$MUNGE_DIR/munge.key"
    # --force: STATE_DIR may lie under a world-writable (sticky) /tmp.
    munged --force \
        --socket="$MUNGE_SOCKET" \
        --key-file="$MUNGE_DIR/munge.key" \
        --pid-file="$MUNGE_PID" \
        --log-file="$MUNGE_DIR/munged.log" \
        --seed-file="$MUNGE_DIR/munged.seed" ||
        die "munged did not start; its log: $MUNGE_DIR/munged.log"
    for _ in $(seq 100); do
        [ -S "$MUNGE_SOCKET" ] && live_pid munged "$MUNGE_PID" >/dev/null && return 0
        sleep 0.1
    done
    die "munged did not create $MUNGE_SOCKET; its log: $MUNGE_DIR/munged.log"
}

node_state() {
    sinfo -h -N -o '%t' 2>/dev/null | head -n 1
}

start() {
    install_packages
    if live_pid slurmctld "$CTLD_PID" >/dev/null || live_pid slurmd "$SLURMD_PID" >/dev/null; then
        echo "local-cluster: already running under $STATE"
    else
        write_config
        start_munge
        # -i: ignore state left by an earlier cluster in the same STATE_DIR.
        slurmctld -i -f "$CONF" || die "slurmctld did not start; its log: $LOG/slurmctld.log"
        slurmd -f "$CONF" || die "slurmd did not start; its log: $LOG/slurmd.log"
    fi
    local deadline=$((SECONDS + WAIT)) state=""
    while [ $SECONDS -lt $deadline ]; do
        state=$(node_state)
        if [ "$state" = idle ]; then
            echo "local-cluster: node $(hostname -s) idle (SLURM_CONF=$CONF)"
            return 0
        fi
        sleep 0.5
    done
    echo "local-cluster: node not idle after ${WAIT}s (state: '${state:-none}'); logs under $LOG" >&2
    tail -n 20 "$LOG/slurmctld.log" "$LOG/slurmd.log" >&2 2>/dev/null || true
    exit 1
}

# Sends TERM to the process in pid file $2 (named $1) and waits for it to exit (KILL after 10 s).
stop_daemon() {
    local name=$1 pid
    pid=$(live_pid "$name" "$2") || return 0
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 100); do
        kill -0 "$pid" 2>/dev/null || { echo "local-cluster: stopped $name ($pid)"; return 0; }
        sleep 0.1
    done
    echo "local-cluster: $name ($pid) ignored TERM for 10 s: KILL" >&2
    kill -KILL "$pid" 2>/dev/null || true
    for _ in $(seq 50); do
        kill -0 "$pid" 2>/dev/null || return 0
        sleep 0.1
    done
    die "$name ($pid) did not exit"
}

stop() {
    if live_pid slurmctld "$CTLD_PID" >/dev/null && [ -f "$CONF" ]; then
        # This cluster's jobs only (SLURM_CONF is this STATE_DIR's): cancel them, so that no job
        # step outlives its slurmd.
        local jobs
        jobs=$(squeue -h -o '%A' 2>/dev/null | sort -u | tr '\n' ' ')
        if [ -n "${jobs// /}" ]; then
            # shellcheck disable=SC2086
            scancel $jobs 2>/dev/null || true
            for _ in $(seq 100); do
                [ -z "$(squeue -h -o '%A' 2>/dev/null)" ] && break
                sleep 0.1
            done
        fi
    fi
    stop_daemon slurmd "$SLURMD_PID"
    stop_daemon slurmctld "$CTLD_PID"
    stop_daemon munged "$MUNGE_PID"
}

status() {
    local name file pid rc=0
    for name in munged slurmctld slurmd; do
        case $name in
            munged) file=$MUNGE_PID ;;
            slurmctld) file=$CTLD_PID ;;
            slurmd) file=$SLURMD_PID ;;
        esac
        if pid=$(live_pid "$name" "$file"); then
            echo "$name: running ($pid)"
        else
            echo "$name: not running"
            rc=3
        fi
    done
    if [ $rc -eq 0 ]; then
        sinfo
    fi
    return $rc
}

case "$CMD" in
    start) start ;;
    stop) stop ;;
    status) status ;;
    env) echo "export SLURM_CONF=$CONF" ;;
esac
