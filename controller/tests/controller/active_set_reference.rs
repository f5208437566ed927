//! The dual active-set backend against Clarabel and against the KKT conditions, on the real
//! prediction models: the states of closed-loop runs (the bench's) and 1000 random states from
//! the frontier grid.
//!
//! Both backends solve the same QP data (the same prediction and bounds); the checks use the
//! tests' own dense statement of the OCP ([`dense_ocp`]), not the controller's condensing:
//! - the active-set solution is feasible to 1e-6 and satisfies stationarity with non-negative
//!   multipliers on the constraints active there (a least-squares fit of the multipliers, so
//!   degenerate active sets are allowed), to 1e-6 relative in the variables' natural scale;
//! - its objective matches Clarabel's to 1e-6 relative (both evaluated by the dense statement).

use crate::dense_ocp::{dense_qp, DenseQp};
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::Formulation;
use kmpc_controller::mpc::{Controller, LinearMpc, SolveStatus};
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::local::LocalLinearModel;
use kmpc_controller::predict::PredictionModel;
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V, X, Y};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The controller's solution as the dense statement's variables `w = [u, s, s_psi]`.
fn solution<M: PredictionModel>(mpc: &LinearMpc<M>, n: usize) -> DVector<f64> {
    let mut w = DVector::zeros(2 * n + 2);
    for k in 0..n {
        let u = mpc.qp().control(k);
        (w[2 * k], w[2 * k + 1]) = (u[0], u[1]);
    }
    [w[2 * n], w[2 * n + 1]] = mpc.qp().slacks();
    w
}

/// Checks the KKT conditions of `qp` at `w`; returns (violation, stationarity, worst multiplier).
///
/// Stationarity is measured in the variables scaled to unit Hessian diagonal (`w = D v`,
/// `D = diag(1/sqrt(H_ii))`), relative to the largest term of the gradient.
fn kkt(qp: &DenseQp, w: &DVector<f64>) -> (f64, f64, f64) {
    let residual = &qp.c * w - &qp.d;
    let violation = residual.max().max(0.0);
    let d = DVector::from_iterator(qp.h.nrows(), qp.h.diagonal().iter().map(|h| 1.0 / h.sqrt()));
    let grad = &qp.h * w + &qp.f;
    // Constraints active at w: within 1e-7 of their bound, scaled by the row's size.
    let active: Vec<usize> = (0..qp.d.len())
        .filter(|&i| residual[i] > -1e-7 * (1.0 + qp.d[i].abs()))
        .collect();
    let scaled_grad = grad.component_mul(&d);
    let scale = scaled_grad
        .amax()
        .max(qp.f.component_mul(&d).amax())
        .max(1.0);
    if active.is_empty() {
        return (violation, scaled_grad.amax() / scale, 0.0);
    }
    // D (grad + C_A' lambda) = 0 in the least-squares sense.
    let ct = DMatrix::from_fn(qp.h.nrows(), active.len(), |j, a| {
        qp.c[(active[a], j)] * d[j]
    });
    // Normal equations with a tiny ridge, so that degenerate (dependent) active sets solve too.
    let normal = ct.transpose() * &ct + DMatrix::identity(active.len(), active.len()) * 1e-14;
    let lambda = normal
        .lu()
        .solve(&(-(ct.transpose() * &scaled_grad)))
        .expect("regularised normal equations");
    let stationarity = (&scaled_grad + &ct * &lambda).amax() / scale;
    let worst_multiplier = lambda.min() / lambda.amax().max(1.0);
    (violation, stationarity, worst_multiplier)
}

/// A random state of a frontier-grid maneuver: somewhere along the course, near the lanes.
fn random_state(rng: &mut ChaCha8Rng) -> (DoubleLaneChange, State) {
    let scenario =
        DoubleLaneChange::new(rng.random_range(10.0..45.0), rng.random_range(15.0..40.0));
    let mut xi = State::zeros();
    xi[X] = rng.random_range(-5.0..120.0);
    xi[Y] = rng.random_range(-0.6..4.0);
    xi[R] = rng.random_range(-0.5..0.5);
    xi[V] = rng.random_range(-1.5..1.5);
    xi[PSI] = rng.random_range(-0.4..0.4);
    xi[U] = rng.random_range(12.0..40.0);
    (scenario, xi)
}

/// Both backends on every state; returns how many states were checked.
fn compare_on<M: PredictionModel, F: Fn() -> M>(
    make: F,
    states: &[(DoubleLaneChange, State, Control)],
) -> usize {
    let params = Params::hmmwv();
    let mut config = MpcConfig::default();
    config.solver.backend = QpBackend::Clarabel;
    // Clarabel tightly, so that the objectives can be compared to 1e-6.
    config.solver.tol_gap = 1e-10;
    config.solver.tol_feas = 1e-10;
    let mut active_config = config;
    active_config.solver.backend = QpBackend::ActiveSet;
    let n = config.steps();
    let (first, _, _) = states[0];
    let mut clarabel = LinearMpc::new(make(), &config, &first, params.actuator);
    let mut active = LinearMpc::new(make(), &active_config, &first, params.actuator);
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    let mut current = first;
    for (i, (scenario, xi, u)) in states.iter().enumerate() {
        if *scenario != current {
            clarabel.start_maneuver(scenario);
            active.start_maneuver(scenario);
            current = *scenario;
        }
        let rc = clarabel.solve(0.0, &(*xi).into(), u, &mut plan);
        let ra = active.solve(0.0, &(*xi).into(), u, &mut plan);
        assert_eq!(ra.status, SolveStatus::Optimal, "state {i}: {ra:?}");
        assert!(rc.status.has_plan(), "state {i}: Clarabel {rc:?}");
        let qp = dense_qp(&config, active.data());
        let wa = solution(&active, n);
        let wc = solution(&clarabel, n);
        let (violation, stationarity, multiplier) = kkt(&qp, &wa);
        assert!(violation < 1e-6, "state {i}: violation {violation}");
        assert!(
            stationarity < 1e-6,
            "state {i}: stationarity {stationarity}"
        );
        assert!(multiplier > -1e-6, "state {i}: multiplier {multiplier}");
        let objective = |w: &DVector<f64>| 0.5 * w.dot(&(&qp.h * w)) + qp.f.dot(w);
        let (ja, jc) = (objective(&wa), objective(&wc));
        let rel = (ja - jc).abs() / jc.abs().max(1.0);
        assert!(
            rel < 1e-6,
            "state {i}: objectives {ja} (active set) vs {jc} (Clarabel)"
        );
    }
    states.len()
}

/// 1000 random frontier states, each with a random control in force.
fn random_states() -> Vec<(DoubleLaneChange, State, Control)> {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let mut states: Vec<_> = (0..1000)
        .map(|_| {
            let (scenario, xi) = random_state(&mut rng);
            let u = Control::new(rng.random_range(-3.0..1.0), rng.random_range(-0.2..0.2));
            (scenario, xi, u)
        })
        .collect();
    // Grouped by scenario point would hide warm starts across maneuvers: keep them mixed, but
    // give consecutive states the same scenario in pairs so that warm starts happen too.
    for pair in states.chunks_exact_mut(2) {
        pair[1].0 = pair[0].0;
    }
    states
}

/// The states of the bench: every solve instant of LHS-KMPC's closed-loop runs at three points.
fn closed_loop_states() -> Vec<(DoubleLaneChange, State, Control)> {
    let params = Params::hmmwv();
    let config = MpcConfig::default();
    let plant = Vehicle::new(params, TireKind::Ntf);
    let prepared = Formulation::Koopman("lhs-cr100".into()).prepare().unwrap();
    let mut states = Vec::new();
    for (l, u0) in [(45.0, 15.0), (30.0, 22.0), (20.0, 30.0)] {
        let scenario = DoubleLaneChange::new(l, u0);
        let mut controller = prepared.build(&config, &scenario, &params);
        let opts = ClosedLoopOptions {
            plant_dt: DEFAULT_PLANT_DT,
            t_update: config.ocp.t_update,
            record_every: (config.ocp.t_update / DEFAULT_PLANT_DT).round() as usize,
        };
        let run = run_closed_loop(plant, controller.as_mut(), &scenario, opts);
        states.extend(
            run.trajectory
                .iter()
                .map(|p| (scenario, p.state, p.control)),
        );
    }
    states
}

fn koopman() -> KoopmanPredictor {
    let config = MpcConfig::default();
    let model = kmpc_koopman::standard_model("lhs-cr100").unwrap();
    KoopmanPredictor::new("LHS-MPC (CR 100%)", model, config.ocp.dt, config.steps())
}

fn local_linear() -> LocalLinearModel {
    let vehicle = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
    LocalLinearModel::new(vehicle, MpcConfig::default().ocp.dt)
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "thousands of QP solves; run with --release"
)]
fn kmpc_active_set_solves_satisfy_kkt_and_match_clarabel() {
    let checked =
        compare_on(koopman, &closed_loop_states()) + compare_on(koopman, &random_states());
    assert!(checked > 1100, "{checked} states");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "thousands of QP solves; run with --release"
)]
fn ll_mpc_active_set_solves_satisfy_kkt_and_match_clarabel() {
    let checked = compare_on(local_linear, &closed_loop_states())
        + compare_on(local_linear, &random_states());
    assert!(checked > 1100, "{checked} states");
}

/// A plan no solve would produce, to see whether a solve replaced it.
fn sentinel_plan() -> Plan {
    Plan::constant(-1.0, 0.1, Control::new(0.123, -0.0456))
}

#[test]
fn at_the_iteration_cap_or_the_budget_the_previous_plan_stays() {
    let params = Params::hmmwv();
    let states = closed_loop_states();
    // A state deep in the maneuver, where the working set has several constraints.
    let (scenario, xi, u) = states
        .iter()
        .copied()
        .find(|(_, xi, _)| xi[X] > 25.0)
        .unwrap();
    let mut config = MpcConfig::default();
    config.solver.backend = QpBackend::ActiveSet;
    config.active_set.warm_start = false;
    config.active_set.max_iter = 1;
    let mut capped = LinearMpc::new(koopman(), &config, &scenario, params.actuator);
    let mut plan = sentinel_plan();
    let report = capped.solve(0.0, &xi.into(), &u, &mut plan);
    assert_eq!(report.status, SolveStatus::Failed, "{report:?}");
    assert!(report.hit_iteration_cap(), "{report:?}");
    assert_eq!(
        plan,
        sentinel_plan(),
        "a capped solve must not replace the plan"
    );

    config.active_set.max_iter = 200;
    let mut budgeted = LinearMpc::new(koopman(), &config, &scenario, params.actuator);
    budgeted.set_budget(Some(std::time::Duration::from_nanos(1)));
    let report = budgeted.solve(0.0, &xi.into(), &u, &mut plan);
    assert_eq!(report.status, SolveStatus::OverBudget, "{report:?}");
    assert_eq!(
        plan,
        sentinel_plan(),
        "an over-budget solve must not replace the plan"
    );
    budgeted.set_budget(None);
    let report = budgeted.solve(0.0, &xi.into(), &u, &mut plan);
    assert_eq!(report.status, SolveStatus::Optimal, "{report:?}");
    assert_ne!(plan, sentinel_plan());
}
