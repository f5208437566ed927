#!/usr/bin/env bash
# Installs what the tests need beyond the Rust toolchain: Debian's chromium, for the browser test
# of the HTML reports (tools/tests/cli/report_html.rs). Idempotent: does nothing when
# /usr/bin/chromium is there. Uses sudo only when not root.
#   bash tools/scripts/install-test-deps.sh
set -euo pipefail

CHROMIUM=/usr/bin/chromium

if [ -x "$CHROMIUM" ]; then
    echo "install-test-deps: $CHROMIUM is installed ($("$CHROMIUM" --version 2>/dev/null || echo '?'))"
    exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
    as_root() { "$@"; }
elif command -v sudo >/dev/null 2>&1; then
    as_root() { sudo "$@"; }
else
    echo "install-test-deps: not root and no sudo: cannot install chromium" >&2
    exit 1
fi

export DEBIAN_FRONTEND=noninteractive
# A fresh image has no package lists; update them first (once).
if ! apt-cache show chromium >/dev/null 2>&1; then
    as_root apt-get update
fi
# Stale package lists name versions the mirror no longer has: update and try once more.
if ! as_root apt-get install -y chromium; then
    as_root apt-get update
    as_root apt-get install -y chromium
fi

if [ ! -x "$CHROMIUM" ]; then
    echo "install-test-deps: apt-get installed chromium but $CHROMIUM is missing" >&2
    exit 1
fi
echo "install-test-deps: installed $("$CHROMIUM" --version 2>/dev/null || echo chromium)"
