//! The closed-loop harness under a real-time budget: deadline-miss accounting and the delayed
//! application of plans, exact on a synthetic controller that sleeps for scripted durations, and
//! the budget reaching Clarabel in a real KMPC.

use kmpc_controller::closed_loop::{
    run_closed_loop, run_closed_loop_with_budget, ClosedLoopOptions,
};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::Formulation;
use kmpc_controller::mpc::{Controller, SolveReport, SolveStatus};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, Vehicle};
use std::time::{Duration, Instant};

/// Sleeps for scripted durations; stopped by the budget like a real solver. Solve `i` plans the
/// constant steering `STEER_STEP * (i + 1)`, so the trajectory shows when each plan took effect.
struct Sleeper {
    script_ms: Vec<f64>,
    calls: usize,
    budget: Option<Duration>,
}

const STEER_STEP: f64 = 1e-4;

impl Controller for Sleeper {
    fn name(&self) -> &str {
        "sleeper"
    }

    fn set_budget(&mut self, budget: Option<Duration>) {
        self.budget = budget;
    }

    fn start_maneuver(&mut self, _scenario: &DoubleLaneChange) {
        self.calls = 0;
    }

    fn solve(
        &mut self,
        t: f64,
        _measured: &Measurement,
        _u: &Control,
        plan: &mut Plan,
    ) -> SolveReport {
        let start = Instant::now();
        let wanted =
            Duration::from_secs_f64(self.script_ms[self.calls % self.script_ms.len()] * 1e-3);
        let stopped = self.budget.is_some_and(|b| wanted > b);
        std::thread::sleep(self.budget.map_or(wanted, |b| wanted.min(b)));
        let status = if stopped {
            SolveStatus::OverBudget
        } else {
            let steer = STEER_STEP * (self.calls + 1) as f64;
            *plan = Plan::constant(t, 0.1, Control::new(0.0, steer));
            SolveStatus::Optimal
        };
        self.calls += 1;
        SolveReport {
            t,
            status,
            solver_status: clarabel::solver::SolverStatus::Solved,
            iterations: 1,
            qp_iterations: 1,
            kkt_residual: 0.0,
            solve_time: start.elapsed().as_secs_f64(),
            objective: 0.0,
            slack: 0.0,
            heading_slack: 0.0,
            schedule: None,
        }
    }
}

fn options(t_update: f64) -> ClosedLoopOptions {
    ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update,
        record_every: 1,
    }
}

fn plant() -> Vehicle {
    Vehicle::new(Params::hmmwv(), TireKind::Ntf)
}

#[test]
fn deadline_misses_and_plan_delays_follow_the_script_exactly() {
    // Budget 20 ms: the scripted 40 and 60 ms solves are stopped and missed, the others are not.
    let script = vec![2.0, 40.0, 5.0, 60.0, 1.0, 12.0, 3.0];
    let mut sleeper = Sleeper {
        script_ms: script.clone(),
        calls: 0,
        budget: None,
    };
    let scenario = DoubleLaneChange::new(45.0, 15.0);
    let budget = Duration::from_millis(20);
    let result =
        run_closed_loop_with_budget(plant(), &mut sleeper, &scenario, options(0.1), budget);
    assert_eq!(sleeper.budget, None, "the budget is lifted after the run");
    let n = result.solves.len();
    assert!(n >= 2 * script.len(), "{n} solves");
    let mut expected_misses = 0;
    for (i, (timing, report)) in result.timings.iter().zip(&result.solves).enumerate() {
        let wanted = script[i % script.len()];
        let over = wanted > 20.0;
        expected_misses += usize::from(over);
        assert_eq!(timing.deadline_missed, over, "solve {i} ({wanted} ms)");
        assert_eq!(report.status.has_plan(), !over, "solve {i}");
        // Solves start on the T_update grid; a late plan does not delay the next one here.
        assert!(
            (timing.t - 0.1 * i as f64).abs() < 1e-9,
            "solve {i} at {}",
            timing.t
        );
        match timing.applied_at {
            None => assert!(over),
            Some(at) => {
                let delay_ms = (at - timing.t) * 1e3;
                assert!(
                    delay_ms >= wanted && delay_ms <= wanted + 5.0,
                    "solve {i}: plan of a {wanted} ms solve took effect after {delay_ms} ms"
                );
                // Before `at` the plant follows the previous plan, from `at` on this one.
                let steer = |t: f64| {
                    let k = (t / 1e-3).round() as usize;
                    result.trajectory[k].control[1]
                };
                let own = STEER_STEP * (i + 1) as f64;
                assert_eq!(steer(at), own, "solve {i}");
                assert_ne!(steer(at - 1e-3), own, "solve {i}");
            }
        }
    }
    assert_eq!(result.deadline_misses(), expected_misses);
}

#[test]
fn a_solve_longer_than_the_period_delays_the_next_solve() {
    // T_update 10 ms, budget 50 ms, every solve takes 25 ms: the controller is busy for three
    // periods, so solves start every 30 ms, none missed.
    let mut sleeper = Sleeper {
        script_ms: vec![25.0],
        calls: 0,
        budget: None,
    };
    let scenario = DoubleLaneChange::new(45.0, 15.0);
    let result = run_closed_loop_with_budget(
        plant(),
        &mut sleeper,
        &scenario,
        options(0.01),
        Duration::from_millis(50),
    );
    assert_eq!(result.deadline_misses(), 0);
    for pair in result.timings.windows(2) {
        let applied = pair[0].applied_at.expect("every solve plans");
        assert!(pair[1].t >= applied - 1e-12, "{pair:?}");
        let gap = pair[1].t - pair[0].t;
        assert!(
            (gap - 0.03).abs() < 1e-9 || (gap - 0.04).abs() < 1e-9,
            "{pair:?}"
        );
    }
}

#[test]
fn without_a_budget_plans_take_effect_at_once_and_nothing_is_missed() {
    let mut sleeper = Sleeper {
        script_ms: vec![3.0],
        calls: 0,
        budget: None,
    };
    let scenario = DoubleLaneChange::new(45.0, 15.0);
    let result = run_closed_loop(plant(), &mut sleeper, &scenario, options(0.1));
    assert_eq!(result.deadline_misses(), 0);
    for t in &result.timings {
        assert_eq!(t.applied_at, Some(t.t));
    }
}

#[test]
fn a_kmpc_budget_reaches_clarabel_and_a_stopped_solve_keeps_the_plan() {
    let prepared = Formulation::Koopman("lhs-cr100".into())
        .prepare()
        .expect("shipped model");
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(30.0, 24.0);
    let mut kmpc = prepared.build(&config, &scenario, &Params::hmmwv());
    let xi = scenario.initial_state();
    let before = Plan::constant(0.0, 0.1, Control::new(0.5, 0.01));
    let mut plan = before;
    kmpc.set_budget(Some(Duration::from_nanos(1)));
    let report = kmpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    assert_eq!(report.status, SolveStatus::OverBudget, "{report:?}");
    assert_eq!(plan, before, "a stopped solve leaves the plan alone");
    kmpc.set_budget(None);
    let report = kmpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    assert_eq!(report.status, SolveStatus::Optimal, "{report:?}");
    assert_ne!(plan, before);
}
