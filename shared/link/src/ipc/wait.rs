//! How a receiver waits for the next sample: [`Wake`] and [`Endpoint::wait_accepted`].

use super::{Endpoint, Found, IpcError, Received};
use crate::rt::{monotonic_ns, sleep_until_ns, termination_requested};
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use std::fmt::Debug;
use std::time::Duration;

/// How a receiver waits for the next sample. Figures: one way, across the two cores, quiet
/// machine, `kmpc bench-ipc --fifo 80 --keep-awake` (see docs/process-pair.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Wake {
    /// Sleep on the iceoryx2 event the sender notifies after each sample; the core is free
    /// while waiting. p99 about 35 us at a 1 ms rhythm, but about 110 us at the pair's 100 ms
    /// rhythm: after a long sleep both processes run cold (the sender's publish alone takes
    /// about 40 us instead of 4 us).
    Event,
    /// Spin on the subscriber, no notification (p99 about 10 us; burns the whole core: under
    /// SCHED_FIFO the kernel's real-time throttling stalls a thread that spins more than 0.95 s
    /// per second for about 50 ms, so use it without SCHED_FIFO or only for short runs).
    Poll,
    /// Sleep on the event like `event` until shortly before the next sample is due (the
    /// receiver says when, `Endpoint::expect_next_at`), approach the due time with short
    /// precise sleeps, then spin on the subscriber like `poll` until it arrives or the spin
    /// window closes. Samples are notified as with `event`, so an early or late sample still
    /// wakes the receiver. Poll-like latency for a spin of at most 0.5 ms before and 1 ms after
    /// the due time per sample (1.5 % of a 100 ms period).
    Hybrid,
}

impl Wake {
    /// Every mode.
    pub const ALL: [Wake; 3] = [Wake::Event, Wake::Poll, Wake::Hybrid];

    /// The command-line and file name (`event`, `poll`, `hybrid`).
    pub fn name(self) -> &'static str {
        match self {
            Wake::Event => "event",
            Wake::Poll => "poll",
            Wake::Hybrid => "hybrid",
        }
    }
}

impl std::fmt::Display for Wake {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no [`Wake`] mode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("wake mode `{0}`: expected event, poll or hybrid")]
pub struct UnknownWake(pub String);

impl std::str::FromStr for Wake {
    type Err = UnknownWake;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Wake::ALL
            .into_iter()
            .find(|w| w.name() == s)
            .ok_or_else(|| UnknownWake(s.to_string()))
    }
}

/// [`Wake::Hybrid`]: how long before the due time of the next sample the receiver starts to spin.
pub const HYBRID_SPIN_BEFORE: Duration = Duration::from_micros(500);

/// [`Wake::Hybrid`]: how long before the spin the receiver stops sleeping on the event and
/// approaches with [`HYBRID_APPROACH_STEP`] sleeps of the high-resolution clock instead, looking
/// at the subscriber after each. The event's timed wait is a socket timeout, counted in kernel
/// ticks (4 ms at this kernel's `CONFIG_HZ=250`) and woken on a tick boundary, so it may end
/// up to two ticks late: ending it at the spin itself missed the window in whole runs, depending
/// on the phase between the sender's period and the ticks.
pub const HYBRID_APPROACH: Duration = Duration::from_millis(10);

/// [`Wake::Hybrid`]: the step of the approach (an early sample waits at most this long).
pub const HYBRID_APPROACH_STEP: Duration = Duration::from_micros(200);

/// [`Wake::Hybrid`]: how long after the due time the receiver gives up spinning and sleeps on the
/// event again (a late sample still wakes it).
pub const HYBRID_SPIN_AFTER: Duration = Duration::from_millis(1);

/// Which part of a wait found the sample it returned ([`Found::by`]): the diagnosis of
/// a slow one-way latency (a sample found by a spin was late before it was seen; one found by
/// the event paid a wake-up).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FoundBy {
    /// It was already pending when the wait began.
    #[default]
    Pending,
    /// A spin on the subscriber ([`Wake::Poll`], or inside the [`Wake::Hybrid`] window).
    Spin,
    /// A look after one of [`Wake::Hybrid`]'s approach sleeps.
    Approach,
    /// A look after a sleep on the event (ended by a notification or by its timeout).
    Event,
}

impl FoundBy {
    /// Every value, in the order of [`FoundBy::index`].
    pub const ALL: [FoundBy; 4] = [
        FoundBy::Pending,
        FoundBy::Spin,
        FoundBy::Approach,
        FoundBy::Event,
    ];

    /// The CSV and report name (`pending`, `spin`, `approach`, `event`).
    pub fn name(self) -> &'static str {
        match self {
            FoundBy::Pending => "pending",
            FoundBy::Spin => "spin",
            FoundBy::Approach => "approach",
            FoundBy::Event => "event",
        }
    }

    /// Position in [`FoundBy::ALL`], for per-path counters.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Per-path counters (indexed by [`FoundBy::index`]) keyed by [`FoundBy::name`], as the
    /// reports write them.
    pub fn named_counts(
        counts: &[u64; FoundBy::ALL.len()],
    ) -> std::collections::BTreeMap<&'static str, u64> {
        FoundBy::ALL
            .iter()
            .map(|f| (f.name(), counts[f.index()]))
            .collect()
    }
}

/// A wait that a signal interrupted counts as a wake-up (the caller then checks for a termination
/// request); other failures are errors.
fn interruptible(result: Result<u64, ListenerWaitError>) -> Result<(), IpcError> {
    match result {
        Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
        Err(e) => Err(IpcError::Wait(e)),
    }
}

impl<In: Debug + ZeroCopySend + Copy + 'static, Out: Debug + ZeroCopySend + Copy + 'static>
    Endpoint<In, Out>
{
    /// [`Wake::Hybrid`]: the next sample is due at `due_ns` (monotonic clock), one `period_ns`
    /// after the last, so the next wait approaches from [`HYBRID_APPROACH`] before the spin,
    /// spins from [`HYBRID_SPIN_BEFORE`] before the due time to [`HYBRID_SPIN_AFTER`] after it,
    /// each at most a quarter of the period. A received sample clears the window. Ignored by
    /// the other modes.
    pub fn expect_next_at(&self, due_ns: u64, period_ns: u64) {
        let part = |d: Duration| (d.as_nanos() as u64).min(period_ns / 4);
        let spin = due_ns.saturating_sub(part(HYBRID_SPIN_BEFORE));
        let approach = spin.saturating_sub(part(HYBRID_APPROACH));
        self.spin_window
            .set(Some([approach, spin, due_ns + part(HYBRID_SPIN_AFTER)]));
    }

    /// Waits up to `timeout` for a sample and returns the newest one, with how it was found
    /// ([`Found`]: the older ones skipped, the part of the wait that found it). With [`Wake::Event`] it
    /// sleeps on the peer's notifications; the event is level-triggered, so its pending
    /// notifications are drained before it sleeps, with one more look at the subscriber after
    /// the drain, and a sample that arrives meanwhile still wakes the next wait. With [`Wake::Poll`] it spins on the subscriber; with
    /// [`Wake::Hybrid`] it sleeps outside and spins inside the window set by
    /// [`Endpoint::expect_next_at`]. Returns early on SIGINT/SIGTERM.
    pub fn wait_latest(&self, timeout: Duration) -> Result<Received<In>, IpcError> {
        self.wait_accepted(timeout, &mut |_, _| true)
    }

    /// [`Endpoint::wait_latest`] that offers every sample to `accept` first (see
    /// [`Endpoint::try_receive_accepted`]): rejected samples neither end the wait nor count as
    /// skipped.
    pub fn wait_accepted(
        &self,
        timeout: Duration,
        accept: &mut impl FnMut(&In, crate::sample_check::Origin) -> bool,
    ) -> Result<Received<In>, IpcError> {
        let start = monotonic_ns();
        let deadline = start + timeout.as_nanos() as u64;
        // Wake-up slices short enough to notice a termination request promptly.
        let slice = Duration::from_millis(20).as_nanos() as u64;
        let mut found_by = FoundBy::Pending;
        loop {
            if termination_requested() {
                return Ok(Received::Terminated);
            }
            // Look first: a sample found by a spin or after an event wake-up is returned without
            // another system call. Only before sleeping are the pending notifications drained,
            // and then the subscriber is looked at again, because the drain may have consumed
            // the notification of a sample that came after the first look.
            let mut found = self.try_receive_accepted(accept)?;
            if found.is_none() && self.wake != Wake::Poll {
                interruptible(self.listener.try_wait(|_| {}))?;
                found = self.try_receive_accepted(accept)?;
            }
            if let Some((sample, Found { skipped, .. })) = found {
                self.spin_window.set(None);
                let by = found_by;
                return Ok(Received::Sample(sample, Found { skipped, by }));
            }
            let now = monotonic_ns();
            if now >= deadline {
                return Ok(Received::Timeout);
            }
            let window = match self.wake {
                Wake::Hybrid => self.spin_window.get(),
                _ => None,
            };
            match (self.wake, window) {
                (Wake::Poll, _) => {
                    self.spin_until(deadline);
                    found_by = FoundBy::Spin;
                }
                (Wake::Hybrid, Some([_, spin, until])) if now >= spin && now < until => {
                    self.spin_until(until.min(deadline));
                    found_by = FoundBy::Spin;
                }
                (Wake::Hybrid, Some([approach, spin, _])) if now >= approach && now < spin => {
                    let step = HYBRID_APPROACH_STEP.as_nanos() as u64;
                    sleep_until_ns((now + step).min(spin).min(deadline), 0);
                    found_by = FoundBy::Approach;
                }
                (_, window) => {
                    // Sleep on the event, at most until the approach begins.
                    let wake_at = match window {
                        Some([approach, ..]) if approach > now => approach.min(deadline),
                        _ => deadline,
                    };
                    let sleep = Duration::from_nanos((wake_at - now).min(slice));
                    interruptible(self.listener.timed_wait(|_| {}, sleep))?;
                    found_by = FoundBy::Event;
                }
            }
        }
    }

    /// Spins on the subscriber until it has a sample, `until_ns` or a termination request.
    fn spin_until(&self, until_ns: u64) {
        while !self.subscriber.has_samples().unwrap_or(true)
            && monotonic_ns() < until_ns
            && !termination_requested()
        {
            std::hint::spin_loop();
        }
    }
}
