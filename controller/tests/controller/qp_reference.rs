//! The semi-condensed QP against an independent dense reference of the same problem.
//!
//! A linear test plant stands in for the prediction model. The test assembles the condensed QP
//! densely from the OCP's definition (cost (23), bounds (24)-(26), tube (27), speed floor), takes
//! the constraints active at Clarabel's solution and solves the equality-constrained KKT system
//! of that active set with a dense LU. The two solutions must agree to 1e-6, every multiplier
//! must be non-negative and every constraint must hold: the KKT conditions of the dense QP.

use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::moves::MoveBlocking;
use kmpc_controller::mpc::{Controller, LinearMpc, SolveStatus};
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::QpData;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::vehicle::{Control, U, X, Y};
use nalgebra::{DMatrix, DVector, Matrix2};

use crate::dense_ocp::dense_qp;

/// A linear plant: heading integrates the steering, lateral position integrates the heading, and
/// acceleration couples weakly into both; the free response is a constant offset `y_free`.
struct LinearPlant {
    dt: f64,
    y_free: f64,
}

impl PredictionModel for LinearPlant {
    fn name(&self) -> &str {
        "linear test plant"
    }

    fn predict(&mut self, measured: &Measurement, _u: &Control, data: &mut QpData) {
        let xi = &measured.state;
        let (dt, speed) = (self.dt, xi[U]);
        for (m, e) in data.markov.iter_mut().enumerate() {
            let steps = m as f64 + 0.5;
            *e = Matrix2::new(
                0.002 * dt,
                0.8 * speed * dt * dt * steps,
                0.001 * dt,
                0.8 * dt,
            );
        }
        for (k, h) in data.free.iter_mut().enumerate() {
            *h = [self.y_free + 0.01 * k as f64 * dt, 0.02];
        }
    }
}

/// Solves the QP with the controller, then checks it against the dense active-set KKT solution.
/// Returns the tube slack.
fn check_against_reference(y_free: f64, x_c: f64, tol: f64) -> f64 {
    check_blocked_against_reference(y_free, x_c, tol, 0, 1)
}

/// As [`check_against_reference`] with `free` single-step moves, then moves of `block` steps, on
/// both QP backends: Clarabel (the semi-condensed QP, to `tol`) and the dual active-set solver
/// (the condensed QP, exact at its active set: to 1e-7). Returns the active-set solution's slack.
fn check_blocked_against_reference(
    y_free: f64,
    x_c: f64,
    tol: f64,
    free: usize,
    block: usize,
) -> f64 {
    let clarabel = check_backend(QpBackend::Clarabel, y_free, x_c, tol, free, block);
    let active_set = check_backend(QpBackend::ActiveSet, y_free, x_c, 1e-7, free, block);
    assert!(
        (clarabel - active_set).abs() < tol,
        "the backends' slacks differ: {clarabel} vs {active_set}"
    );
    active_set
}

/// One backend against the dense KKT reference.
fn check_backend(
    backend: QpBackend,
    y_free: f64,
    x_c: f64,
    tol: f64,
    free: usize,
    block: usize,
) -> f64 {
    // The comparison is about the QP, so Clarabel solves it tightly here (the controller's own
    // tolerances are looser: with them the infeasible case agrees to about 3e-4 only).
    let mut config = MpcConfig::default();
    config.solver.backend = backend;
    config.solver.tol_gap = 1e-10;
    config.solver.tol_feas = 1e-10;
    config.solver.iterative_refinement = true;
    config.ocp.move_block = block;
    config.ocp.free_moves = free;
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(20.0, 20.0);
    let plant = LinearPlant {
        dt: config.ocp.dt,
        y_free,
    };
    let mut mpc = LinearMpc::new(plant, &config, &scenario, params.actuator);
    let mut xi = scenario.initial_state();
    xi[X] = x_c;
    xi[Y] = y_free;
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    let report = mpc.solve(0.0, &xi.into(), &Control::zeros(), &mut plan);
    assert_eq!(report.status, SolveStatus::Optimal, "{report:?}");

    let n = config.steps();
    let blocking = MoveBlocking::with(n, free, block);
    let qp = dense_qp(&config, mpc.data()).blocked(blocking);
    let moves = blocking.moves();
    for k in 0..n {
        let first = blocking.steps_of(blocking.move_of(k)).start;
        assert_eq!(
            mpc.qp().control(k),
            mpc.qp().control(first),
            "step {k} holds its move's control"
        );
    }
    let mut w = DVector::zeros(2 * moves + 2);
    for m in 0..moves {
        let u = mpc.qp().control(blocking.steps_of(m).start);
        w[2 * m] = u[0];
        w[2 * m + 1] = u[1];
    }
    [w[2 * moves], w[2 * moves + 1]] = mpc.qp().slacks();
    let residual = &qp.c * &w - &qp.d;
    let worst = residual.max();
    assert!(worst < 1e-6, "a constraint is violated by {worst}");
    let active: Vec<usize> = (0..qp.d.len()).filter(|&i| residual[i] > -1e-6).collect();
    assert!(!active.is_empty(), "the test case has active constraints");
    let (nw, na) = (w.len(), active.len());
    let mut kkt = DMatrix::zeros(nw + na, nw + na);
    kkt.view_mut((0, 0), (nw, nw)).copy_from(&qp.h);
    let mut rhs = DVector::zeros(nw + na);
    rhs.rows_mut(0, nw).copy_from(&(-&qp.f));
    for (a, &i) in active.iter().enumerate() {
        for j in 0..nw {
            kkt[(nw + a, j)] = qp.c[(i, j)];
            kkt[(j, nw + a)] = qp.c[(i, j)];
        }
        rhs[nw + a] = qp.d[i];
    }
    let sol = kkt
        .lu()
        .solve(&rhs)
        .expect("the active-set KKT system is regular");
    let w_ref = sol.rows(0, nw);
    let diff = (w_ref - &w).amax();
    assert!(
        diff < tol,
        "{backend} and the dense KKT reference differ by {diff}"
    );
    let min_multiplier = sol.rows(nw, na).min();
    assert!(
        min_multiplier > -1e-6,
        "{backend}: a multiplier of the active set is negative: {min_multiplier}"
    );
    w[2 * moves]
}

#[test]
fn feasible_tube_matches_dense_reference_with_zero_slack() {
    // Gate 1 (x 20..30 m) lies inside the horizon; the free response sits below its band.
    let slack = check_against_reference(-0.2, 0.0, 1e-6);
    assert!(
        slack.abs() < 1e-6,
        "the tube is feasible but the slack is {slack}"
    );
}

#[test]
fn infeasible_tube_uses_the_slack_and_still_matches_the_reference() {
    // Inside gate 1 already, 1 m below its band: the first steps cannot reach it.
    // With the slack open, its weight (6e4) and the control weights (2e-3) are 3e7 apart; the
    // interior-point solution is then accurate to a few 1e-6 (measured 6.6e-6) at tolerance 1e-10.
    let slack = check_against_reference(-1.0, 19.0, 2e-5);
    assert!(
        slack > 0.5,
        "the tube cannot be met, so the slack must open (got {slack})"
    );
}

#[test]
fn move_blocking_matches_the_blocked_dense_reference() {
    // Blocks of 4 steps (30 steps: 8 moves, the last one 2 steps long), feasible and infeasible.
    let slack = check_blocked_against_reference(-0.2, 0.0, 1e-6, 0, 4);
    assert!(slack.abs() < 1e-6, "feasible tube, slack {slack}");
    let slack = check_blocked_against_reference(-1.0, 19.0, 2e-5, 0, 4);
    assert!(slack > 0.5, "infeasible tube, slack {slack}");
}

#[test]
fn partial_move_blocking_matches_the_blocked_dense_reference() {
    // 7 free moves, then blocks of 3 steps (30 steps: 7 + 8 moves, the last one 2 steps long).
    let slack = check_blocked_against_reference(-0.2, 0.0, 1e-6, 7, 3);
    assert!(slack.abs() < 1e-6, "feasible tube, slack {slack}");
    let slack = check_blocked_against_reference(-1.0, 19.0, 2e-5, 7, 3);
    assert!(slack > 0.5, "infeasible tube, slack {slack}");
}

#[test]
fn move_blocking_maps_steps_to_moves() {
    let partial = MoveBlocking::with(30, 7, 3);
    assert_eq!(partial.moves(), 15);
    let moves: Vec<usize> = (0..30).map(|j| partial.move_of(j)).collect();
    let mut expected: Vec<usize> = (0..7).collect();
    expected.extend((7..30).map(|j| 7 + (j - 7) / 3));
    assert_eq!(moves, expected);
    assert_eq!(partial.steps_of(14), 28..30, "the last move is shorter");
    for m in 0..partial.moves() {
        for j in partial.steps_of(m) {
            assert_eq!(partial.move_of(j), m, "move {m} holds step {j}");
        }
    }
    assert_eq!(
        MoveBlocking::with(30, 7, 1).moves(),
        30,
        "block 1 leaves every step free"
    );
    assert_eq!(MoveBlocking::with(30, 0, 2).moves(), 15, "uniform blocking");
    assert_eq!(MoveBlocking::with(30, 30, 2).moves(), 30, "all steps free");
}
