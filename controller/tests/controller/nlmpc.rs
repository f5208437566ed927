//! NL-MPC: exact derivatives of the shooting map, SQP convergence on a problem with a known
//! optimum, failure reporting, a cross-check of the optimum against an independent solution,
//! and closed-loop regression points of the paper grid.

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions, ClosedLoopResult};
use kmpc_controller::config::{Globalisation, HessianKind, MpcConfig};
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_controller::mpc::{Controller, SolveStatus};
use kmpc_controller::nlmpc::shooting::{
    expand, reduce, ShootState, ShootingMap, NZU_PLANAR as NZU, NZ_PLANAR as NZ,
};
use kmpc_controller::nlmpc::sqp::{Sqp, SqpExit};
use kmpc_controller::nlmpc::NonlinearMpc;
use kmpc_controller::ocp::OcpBounds;
use kmpc_controller::qp::QpData;
use kmpc_vehicle::integrate::rk4_step;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V, X, Y};
use proptest::prelude::*;
use std::time::Duration;

fn vehicle() -> Vehicle {
    Vehicle::new(Params::hmmwv(), TireKind::Ntf)
}

fn state(x: f64, y: f64, r: f64, v: f64, psi: f64, u: f64) -> State {
    let mut xi = State::zeros();
    (xi[X], xi[Y], xi[R], xi[V], xi[PSI], xi[U]) = (x, y, r, v, psi, u);
    xi
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// The dual-number Jacobians and the multiplier-weighted Hessian of the RK4 shooting map
    /// match central finite differences, over random states and controls across the tire
    /// curve (front slip up to and past the Pacejka peak).
    #[test]
    fn shooting_derivatives_match_finite_differences(
        y in -1.0..4.0f64, r in -0.6..0.6f64, v in -2.5..2.5f64, psi in -0.5..0.5f64,
        u in 8.0..35.0f64, ax in -6.0..3.0f64, delta in -0.5..0.5f64,
        l0 in -1.0..1.0f64, l1 in -1.0..1.0f64, l2 in -1.0..1.0f64,
    ) {
        let map = ShootingMap::new(vehicle(), 0.1, 2);
        let z = ShootState::<NZ>::new(y, r, v, psi, u);
        let c = Control::new(ax, delta);
        let (f, a, b) = map.step_with_jacobians(&z, &c);
        prop_assert!((f - map.step(&z, &c)).norm() < 1e-12);
        let input = |z: ShootState, c: Control, i: usize, h: f64| {
            let (mut z, mut c) = (z, c);
            if i < NZ { z[i] += h } else { c[i - NZ] += h }
            (z, c)
        };
        let h = 1e-6;
        for i in 0..NZU {
            let (zp, cp) = input(z, c, i, h);
            let (zm, cm) = input(z, c, i, -h);
            let fd = (map.step(&zp, &cp) - map.step(&zm, &cm)) / (2.0 * h);
            for row in 0..NZ {
                let exact = if i < NZ { a[(row, i)] } else { b[(row, i - NZ)] };
                prop_assert!((exact - fd[row]).abs() <= 1e-5 * (1.0 + exact.abs()),
                    "dF{row}/d{i}: exact {exact}, finite differences {}", fd[row]);
            }
        }
        // Hessian of lambda' F: central differences of the exact gradient J' lambda.
        let lambda = ShootState::<NZ>::new(l0, l1, l2, 0.5 * l0, 0.3);
        let hess = map.weighted_hessian(&z, &c, &lambda);
        let grad = |z: ShootState, c: Control| {
            let (_, a, b) = map.step_with_jacobians(&z, &c);
            let mut g = [0.0; NZU];
            for (i, gi) in g.iter_mut().enumerate() {
                *gi = (0..NZ)
                    .map(|row| lambda[row] * if i < NZ { a[(row, i)] } else { b[(row, i - NZ)] })
                    .sum();
            }
            g
        };
        let h = 1e-5;
        for i in 0..NZU {
            let (zp, cp) = input(z, c, i, h);
            let (zm, cm) = input(z, c, i, -h);
            let (gp, gm) = (grad(zp, cp), grad(zm, cm));
            for j in 0..NZU {
                let fd = (gp[j] - gm[j]) / (2.0 * h);
                prop_assert!((hess[(i, j)] - fd).abs() <= 1e-4 * (1.0 + fd.abs()),
                    "d2/d{i}d{j}: exact {}, finite differences {fd}", hess[(i, j)]);
            }
        }
    }
}

/// A small OCP (N = 6) on the vehicle with linear tires (no force at zero slip; the dynamics
/// stay nonlinear: heading kinematics, slip angles, load transfer) at a state past both gates
/// (no tube), driving straight: its optimum is known, zero controls with the car going straight
/// on (cost 0). (With the Pacejka tires the car drifts at zero steer, so the optimum is not
/// known in closed form.) From a start far from it
/// (steering and braking, perturbed shooting states: a nonlinear start, infeasible in the
/// dynamics) the SQP converges to it, and the KKT residual falls faster than linearly
/// (quadratically: the multipliers vanish at this optimum, so the Hessian there is exact and
/// no projection is active).
#[test]
fn sqp_converges_superlinearly_to_a_known_optimum() {
    let mut config = MpcConfig::default();
    config.ocp.horizon = 0.6;
    config.sqp.kkt_tol = 1e-8;
    let scenario = DoubleLaneChange::new(25.0, 20.0);
    let xi = state(200.0, 0.0, 0.0, 0.0, 0.0, 20.0);
    let linear_tires = Vehicle::new(Params::hmmwv(), TireKind::Ltf);
    let map = ShootingMap::new(linear_tires, config.ocp.dt, config.sqp.rk4_substeps);
    let z0 = reduce(&xi);
    let mut sqp = Sqp::new(&config, map, &z0);
    let mut data = QpData::new(config.steps());
    OcpBounds::new(config.ocp, &scenario, Params::hmmwv().actuator).fill(&xi, &mut data);
    let l = sqp.layout();
    {
        let w = sqp.iterate_mut();
        let mut z = z0;
        for k in 0..l.n {
            let c = Control::new(-4.0, 0.3 * (-1.0f64).powi(k as i32));
            w[l.u(k, 0)] = c[0];
            w[l.u(k, 1)] = c[1];
            z = map.step(&z, &c);
            for i in 0..NZ {
                w[l.z(k + 1, i)] = z[i] + 0.3 * ((k + i) as f64).sin();
            }
        }
        w[l.s()] = 10.0; // keeps the tube rows; 0 is optimal
        w[l.s_psi()] = 1.0;
    }
    sqp.start_multipliers(None);
    let summary = sqp.solve(&z0, &data, None);
    assert_eq!(summary.exit, SqpExit::Converged, "{summary:?}");
    assert!(summary.iterations <= 10, "{summary:?}");
    // The known optimum.
    let w = sqp.iterate();
    let mut z = z0;
    for k in 0..l.n {
        let u = [w[l.u(k, 0)], w[l.u(k, 1)]];
        assert!(u[0].abs() < 1e-5 && u[1].abs() < 1e-8, "u_{k} = {u:?}");
        z = map.step(&z, &Control::zeros());
        for i in 0..NZ {
            assert!((w[l.z(k + 1, i)] - z[i]).abs() < 1e-5, "z_{}[{i}]", k + 1);
        }
    }
    // Zero up to the QP's interior-point accuracy (the slacks' linear weight is 1e3).
    assert!(summary.objective.abs() < 1e-5, "{summary:?}");
    // Quadratic: every residual after one below 1 is at most 5 times its square, down to the
    // accuracy floor of the QP solves (Clarabel at 1e-7 leaves complementarity products of a
    // few 1e-9), and the last contraction is below 1e-2.
    let r = Residuals(sqp.history().iter().map(|h| h.kkt_residual).collect());
    println!("KKT residuals: {r:.2e}");
    let tail: Vec<(f64, f64)> =
        r.0.windows(2)
            .map(|p| (p[0], p[1]))
            .filter(|p| p.0 < 1.0)
            .collect();
    assert!(
        tail.len() >= 2,
        "too few iterations near the optimum: {r:.2e}"
    );
    for &(prev, next) in &tail {
        assert!(
            next <= 5.0 * prev * prev + 1e-8,
            "not quadratic: {prev:.2e} -> {next:.2e} in {r:.2e}"
        );
    }
    let (prev, next) = tail[tail.len() - 1];
    assert!(next < 1e-2 * prev, "{r:.2e}");
}

/// A residual history printed in scientific notation.
struct Residuals(Vec<f64>);

impl std::fmt::LowerExp for Residuals {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, r) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            std::fmt::LowerExp::fmt(r, f)?;
        }
        Ok(())
    }
}

fn default_nl(scenario: &DoubleLaneChange, config: &MpcConfig) -> NonlinearMpc {
    NonlinearMpc::new(config, scenario, &Params::hmmwv())
}

/// A state below the speed bound that cannot accelerate back above it within one step makes
/// the QP infeasible: the solve says so and leaves the plan alone.
#[test]
fn infeasible_problem_is_reported_and_the_plan_kept() {
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(25.0, 20.0);
    let mut mpc = default_nl(&scenario, &config);
    let xi = state(0.0, 0.0, 0.0, 0.0, 0.0, 0.3);
    let mut plan = Plan::constant(1.0, 0.1, Control::new(0.5, 0.01));
    let before = plan;
    let report = mpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    assert_eq!(report.status, SolveStatus::Failed, "{report:?}");
    let summary = mpc.last_summary().expect("solved");
    assert!(
        matches!(
            summary.exit,
            SqpExit::QpFailed(
                clarabel::solver::SolverStatus::PrimalInfeasible
                    | clarabel::solver::SolverStatus::AlmostPrimalInfeasible
            )
        ),
        "{summary:?}"
    );
    assert_eq!(plan, before, "a failed solve must not touch the plan");
}

/// The iteration cap stops the SQP with the cap as the reason and a KKT residual above the
/// tolerance; the budget stops it too, with the plan untouched when nothing usable exists.
#[test]
fn iteration_cap_and_budget_are_reported() {
    let mut config = MpcConfig::default();
    config.sqp.max_iterations = 1;
    let scenario = DoubleLaneChange::new(20.0, 30.0);
    let mut mpc = default_nl(&scenario, &config);
    let xi = scenario.initial_state();
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    let report = mpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    let summary = *mpc.last_summary().expect("solved");
    assert_eq!(summary.exit, SqpExit::IterationCap, "{summary:?}");
    assert_eq!(report.iterations, 1);
    assert!(report.kkt_residual > config.sqp.kkt_tol, "{report:?}");
    assert_ne!(report.status, SolveStatus::Optimal);
    assert_eq!(report.status.has_plan(), summary.usable);

    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let xi = scenario.initial_state();
    let mut mpc = default_nl(&scenario, &config);
    mpc.set_budget(Some(Duration::from_nanos(1)));
    let mut plan = Plan::constant(3.0, 0.1, Control::new(0.1, 0.2));
    let before = plan;
    let report = mpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    let summary = *mpc.last_summary().expect("solved");
    assert_eq!(summary.exit, SqpExit::Budget, "{summary:?}");
    assert!(report.iterations <= 1, "{report:?}");
    if report.status == SolveStatus::OverBudget {
        assert_eq!(plan, before);
    } else {
        assert_eq!(report.status, SolveStatus::Inaccurate, "{report:?}");
    }
    // Unbounded again: solved to convergence from the same state.
    mpc.set_budget(None);
    mpc.reset();
    let report = mpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    assert_eq!(report.status, SolveStatus::Optimal, "{report:?}");
    assert!(report.kkt_residual <= config.sqp.kkt_tol);
}

/// States from a closed-loop NL-MPC run of `scenario`, every `every`-th solve instant.
fn closed_loop_states(scenario: &DoubleLaneChange, every: usize) -> Vec<State> {
    let r = run(&Prepared::Nonlinear, scenario.l_obs1, scenario.u0);
    r.trajectory
        .iter()
        .step_by(every)
        .map(|p| p.state)
        .collect()
}

/// The cost (23) of a control sequence, evaluated independently: the plant's RK4 (two half
/// steps of `rk4_step` per prediction step) on the full state, the slacks set to the smallest
/// values that satisfy the tube and heading rows.
fn independent_cost(config: &MpcConfig, xi: &State, data: &QpData, plan: &Plan) -> f64 {
    let o = &config.ocp;
    let w = &o.weights;
    let v = vehicle();
    let (mut x, mut cost, mut s, mut s_psi) = (*xi, 0.0, 0.0f64, 0.0f64);
    for k in 0..plan.len {
        let [ax, delta] = plan.controls[k];
        let c = Control::new(ax, delta);
        x = rk4_step(&v, &rk4_step(&v, &x, &c, o.dt / 2.0), &c, o.dt / 2.0);
        cost += o.dt * (w.ax * ax * ax + w.delta * delta * delta);
        cost += o.dt * (w.y * x[Y] * x[Y] + w.psi * x[PSI] * x[PSI]);
        s = s.max(x[Y] - data.tube[k][1]).max(data.tube[k][0] - x[Y]);
        s_psi = s_psi.max(x[PSI].abs() - o.psi_max);
    }
    cost + o.horizon * (w.slack * s * s + w.heading_slack * s_psi * s_psi)
        + w.slack_linear * s
        + w.heading_slack_linear * s_psi
}

/// Cross-check on several states of a closed-loop run: the default NL-MPC (exact Hessian,
/// filter, warm start) and an independently configured solve of the same discretised problem
/// (Gauss-Newton Hessian, merit line search, cold start from the zero-control rollout,
/// converged to 1e-6 like the main solve here) reach the same optimum in cost and trajectory; the cost of the returned
/// controls, recomputed with the plant's own integrator, equals the reported objective.
#[test]
fn optimum_matches_an_independent_solve() {
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let mut config = MpcConfig::default();
    config.sqp.kkt_tol = 1e-6;
    let mut other = MpcConfig::default();
    other.sqp.hessian = HessianKind::GaussNewton;
    other.sqp.globalisation = Globalisation::Merit;
    other.sqp.max_iterations = 400;
    other.sqp.kkt_tol = 1e-6;
    let states = closed_loop_states(&scenario, 400);
    assert!(states.len() >= 5);
    let mut main = default_nl(&scenario, &config);
    let mut reference = default_nl(&scenario, &other);
    let mut checked = 0;
    let mut previous: Option<State> = None;
    for xi in &states {
        // Warm: first solve the previous state, then this one (shifted warm start).
        main.reset();
        let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
        if let Some(p) = previous {
            main.solve(0.0, &p.into(), &Control::zeros(), &mut plan);
        }
        previous = Some(*xi);
        let a = main.solve(0.1, &(*xi).into(), &Control::zeros(), &mut plan);
        reference.reset();
        let mut ref_plan = Plan::constant(0.0, 0.1, Control::zeros());
        let b = reference.solve(0.1, &(*xi).into(), &Control::zeros(), &mut ref_plan);
        assert_eq!(a.status, SolveStatus::Optimal, "{a:?}");
        assert_eq!(b.status, SolveStatus::Optimal, "{b:?}");
        let rel = (a.objective - b.objective).abs() / b.objective.abs().max(1e-3);
        assert!(
            rel < 1e-4,
            "x {}: cost {} vs {}",
            xi[X],
            a.objective,
            b.objective
        );
        for k in 0..plan.len {
            for c in 0..2 {
                // a_x costs little (2 dt w_ax = 0.002), so a stationarity residual of 1e-5
                // leaves it least determined.
                let d = (plan.controls[k][c] - ref_plan.controls[k][c]).abs();
                assert!(
                    d < [1e-2, 2e-3][c],
                    "x {}: u_{k}[{c}] {:?} vs {:?}",
                    xi[X],
                    plan.controls[k],
                    ref_plan.controls[k]
                );
            }
        }
        let l = main.sqp().layout();
        let (wa, wb) = (main.sqp().iterate(), reference.sqp().iterate());
        for k in 1..=l.n {
            let za = expand(&ShootState::<NZ>::from_fn(|i, _| wa[l.z(k, i)]), 0.0);
            let zb = expand(&ShootState::<NZ>::from_fn(|i, _| wb[l.z(k, i)]), 0.0);
            // Tolerances per state (U integrates the least determined a_x).
            for (i, tol) in [(Y, 1e-4), (R, 1e-3), (V, 1e-3), (PSI, 1e-4), (U, 2e-2)] {
                assert!(
                    (za[i] - zb[i]).abs() < tol,
                    "x {}: z_{k} {za:?} vs {zb:?}",
                    xi[X]
                );
            }
        }
        let recomputed = independent_cost(&config, xi, main.data(), &plan);
        assert!(
            (recomputed - a.objective).abs() < 1e-6 * (1.0 + a.objective.abs()),
            "x {}: recomputed {recomputed} vs reported {}",
            xi[X],
            a.objective
        );
        checked += 1;
    }
    assert!(checked >= 5);
}

fn run(prepared: &Prepared, l: f64, u0: f64) -> ClosedLoopResult {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(l, u0);
    let mut controller = prepared.build(&config, &scenario, &params);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 1,
    };
    run_closed_loop(vehicle(), controller.as_mut(), &scenario, opts)
}

/// NL-MPC passes an easy, a middle and the hardest corner of the paper grid (which LHS-MPC
/// fails), converging at most solves (on the hardest corner the cold first solve and a few
/// after it stop at the iteration cap or the line search with a usable iterate).
#[test]
fn nl_mpc_regression_on_fixed_grid_points() {
    assert_eq!("nl".parse::<Formulation>(), Ok(Formulation::Nonlinear));
    assert_eq!(Formulation::Nonlinear.label(), "NL-MPC");
    for (l, u0) in [(45.0, 15.0), (30.0, 22.0), (20.0, 30.0)] {
        let r = run(&Prepared::Nonlinear, l, u0);
        assert!(r.verdict.passed(), "L {l} U0 {u0}: {}", r.verdict);
        let optimal = r
            .solves
            .iter()
            .filter(|s| s.status == SolveStatus::Optimal)
            .count();
        assert!(
            optimal * 10 >= r.solves.len() * 8,
            "L {l} U0 {u0}: {optimal} of {} solves converged",
            r.solves.len()
        );
    }
}
