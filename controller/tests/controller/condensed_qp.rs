//! The dense condensed QP ([`kmpc_controller::qp::condensed`]) against the semi-condensed QP on
//! closed-loop states of KMPC and LL-MPC (same objective after the elimination's constant, same
//! control moves), an independent KKT check of its solution, and its structured Hessian against
//! a naive `G'QG + diag` for random Markov parameters, with and without move blocking.
#![allow(clippy::needless_range_loop)] // index loops read as the matrix formulas

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::moves::MoveBlocking;
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::ocp::OcpBounds;
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::local::LocalLinearModel;
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::condensed::{CondensedQp, DenseQp};
use kmpc_controller::qp::dense_clarabel::ClarabelDense;
use kmpc_controller::qp::{LtrRows, QpData, SemiCondensedQp};
use kmpc_koopman::standard_model;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle};
use nalgebra::{DMatrix, Matrix2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(1.0)
}

/// States (with the control in force) along a closed-loop run of `mpc` on `scenario`.
fn states(mpc: &mut dyn Controller, scenario: &DoubleLaneChange) -> Vec<(State, Control)> {
    let plant = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: 0.1,
        record_every: 100,
    };
    let run = run_closed_loop(plant, mpc, scenario, opts);
    run.trajectory
        .iter()
        .map(|p| (p.state, p.control))
        .collect()
}

/// Independent KKT check of `x` with the backend's signed multipliers on the stored problem.
fn kkt_residual(qp: &DenseQp, x: &[f64], backend: &ClarabelDense) -> f64 {
    let (n, lam, mu) = (qp.n, &backend.row_multipliers, &backend.bound_multipliers);
    let mut worst: f64 = 0.0;
    for i in 0..n {
        let mut g = qp.f[i] + mu[i];
        for j in 0..n {
            g += qp.h[i + n * j] * x[j];
        }
        for r in 0..qp.m {
            g += qp.a[n * r + i] * lam[r];
        }
        worst = worst.max(g.abs());
        // Feasibility and complementarity of the simple bounds.
        worst = worst.max(qp.lb[i] - x[i]).max(x[i] - qp.ub[i]);
        let gap = if mu[i] > 0.0 {
            qp.ub[i] - x[i]
        } else {
            x[i] - qp.lb[i]
        };
        worst = worst.max((mu[i] * gap).abs().min(mu[i].abs()));
    }
    for r in 0..qp.m {
        let ax: f64 = (0..n).map(|j| qp.a[n * r + j] * x[j]).sum();
        worst = worst.max(qp.bl[r] - ax).max(ax - qp.bu[r]);
        let gap = if lam[r] > 0.0 {
            qp.bu[r] - ax
        } else {
            ax - qp.bl[r]
        };
        worst = worst.max((lam[r] * gap).abs().min(lam[r].abs()));
    }
    worst
}

/// Solves both QPs on every closed-loop state of `mpc`'s run, the data from `model`.
fn compare<M: PredictionModel>(name: &str, mpc: LinearMpc<M>, mut model: M) {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let mut mpc = mpc;
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let trajectory = states(&mut mpc, &scenario);
    assert!(trajectory.len() > 20);
    let bounds = OcpBounds::new(config.ocp, &scenario, params.actuator);
    let mut settings = SemiCondensedQp::settings(&config);
    (
        settings.tol_gap_abs,
        settings.tol_gap_rel,
        settings.tol_feas,
    ) = (1e-11, 1e-11, 1e-11);
    let mut semi = SemiCondensedQp::with_settings(&config, settings, LtrRows::Without);
    let mut condensed = CondensedQp::new(&config, LtrRows::Without);
    let mut data = QpData::new(config.steps());
    let mut backend = ClarabelDense::default();
    let mut x = vec![0.0; condensed.data().n];
    for (xi, u) in &trajectory {
        model.predict(&(*xi).into(), u, &mut data);
        bounds.fill(xi, &mut data);
        let reference = semi.solve(&data);
        assert!(reference.usable(), "{name}: semi-condensed {reference:?}");
        condensed.write(&data);
        let outcome = condensed.solve(&mut backend, &mut x);
        assert!(outcome.usable(), "{name}: condensed {outcome:?}");
        let objective = outcome.objective + condensed.constant();
        assert!(
            close(objective, reference.objective, 1e-6),
            "{name}: objective {objective} vs {}",
            reference.objective
        );
        for k in 0..config.steps() {
            let (a, b) = (condensed.control(&x, k), semi.control(k));
            for c in 0..2 {
                assert!(
                    close(a[c], b[c], 1e-6),
                    "{name}: u_{k}[{c}] {} vs {}",
                    a[c],
                    b[c]
                );
            }
        }
        let mut scaled = vec![0.0; x.len()];
        for ((s, &xi), &d) in scaled.iter_mut().zip(&x).zip(condensed.scaling()) {
            *s = xi / d;
        }
        let kkt = kkt_residual(condensed.data(), &scaled, &backend);
        assert!(kkt < 1e-6, "{name}: KKT residual {kkt}");
    }
}

#[test]
fn kmpc_condensed_qp_matches_the_semi_condensed_qp() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let make = || {
        let model = standard_model("lhs-cr100").expect("the shipped LHS model loads");
        KoopmanPredictor::new("LHS-MPC", model, config.ocp.dt, config.steps())
    };
    let mpc = LinearMpc::new(make(), &config, &scenario, params.actuator);
    compare("KMPC", mpc, make());
}

#[test]
fn ll_condensed_qp_matches_the_semi_condensed_qp() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let make = || LocalLinearModel::new(Vehicle::new(params, TireKind::Ntf), config.ocp.dt);
    let mpc = LinearMpc::new(make(), &config, &scenario, params.actuator);
    compare("LL-MPC", mpc, make());
}

/// The structured `G'QG + diag` against an explicit `G` (2N x 2M) for random `E_m`.
fn check_hessian(free: usize, block: usize) {
    let mut config = MpcConfig::default();
    config.ocp.free_moves = free;
    config.ocp.move_block = block;
    let n = config.steps();
    let blocking = MoveBlocking::new(&config.ocp, n);
    let moves = blocking.moves();
    let mut rng = ChaCha8Rng::seed_from_u64(7 + block as u64);
    let mut data = QpData::new(n);
    for e in data.markov.iter_mut() {
        *e = Matrix2::from_fn(|_, _| rng.random_range(-1.0..1.0));
    }
    for h in data.free.iter_mut() {
        *h = [rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1)];
    }
    (data.u_lo, data.u_hi, data.speed) = ([-5.0, -0.5], [3.0, 0.5], 20.0);
    let mut qp = CondensedQp::new(&config, LtrRows::Without);
    qp.write(&data);
    let w = &config.ocp.weights;
    let (dt, tp) = (config.ocp.dt, config.ocp.horizon);
    let mut g = DMatrix::zeros(2 * n, 2 * moves);
    for k in 1..=n {
        for j in 0..k {
            let m = blocking.move_of(j);
            for (a, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                g[(2 * (k - 1) + a, 2 * m + c)] += data.markov[k - 1 - j][(a, c)];
            }
        }
    }
    let q = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(2 * n, |i, _| {
        2.0 * dt * if i % 2 == 0 { w.y } else { w.psi }
    }));
    let guu = g.transpose() * &q * &g;
    let nv = 2 * moves + 2;
    let mut naive = DMatrix::zeros(nv, nv);
    naive
        .view_mut((0, 0), (2 * moves, 2 * moves))
        .copy_from(&guu);
    for m in 0..moves {
        let held = blocking.steps_of(m).len() as f64;
        naive[(2 * m, 2 * m)] += 2.0 * dt * w.ax * held;
        naive[(2 * m + 1, 2 * m + 1)] += 2.0 * dt * w.delta * held;
    }
    naive[(nv - 2, nv - 2)] = 2.0 * tp * w.slack;
    naive[(nv - 1, nv - 1)] = 2.0 * tp * w.heading_slack;
    let scale = naive.abs().max();
    let (h, d) = (&qp.data().h, qp.scaling());
    for i in 0..nv {
        for j in 0..nv {
            let structured = h[i + nv * j] / (d[i] * d[j]);
            assert!(
                (structured - naive[(i, j)]).abs() <= 1e-12 * scale,
                "H[{i},{j}] = {structured} vs {} (free {free}, block {block})",
                naive[(i, j)]
            );
        }
    }
    // f_u = G'Qh.
    let h_vec = nalgebra::DVector::from_fn(2 * n, |i, _| data.free[i / 2][i % 2]);
    let f = g.transpose() * &q * h_vec;
    for i in 0..2 * moves {
        let structured = qp.data().f[i] / d[i];
        assert!((structured - f[i]).abs() <= 1e-12 * f.abs().max().max(1.0));
    }
}

#[test]
fn structured_hessian_equals_naive_without_blocking() {
    check_hessian(0, 1);
}

#[test]
fn structured_hessian_equals_naive_with_blocking() {
    check_hessian(3, 4);
    check_hessian(5, 7);
}
