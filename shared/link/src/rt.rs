//! Real-time process set-up and clocks: pinning to a core, SCHED_FIFO, mlockall, the monotonic
//! clock both processes stamp samples with, absolute-time sleeps, the [`Clock`] a control loop
//! is given (real time or lockstep), and a termination flag set by SIGINT/SIGTERM that a control
//! loop can poll without a lock or a system call; and the one-write stderr line both processes
//! report with.

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

/// Nanoseconds on `CLOCK_MONOTONIC`: one clock for every process of the machine, so a stamp
/// taken by the plant can be compared with one taken by the controller. vDSO, no system call.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `deadline_ns` on [`monotonic_ns`]'s clock (`clock_nanosleep` with
/// `TIMER_ABSTIME`: no drift from the time spent awake), then spins for the last `spin_ns`
/// (0: none) to cut the wake-up latency. Returns early on a signal.
pub fn sleep_until_ns(deadline_ns: u64, spin_ns: u64) {
    let sleep_to = deadline_ns.saturating_sub(spin_ns);
    if monotonic_ns() < sleep_to {
        let ts = libc::timespec {
            tv_sec: (sleep_to / 1_000_000_000) as libc::time_t,
            tv_nsec: (sleep_to % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: `ts` is valid; a null remainder is allowed with TIMER_ABSTIME.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
    }
    while spin_ns > 0 && monotonic_ns() < deadline_ns && !termination_requested() {
        std::hint::spin_loop();
    }
}

/// The time base of a control loop, injected into it: the stamps it puts on samples and
/// measures latencies with, and how its periodic steps are paced. A loop calls no clock
/// function of its own, so the same loop runs on the wall clock, in lockstep with its peer, or
/// on a test's clock.
pub trait Clock {
    /// Now [ns], on the time base of the samples' stamps.
    fn now_ns(&self) -> u64;

    /// Waits until a periodic step due at `due_ns` and returns when it woke [ns]; `None` for a
    /// clock that does not pace (lockstep: the loop's time advances only as its peer answers).
    fn wait_until_ns(&self, due_ns: u64) -> Option<u64>;
}

/// The real-time clock: [`monotonic_ns`], steps paced by absolute sleeps ([`sleep_until_ns`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MonotonicClock {
    /// Spin this long before each step instead of sleeping [ns] (0: sleep only).
    pub spin_ns: u64,
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn wait_until_ns(&self, due_ns: u64) -> Option<u64> {
        sleep_until_ns(due_ns, self.spin_ns);
        Some(monotonic_ns())
    }
}

/// The lockstep clock: stamps on [`monotonic_ns`] (latencies stay real), no pacing: a loop on it
/// waits for its peer's answer instead of the wall clock, so its trajectory does not depend on
/// timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LockstepClock;

impl Clock for LockstepClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }

    fn wait_until_ns(&self, _due_ns: u64) -> Option<u64> {
        None
    }
}

static TERMINATE: AtomicBool = AtomicBool::new(false);

extern "C" fn on_termination_signal(_: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Installs SIGINT and SIGTERM handlers that only set the flag [`termination_requested`] reads
/// (async-signal-safe; without `SA_RESTART`, so a blocking wait returns early).
pub fn install_termination_handler() {
    // SAFETY: the handler only stores to an atomic; `sigaction` is given valid pointers.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_termination_signal as *const () as usize;
        libc::sigemptyset(&mut action.sa_mask);
        libc::sigaction(libc::SIGINT, &action, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &action, std::ptr::null_mut());
    }
}

/// True once SIGINT or SIGTERM arrived (after [`install_termination_handler`]). One atomic load.
pub fn termination_requested() -> bool {
    TERMINATE.load(Ordering::Relaxed)
}

/// What a process asks of the system before its control loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtRequest {
    /// Core to pin the calling thread to (`None`: not pinned).
    pub core: Option<usize>,
    /// SCHED_FIFO priority 1..=99 for the calling thread (`None`: the default scheduler).
    pub fifo_priority: Option<i32>,
    /// Lock all current and future pages in memory (`mlockall`), so no page fault stalls the loop.
    pub lock_memory: bool,
    /// Keep the pinned core from idling: a `SCHED_IDLE` thread on the same core spins whenever
    /// nothing else runs (see [`keep_core_awake`]).
    pub keep_awake: bool,
}

/// What the system granted, for the report: each entry is `"ok"`, `"not requested"` or the
/// refusal with its reason.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RtStatus {
    /// Pinning.
    pub pinned: String,
    /// SCHED_FIFO.
    pub fifo: String,
    /// mlockall.
    pub mlock: String,
    /// The keep-awake spinner on the pinned core.
    pub keep_awake: String,
}

impl RtStatus {
    /// True when everything requested was granted.
    pub fn all_granted(&self) -> bool {
        [&self.pinned, &self.fifo, &self.mlock, &self.keep_awake]
            .iter()
            .all(|s| s.starts_with("ok") || s.as_str() == NOT_REQUESTED)
    }
}

const NOT_REQUESTED: &str = "not requested";

/// A real-time measure beyond pinning that a process may run without: the latencies it changes
/// on a virtual machine are in `docs/process-pair.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum RealTimeMeasure {
    /// SCHED_FIFO for the loop thread.
    Fifo,
    /// `mlockall` of the process's memory.
    Mlock,
    /// The keep-awake spinner on the pinned core.
    KeepAwake,
}

impl RealTimeMeasure {
    /// Every measure, in the order a note lists them.
    pub const ALL: [RealTimeMeasure; 3] = [Self::Fifo, Self::Mlock, Self::KeepAwake];

    /// The name a report uses (`SCHED_FIFO`, `mlockall`, `keep-awake`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Fifo => "SCHED_FIFO",
            Self::Mlock => "mlockall",
            Self::KeepAwake => "keep-awake",
        }
    }

    /// Whether the system grants it only to root (or a process with CAP_SYS_NICE / CAP_IPC_LOCK).
    pub fn needs_root(self) -> bool {
        matches!(self, Self::Fifo | Self::Mlock)
    }

    /// The command-line option that asks for it (`--fifo 80`, `--mlock`, `--keep-awake`).
    pub fn option(self) -> &'static str {
        match self {
            Self::Fifo => "--fifo 80",
            Self::Mlock => "--mlock",
            Self::KeepAwake => "--keep-awake",
        }
    }
}

impl RtStatus {
    /// The measures not in effect: not requested, or refused.
    pub fn not_in_effect(&self) -> Vec<RealTimeMeasure> {
        let granted = |s: &str| s.starts_with("ok");
        RealTimeMeasure::ALL
            .into_iter()
            .filter(|m| match m {
                RealTimeMeasure::Fifo => !granted(&self.fifo),
                RealTimeMeasure::Mlock => !granted(&self.mlock),
                RealTimeMeasure::KeepAwake => !granted(&self.keep_awake),
            })
            .collect()
    }
}

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Pins the calling thread to CPU `index` (the kernel's CPU number). Checked against the CPUs
/// online, not the caller's current affinity, so a process started by a pinned parent can still
/// move to another core.
pub fn pin_to_core(index: usize) -> Result<(), String> {
    // SAFETY: plain sysconf query.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize;
    if index >= online {
        return Err(format!(
            "core {index} does not exist ({online} cores online)"
        ));
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: index }) {
        Ok(())
    } else {
        Err(format!("sched_setaffinity failed: {}", os_error()))
    }
}

/// Switches the calling thread to SCHED_FIFO at `priority`.
pub fn set_fifo(priority: i32) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("priority {priority} is outside 1..=99"));
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pid 0 is the calling thread; `param` is valid.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(format!("sched_setscheduler failed: {}", os_error()))
    }
}

/// Locks all current and future pages of the process in memory.
pub fn lock_memory() -> Result<(), String> {
    // SAFETY: plain system call with constant flags.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(())
    } else {
        Err(format!("mlockall failed: {}", os_error()))
    }
}

/// Writes `line` and a newline to stderr in one `write`, so that the lines of the plant and the
/// controller, which share the launcher's stderr, never interleave (`eprintln!` writes each
/// piece of its format on its own, and did interleave at start-up). An error writing stderr is
/// ignored, where `eprintln!` would panic.
pub fn eprint_line(line: &str) {
    use std::io::Write;
    let mut whole = String::with_capacity(line.len() + 1);
    whole.push_str(line);
    whole.push('\n');
    let _ = std::io::stderr().lock().write_all(whole.as_bytes());
}

/// Starts a detached thread pinned to CPU `core` under `SCHED_IDLE` that spins until the process
/// exits, so that the core never halts.
///
/// Why: on this virtual machine an idle vCPU halts (no cpuidle driver, `HLT` exits to the host),
/// and waking it for an event or a timer costs tens of microseconds: iceoryx2 event wake-ups
/// across the two cores measured one way p50 53 us, p99 250-310 us on the quiet machine, and
/// p50 13 us, p99 33 us with this spinner on both cores (`kmpc bench-ipc --keep-awake`). It is
/// the `idle=poll` kernel option for one core, without a reboot. Cost: the core shows 100 % busy
/// and draws full power; the spinner only runs when nothing else wants the core (`SCHED_IDLE`
/// yields to every normal and real-time thread at once), and it is not a real-time thread, so
/// the kernel's real-time throttling does not apply to it.
pub fn keep_core_awake(core: usize) -> Result<(), String> {
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name(format!("keep-awake-{core}"))
        .spawn(move || {
            let set_up = pin_to_core(core).and_then(|()| {
                let param = libc::sched_param { sched_priority: 0 };
                // SAFETY: pid 0 is the calling thread; `param` is valid.
                if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0 {
                    Ok(())
                } else {
                    Err(format!(
                        "sched_setscheduler(SCHED_IDLE) failed: {}",
                        os_error()
                    ))
                }
            });
            let ok = set_up.is_ok();
            let _ = ready_tx.send(set_up);
            if ok {
                loop {
                    std::hint::spin_loop();
                }
            }
        })
        .map_err(|e| format!("cannot start the spinner thread: {e}"))?;
    ready_rx
        .recv()
        .map_err(|_| "the spinner thread died at start-up".to_string())?
}

impl RtRequest {
    /// Applies the request to the calling thread and process. A refusal does not stop the
    /// process: it is printed on stderr as `<who>: ... REFUSED ...` with the system's reason and
    /// recorded in the returned status.
    pub fn apply(&self, who: &str) -> RtStatus {
        let report = |what: &str, result: Option<Result<(), String>>| match result {
            None => NOT_REQUESTED.to_string(),
            Some(Ok(())) => {
                eprint_line(&format!("{who}: {what}: ok"));
                "ok".to_string()
            }
            Some(Err(reason)) => {
                eprint_line(&format!(
                    "{who}: {what} REFUSED by the system: {reason}; continuing without it, \
                     timing is not guaranteed"
                ));
                format!("refused: {reason}")
            }
        };
        RtStatus {
            pinned: report(
                &format!("pin to core {}", self.core.unwrap_or(0)),
                self.core.map(pin_to_core),
            ),
            fifo: report(
                &format!("SCHED_FIFO priority {}", self.fifo_priority.unwrap_or(0)),
                self.fifo_priority.map(set_fifo),
            ),
            mlock: report("mlockall", self.lock_memory.then(lock_memory)),
            keep_awake: match (self.keep_awake, self.core) {
                (false, _) => NOT_REQUESTED.to_string(),
                (true, None) => report(
                    "keep-awake spinner",
                    Some(Err("the loop is not pinned to a core".to_string())),
                ),
                (true, Some(core)) => report(
                    &format!("keep-awake spinner on core {core}"),
                    Some(keep_core_awake(core)),
                ),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{RealTimeMeasure, RtStatus};

    #[test]
    fn measures_not_granted_are_not_in_effect() {
        let status = RtStatus {
            pinned: "ok".into(),
            fifo: "refused: sched_setscheduler failed: Operation not permitted".into(),
            mlock: "ok".into(),
            keep_awake: "not requested".into(),
        };
        assert_eq!(
            status.not_in_effect(),
            [RealTimeMeasure::Fifo, RealTimeMeasure::KeepAwake]
        );
        let all = RtStatus {
            fifo: "ok".into(),
            keep_awake: "ok".into(),
            ..status
        };
        assert!(all.not_in_effect().is_empty());
    }
}
