//! The in-process closed-loop harness: the plant (RK4 at 1 ms on the ntf vehicle) and a
//! [`Controller`] re-solving every T_update, its plan applied by zero-order hold. Deterministic:
//! the same inputs give the same trajectory bit for bit. Under a real-time budget
//! ([`run_closed_loop_with_budget`]) each plan takes effect only after its measured solve time.

use crate::mpc::{Controller, SolveReport, SolveStatus};
use kmpc_vehicle::integrate::rk4_step;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::{DoubleLaneChange, Verdict};
use kmpc_vehicle::vehicle::{Control, State, Vehicle};
use std::time::Duration;

/// Timing of a closed-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedLoopOptions {
    /// Plant integration step [s].
    pub plant_dt: f64,
    /// Execution horizon T_update [s]: a whole multiple of `plant_dt`.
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
    plant: &Vehicle,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
) -> ClosedLoopResult {
    run(plant, controller, scenario, opts, None)
}

/// Runs `scenario` under a real-time budget per solve: the controller is told the budget
/// ([`Controller::set_budget`]), a plan computed from the state at `t` is followed only from `t`
/// plus its measured solve time (rounded up to the plant step), the plant meanwhile following the
/// previous plan, and a solve that exceeds the budget (or is stopped by it) is a deadline miss.
/// While a solve is running no other starts: the next one waits for the first solve instant
/// (a multiple of T_update) after the plan took effect.
pub fn run_closed_loop_with_budget(
    plant: &Vehicle,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
    budget: Duration,
) -> ClosedLoopResult {
    controller.set_budget(Some(budget));
    let result = run(plant, controller, scenario, opts, Some(budget));
    controller.set_budget(None);
    result
}

/// The harness: `budget` `None` applies plans at once (no time accounting).
fn run(
    plant: &Vehicle,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
    budget: Option<Duration>,
) -> ClosedLoopResult {
    let steps_per_update = (opts.t_update / opts.plant_dt).round().max(1.0) as usize;
    let max_steps = (scenario.config.time_limit / opts.plant_dt).ceil() as usize + 1;
    let mut checker = scenario.checker();
    let mut xi = scenario.initial_state();
    let mut plan = Plan::constant(0.0, opts.t_update, Control::zeros());
    let mut trajectory = Vec::with_capacity(max_steps / opts.record_every.max(1) + 2);
    let mut solves = Vec::with_capacity(max_steps / steps_per_update + 2);
    let mut timings = Vec::with_capacity(max_steps / steps_per_update + 2);
    // A computed plan waiting for its solve time to pass: (first plant step it applies at, plan).
    let mut pending: Option<(usize, Plan)> = None;
    let mut next_solve = 0;
    let mut u = Control::zeros();
    for step in 0..=max_steps {
        let t = step as f64 * opts.plant_dt;
        if let Some((at, _)) = pending {
            if step >= at {
                plan = pending.take().expect("checked").1;
            }
        }
        if step >= next_solve && step % steps_per_update == 0 {
            let mut candidate = plan;
            let report = controller.solve(t, &xi, &u, &mut candidate);
            let delay_steps = match budget {
                None => 0,
                Some(_) => (report.solve_time / opts.plant_dt).ceil() as usize,
            };
            let deadline_missed = budget.is_some_and(|b| {
                report.status == SolveStatus::OverBudget || report.solve_time > b.as_secs_f64()
            });
            let applied_at = report.status.has_plan().then(|| {
                if delay_steps == 0 {
                    plan = candidate;
                } else {
                    pending = Some((step + delay_steps, candidate));
                }
                (step + delay_steps) as f64 * opts.plant_dt
            });
            next_solve = step + delay_steps;
            solves.push(report);
            timings.push(SolveTiming {
                t,
                applied_at,
                deadline_missed,
            });
        }
        u = plan.control_at(t);
        if step % opts.record_every.max(1) == 0 {
            trajectory.push(TrajectoryPoint {
                t,
                state: xi,
                control: u,
            });
        }
        if let Some(verdict) = checker.observe(t, &xi) {
            return ClosedLoopResult {
                verdict,
                trajectory,
                solves,
                timings,
            };
        }
        xi = rk4_step(plant, &xi, &u, opts.plant_dt);
    }
    let t = (max_steps + 1) as f64 * opts.plant_dt;
    let verdict = checker
        .observe(t.max(scenario.config.time_limit), &xi)
        .expect("the time limit decides");
    ClosedLoopResult {
        verdict,
        trajectory,
        solves,
        timings,
    }
}
