//! The roll-aware KMPC (issue #21): its LTR prediction against the discretised model and read-out
//! stepped here on their own, which formulations get their roll models, the bound keeping a
//! wheel down where the unbounded KMPC lifts one, and no allocation in its solves.
#![allow(clippy::needless_range_loop)] // index loops read as the prediction formulas

use kmpc_alloc_count::count_allocations;
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::{QpData, LTR_OUTPUTS};
use kmpc_koopman::{standard_model, ROLL_MODELS};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::{Measurement, PlantKind, PlantModel};
use kmpc_vehicle::scenario::{DoubleLaneChange, FailureKind, Verdict};
use kmpc_vehicle::tire::Axle;
use kmpc_vehicle::vehicle::{Control, State};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The LTR outputs of step k (0-based) from the QP data: `h_L,k + sum_{j<=k} L_{k-j} u_j`.
fn from_qp_data(data: &QpData, controls: &[Control], k: usize) -> [f64; LTR_OUTPUTS] {
    let mut l = data.ltr_free[k];
    for j in 0..=k {
        let e = data.ltr_markov[k - j];
        for a in 0..LTR_OUTPUTS {
            l[a] += e[(a, 0)] * controls[j][0] + e[(a, 1)] * controls[j][1];
        }
    }
    l
}

/// For every shipped roll model at random roll-plant measurements and random controls, the QP
/// data's LTRs equal the model stepped here: z_{k+1} = A_d z_k + Gamma B_lin u_k from the lifted
/// measurement, LTR = C_L z + D_lin u at each step's start (z_k) and end (z_{k+1}), with
/// B_lin and D_lin at z0 (eq. (17) and its read-out).
#[test]
fn the_kmpc_ltr_prediction_equals_the_model_stepped_on_its_own() {
    let config = MpcConfig::default();
    let (dt, n) = (config.ocp.dt, config.steps());
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for m in ROLL_MODELS {
        let model = standard_model(m.name).unwrap();
        let readout = model.ltr.clone().unwrap();
        let mut predictor = KoopmanPredictor::new(m.name, model.clone(), dt, n);
        assert!(predictor.predicts_ltr());
        let (a_d, gamma) = model.discretize(dt);
        let nz = model.nz();
        for _ in 0..5 {
            let state = State::from([
                rng.random_range(-5.0..50.0),
                rng.random_range(-2.0..5.0),
                rng.random_range(-0.4..0.4),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.3..0.3),
                rng.random_range(15.0..30.0),
            ]);
            let roll = [rng.random_range(-0.1..0.1), rng.random_range(-0.5..0.5)];
            let measured = Measurement {
                state,
                roll: Some(roll),
            };
            let controls: Vec<Control> = (0..n)
                .map(|_| Control::new(rng.random_range(-3.0..1.0), rng.random_range(-0.2..0.2)))
                .collect();
            let mut data = QpData::new(n);
            predictor.predict(&measured, &Control::zeros(), &mut data);
            let mut z = DVector::zeros(nz);
            model
                .basis
                .lift_with_roll_into(&state, roll, z.as_mut_slice());
            let (mut b_lin, mut d_lin) = (DMatrix::zeros(nz, 2), DMatrix::zeros(2, 2));
            model.b_lin_into(z.as_slice(), &mut b_lin);
            readout.d_lin_into(z.as_slice(), &mut d_lin);
            let bd = &gamma * &b_lin;
            for k in 0..n {
                let u = DVector::from_column_slice(controls[k].as_slice());
                let start = &readout.c * &z + &d_lin * &u;
                z = &a_d * &z + &bd * &u;
                let end = &readout.c * &z + &d_lin * &u;
                let expected = [start[0], start[1], end[0], end[1]];
                let got = from_qp_data(&data, &controls, k);
                for a in 0..LTR_OUTPUTS {
                    assert!(
                        (got[a] - expected[a]).abs() < 1e-9 * (1.0 + expected[a].abs()),
                        "{}: step {k} output {a}: {} vs {}",
                        m.name,
                        got[a],
                        expected[a]
                    );
                }
            }
        }
    }
}

/// Every formulation is roll-aware on either roll set (each KMPC's roll model matches the set's
/// transfer kind, the scheduled KMPC has the LHS family's) and none is on the planar plant.
#[test]
fn every_formulation_is_roll_aware_on_both_roll_sets() {
    let nominal = PlantKind::Roll.model(&Params::hmmwv()).unwrap();
    let worst = PlantKind::Roll.model(&Params::hmmwv_roll_worst()).unwrap();
    let planar = PlantKind::Planar.model(&Params::hmmwv()).unwrap();
    let names = kmpc_koopman::STANDARD_NAMES.iter().copied().chain([
        "lhs-sched",
        "lhs-sched-max",
        "ll",
        "ll-u",
        "nl",
    ]);
    for name in names {
        let p = name.parse::<Formulation>().unwrap().prepare().unwrap();
        assert!(
            p.is_roll_aware(&nominal) && p.is_roll_aware(&worst),
            "{name}"
        );
        assert!(!p.is_roll_aware(&planar), "{name}");
    }
    // Which controllers have the bound: the roll-aware ones with ltr_max > 0, NL-MPC on either
    // subproblem solver.
    let clarabel = MpcConfig::default();
    let mut active_set = clarabel;
    active_set.sqp.qp_solver = QpBackend::ActiveSet;
    let off = MpcConfig {
        ocp: clarabel.ocp.without_ltr(),
        ..clarabel
    };
    let kmpc = "lhs-cr40"
        .parse::<Formulation>()
        .unwrap()
        .prepare()
        .unwrap();
    let nl = Formulation::Nonlinear.prepare().unwrap();
    assert!(kmpc.bounds_ltr(&worst, &clarabel) && kmpc.bounds_ltr(&nominal, &active_set));
    assert!(!kmpc.bounds_ltr(&worst, &off) && !kmpc.bounds_ltr(&planar, &clarabel));
    assert!(nl.bounds_ltr(&worst, &clarabel) && nl.bounds_ltr(&worst, &active_set));
    assert!(nl.bounds_ltr(&nominal, &clarabel) && !nl.bounds_ltr(&planar, &clarabel));
}

fn fly(
    plant: &PlantModel,
    c: &mut dyn Controller,
    s: &DoubleLaneChange,
    config: &MpcConfig,
) -> kmpc_controller::closed_loop::ClosedLoopResult {
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 100,
    };
    run_closed_loop(*plant, c, s, opts)
}

/// On the worst-case set at (30 m, 21 m/s) `lhs-cr40` lifts a wheel without the bound and keeps
/// every wheel down with it, its largest |LTR| below 0.9.
#[test]
fn the_bound_keeps_the_wheels_down_where_the_unbounded_kmpc_lifts_one() {
    let prepared = "lhs-cr40"
        .parse::<Formulation>()
        .unwrap()
        .prepare()
        .unwrap();
    let kept = lifts_without_the_bound_and_passes_with_it(&prepared, (30.0, 21.0));
    let ltr = kept.roll_peaks.expect("roll plant").ltr;
    assert!(ltr.iter().all(|&l| l < 0.9), "{ltr:?}");
}

/// `prepared`, built for the worst-case roll plant at `(L, U0)`, lifts a wheel without the bound
/// and passes with it; returns the bounded run.
fn lifts_without_the_bound_and_passes_with_it(
    prepared: &Prepared,
    (l, u0): (f64, f64),
) -> kmpc_controller::closed_loop::ClosedLoopResult {
    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let scenario = DoubleLaneChange::new(l, u0);
    let bounded = MpcConfig::default();
    let unbounded = MpcConfig {
        ocp: bounded.ocp.without_ltr(),
        ..bounded
    };
    let run = |config: &MpcConfig| {
        let mut c = prepared
            .build_on(PlantKind::Roll, config, &scenario, &params)
            .unwrap();
        fly(&plant, c.as_mut(), &scenario, config)
    };
    let free = run(&unbounded);
    assert!(
        matches!(&free.verdict, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. })),
        "unbounded: {:?}",
        free.verdict
    );
    let kept = run(&bounded);
    assert!(kept.verdict.passed(), "bounded: {:?}", kept.verdict);
    kept
}

/// The roll-aware KMPC's solves (a fixed model, `lhs-cr70`, and the scheduled one) allocate
/// nothing on the active-set backend and only Clarabel's own (at most two per solve) on
/// Clarabel, on the dynamic set (roll coordinates in the lift).
#[test]
fn roll_aware_kmpc_solves_allocate_nothing_of_ours() {
    let params = Params::hmmwv();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let scenario = DoubleLaneChange::new(25.0, 20.0);
    for (name, backend) in [
        ("lhs-cr70", QpBackend::ActiveSet),
        ("lhs-cr70", QpBackend::Clarabel),
        ("lhs-sched", QpBackend::ActiveSet),
        ("lhs-sched-max", QpBackend::ActiveSet),
    ] {
        let mut config = MpcConfig::default();
        config.solver.backend = backend;
        let prepared = name.parse::<Formulation>().unwrap().prepare().unwrap();
        assert!(prepared.bounds_ltr(&plant, &config), "{name}");
        let mut mpc = prepared
            .build_on(PlantKind::Roll, &config, &scenario, &params)
            .unwrap();
        let states: Vec<(f64, Measurement, Control)> =
            fly(&plant, mpc.as_mut(), &scenario, &config)
                .trajectory
                .iter()
                .map(|p| (p.t, p.measurement(), p.control))
                .collect();
        assert!(states
            .iter()
            .any(|(_, m, _)| m.roll.unwrap()[0].abs() > 0.01));
        let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
        mpc.solve(states[0].0, &states[0].1, &states[0].2, &mut plan);
        let (_, allocs) = count_allocations(|| {
            for (t, m, u) in &states {
                mpc.solve(*t, m, u, &mut plan);
            }
        });
        let limit = match backend {
            QpBackend::ActiveSet => 0,
            QpBackend::Clarabel => 2 * states.len() as u64,
        };
        assert!(
            allocs <= limit,
            "{name} {backend:?}: {allocs} allocations in {} solves",
            states.len()
        );
    }
}

/// The scheduled KMPC built from one prepared formulation first for the planar plant, then for
/// the worst-case roll plant: the roll build predicts with the roll family (not the planar
/// predictor cached first), so at (30 m, 24 m/s) it lifts a wheel without the bound and passes
/// with it (recorded in results/rollover-bound: the rear |LTR| peaks at 0.87).
#[test]
fn the_scheduled_kmpc_keeps_the_wheels_down_where_the_unbounded_one_lifts() {
    let prepared = "lhs-sched"
        .parse::<Formulation>()
        .unwrap()
        .prepare()
        .unwrap();
    let (params, scenario) = (
        Params::hmmwv_roll_worst(),
        DoubleLaneChange::new(30.0, 24.0),
    );
    let _planar = prepared.build(&MpcConfig::default(), &scenario, &params);
    lifts_without_the_bound_and_passes_with_it(&prepared, (30.0, 24.0));
}

/// The scheduled KMPC on the roll plant interpolates the LHS family's roll models, eq. (29) on
/// the LTR read-out too: at a member's CR its LTR prediction is that member's KMPC's, and at the
/// midpoints of the grid intervals the blended maps stay within 0.02 of the exact map of the
/// interpolated model `K(c)`; on both sets, at random roll-plant measurements and controls.
#[test]
fn the_scheduled_kmpc_interpolates_the_roll_models_ltr() {
    use kmpc_controller::config::ScheduleConfig;
    use kmpc_controller::predict::scheduled::ScheduledPredictor;
    use kmpc_koopman::{lhs_name, roll_model_name, KoopmanModel, LHS_CRS};

    let config = MpcConfig::default();
    let (dt, n) = (config.ocp.dt, config.steps());
    let schedule = ScheduleConfig {
        cr_lo: 40.0,
        cr_hi: 100.0,
        blend: true,
        subdivisions: 2,
        ..ScheduleConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let worst_at = |a: &QpData, b: &QpData, controls: &[Control]| {
        (0..n).fold(0.0f64, |m, k| {
            let (x, y) = (from_qp_data(a, controls, k), from_qp_data(b, controls, k));
            (0..LTR_OUTPUTS).fold(m, |m, c| m.max((x[c] - y[c]).abs()))
        })
    };
    for params in [Params::hmmwv(), Params::hmmwv_roll_worst()] {
        let roll = params.roll.unwrap();
        let family: Vec<(f64, KoopmanModel)> = LHS_CRS
            .iter()
            .map(|&cr| {
                let name = roll_model_name(lhs_name(cr).unwrap(), &roll).unwrap();
                (cr, standard_model(name).unwrap())
            })
            .collect();
        let la = params.vehicle.la;
        let mut sched = ScheduledPredictor::new("s", family.clone(), schedule, la, 1.0, dt, n)
            .expect("the roll family shares one basis");
        assert!(sched.predicts_ltr());
        assert_eq!(sched.trained_on(), Some(roll.transfer_name()));
        let kappa = params.vehicle.axle_load_sensitivity();
        assert_eq!(sched.ltr_load_sensitivity(), kappa);
        // A member relative to other axle loads is refused, naming it.
        let mut other = family.clone();
        other[2].1.ltr.as_mut().unwrap().load_sensitivity = [0.0; 2];
        let err = ScheduledPredictor::new("s", other, schedule, la, 1.0, dt, n)
            .err()
            .unwrap();
        assert!(
            err.starts_with(&format!(
                "the CR {} % model's LTR read-out has the axle-load sensitivity",
                family[2].0
            )),
            "{err}"
        );
        let (mut member_error, mut blend_error) = (0.0f64, 0.0f64);
        for _ in 0..4 {
            let state = State::from([
                0.0,
                rng.random_range(-1.0..4.0),
                rng.random_range(-0.4..0.4),
                rng.random_range(-1.0..1.0),
                rng.random_range(-0.3..0.3),
                rng.random_range(15.0..30.0),
            ]);
            let roll_states = [rng.random_range(-0.1..0.1), rng.random_range(-0.5..0.5)];
            let measured = Measurement {
                state,
                roll: Some(roll_states),
            };
            let controls: Vec<Control> = (0..n)
                .map(|_| Control::new(rng.random_range(-3.0..1.0), rng.random_range(-0.2..0.2)))
                .collect();
            let (mut a, mut b) = (QpData::new(n), QpData::new(n));
            for (cr, model) in &family {
                let mut member = KoopmanPredictor::new("m", model.clone(), dt, n);
                assert_eq!(sched.predict_at(*cr, &measured, &mut a), *cr);
                member.predict(&measured, &Control::zeros(), &mut b);
                member_error = member_error.max(worst_at(&a, &b, &controls));
            }
            for pair in sched.grid().to_vec().windows(2) {
                let c = 0.5 * (pair[0] + pair[1]);
                let mut exact = KoopmanPredictor::new("k", sched.model_at(c), dt, n);
                sched.predict_at(c, &measured, &mut a);
                exact.predict(&measured, &Control::zeros(), &mut b);
                blend_error = blend_error.max(worst_at(&a, &b, &controls));
            }
        }
        println!(
            "{}: member LTR error {member_error:.1e}, blend LTR error {blend_error:.2e}",
            roll.transfer_name()
        );
        assert!(member_error < 1e-12, "member LTR error {member_error}");
        assert!(blend_error < 0.02, "blend LTR error {blend_error}");
        assert!(blend_error > 0.0, "the blend is not the exact map");
    }
}

/// The fitted read-out: `model`'s with its multi-step calibration undone.
fn fitted(model: &kmpc_koopman::KoopmanModel) -> kmpc_koopman::KoopmanModel {
    model.with_fitted_readout()
}

/// The bound relative to the axle loads at the commanded acceleration keeps the wheels down
/// where the same bound on the transfer alone lifts one: `lhs-cr40` on the worst-case set with
/// its fitted read-out, the multi-step calibration undone to isolate the load term
/// (`|tau| <= 0.8 (1 + kappa a_x)`), passes at (20 m, 24 m/s) and
/// (30 m, 30 m/s) and misses the first gate at (20 m, 30 m/s) with every wheel down, while the
/// same model with the sensitivity zeroed (`|tau| <= 0.8`: the braking that unloads the rear
/// axle unseen) lifts a rear wheel at all three (at 0.33 s, 2.23 s and with its first plan).
#[test]
fn the_axle_load_term_keeps_the_wheels_down_where_the_bound_on_the_transfer_alone_lifts() {
    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let config = MpcConfig::default();
    let shipped = fitted(&standard_model("lhs-cr40-roll-worst").unwrap());
    let mut unseen = shipped.clone();
    unseen.ltr.as_mut().unwrap().load_sensitivity = [0.0; 2];
    for (l, u0, passes) in [(20.0, 24.0, true), (30.0, 30.0, true), (20.0, 30.0, false)] {
        let scenario = DoubleLaneChange::new(l, u0);
        let run = |model: &kmpc_koopman::KoopmanModel| {
            let predictor =
                KoopmanPredictor::new("lhs-cr40", model.clone(), config.ocp.dt, config.steps());
            let mut mpc = LinearMpc::new(predictor, &config, &scenario, params.actuator);
            fly(&plant, &mut mpc, &scenario, &config).verdict
        };
        let lifts = |v: &Verdict| matches!(v, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. }));
        let lifts_rear = |v: &Verdict| {
            matches!(v, Verdict::Fail(f)
                if matches!(f.kind, FailureKind::WheelLift { axle: Axle::Rear, .. }))
        };
        let (with, without) = (run(&shipped), run(&unseen));
        let misses_gate_1 = matches!(&with, Verdict::Fail(f)
            if matches!(f.kind, FailureKind::Gate { gate: 1, .. }));
        assert!(
            !lifts(&with) && if passes { with.passed() } else { misses_gate_1 },
            "({l}, {u0}) with the load term: {with:?}"
        );
        assert!(lifts_rear(&without), "({l}, {u0}) without: {without:?}");
    }
}

/// The multi-step calibration keeps the wheels down where the fitted read-out lifts one:
/// `lhs-cr70` on the worst-case set, bounded at 0.8, lifts a rear wheel with its fitted
/// read-out (which underpredicts the transfer over the horizon about 2.7-fold) at
/// (20 m, 30 m/s) of the paper grid and at (15 m, 15 m/s) and (35 m, 35 m/s) of the frontier
/// (recorded at `ca24758`: the first at 0.1 s, the others in the second lane change), and keeps
/// every wheel down with the shipped, calibrated one.
#[test]
fn the_calibrated_read_out_keeps_the_wheels_down_where_the_fitted_one_lifts() {
    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let config = MpcConfig::default();
    let calibrated = standard_model("lhs-cr70-roll-worst").unwrap();
    assert!(calibrated.ltr.as_ref().unwrap().calibration[1] > 2.0);
    let raw = fitted(&calibrated);
    for (l, u0) in [(20.0, 30.0), (15.0, 15.0), (35.0, 35.0)] {
        let scenario = DoubleLaneChange::new(l, u0);
        let run = |model: &kmpc_koopman::KoopmanModel| {
            let predictor =
                KoopmanPredictor::new("lhs-cr70", model.clone(), config.ocp.dt, config.steps());
            let mut mpc = LinearMpc::new(predictor, &config, &scenario, params.actuator);
            fly(&plant, &mut mpc, &scenario, &config)
        };
        let lifts = |v: &Verdict| matches!(v, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. }));
        let (with, without) = (run(&calibrated), run(&raw));
        assert!(
            lifts(&without.verdict),
            "({l}, {u0}) fitted: {:?}",
            without.verdict
        );
        assert!(
            !lifts(&with.verdict),
            "({l}, {u0}) calibrated: {:?}",
            with.verdict
        );
        let peak = with.roll_peaks.expect("roll plant").ltr;
        assert!(peak.iter().all(|p| *p < 1.0), "({l}, {u0}): {peak:?}");
    }
}

/// Braking is no way out of the bound: `lhs-cr40` on the worst-case set at (35 m, 40 m/s) of the
/// frontier, whose read-out was fitted with acceleration terms until `04a8324`, braked fully
/// while steering hard at t = 1.7 s on their promise of a lower transfer and lifted a rear wheel
/// at 1.77 s (recorded at `9f21dcd`). With the read-out's transfer independent of the
/// acceleration it keeps every wheel down, its largest |LTR| below 0.95.
#[test]
fn the_kmpc_does_not_brake_into_a_wheel_lift() {
    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(35.0, 40.0);
    let prepared = "lhs-cr40"
        .parse::<Formulation>()
        .unwrap()
        .prepare()
        .unwrap();
    let mut c = prepared
        .build_on(PlantKind::Roll, &config, &scenario, &params)
        .unwrap();
    let run = fly(&plant, c.as_mut(), &scenario, &config);
    assert!(
        !matches!(&run.verdict, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. })),
        "{:?}",
        run.verdict
    );
    let peak = run.roll_peaks.expect("roll plant").ltr;
    assert!(peak.iter().all(|p| *p < 0.95), "{peak:?}");
}
