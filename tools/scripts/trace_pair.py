#!/usr/bin/env python3
"""Diagnose slow state samples of the real-time pair with the kernel's event tracer.

Runs `kmpc run` (any of its options after `--`) while ftrace records, on both cores, context
switches, wake-ups, migrations, hard and soft interrupts, IPIs, local-timer interrupts and page
faults, on the CLOCK_MONOTONIC clock the processes stamp with. Then, for every state sample whose
one-way IPC latency exceeded --slow-us, it prints what happened on either core between the
plant's stamp and the controller's receipt, and a tally of the event kinds seen in those windows
against the same tally for fast samples.

Needs root and debugfs (/sys/kernel/debug/tracing); not needed to build or test kmpc.

    python3 tools/scripts/trace_pair.py --slow-us 30 -- --wake hybrid --keep-awake --fifo 80 --mlock
"""

import argparse
import collections
import csv
import glob
import os
import re
import subprocess
import sys

TRACING = "/sys/kernel/debug/tracing"
EVENTS = [
    "sched/sched_switch",
    "sched/sched_wakeup",
    "sched/sched_migrate_task",
    "irq/irq_handler_entry",
    "irq/softirq_entry",
    "irq/softirq_exit",
    "irq_vectors/local_timer_entry",
    "irq_vectors/local_timer_exit",
    "irq_vectors/reschedule_entry",
    "irq_vectors/call_function_entry",
    "irq_vectors/call_function_single_entry",
    "timer/hrtimer_expire_entry",
    "timer/timer_expire_entry",
    "exceptions/page_fault_user",
    "exceptions/page_fault_kernel",
]
LINE = re.compile(r"^\s*(?P<task>.+?)-(?P<pid>\d+)\s+\[(?P<cpu>\d+)\]\s+\S+\s+(?P<ts>\d+\.\d+):\s+(?P<event>[\w]+):\s?(?P<detail>.*)$")


def write(name, value):
    with open(os.path.join(TRACING, name), "w") as f:
        f.write(value)


def set_events(on):
    for e in EVENTS:
        path = os.path.join("events", e, "enable")
        if os.path.exists(os.path.join(TRACING, path)):
            write(path, "1" if on else "0")


def record(kmpc, run_args, out_dir, run_id):
    write("tracing_on", "0")
    write("trace", "")
    write("trace_clock", "mono")
    write("buffer_size_kb", "65536")
    set_events(True)
    write("tracing_on", "1")
    try:
        cmd = [kmpc, "run", "--out", out_dir, "--run-id", run_id] + run_args
        print("running:", " ".join(cmd), file=sys.stderr)
        code = subprocess.call(cmd)
    finally:
        write("tracing_on", "0")
        set_events(False)
    trace_path = os.path.join(out_dir, f"trace-{run_id}.txt")
    with open(os.path.join(TRACING, "trace")) as src, open(trace_path, "w") as dst:
        for line in src:
            dst.write(line)
    write("trace", "")
    return code, trace_path


def parse_trace(path):
    events = []
    with open(path) as f:
        for line in f:
            m = LINE.match(line)
            if not m:
                continue
            ts_ns = int(round(float(m["ts"]) * 1e9))
            events.append((ts_ns, int(m["cpu"]), m["task"].strip(), m["event"], m["detail"]))
    events.sort()
    return events


def cycles(run_dir):
    rows = []
    for path in sorted(glob.glob(os.path.join(run_dir, "**", "controller-cycles*.csv"), recursive=True)):
        with open(path) as f:
            for r in csv.DictReader(f):
                state_ns = int(r["published_ns"]) - int(r["response_ns"])
                rows.append((state_ns, int(r["ipc_ns"]), r.get("found_by", "?"), r["cycle"]))
    return rows


# Event name -> (label prefix, pattern whose last group names the source), for the tallies.
KINDS = {
    "irq_handler_entry": ("irq:", r"name=(\S+)"),
    "softirq_entry": ("softirq:", r"action=(\w+)"),
    "sched_switch": ("switch->", r"next_comm=(.+?) next_pid"),
    "sched_wakeup": ("wakeup:", r"comm=(.+?) pid"),
    "hrtimer_expire_entry": ("hrtimer:", r"function=(\S+)"),
    "timer_expire_entry": ("timer:", r"function=(\S+)"),
}


def kind(event, detail):
    if event not in KINDS:
        return event
    prefix, pattern = KINDS[event]
    m = re.search(pattern, detail)
    return f"{prefix}{m.group(1) if m else '?'}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kmpc", default="target/release/kmpc", help="the kmpc binary")
    ap.add_argument("--out", default="runs", help="directory for the run directory and the trace")
    ap.add_argument("--slow-us", type=float, default=30.0, help="a state slower than this is listed")
    ap.add_argument("--margin-us", type=float, default=20.0, help="events this long before the stamp count too")
    ap.add_argument("--show", type=int, default=10, help="slow states printed in full")
    ap.add_argument("--trace", help="analyse this trace file and --run-dir instead of recording")
    ap.add_argument("--run-dir", help="run directory of --trace")
    ap.add_argument("run_args", nargs=argparse.REMAINDER, help="after `--`: options of `kmpc run`")
    a = ap.parse_args()
    if a.trace:
        trace_path, run_dir = a.trace, a.run_dir
    else:
        run_id = f"trace-{os.getpid()}"
        os.makedirs(a.out, exist_ok=True)
        args = [x for x in a.run_args if x != "--"]
        code, trace_path = record(a.kmpc, args, a.out, run_id)
        if code != 0:
            print(f"kmpc run exited with {code}", file=sys.stderr)
        dirs = [d for d in glob.glob(os.path.join(a.out, f"*{run_id}*")) if os.path.isdir(d)]
        if not dirs:
            sys.exit(f"no run directory for run id {run_id} under {a.out}")
        run_dir = dirs[0]
    events = parse_trace(trace_path)
    times = [e[0] for e in events]
    import bisect

    tally = {"slow": collections.Counter(), "fast": collections.Counter()}
    counts = collections.Counter()
    shown = 0
    for state_ns, ipc_ns, found_by, cycle in cycles(run_dir):
        slow = ipc_ns > a.slow_us * 1e3
        group = "slow" if slow else "fast"
        counts[(group, found_by)] += 1
        lo = bisect.bisect_left(times, state_ns - int(a.margin_us * 1e3))
        hi = bisect.bisect_right(times, state_ns + ipc_ns)
        window = events[lo:hi]
        tally[group].update({kind(e[3], e[4]) for e in window})
        if slow and shown < a.show:
            shown += 1
            print(f"\ncycle {cycle}: ipc {ipc_ns / 1e3:.1f} us, found by {found_by}")
            for ts, cpu, task, event, detail in window:
                print(f"  {(ts - state_ns) / 1e3:+9.1f} us cpu{cpu} {task:<18} {event} {detail[:90]}")
    print("\nstates by speed and by the part of the wait that found them:")
    for (group, found_by), n in sorted(counts.items()):
        print(f"  {group:<5} {found_by:<9} {n}")
    for group in ("slow", "fast"):
        n = sum(v for (g, _), v in counts.items() if g == group)
        print(f"\nevent kinds in the windows of {group} states (share of {n} windows):")
        for k, v in tally[group].most_common(15):
            print(f"  {v / max(n, 1):6.1%}  {k}")


if __name__ == "__main__":
    main()
