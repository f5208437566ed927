//! The closed-loop harness and KMPC on the shipped LHS model: determinism, constraint handling
//! over many random states, and a regression on fixed grid points.

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions, ClosedLoopResult};
use kmpc_controller::config::MpcConfig;
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, PSI, R, U, V, X, Y};
use proptest::prelude::*;
use std::sync::OnceLock;

fn lhs() -> &'static Prepared {
    static LHS: OnceLock<Prepared> = OnceLock::new();
    LHS.get_or_init(|| {
        Formulation::Koopman("lhs-cr100".into())
            .prepare()
            .expect("shipped model")
    })
}

fn run(prepared: &Prepared, l: f64, u0: f64) -> ClosedLoopResult {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(l, u0);
    let mut controller = prepared.build(&config, &scenario, &params);
    let plant = Vehicle::new(params, TireKind::Ntf);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 1,
    };
    run_closed_loop(plant, controller.as_mut(), &scenario, opts)
}

/// One controller reused for a second maneuver (`Controller::start_maneuver`, as the soak's
/// controller process does) flies it exactly like a controller built for it.
#[test]
fn a_reused_controller_equals_a_fresh_one() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let plant = Vehicle::new(params, TireKind::Ntf);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 1,
    };
    let (first, second) = (
        DoubleLaneChange::new(40.0, 16.0),
        DoubleLaneChange::new(25.0, 26.0),
    );
    for prepared in [lhs(), &Prepared::LocalLinear] {
        let mut reused = prepared.build(&config, &first, &params);
        run_closed_loop(plant, reused.as_mut(), &first, opts);
        reused.start_maneuver(&second);
        let again = run_closed_loop(plant, reused.as_mut(), &second, opts);
        let fresh = run(prepared, 25.0, 26.0);
        assert_eq!(again.verdict, fresh.verdict);
        assert_eq!(again.trajectory.len(), fresh.trajectory.len());
        for (p, q) in again.trajectory.iter().zip(&fresh.trajectory) {
            for i in 0..6 {
                assert_eq!(p.state[i].to_bits(), q.state[i].to_bits(), "t = {}", p.t);
            }
        }
    }
}

#[test]
fn harness_is_deterministic_bit_for_bit() {
    for prepared in [lhs(), &Prepared::LocalLinear] {
        let a = run(prepared, 30.0, 24.0);
        let b = run(prepared, 30.0, 24.0);
        assert_eq!(a.trajectory.len(), b.trajectory.len());
        for (p, q) in a.trajectory.iter().zip(&b.trajectory) {
            assert_eq!(p.t.to_bits(), q.t.to_bits());
            for i in 0..6 {
                assert_eq!(
                    p.state[i].to_bits(),
                    q.state[i].to_bits(),
                    "state {i} at t = {}",
                    p.t
                );
            }
            assert_eq!(p.control, q.control);
        }
        assert_eq!(a.verdict, b.verdict);
    }
}

#[test]
fn lhs_mpc_regression_on_fixed_grid_points() {
    // Easy points pass; the hardest corner of the paper grid and a frontier point fail.
    for (l, u0) in [(45.0, 15.0), (30.0, 22.0), (25.0, 27.0)] {
        let r = run(lhs(), l, u0);
        assert!(r.verdict.passed(), "L {l} U0 {u0}: {}", r.verdict);
        assert!(r.solves.iter().all(|s| s.status.has_plan()));
    }
    for (l, u0) in [(20.0, 30.0), (10.0, 40.0)] {
        let r = run(lhs(), l, u0);
        assert!(
            !r.verdict.passed(),
            "L {l} U0 {u0} was expected to fail but passed"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    /// Over random states near the scenario, a returned plan keeps the control bounds (24)-(25)
    /// at the current speed, and its predicted heading stays within (26) unless the heading slack
    /// says the bound could not be met.
    #[test]
    fn returned_plans_respect_control_and_heading_bounds(
        x in 0.0..80.0f64, y in -0.5..3.5f64, r in -0.4..0.4f64, v in -1.0..1.0f64,
        psi in -0.3..0.3f64, u in 15.0..30.0f64,
    ) {
        let config = MpcConfig::default();
        let params = Params::hmmwv();
        let scenario = DoubleLaneChange::new(25.0, 20.0);
        let Prepared::Koopman { label, planar, .. } = lhs() else { unreachable!() };
        let predictor = kmpc_controller::predict::koopman::KoopmanPredictor::new(label, (*planar.model).clone(), config.ocp.dt, config.steps());
        let mut mpc = kmpc_controller::mpc::LinearMpc::new(predictor, &config, &scenario, params.actuator);
        let mut xi = State::zeros();
        (xi[X], xi[Y], xi[R], xi[V], xi[PSI], xi[U]) = (x, y, r, v, psi, u);
        let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
        let report = kmpc_controller::mpc::Controller::solve(&mut mpc, 0.0, &xi.into(), &Control::zeros(), &mut plan);
        prop_assert!(report.status.has_plan(), "{:?}", report);
        let a = &params.actuator;
        // Exact: the plant rejects a plan a hair outside the bounds.
        let tol = 1e-6;
        for k in 0..plan.len {
            let [ax, delta] = plan.controls[k];
            prop_assert!(delta.abs() <= a.delta_max, "delta {} at step {}", delta, k);
            prop_assert!(ax <= a.ax_max(u) && ax >= a.ax_min(u), "a_x {} at step {}", ax, k);
            let psi_k = mpc.output(k + 1)[1];
            let allowed = config.ocp.psi_max + report.heading_slack + tol;
            prop_assert!(psi_k.abs() <= allowed, "psi {} at step {} (slack {})", psi_k, k + 1, report.heading_slack);
        }
    }
}

/// T_update shorter than the prediction step (0.02 and 0.05 s with dt = 0.1 s): the plan's first
/// move holds for T_update, then a new solve; the maneuver flies with 5x and 2x the solves.
#[test]
fn t_update_below_the_prediction_step_solves_more_often_and_flies() {
    let params = Params::hmmwv();
    let plant = Vehicle::new(params, TireKind::Ntf);
    let scenario = DoubleLaneChange::new(30.0, 22.0);
    let mut solves = Vec::new();
    for t_update in [0.1, 0.05, 0.02] {
        let mut config = MpcConfig::default();
        config.ocp.t_update = t_update;
        config.validate("test").unwrap();
        for prepared in [lhs(), &Prepared::LocalLinear] {
            let mut controller = prepared.build(&config, &scenario, &params);
            let opts = ClosedLoopOptions {
                plant_dt: 1e-3,
                t_update,
                record_every: usize::MAX,
            };
            let result = run_closed_loop(plant, controller.as_mut(), &scenario, opts);
            assert!(
                result.verdict.passed(),
                "T_update {t_update}: {:?}",
                result.verdict
            );
            assert!(result.solves.iter().all(|s| s.status.has_plan()));
            solves.push(result.solves.len() as f64);
        }
    }
    // LHS and LL at 0.1, 0.05, 0.02 s: the finish comes at about the same time, so the number of
    // solves scales with 1 / T_update.
    for (i, ratio) in [(2, 2.0), (4, 5.0)] {
        for m in 0..2 {
            let r = solves[i + m] / solves[m];
            assert!((r - ratio).abs() < 0.1 * ratio, "solves {solves:?}");
        }
    }
}
