//! The in-process closed-loop harness: the plant (RK4 at 1 ms on the ntf vehicle) and a
//! [`Controller`] re-solving every T_update, its plan applied by zero-order hold. Deterministic:
//! the same inputs give the same trajectory bit for bit.

use crate::mpc::{Controller, SolveReport};
use kmpc_shared::integrate::rk4_step;
use kmpc_shared::plan::Plan;
use kmpc_shared::scenario::{DoubleLaneChange, Verdict};
use kmpc_shared::vehicle::{Control, State, Vehicle};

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

/// Everything a closed-loop run produced.
#[derive(Debug, Clone)]
pub struct ClosedLoopResult {
    /// Pass, or why it failed.
    pub verdict: Verdict,
    /// Recorded plant samples.
    pub trajectory: Vec<TrajectoryPoint>,
    /// One report per solve.
    pub solves: Vec<SolveReport>,
}

/// Runs `scenario` with `controller` on the `plant` vehicle until the success check decides.
pub fn run_closed_loop(
    plant: &Vehicle,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    opts: ClosedLoopOptions,
) -> ClosedLoopResult {
    let steps_per_update = (opts.t_update / opts.plant_dt).round().max(1.0) as usize;
    let max_steps = (scenario.config.time_limit / opts.plant_dt).ceil() as usize + 1;
    let mut checker = scenario.checker();
    let mut xi = scenario.initial_state();
    let mut plan = Plan::constant(0.0, opts.t_update, Control::zeros());
    let mut trajectory = Vec::with_capacity(max_steps / opts.record_every.max(1) + 2);
    let mut solves = Vec::with_capacity(max_steps / steps_per_update + 2);
    let mut u = Control::zeros();
    for step in 0..=max_steps {
        let t = step as f64 * opts.plant_dt;
        if step % steps_per_update == 0 {
            solves.push(controller.solve(t, &xi, &u, &mut plan));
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
    }
}
