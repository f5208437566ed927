//! The plant's control loop in the process pair: steps the [`Maneuver`], publishes a state sample
//! every control period and applies the plans that come back, on one of two clocks.
//!
//! - [`Clock::Lockstep`]: after publishing a state the plant waits for the plan answering it,
//!   then goes on. Deterministic: the trajectory equals the in-process harness's bit for bit.
//! - [`Clock::RealTime`]: plant step k runs at wall time t0 + k * plant_dt (absolute sleeps). At
//!   each step the newest plan that arrived is applied; a late plan is applied from its arrival
//!   (its controls start at the state's time, so `control_at(t)` skips the elapsed part) and
//!   until then the previous plan goes on, shifted. The [`crate::watchdog`] applies: no valid
//!   plan for `timeout` -> the rest of the last plan -> the safe fallback law; a valid plan
//!   resumes normal control. While the watchdog is active the plant also re-reads the link's
//!   connections at each control period, so a restarted controller is connected there (its
//!   allocations happen in that stretch, not in the steady state).
//!
//! Lockstep has no watchdog: it waits for the plan answering each state up to the peer timeout
//! and then fails with [`PlantLoopError::NoAnswer`] (an experiment, not a car: a fallback would
//! make the run depend on timing). In both clocks every received plan is validated
//! ([`PlanSampleCheck`]); a rejected plan is counted and never applied (real time: it counts as
//! missing for the watchdog; lockstep: the wait goes on). A new controller (a new publisher)
//! starts a new sequence stream.
//!
//! Maneuvers: the loop flies one [`Maneuver`] ([`PlantLoop::run`]) or many back to back on the
//! same link ([`PlantLoop::run_maneuver`], [`PlantLoop::start_maneuver`], [`PlantLoop::finish`];
//! `crate::sequence` drives them for the soak). Every state sample carries the maneuver's index
//! and scenario; a plan answering a state of another maneuver is ignored.
//!
//! Each step is receive ([`rt::Clock::wait_until_ns`] paces it in real time, then the newest
//! plan is taken and the watchdog gives the mode; at an update step the state is published and,
//! in lockstep, its answer awaited), respond (the plan's control or the fallback law, the
//! success check) and account (the trajectory row), then the maneuver advances. The loop reads
//! time only from its injected [`rt::Clock`]: a clock that paces runs it in real time, one that
//! does not ([`LockstepClock`]) in lockstep.
//!
//! Steady state: no allocation, no lock, no I/O: trajectory rows and plan events go into
//! preallocated rings drained by a writer thread; histograms are preallocated.

use crate::maneuver::Maneuver;
use crate::watchdog::{FallbackLaw, Mode, Watchdog, WatchdogConfig};
use kmpc_link::ipc::{IpcError, PlantEndpoint, Received};
use kmpc_link::latency::LatencyHistogram;
use kmpc_link::record::{RejectionRecord, WatchdogRecord};
use kmpc_link::ring::Producer;
use kmpc_link::rt::{self, termination_requested, LockstepClock, MonotonicClock};
use kmpc_link::sample::{PlanSample, StateSample};
use kmpc_link::sample_check::{Origin, PlanSampleCheck};
use kmpc_vehicle::plant::RollReading;
use kmpc_vehicle::scenario::Verdict;
use kmpc_vehicle::vehicle::{NU, NX};
use std::time::Duration;

/// The plant's clock, as chosen on the command line ([`Clock::time_base`] gives the
/// [`rt::Clock`] the loop runs on).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// Wait for the plan answering each state (deterministic, for experiments).
    Lockstep,
    /// Run on the wall clock; a late plan is applied late.
    RealTime,
}

impl Clock {
    /// The time base of this clock: [`LockstepClock`], or [`MonotonicClock`] spinning `spin_ns`
    /// before each step.
    pub fn time_base(self, spin_ns: u64) -> Box<dyn rt::Clock + Send> {
        match self {
            Clock::Lockstep => Box::new(LockstepClock),
            Clock::RealTime => Box::new(MonotonicClock { spin_ns }),
        }
    }
}

/// One plant step as recorded in the trajectory.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrajectoryRow {
    /// Plant time [s].
    pub t: f64,
    /// State `[x, y, r, V, psi, U]`.
    pub state: [f64; NX],
    /// Control applied from `t` on `[a_x, delta_f]`.
    pub control: [f64; NU],
    /// Watchdog mode at `t` ([`Mode::code`]: 0 normal, 1 stale plan, 2 fallback).
    pub watchdog: u8,
    /// On the roll plant: roll angle, rate and load transfer ratios at `t`.
    pub roll: Option<RollReading>,
}

/// One plan the plant received (defined with the other records the pair streams).
pub use kmpc_link::record::PlanEvent;

/// How the loop ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantEnd {
    /// The success check decided.
    Decided(Verdict),
    /// SIGINT/SIGTERM stopped the maneuver at plant time `t`.
    Interrupted {
        /// Plant time [s].
        t: f64,
    },
}

/// Why the plant loop failed.
#[derive(Debug, thiserror::Error)]
pub enum PlantLoopError {
    /// The link failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// In lockstep, no plan answered state `sequence` in time.
    #[error("no plan answered state {sequence} within {timeout:?}: the controller stopped?")]
    NoAnswer {
        /// The state's sequence number.
        sequence: u64,
        /// The wait.
        timeout: Duration,
    },
}

/// The counters of one plant run, kept by the loop and written as they are into `plant.json`
/// (`counters`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantCounters {
    /// State samples published (without the final one).
    pub states_published: u64,
    /// Plans received.
    pub plans_received: u64,
    /// Plans overtaken by a newer one (in the same step) before the plant applied them.
    pub plans_skipped: u64,
    /// Control periods that started before the plan answering the previous state arrived.
    pub plans_late: u64,
    /// Plans flagged by the controller as past their deadline.
    pub plans_flagged_late: u64,
    /// Plans of an earlier maneuver that arrived after the next one had started (ignored).
    pub plans_stale: u64,
    /// Real time: plant steps that started more than one plant step late.
    pub step_overruns: u64,
}

/// Counters and histograms of one plant run.
#[derive(Debug, Clone)]
pub struct PlantStats {
    /// The counters.
    pub counters: PlantCounters,
    /// State stamped -> sent, before the notification: the plant's part of the state's IPC
    /// latency.
    pub state_send: LatencyHistogram,
    /// State published -> plan received back at the plant (real time: seen at the next step).
    pub end_to_end: LatencyHistogram,
    /// Plan published -> plan received at the plant.
    pub plan_ipc: LatencyHistogram,
    /// Real time: wake-up latency of the plant's periodic step (woke - scheduled), as cyclictest
    /// reports it.
    pub wakeup_jitter: LatencyHistogram,
}

/// Where the loop streams the samples it rejects and its watchdog's mode changes (the soak
/// attributes them to the faults in force).
pub struct PlantRecords {
    /// Every rejected plan.
    pub rejections: Producer<RejectionRecord>,
    /// Every change of the watchdog's mode, with its time.
    pub modes: Producer<WatchdogRecord>,
}

/// The plant's loop with everything it needs allocated.
pub struct PlantLoop {
    endpoint: PlantEndpoint,
    maneuver: Maneuver,
    maneuver_index: u64,
    check: PlanSampleCheck,
    watchdog: Watchdog,
    fallback: FallbackLaw,
    clock: Box<dyn rt::Clock + Send>,
    peer_timeout: Duration,
    record_every: usize,
    rows: Producer<TrajectoryRow>,
    events: Producer<PlanEvent>,
    records: Option<PlantRecords>,
    mode: Mode,
    sequence: u64,
    last_answered: Option<u64>,
    stats: PlantStats,
}

/// Timing settings of the plant loop.
#[derive(Debug, Clone, Copy)]
pub struct PlantTiming {
    /// The clock.
    pub clock: Clock,
    /// Real time: spin this long before each step instead of sleeping [ns] (0: sleep only).
    pub spin_ns: u64,
    /// Longest wait for a plan in lockstep.
    pub peer_timeout: Duration,
    /// Record every `record_every`-th step (1: all).
    pub record_every: usize,
    /// Real time: the watchdog's settings.
    pub watchdog: WatchdogConfig,
}

/// Watchdog intervals the plant lists (more are counted).
pub const MAX_WATCHDOG_INTERVALS: usize = crate::watchdog::MAX_INTERVALS;

/// What the plant received at the start of a step, and the mode it steps in.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StepStart {
    /// The clock paces the steps (real time); `false` in lockstep.
    paced: bool,
    /// The watchdog's mode (always normal in lockstep).
    mode: Mode,
}

impl PlantLoop {
    /// A loop over `maneuver` on a connected `endpoint`, writing into `rows` and `events`; plans
    /// are checked against the actuator limits of the maneuver's vehicle. `t_update` is the
    /// maneuver's control period (its update steps and initial plan come from `maneuver`). The
    /// loop runs on `timing.clock`'s time base ([`Clock::time_base`]; another with
    /// [`PlantLoop::with_clock`]).
    pub fn new(
        endpoint: PlantEndpoint,
        maneuver: Maneuver,
        t_update: f64,
        timing: PlantTiming,
        rows: Producer<TrajectoryRow>,
        events: Producer<PlanEvent>,
    ) -> Self {
        debug_assert_eq!(*maneuver.plan(), Maneuver::initial_plan(t_update));
        Self {
            endpoint,
            maneuver_index: 0,
            check: PlanSampleCheck::new(maneuver.vehicle().params.actuator),
            watchdog: Watchdog::new(timing.watchdog),
            fallback: FallbackLaw::new(&maneuver.vehicle().params),
            maneuver,
            clock: timing.clock.time_base(timing.spin_ns),
            peer_timeout: timing.peer_timeout,
            record_every: timing.record_every.max(1),
            rows,
            events,
            records: None,
            mode: Mode::Normal,
            sequence: 0,
            last_answered: None,
            stats: PlantStats {
                counters: PlantCounters::default(),
                state_send: LatencyHistogram::new("state_send"),
                end_to_end: LatencyHistogram::new("end_to_end"),
                plan_ipc: LatencyHistogram::new("plan_ipc"),
                wakeup_jitter: LatencyHistogram::new("wakeup_jitter"),
            },
        }
    }

    /// Streams the rejected plans and the watchdog's mode changes into `records`.
    pub fn with_records(mut self, records: PlantRecords) -> Self {
        self.records = Some(records);
        self
    }

    /// Runs the loop on `clock` instead: a pacing clock steps in real time, one that does not
    /// ([`rt::Clock::wait_until_ns`] `None`) in lockstep.
    pub fn with_clock(mut self, clock: Box<dyn rt::Clock + Send>) -> Self {
        self.clock = clock;
        self
    }

    /// Runs the maneuver to its verdict (or an interruption), then publishes the final state
    /// sample that stops the controller. Allocation-free.
    pub fn run(&mut self) -> Result<PlantEnd, PlantLoopError> {
        let end = self.run_maneuver();
        self.finish()?;
        end
    }

    /// Runs the current maneuver to its verdict (or an interruption); the link stays open for
    /// the next one. Allocation-free.
    pub fn run_maneuver(&mut self) -> Result<PlantEnd, PlantLoopError> {
        let dt_ns = (self.maneuver.plant_dt() * 1e9).round() as u64;
        // Real time: plant time 0 is one step from now.
        let t0 = self.clock.now_ns() + dt_ns;
        loop {
            let start = self.receive(t0 + self.maneuver.step() as u64 * dt_ns, dt_ns)?;
            if termination_requested() || !self.exchange(start)? {
                return Ok(PlantEnd::Interrupted {
                    t: self.maneuver.t(),
                });
            }
            let verdict = self.respond(start.mode);
            self.account(start.mode);
            if let Some(v) = verdict.or_else(|| self.maneuver.advance()) {
                return Ok(PlantEnd::Decided(v));
            }
            if start.paced && self.maneuver.is_update_step() {
                // The next step publishes: loan its slot now, a step ahead of the state.
                self.endpoint.loan_ahead()?;
            }
        }
    }

    /// Replaces the finished maneuver by `next` (index + 1), which starts from its initial
    /// plan; sequence numbers and statistics go on. Allocation-free.
    pub fn start_maneuver(&mut self, next: Maneuver) {
        self.maneuver = next;
        self.maneuver_index += 1;
        self.watchdog.new_maneuver();
        let now = self.clock.now_ns();
        self.note_mode(Mode::Normal, now);
    }

    /// Records a change of the watchdog's mode to `mode` at `at_ns`.
    fn note_mode(&mut self, mode: Mode, at_ns: u64) {
        if mode == self.mode {
            return;
        }
        self.mode = mode;
        if let Some(records) = &mut self.records {
            records.modes.push(WatchdogRecord {
                at_ns,
                maneuver: self.maneuver_index,
                t: self.maneuver.t(),
                mode: mode.code(),
            });
        }
    }

    /// Publishes the final state sample that stops the controller.
    pub fn finish(&mut self) -> Result<(), PlantLoopError> {
        let last = StateSample {
            flags: StateSample::FINAL,
            ..self.state_sample()
        };
        self.endpoint.publish(last)?;
        Ok(())
    }

    /// Index of the current maneuver (0 for the first).
    pub fn maneuver_index(&self) -> u64 {
        self.maneuver_index
    }

    /// The current maneuver.
    pub fn maneuver(&self) -> &Maneuver {
        &self.maneuver
    }

    /// The state sample of the current state, tagged with the maneuver.
    fn state_sample(&self) -> StateSample {
        StateSample::new(
            self.sequence,
            self.maneuver.t(),
            self.maneuver.state(),
            self.maneuver.control(),
            self.clock.now_ns(),
        )
        .in_maneuver(self.maneuver_index, self.maneuver.scenario_point())
        .with_roll(self.maneuver.roll_states())
    }

    /// Receive, at the start of a step due at `due_ns`: a pacing clock sleeps until then (the
    /// wake-up jitter is measured, a step more than `dt_ns` late is an overrun), the newest
    /// valid plan that arrived is adopted and the watchdog gives the mode. Lockstep receives
    /// in [`PlantLoop::exchange`].
    fn receive(&mut self, due_ns: u64, dt_ns: u64) -> Result<StepStart, PlantLoopError> {
        let Some(woke) = self.clock.wait_until_ns(due_ns) else {
            let mode = Mode::Normal;
            return Ok(StepStart { paced: false, mode });
        };
        let late = woke.saturating_sub(due_ns);
        self.stats.wakeup_jitter.record_ns(late);
        if late > dt_ns {
            self.stats.counters.step_overruns += 1;
        }
        if let Some((plan, skipped)) = self.receive_plans()? {
            self.stats.counters.plans_skipped += skipped;
            self.adopt(&plan, woke);
        }
        let mode = self.watchdog.mode(self.maneuver.t(), self.maneuver.plan());
        self.note_mode(mode, woke);
        Ok(StepStart { paced: true, mode })
    }

    /// At an update step: publishes the state and, in lockstep, waits for the plan answering
    /// it. False on interruption.
    fn exchange(&mut self, start: StepStart) -> Result<bool, PlantLoopError> {
        if !self.maneuver.is_update_step() {
            return Ok(true);
        }
        if start.mode != Mode::Normal {
            // A restarted controller's ports get connected here, not in the steady state.
            self.endpoint.update_connections()?;
        }
        self.publish_state()?;
        if start.paced {
            return Ok(true);
        }
        self.await_answer()
    }

    /// Respond: sets the control of this step (the plan in force, or the fallback law) and
    /// checks the state; the verdict once decided.
    fn respond(&mut self, mode: Mode) -> Option<Verdict> {
        if mode != Mode::Fallback {
            return self.maneuver.apply();
        }
        let xi = *self.maneuver.state();
        let lane = self.watchdog.lane(&self.fallback, &xi);
        let params = &self.maneuver.vehicle().params;
        let u = self.fallback.control(
            params,
            &xi,
            lane,
            self.maneuver.control(),
            self.maneuver.plant_dt(),
        );
        self.maneuver.apply_control(u)
    }

    /// Account: records every `record_every`-th step into the trajectory ring.
    fn account(&mut self, mode: Mode) {
        if !self.maneuver.step().is_multiple_of(self.record_every) {
            return;
        }
        let (xi, u) = (self.maneuver.state(), self.maneuver.control());
        self.rows.push(TrajectoryRow {
            t: self.maneuver.t(),
            state: std::array::from_fn(|i| xi[i]),
            control: [u[0], u[1]],
            watchdog: mode.code(),
            roll: self.maneuver.roll_reading(),
        });
    }

    fn publish_state(&mut self) -> Result<(), PlantLoopError> {
        if self.sequence > 0 && self.last_answered != Some(self.sequence - 1) {
            self.stats.counters.plans_late += 1;
        }
        let sample = self.state_sample();
        let sent = self.endpoint.publish(sample)?;
        self.stats
            .state_send
            .record_ns(sent.saturating_sub(sample.published_ns));
        self.sequence += 1;
        self.stats.counters.states_published += 1;
        Ok(())
    }

    /// Validates every pending plan (counting rejections, telling the watchdog) and returns the
    /// newest valid one with the number of valid ones it skipped.
    fn receive_plans(&mut self) -> Result<Option<(PlanSample, u64)>, IpcError> {
        let published = self.sequence.saturating_sub(1);
        let (endpoint, mut judge) = self.judge();
        let found = endpoint
            .try_receive_accepted(&mut |plan, origin| judge.accept(plan, origin, published))?;
        Ok(found.map(|(plan, found)| (plan, found.skipped)))
    }

    /// Lockstep: waits for the plan answering the state just published. False on interruption.
    fn await_answer(&mut self) -> Result<bool, PlantLoopError> {
        let wanted = self.sequence - 1;
        loop {
            let timeout = self.peer_timeout;
            let (endpoint, mut judge) = self.judge();
            let received = endpoint.wait_accepted(timeout, &mut |plan, origin| {
                judge.accept(plan, origin, wanted)
            })?;
            match received {
                Received::Sample(plan, found) => {
                    self.stats.counters.plans_skipped += found.skipped;
                    let now = self.clock.now_ns();
                    self.adopt(&plan, now);
                    if plan.answers == wanted {
                        return Ok(true);
                    }
                }
                Received::Terminated => return Ok(false),
                Received::Timeout => {
                    return Err(PlantLoopError::NoAnswer {
                        sequence: wanted,
                        timeout: self.peer_timeout,
                    })
                }
            }
        }
    }

    /// The link and the judge of the plans it brings, borrowing the loop's parts apart.
    fn judge(&mut self) -> (&PlantEndpoint, PlanJudge<'_>) {
        let judge = PlanJudge {
            check: &mut self.check,
            watchdog: &mut self.watchdog,
            records: self.records.as_mut(),
            clock: self.clock.as_ref(),
            maneuver: self.maneuver_index,
        };
        (&self.endpoint, judge)
    }

    fn adopt(&mut self, sample: &PlanSample, received_ns: u64) {
        if sample.maneuver != self.maneuver_index {
            self.stats.counters.plans_stale += 1;
            return; // answers a state of another maneuver
        }
        if self.last_answered.is_some_and(|a| sample.answers <= a) {
            return; // an older plan than the one in force
        }
        self.maneuver.adopt(sample.plan());
        self.last_answered = Some(sample.answers);
        self.watchdog.plan_accepted(self.maneuver.t());
        let end_to_end_ns = received_ns.saturating_sub(sample.state_published_ns);
        let plan_ipc_ns = received_ns.saturating_sub(sample.published_ns);
        self.stats.counters.plans_received += 1;
        self.stats.end_to_end.record_ns(end_to_end_ns);
        self.stats.plan_ipc.record_ns(plan_ipc_ns);
        if sample.deadline_missed() {
            self.stats.counters.plans_flagged_late += 1;
        }
        self.events.push(PlanEvent {
            maneuver: self.maneuver_index,
            received_ns,
            t_applied: self.maneuver.t(),
            sequence: sample.sequence,
            answers: sample.answers,
            status: sample.status,
            deadline_missed: sample.deadline_missed(),
            end_to_end_ns,
            plan_ipc_ns,
        });
    }

    /// Counters and histograms so far.
    pub fn stats(&self) -> &PlantStats {
        &self.stats
    }

    /// The plan check with its rejection counts.
    pub fn plan_check(&self) -> &PlanSampleCheck {
        &self.check
    }

    /// The watchdog with its intervals.
    pub fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    /// The clock the loop runs on.
    pub fn clock(&self) -> &dyn rt::Clock {
        self.clock.as_ref()
    }

    /// Steps integrated so far.
    pub fn steps_done(&self) -> usize {
        self.maneuver.step()
    }
}

/// The plant's verdict on received plans, borrowing what it needs from the loop.
struct PlanJudge<'a> {
    check: &'a mut PlanSampleCheck,
    watchdog: &'a mut Watchdog,
    records: Option<&'a mut PlantRecords>,
    clock: &'a dyn rt::Clock,
    maneuver: u64,
}

impl PlanJudge<'_> {
    /// Accepts `plan` from `origin` (a new publisher, a restarted controller, starts a new
    /// sequence stream) when `published` is the last state sent; a rejected plan is counted by
    /// the check and recorded, and one of the controller's own is reported to the watchdog (a
    /// foreign publisher's says nothing about the controller).
    fn accept(&mut self, plan: &PlanSample, origin: Origin, published: u64) -> bool {
        let Err(rejection) = self.check.accept_from(plan, published, origin) else {
            return true;
        };
        if origin != Origin::Foreign {
            self.watchdog.plan_rejected();
        }
        if let Some(records) = self.records.as_deref_mut() {
            let at = self.clock.now_ns();
            let record = RejectionRecord::new(at, self.maneuver, plan.sequence, &rejection, origin);
            records.rejections.push(record);
        }
        false
    }
}
