//! The controller's loop in the process pair: wakes on a state sample, solves with any
//! [`Controller`] (the same code as the in-process harness), publishes the plan, and monitors
//! the deadline.
//!
//! Deadline monitor: a cycle's response time runs from the plant's publication stamp of the state
//! to the controller's publication of the plan (IPC + wake-up + solve). A cycle misses when the
//! response time exceeds the deadline (default T_update). Miss policy: the late plan is still
//! published, flagged [`PlanSample::DEADLINE_MISSED`], counted and listed; the plant keeps
//! following its previous plan (shifted: its controls are indexed by plant time) until the late
//! one arrives, and applies that one from its arrival. When several states queued up during a
//! long solve, the controller answers only the newest and counts the others as skipped.
//!
//! Validation: every received state is checked ([`StateSampleCheck`]); a rejected one is
//! counted and never solved on. A new plant publisher starts a new sequence stream.
//!
//! Plant death: after the first state, the controller waits at most the plant-silence bound
//! ([`ControllerLoop::plant_silence`], default the peer timeout; `kmpc-controller` sets 1 s)
//! for the next valid one, then stops with [`ControllerLoopError::PlantSilent`].
//!
//! Maneuvers: every state sample carries its maneuver's index and scenario; when the index
//! changes (the plant flies many maneuvers back to back, as in the soak) the controller starts
//! the new maneuver ([`Controller::start_maneuver`]) from the initial plan, as the in-process
//! harness does, without allocating.
//!
//! Steady state: no allocation (outside Clarabel's solve, see `controller/tests/controller/no_alloc.rs`), no
//! lock, no I/O: cycle records go into a preallocated ring, misses into a preallocated list.

use crate::mpc::{Controller, SolveReport};
use kmpc_link::ipc::{ControllerEndpoint, Found, IpcError, Received};
use kmpc_link::latency::LatencyHistogram;
use kmpc_link::record::RejectionRecord;
use kmpc_link::ring::Producer;
use kmpc_link::rt::{Clock, MonotonicClock};
use kmpc_link::sample::{PlanSample, StateSample};
use kmpc_link::sample_check::StateSampleCheck;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::{DoubleLaneChange, ScenarioConfig};
use kmpc_vehicle::stepper::ManeuverStepper;
use serde::Serialize;
use std::time::Duration;

/// A deliberately slow controller, for tests and diagnostics: every `every`-th solve (the
/// `every`-th, `2 every`-th, ...) takes `delay` longer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InjectedDelay {
    /// Added time.
    pub delay: Duration,
    /// Period in solves (at least 1).
    pub every: u64,
}

/// How the controller treats the states it receives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateValidation {
    /// Every state is checked ([`StateSampleCheck`]); a rejected one is never solved on.
    Checked,
    /// States are checked and counted but solved on even when rejected: a deliberately broken
    /// controller, for the chaos soak's test that its verdict catches one (never the product).
    Ignored,
}

/// One missed deadline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct DeadlineMiss {
    /// Maneuver index of the cycle.
    pub maneuver: u64,
    /// Sequence number of the state the late plan answers (the cycle).
    pub cycle: u64,
    /// Plant time of that state [s].
    pub t: f64,
    /// Its response time [ms].
    pub response_ms: f64,
    /// Response time minus the deadline [ms].
    pub overrun_ms: f64,
}

/// One controller cycle, as logged (defined with the other records the pair streams).
pub use kmpc_link::record::CycleRecord;

/// Why the controller loop stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ControllerLoopError {
    /// The link failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// No valid state arrived within the bound (the peer timeout for the first one, the
    /// plant-silence bound after it).
    #[error(
        "no valid state sample from the plant for {waited:?} (last accepted: {last:?}): \
         the plant died or stopped"
    )]
    PlantSilent {
        /// How long the controller waited.
        waited: Duration,
        /// Sequence number of the last accepted state, if any.
        last: Option<u64>,
    },
}

/// How the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerEnd {
    /// The plant sent its final sample.
    PlantFinished,
    /// SIGINT/SIGTERM.
    Interrupted,
}

/// Counters, histograms and the miss list of one controller run.
#[derive(Debug, Clone)]
pub struct ControllerStats {
    /// Plans published.
    pub solves: u64,
    /// Solves per status (optimal, inaccurate, failed, over budget).
    pub statuses: [u64; 4],
    /// States skipped because a newer one was waiting.
    pub skipped_states: u64,
    /// Accepted states by the part of the wait that found them (indexed by [`FoundBy::index`]).
    pub found_by: [u64; 4],
    /// Maneuvers started (1 for a single run).
    pub maneuvers: u64,
    /// Deadline misses, in order (up to the `max_cycles` given to [`ControllerLoop::new`], at
    /// most [`MAX_LISTED_MISSES`]).
    pub misses: heapless::Vec<DeadlineMiss, MAX_LISTED_MISSES>,
    /// Misses beyond the list (counted, not listed; 0 in a normal run).
    pub misses_unlisted: u64,
    /// Solve wall time.
    pub solve: LatencyHistogram,
    /// IPC one way: state published -> received by the controller.
    pub ipc: LatencyHistogram,
    /// Response time: state published -> plan published.
    pub response: LatencyHistogram,
}

/// Deadline misses a controller lists at most (the list is inline, of fixed capacity): a
/// maneuver of 12 s has 124 cycles at T_update = 0.1 s and 604 at 0.02 s.
pub const MAX_LISTED_MISSES: usize = 1024;

impl ControllerStats {
    /// All deadline misses (listed and unlisted).
    pub fn miss_count(&self) -> u64 {
        self.misses.len() as u64 + self.misses_unlisted
    }
}

/// A received state to answer: the sample, how it was found, when it was taken [ns].
#[derive(Debug, Clone, Copy)]
struct Cycle {
    state: StateSample,
    found: Found,
    received_ns: u64,
}

/// The answer to a [`Cycle`]: the solve, its timing, and whether it missed the deadline.
#[derive(Debug, Clone, Copy)]
struct Answer {
    report: SolveReport,
    solve_ns: u64,
    published_ns: u64,
    response_ns: u64,
    missed: bool,
}

/// The controller's loop with everything it needs allocated.
pub struct ControllerLoop {
    endpoint: ControllerEndpoint,
    controller: Box<dyn Controller>,
    plan: Plan,
    t_update: f64,
    maneuver: u64,
    scenario_config: ScenarioConfig,
    deadline_ns: u64,
    peer_timeout: Duration,
    silence: Duration,
    check: StateSampleCheck,
    validation: StateValidation,
    last_accepted: Option<u64>,
    inject: Option<InjectedDelay>,
    cycles: Producer<CycleRecord>,
    rejections: Option<Producer<RejectionRecord>>,
    sequence: u64,
    max_listed: usize,
    clock: Box<dyn Clock + Send>,
    stats: ControllerStats,
}

impl ControllerLoop {
    /// A loop driving `controller` on a connected `endpoint`, on the monotonic clock (another
    /// with [`ControllerLoop::with_clock`]). `t_update` sets the initial plan (as in the
    /// in-process harness); `max_cycles` bounds the miss list (at most [`MAX_LISTED_MISSES`]).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        endpoint: ControllerEndpoint,
        controller: Box<dyn Controller>,
        t_update: f64,
        deadline: Duration,
        peer_timeout: Duration,
        inject: Option<InjectedDelay>,
        max_cycles: usize,
        cycles: Producer<CycleRecord>,
    ) -> Self {
        Self {
            endpoint,
            controller,
            plan: ManeuverStepper::initial_plan(t_update),
            t_update,
            maneuver: 0,
            scenario_config: ScenarioConfig::default(),
            deadline_ns: deadline.as_nanos() as u64,
            peer_timeout,
            silence: peer_timeout,
            check: StateSampleCheck::new(),
            validation: StateValidation::Checked,
            last_accepted: None,
            inject,
            cycles,
            rejections: None,
            sequence: 0,
            max_listed: max_cycles.min(MAX_LISTED_MISSES),
            clock: Box::new(MonotonicClock::default()),
            stats: ControllerStats {
                solves: 0,
                statuses: [0; 4],
                skipped_states: 0,
                found_by: [0; 4],
                maneuvers: 1,
                misses: heapless::Vec::new(),
                misses_unlisted: 0,
                solve: LatencyHistogram::new("solve"),
                ipc: LatencyHistogram::new("ipc"),
                response: LatencyHistogram::new("response"),
            },
        }
    }

    /// Sets the plant-silence bound: after the first state, the longest wait for the next valid
    /// one before the loop stops with [`ControllerLoopError::PlantSilent`].
    pub fn plant_silence(mut self, bound: Duration) -> Self {
        self.silence = bound;
        self
    }

    /// Streams every rejected state into `rejections`.
    pub fn with_rejections(mut self, rejections: Producer<RejectionRecord>) -> Self {
        self.rejections = Some(rejections);
        self
    }

    /// Sets how received states are validated ([`StateValidation::Ignored`] only for the chaos
    /// soak's test of itself).
    pub fn with_validation(mut self, validation: StateValidation) -> Self {
        self.validation = validation;
        self
    }

    /// Stamps and times the cycles on `clock` instead of the monotonic clock.
    pub fn with_clock(mut self, clock: Box<dyn Clock + Send>) -> Self {
        self.clock = clock;
        self
    }

    /// The geometry later maneuvers are built with (their L_OBS1 and U0 come in the state
    /// samples); the default geometry otherwise.
    pub fn with_scenario_config(mut self, config: ScenarioConfig) -> Self {
        self.scenario_config = config;
        self
    }

    /// Starts the maneuver of `state` when it is a new one. Allocation-free.
    fn follow_maneuver(&mut self, state: &StateSample) {
        if state.maneuver == self.maneuver {
            return;
        }
        self.maneuver = state.maneuver;
        let [l_obs1, u0] = state.scenario;
        let scenario = DoubleLaneChange::with_config(l_obs1, u0, self.scenario_config);
        self.controller.start_maneuver(&scenario);
        self.plan = ManeuverStepper::initial_plan(self.t_update);
        self.stats.maneuvers += 1;
    }

    /// Answers states until the plant's final sample or a termination request: receive,
    /// respond, account. Allocation-free outside `Controller::solve`.
    pub fn run(&mut self) -> Result<ControllerEnd, ControllerLoopError> {
        loop {
            let cycle = match self.receive()? {
                Ok(cycle) => cycle,
                Err(end) => return Ok(end),
            };
            let answer = self.respond(&cycle)?;
            self.account(&cycle, &answer);
        }
    }

    /// Receive: waits for the next valid state (the peer timeout for the first, the
    /// plant-silence bound after it) and starts its maneuver when it is a new one; `Err` with
    /// how the loop ends on the plant's final sample or a termination request.
    fn receive(&mut self) -> Result<Result<Cycle, ControllerEnd>, ControllerLoopError> {
        let wait = match self.last_accepted {
            None => self.peer_timeout,
            Some(_) => self.silence,
        };
        let (check, validation) = (&mut self.check, self.validation);
        let (rejections, clock, maneuver) = (&mut self.rejections, &self.clock, self.maneuver);
        let received = self.endpoint.wait_accepted(wait, &mut |s, origin| {
            let verdict = check.accept_from(s, origin);
            let Err(rejection) = verdict else {
                return true;
            };
            if let Some(rejections) = rejections {
                let at = clock.now_ns();
                rejections.push(RejectionRecord::new(
                    at, maneuver, s.sequence, &rejection, origin,
                ));
            }
            validation == StateValidation::Ignored
        })?;
        let (state, found) = match received {
            Received::Sample(s, found) => (s, found),
            Received::Terminated => return Ok(Err(ControllerEnd::Interrupted)),
            Received::Timeout => {
                return Err(ControllerLoopError::PlantSilent {
                    waited: wait,
                    last: self.last_accepted,
                })
            }
        };
        self.last_accepted = Some(state.sequence);
        let received_ns = self.clock.now_ns();
        if state.is_final() {
            return Ok(Err(ControllerEnd::PlantFinished));
        }
        self.follow_maneuver(&state);
        Ok(Ok(Cycle {
            state,
            found,
            received_ns,
        }))
    }

    /// Respond: solves on the cycle's state (after any injected delay) and publishes the plan,
    /// flagged when it misses the deadline; then tells the link when the next state is due.
    fn respond(&mut self, cycle: &Cycle) -> Result<Answer, ControllerLoopError> {
        let state = &cycle.state;
        let solve_start = self.clock.now_ns();
        if let Some(inject) = self.inject {
            if (self.stats.solves + 1).is_multiple_of(inject.every.max(1)) {
                std::thread::sleep(inject.delay);
            }
        }
        let report = self.controller.solve(
            state.plant_time,
            &state.measurement(),
            &state.applied_control(),
            &mut self.plan,
        );
        let solve_ns = self.clock.now_ns() - solve_start;
        let mut plan = PlanSample::new(
            self.sequence,
            state.sequence,
            &self.plan,
            report.status as u32,
            solve_ns as f64 * 1e-9,
        );
        plan.maneuver = state.maneuver;
        plan.state_published_ns = state.published_ns;
        plan.state_received_ns = cycle.received_ns;
        plan.published_ns = self.clock.now_ns();
        let response_ns = plan.published_ns.saturating_sub(state.published_ns);
        let missed = response_ns > self.deadline_ns;
        if missed {
            plan.flags |= PlanSample::DEADLINE_MISSED;
        }
        self.endpoint.publish(plan)?;
        // The plant publishes a state every T_update of its wall clock.
        let period_ns = (self.t_update * 1e9) as u64;
        self.endpoint
            .expect_next_at(state.published_ns + period_ns, period_ns);
        self.sequence += 1;
        Ok(Answer {
            report,
            solve_ns,
            published_ns: plan.published_ns,
            response_ns,
            missed,
        })
    }

    /// Account: counters, histograms, the miss list and the cycle record of one answered cycle.
    fn account(&mut self, cycle: &Cycle, answer: &Answer) {
        let (state, report) = (&cycle.state, &answer.report);
        let ipc_ns = cycle.received_ns.saturating_sub(state.published_ns);
        let s = &mut self.stats;
        s.solves += 1;
        s.statuses[(report.status as usize).min(3)] += 1;
        s.skipped_states += cycle.found.skipped;
        s.found_by[cycle.found.by.index()] += 1;
        s.solve.record_ns(answer.solve_ns);
        s.ipc.record_ns(ipc_ns);
        s.response.record_ns(answer.response_ns);
        if answer.missed {
            let miss = DeadlineMiss {
                maneuver: state.maneuver,
                cycle: state.sequence,
                t: state.plant_time,
                response_ms: answer.response_ns as f64 * 1e-6,
                overrun_ms: (answer.response_ns - self.deadline_ns) as f64 * 1e-6,
            };
            if s.misses.len() >= self.max_listed || s.misses.push(miss).is_err() {
                s.misses_unlisted += 1;
            }
        }
        self.cycles.push(CycleRecord {
            maneuver: state.maneuver,
            cycle: state.sequence,
            published_ns: answer.published_ns,
            t: state.plant_time,
            ipc_ns,
            found_by: cycle.found.by,
            solve_ns: answer.solve_ns,
            response_ns: answer.response_ns,
            status: report.status as u8,
            iterations: report.iterations,
            missed: answer.missed,
            skipped: cycle.found.skipped,
            sched_alpha_f: report.schedule.map(|p| p.alpha_f),
            sched_cr: report.schedule.map(|p| p.cr),
        });
    }

    /// Counters, histograms and misses so far.
    pub fn stats(&self) -> &ControllerStats {
        &self.stats
    }

    /// The state check with its rejection counts.
    pub fn state_check(&self) -> &StateSampleCheck {
        &self.check
    }

    /// The controller's name.
    pub fn controller_name(&self) -> &str {
        self.controller.name()
    }
}
