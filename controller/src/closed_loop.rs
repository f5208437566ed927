//! The in-process closed-loop harness: the plant (RK4 at 1 ms on the ntf vehicle, planar or
//! rollover-aware, [`PlantModel`]) and a
//! [`Controller`] re-solving every T_update, its plan applied by zero-order hold. Deterministic:
//! the same inputs give the same trajectory bit for bit. Under a real-time budget
//! ([`run_closed_loop_with_budget`]) each plan takes effect only after its measured solve time.

use crate::mpc::{Controller, SolveReport, SolveStatus};
use kmpc_vehicle::mismatch::PlantMismatch;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::{Measurement, PlantModel, RollPeaks, RollReading};
use kmpc_vehicle::scenario::{DoubleLaneChange, Verdict};
use kmpc_vehicle::stepper::ManeuverStepper;
use kmpc_vehicle::vehicle::{Control, State};
use std::time::Duration;

/// Timing of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedLoopOptions {
    /// Plant integration step [s].
    pub plant_dt: f64,
    /// Execution horizon T_update [s], rounded to whole plant steps; it need not be a multiple
    /// of the plan's prediction step ([`kmpc_vehicle::stepper::UpdateSchedule`]).
    pub t_update: f64,
    /// Keep every `record_every`-th plant step in the trajectory (1 = all).
    pub record_every: usize,
}

/// One recorded plant sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryPoint {
    /// Plant time [s].
    pub t: f64,
    /// State.
    pub state: State,
    /// Control applied from `t` on.
    pub control: Control,
    /// Roll angle, rate and load transfer ratios on the roll plant; `None` on the planar one.
    pub roll: Option<RollReading>,
}

impl TrajectoryPoint {
    /// The sample as a controller would measure it (exact: no noise).
    pub fn measurement(&self) -> Measurement {
        Measurement {
            state: self.state,
            roll: self.roll.map(|r| [r.phi, r.p]),
        }
    }
}

/// When a solve's plan takes effect, and whether it met its deadline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveTiming {
    /// Plant time of the state the solve answers [s].
    pub t: f64,
    /// Plant time from which its plan is followed [s]; `None` when it produced no plan (the
    /// previous plan went on, shifted).
    pub applied_at: Option<f64>,
    /// The solve exceeded the budget (it took longer, or the budget stopped it).
    pub deadline_missed: bool,
}

/// Everything a closed-loop run produced.
#[derive(Debug, Clone)]
pub struct ClosedLoopResult {
    /// Pass, or why it failed.
    pub verdict: Verdict,
    /// Recorded plant samples.
    pub trajectory: Vec<TrajectoryPoint>,
    /// One report per solve.
    pub solves: Vec<SolveReport>,
    /// One timing record per solve, in the order of `solves`.
    pub timings: Vec<SolveTiming>,
    /// On the roll plant, the largest |LTR| per axle and |phi| of the run.
    pub roll_peaks: Option<RollPeaks>,
}

impl ClosedLoopResult {
    /// Solves that missed their deadline.
    pub fn deadline_misses(&self) -> usize {
        self.timings.iter().filter(|t| t.deadline_missed).count()
    }
}

/// Runs `scenario` with `controller` on the `plant` vehicle until the success check decides.
/// Every plan takes effect at the time of the state it was computed from: the solve time is not
/// accounted for (the paper's setting, which did not constrain solve time). Deterministic.
pub fn run_closed_loop(
    plant: impl Into<PlantModel>,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
) -> ClosedLoopResult {
    let maneuver = ManeuverStepper::new(plant, scenario, opts.plant_dt, opts.t_update);
    run(maneuver, controller, opts, None)
}

/// Runs `scenario` under a real-time budget per solve: the controller is told the budget
/// ([`Controller::set_budget`]), a plan computed from the state at `t` is followed only from `t`
/// plus its measured solve time (rounded up to the plant step), the plant meanwhile following the
/// previous plan, and a solve that exceeds the budget (or is stopped by it) is a deadline miss.
/// While a solve is running no other starts: the next one waits for the first solve instant
/// (a multiple of T_update) after the plan took effect.
pub fn run_closed_loop_with_budget(
    plant: impl Into<PlantModel>,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
    budget: Duration,
) -> ClosedLoopResult {
    let maneuver = ManeuverStepper::new(plant, scenario, opts.plant_dt, opts.t_update);
    run_with_budget(maneuver, controller, opts, Some(budget))
}

/// Runs `scenario` on a plant that differs from `plant` by `mismatch` (issue #19: friction,
/// mass, CG, actuators, measurement noise seeded by `noise_seed`;
/// [`ManeuverStepper::with_mismatch`]), with the controller built for the nominal vehicle;
/// under `budget` as [`run_closed_loop_with_budget`] does, else as [`run_closed_loop`]. Fails
/// on a mismatch the plant cannot take.
pub fn run_closed_loop_perturbed(
    plant: impl Into<PlantModel>,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
    mismatch: &PlantMismatch,
    noise_seed: u64,
    budget: Option<Duration>,
) -> Result<ClosedLoopResult, String> {
    let maneuver = ManeuverStepper::new(plant, scenario, opts.plant_dt, opts.t_update)
        .with_mismatch(mismatch, noise_seed)?;
    Ok(run_with_budget(maneuver, controller, opts, budget))
}

/// [`run`] with the controller told the budget for the run's length.
fn run_with_budget(
    maneuver: ManeuverStepper,
    controller: &mut dyn Controller,
    opts: ClosedLoopOptions,
    budget: Option<Duration>,
) -> ClosedLoopResult {
    if budget.is_none() {
        return run(maneuver, controller, opts, None);
    }
    controller.set_budget(budget);
    let result = run(maneuver, controller, opts, budget);
    controller.set_budget(None);
    result
}

/// The harness: `budget` `None` applies plans at once (no time accounting). The maneuver's step
/// order is the shared [`ManeuverStepper`]'s; this adds the solves and their timing.
fn run(
    mut maneuver: ManeuverStepper,
    controller: &mut dyn Controller,
    opts: ClosedLoopOptions,
    budget: Option<Duration>,
) -> ClosedLoopResult {
    let record_every = opts.record_every.max(1);
    let mut result = ClosedLoopResult {
        verdict: Verdict::Pass { t: 0.0 },
        trajectory: Vec::with_capacity(maneuver.max_steps() / record_every + 2),
        solves: Vec::with_capacity(maneuver.max_updates()),
        timings: Vec::with_capacity(maneuver.max_updates()),
        roll_peaks: None,
    };
    let mut solver = Solver {
        controller,
        plant_dt: opts.plant_dt,
        budget,
        pending: None,
        next_solve: 0,
    };
    loop {
        solver.before_step(&mut maneuver, &mut result);
        let verdict = maneuver.apply();
        if maneuver.step().is_multiple_of(record_every) {
            result.trajectory.push(TrajectoryPoint {
                t: maneuver.t(),
                state: *maneuver.state(),
                control: *maneuver.applied_control(),
                roll: maneuver.roll_reading(),
            });
        }
        if let Some(verdict) = verdict.or_else(|| maneuver.advance()) {
            result.verdict = verdict;
            result.roll_peaks = maneuver.roll_peaks();
            return result;
        }
    }
}

/// The harness's controller side: solves at update steps, and plans waiting for their solve time.
struct Solver<'a> {
    controller: &'a mut dyn Controller,
    plant_dt: f64,
    budget: Option<Duration>,
    /// A computed plan waiting for its solve time to pass: (first plant step it applies at, plan).
    pending: Option<(usize, Plan)>,
    /// First plant step a new solve may start at (none starts while one is running).
    next_solve: usize,
}

impl Solver<'_> {
    /// Before plant step `maneuver.step()` is applied: adopts a pending plan whose time came, and
    /// at an update step with no solve running solves on the current state.
    fn before_step(&mut self, maneuver: &mut ManeuverStepper, result: &mut ClosedLoopResult) {
        let step = maneuver.step();
        if let Some((at, _)) = self.pending {
            if step >= at {
                maneuver.adopt(self.pending.take().expect("checked").1);
            }
        }
        if step < self.next_solve || !maneuver.is_update_step() {
            return;
        }
        let t = maneuver.t();
        let mut candidate = *maneuver.plan();
        let measured = maneuver.measured_state();
        let report = self
            .controller
            .solve(t, &measured, maneuver.control(), &mut candidate);
        let delay_steps = match self.budget {
            None => 0,
            Some(_) => (report.solve_time / self.plant_dt).ceil() as usize,
        };
        let deadline_missed = self.budget.is_some_and(|b| {
            report.status == SolveStatus::OverBudget || report.solve_time > b.as_secs_f64()
        });
        let applied_at = report.status.has_plan().then(|| {
            if delay_steps == 0 {
                maneuver.adopt(candidate);
            } else {
                self.pending = Some((step + delay_steps, candidate));
            }
            (step + delay_steps) as f64 * self.plant_dt
        });
        self.next_solve = step + delay_steps;
        result.solves.push(report);
        result.timings.push(SolveTiming {
            t,
            applied_at,
            deadline_missed,
        });
    }
}
