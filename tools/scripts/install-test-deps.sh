#!/usr/bin/env bash
# Installs what the tests need beyond the Rust toolchain, from Debian's packages:
#   - chromium, for the browser test of the HTML reports (tools/tests/cli/report_html.rs);
#   - slurm-wlm and munge, for the Slurm job-array test (tools/tests/cli/slurm.rs, which runs
#     tools/slurm/test-array.sh on a one-node cluster of its own).
# Idempotent: installs only what is missing (/usr/bin/chromium; slurmctld, slurmd, sbatch;
# munged), running `apt-get update` at most once and only when needed. Uses sudo only when not
# root.
#   bash tools/scripts/install-test-deps.sh
set -euo pipefail

CHROMIUM=/usr/bin/chromium

have() { command -v "$1" >/dev/null 2>&1; }

# Each group: the packages, installed together when any of the commands is missing.
NEED_CHROMIUM=0
NEED_SLURM=()
if [ -x "$CHROMIUM" ]; then
    echo "install-test-deps: $CHROMIUM is installed ($("$CHROMIUM" --version 2>/dev/null || echo '?'))"
else
    NEED_CHROMIUM=1
fi
if have slurmctld && have slurmd && have sbatch; then
    echo "install-test-deps: Slurm is installed ($(slurmd -V 2>/dev/null || echo "?"))"
else
    NEED_SLURM+=(slurm-wlm)
fi
if have munged; then
    echo "install-test-deps: munge is installed ($(munged --version 2>/dev/null | head -n 1 || echo '?'))"
else
    NEED_SLURM+=(munge)
fi
if [ "$NEED_CHROMIUM" -eq 0 ] && [ ${#NEED_SLURM[@]} -eq 0 ]; then
    exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
    as_root() { "$@"; }
elif have sudo; then
    as_root() { sudo "$@"; }
else
    echo "install-test-deps: not root and no sudo: cannot install chromium, slurm-wlm or munge" >&2
    exit 1
fi

export DEBIAN_FRONTEND=noninteractive
UPDATED=0
update_once() {
    if [ "$UPDATED" -eq 0 ]; then
        as_root apt-get update
        UPDATED=1
    fi
}
# apt-get install "$@"; when it fails (stale package lists name versions the mirror no longer
# has) and the lists were not updated yet, update them and try once more.
apt_install() {
    if ! as_root apt-get install -y "$@"; then
        [ "$UPDATED" -eq 0 ] || return 1
        update_once
        as_root apt-get install -y "$@"
    fi
}

# A fresh image has no package lists: update them first (once).
WANTED=()
[ "$NEED_CHROMIUM" -eq 1 ] && WANTED+=(chromium)
WANTED+=("${NEED_SLURM[@]}")
if ! apt-cache show "${WANTED[@]}" >/dev/null 2>&1; then
    update_once
fi

if [ "$NEED_CHROMIUM" -eq 1 ]; then
    apt_install chromium
    if [ ! -x "$CHROMIUM" ]; then
        echo "install-test-deps: apt-get installed chromium but $CHROMIUM is missing" >&2
        exit 1
    fi
    echo "install-test-deps: installed $("$CHROMIUM" --version 2>/dev/null || echo chromium)"
fi
if [ ${#NEED_SLURM[@]} -gt 0 ]; then
    # The daemons, the clients and the basic plugins; not the recommended extra plugins
    # (HDF5, MySQL, InfluxDB, ...), which the tests do not use.
    apt_install --no-install-recommends "${NEED_SLURM[@]}"
    for tool in slurmctld slurmd sbatch munged; do
        have "$tool" || {
            echo "install-test-deps: apt-get installed ${NEED_SLURM[*]} but $tool is missing" >&2
            exit 1
        }
    done
    echo "install-test-deps: installed $(slurmd -V 2>/dev/null || echo slurm-wlm) and munge"
fi
