//! The load-transfer bound of the roll-aware LL-MPC (issue #21): its LTR prediction against the
//! roll plant itself (RK4, no shared code with the exponential discretisation), the bound in both
//! QP forms (Clarabel on the semi-condensed QP against the active-set solver on the condensed
//! QP, and the bound checked on the returned controls through the prediction), the closed loop
//! with and without it, its configuration, and no allocation in its solves.
#![allow(clippy::needless_range_loop)] // index loops read as the prediction formulas

use kmpc_alloc_count::count_allocations;
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions, ClosedLoopResult};
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::Formulation;
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::ocp::OcpBounds;
use kmpc_controller::predict::local::{LinearisationPoint, LocalLinearModel};
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::linear::LinearQp;
use kmpc_controller::qp::{LtrRows, QpData, SemiCondensedQp, LTR_OUTPUTS};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::{Measurement, PlantKind, PlantModel};
use kmpc_vehicle::scenario::{DoubleLaneChange, FailureKind, Verdict};
use kmpc_vehicle::vehicle::{Control, State};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::Instant;

const PLANT_DT: f64 = 1e-3;

fn roll_plant(params: &Params) -> PlantModel {
    PlantKind::Roll
        .model(params)
        .expect("the set has a [roll] section")
}

/// The predicted LTR outputs of step `k` (1..N) under `controls` (one per step), from the QP data
/// alone: `l_k = h_L,k + sum_{j<k} L_{k-1-j} u_j`.
fn predicted_ltr(data: &QpData, controls: &[Control], k: usize) -> [f64; LTR_OUTPUTS] {
    let mut l = data.ltr_free[k - 1];
    for j in 0..k {
        let e = data.ltr_markov[k - 1 - j];
        for (c, v) in l.iter_mut().enumerate() {
            *v += e[(c, 0)] * controls[j][0] + e[(c, 1)] * controls[j][1];
        }
    }
    l
}

/// The roll plant's LTRs at the start and the end of each of `steps` prediction steps under
/// `controls` held step by step (RK4 at 1 ms): `[front, rear at start; front, rear at end]`.
fn simulated_ltr(
    plant: &PlantModel,
    (xi, roll): (&State, [f64; 2]),
    controls: &[Control],
    dt: f64,
    steps: usize,
) -> Vec<[f64; LTR_OUTPUTS]> {
    let substeps = (dt / PLANT_DT).round() as usize;
    let (mut x, mut roll) = (*xi, roll);
    let ltr = |x: &State, roll, u: &Control| plant.roll_reading(x, roll, u).expect("roll").0.ltr;
    (0..steps)
        .map(|k| {
            let u = &controls[k];
            let start = ltr(&x, roll, u);
            for _ in 0..substeps {
                (x, roll) = plant.rk4_step(&x, roll, u, PLANT_DT);
            }
            let end = ltr(&x, roll, u);
            [start[0], start[1], end[0], end[1]]
        })
        .collect()
}

/// The set with the Pacejka fit's shifts removed (`phy*`, `pvy*`: no lateral force at zero
/// slip), so that straight driving at constant speed is an equilibrium.
fn symmetric(mut params: Params) -> Params {
    let p = &mut params.pacejka;
    (p.phy1, p.phy2, p.pvy1, p.pvy2) = (0.0, 0.0, 0.0, 0.0);
    params
}

/// At an equilibrium (straight driving on symmetric tires) the linearised discrete model is the
/// exact first-order expansion of the roll plant's map in the controls: the LTR prediction error
/// (start and end of every step, both axles) must fall by a factor of about 4 when the controls
/// halve. A wrong feedthrough, sample time or Markov index leaves a first-order error (factor 2).
#[test]
fn ll_roll_ltr_prediction_is_exact_to_first_order() {
    let config = MpcConfig::default();
    let (dt, steps) = (config.ocp.dt, 10);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for params in [Params::hmmwv(), Params::hmmwv_roll_worst()].map(symmetric) {
        let plant = roll_plant(&params);
        let mut model = LocalLinearModel::new(plant, dt);
        assert!(model.predicts_ltr());
        let xi = DoubleLaneChange::new(30.0, 20.0).initial_state();
        let mut data = QpData::new(config.steps());
        model.predict(
            &Measurement {
                state: xi,
                roll: Some([0.0; 2]),
            },
            &Control::zeros(),
            &mut data,
        );
        for _ in 0..5 {
            let shape: Vec<[f64; 2]> = (0..config.steps())
                .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-0.02..0.02)])
                .collect();
            let error = |scale: f64| {
                let controls: Vec<Control> = shape
                    .iter()
                    .map(|u| Control::new(scale * u[0], scale * u[1]))
                    .collect();
                let truth = simulated_ltr(&plant, (&xi, [0.0; 2]), &controls, dt, steps);
                let (mut err, mut size): (f64, f64) = (0.0, 0.0);
                for k in 1..=steps {
                    let p = predicted_ltr(&data, &controls, k);
                    for c in 0..LTR_OUTPUTS {
                        err = err.max((p[c] - truth[k - 1][c]).abs());
                        size = size.max(truth[k - 1][c].abs());
                    }
                }
                (err, size)
            };
            let ((e1, size), (e2, _)) = (error(1.0), error(0.5));
            assert!(size > 0.02, "the controls transfer load ({size})");
            assert!(e1 < 0.2 * size, "error {e1} against LTRs up to {size}");
            let ratio = e1 / e2;
            println!("error {e1:.2e} -> {e2:.2e} (ratio {ratio:.2}) against LTRs up to {size:.3}");
            assert!(
                (3.5..4.6).contains(&ratio),
                "halving the controls divides the error by {ratio} (want about 4: {e1} -> {e2})"
            );
        }
    }
}

/// Off equilibrium, in the transient of a step steer, `ll-u` linearises at the applied
/// control: the LTR it predicts for the step's start under that control is the plant's exactly
/// (the `- D_L u_a` of the free response), and for the step's end it follows the plant's to a
/// small fraction of how far the LTR moves over the step (the end sample reads the state at the
/// step's end).
#[test]
fn ll_u_roll_ltr_prediction_holds_off_equilibrium() {
    let config = MpcConfig::default();
    let dt = config.ocp.dt;
    for params in [Params::hmmwv(), Params::hmmwv_roll_worst()] {
        let plant = roll_plant(&params);
        let u_a = Control::new(0.5, 0.06);
        let (mut xi, mut roll) = (DoubleLaneChange::new(30.0, 20.0).initial_state(), [0.0; 2]);
        for _ in 0..150 {
            (xi, roll) = plant.rk4_step(&xi, roll, &u_a, PLANT_DT);
        }
        let mut model = LocalLinearModel::with_point(plant, dt, LinearisationPoint::AppliedControl);
        let mut data = QpData::new(config.steps());
        let measured = Measurement {
            state: xi,
            roll: Some(roll),
        };
        model.predict(&measured, &u_a, &mut data);
        let controls = vec![u_a; config.steps()];
        let predicted = predicted_ltr(&data, &controls, 1);
        let truth = simulated_ltr(&plant, (&xi, roll), &controls, dt, 1)[0];
        for c in 0..2 {
            assert!(
                (predicted[c] - truth[c]).abs() < 1e-9,
                "start, axle {c}: {} vs {}",
                predicted[c],
                truth[c]
            );
            let moved = (truth[2 + c] - truth[c]).abs();
            let error = (predicted[2 + c] - truth[2 + c]).abs();
            assert!(moved > 0.01, "the LTR moves over the step ({moved})");
            assert!(
                error < 0.2 * moved,
                "end, axle {c}: error {error}, moved {moved}"
            );
        }
    }
}

/// Measurements along LL-MPC's closed loop on the roll plant of `params` at `scenario`.
fn roll_states(
    params: &Params,
    config: &MpcConfig,
    scenario: &DoubleLaneChange,
) -> Vec<(f64, Measurement, Control)> {
    let plant = roll_plant(params);
    let mut mpc = LinearMpc::new(
        LocalLinearModel::new(plant, config.ocp.dt),
        config,
        scenario,
        params.actuator,
    );
    let run = fly(&plant, &mut mpc, scenario, config);
    run.trajectory
        .iter()
        .map(|p| (p.t, p.measurement(), p.control))
        .collect()
}

fn fly(
    plant: &PlantModel,
    controller: &mut dyn Controller,
    scenario: &DoubleLaneChange,
    config: &MpcConfig,
) -> ClosedLoopResult {
    let opts = ClosedLoopOptions {
        plant_dt: PLANT_DT,
        t_update: config.ocp.t_update,
        record_every: 100,
    };
    run_closed_loop(*plant, controller, scenario, opts)
}

/// On the worst-case set's closed-loop states the bound is active: Clarabel (semi-condensed)
/// and the warm-started active-set solver (condensed) return the same controls, and those
/// controls keep every predicted LTR (computed here from the QP data) within `ltr_max` plus the
/// reported slack, which is zero where the bound can be met. The semi-condensed QP's LTR
/// variables equal the prediction. With and without move blocking, and with the bound on the
/// ratio itself and on outputs relative to the axle loads (`|l| <= ltr_max (1 + kappa a_x)`,
/// the Koopman read-out's form, with the HMMWV's sensitivity).
#[test]
fn both_qp_forms_keep_the_predicted_ltr_within_the_bound() {
    let params = Params::hmmwv_roll_worst();
    let scenario = DoubleLaneChange::new(20.0, 15.0);
    let states = roll_states(&params, &MpcConfig::default(), &scenario);
    assert!(states.len() > 30);
    let mut blocked = MpcConfig::default();
    (blocked.ocp.move_block, blocked.ocp.free_moves) = (3, 4);
    let relative = LtrRows::FromConfig {
        load_sensitivity: params.vehicle.axle_load_sensitivity(),
    };
    for ltr in [LtrRows::RATIO, relative] {
        for config in [MpcConfig::default(), blocked] {
            let at_bound = compare_forms(&config, ltr, &params, &scenario, &states);
            assert!(
                at_bound >= 4,
                "move_block {}, {ltr:?}: the bound was active in {at_bound} states",
                config.ocp.move_block
            );
        }
    }
}

/// Solves both forms on every state (module doc of the test above); returns the number of
/// states where the bound is active in both with zero slack.
fn compare_forms(
    config: &MpcConfig,
    ltr: LtrRows,
    params: &Params,
    scenario: &DoubleLaneChange,
    states: &[(f64, Measurement, Control)],
) -> usize {
    let ltr_max = config.ocp.ltr_max;
    let mut model = LocalLinearModel::new(roll_plant(params), config.ocp.dt);
    let bounds = OcpBounds::new(config.ocp, scenario, params.actuator);
    let mut data = QpData::new(config.steps());
    let mut settings = SemiCondensedQp::settings(config);
    (
        settings.tol_gap_abs,
        settings.tol_gap_rel,
        settings.tol_feas,
    ) = (1e-11, 1e-11, 1e-11);
    let mut clarabel = SemiCondensedQp::with_settings(config, settings, ltr);
    let mut active_set = LinearQp::with_backend(config, QpBackend::ActiveSet, ltr);
    let mut at_bound = 0;
    for (_, measured, u) in states {
        model.predict(measured, u, &mut data);
        bounds.fill(&measured.state, &mut data);
        let reference = clarabel.solve(&data);
        assert!(reference.usable(), "Clarabel: {reference:?}");
        active_set.update(&data);
        let outcome = active_set.solve(Instant::now());
        assert!(outcome.usable(), "active set: {outcome:?}");
        let solutions = [
            (
                "Clarabel",
                plan_of(config, |k| clarabel.control(k)),
                clarabel.ltr_slack(),
            ),
            (
                "active set",
                plan_of(config, |k| active_set.control(k)),
                active_set.ltr_slack(),
            ),
        ];
        let mut active = true;
        for (name, c, slack) in &solutions {
            let kappa = ltr.load_sensitivity();
            // The largest excess of |l_k,c| over ltr_max (1 + kappa a_x,k-1), and its step's
            // axle-load term.
            let (worst, load) = (1..=config.steps())
                .flat_map(|k| {
                    let l = predicted_ltr(&data, c, k);
                    (0..LTR_OUTPUTS).map(move |o| (k, o, l[o]))
                })
                .map(|(k, o, l)| {
                    let load = kappa[o % 2] * c[k - 1][0];
                    (l.abs() - ltr_max * (1.0 + load), load)
                })
                .fold(
                    (f64::NEG_INFINITY, 0.0),
                    |m, e| if e.0 > m.0 { e } else { m },
                );
            assert!(
                worst <= slack + 1e-5,
                "{name}: predicted |LTR| over its bound by {worst}, slack {slack}"
            );
            // Relative to the axle loads, the active row must have a load term that matters
            // (a QP that ignored it would then break the bound checked above).
            let load_matters = kappa == [0.0; 2] || load.abs() > 0.01;
            active &= *slack < 1e-6 && worst > -1e-4 && load_matters;
        }
        at_bound += usize::from(active);
        for k in 1..=config.steps() {
            let want = predicted_ltr(&data, &solutions[0].1, k);
            let l = clarabel.ltr_output(k).unwrap();
            let from_active_set = active_set.ltr_output(&data, k).unwrap();
            let own = predicted_ltr(&data, &solutions[1].1, k);
            for c in 0..LTR_OUTPUTS {
                assert!(
                    (from_active_set[c] - own[c]).abs() < 1e-9,
                    "active set l_{k},{c}"
                );
            }
            for c in 0..LTR_OUTPUTS {
                assert!(
                    (l[c] - want[c]).abs() < 1e-6,
                    "l_{k},{c}: {} vs {}",
                    l[c],
                    want[c]
                );
            }
        }
        for k in 0..config.steps() {
            for i in 0..2 {
                let (a, b) = (solutions[0].1[k][i], solutions[1].1[k][i]);
                assert!(
                    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1.0),
                    "u_{k}[{i}]: Clarabel {a} vs active set {b}"
                );
            }
        }
    }
    at_bound
}

/// The per-step controls of a solution.
fn plan_of(config: &MpcConfig, control: impl Fn(usize) -> [f64; 2]) -> Vec<Control> {
    (0..config.steps())
        .map(|k| Control::from(control(k)))
        .collect()
}

/// LL-MPC without the bound lifts a wheel on the worst case at (20 m, 15 m/s); with the default
/// bound it passes with every |LTR| below 1. On the nominal set the bound lowers the largest
/// |LTR| of a hard frontier run to the bound's neighbourhood.
#[test]
fn the_bound_keeps_the_wheels_down_where_unbounded_ll_mpc_lifts_one() {
    let prepared = Formulation::LocalLinear.prepare().unwrap();
    let bounded = MpcConfig::default();
    let unbounded = MpcConfig {
        ocp: bounded.ocp.without_ltr(),
        ..bounded
    };
    let run = |params: &Params, config: &MpcConfig, l: f64, u0: f64| {
        let scenario = DoubleLaneChange::new(l, u0);
        let mut c = prepared
            .build_on(PlantKind::Roll, config, &scenario, params)
            .unwrap();
        fly(&roll_plant(params), c.as_mut(), &scenario, config)
    };
    let worst = Params::hmmwv_roll_worst();
    let free = run(&worst, &unbounded, 20.0, 15.0);
    assert!(
        matches!(&free.verdict, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. })),
        "unbounded: {:?}",
        free.verdict
    );
    let kept = run(&worst, &bounded, 20.0, 15.0);
    assert!(kept.verdict.passed(), "bounded: {:?}", kept.verdict);
    let peaks = kept.roll_peaks.expect("roll plant");
    assert!(peaks.ltr.iter().all(|&l| l < 1.0), "{peaks:?}");
    let nominal = Params::hmmwv();
    let (free, kept) = (
        run(&nominal, &unbounded, 15.0, 20.0),
        run(&nominal, &bounded, 15.0, 20.0),
    );
    let peak = |r: &ClosedLoopResult| {
        let p = r.roll_peaks.expect("roll plant").ltr;
        p[0].max(p[1])
    };
    assert!(
        peak(&kept) < peak(&free) && peak(&kept) < bounded.ocp.ltr_max + 0.1,
        "largest |LTR| bounded {} vs unbounded {}",
        peak(&kept),
        peak(&free)
    );
}

/// Which controllers get the LTR rows: the roll-aware LL-MPC with `ltr_max > 0`; never the
/// planar LL-MPC, nor with `ltr_max = 0`.
#[test]
fn the_ltr_rows_exist_only_for_a_model_that_predicts_ltr_and_a_bound_in_force() {
    let params = Params::hmmwv();
    let scenario = DoubleLaneChange::new(30.0, 20.0);
    let has_rows = |plant: PlantModel, config: &MpcConfig| {
        let model = LocalLinearModel::new(plant, config.ocp.dt);
        let mpc = LinearMpc::new(model, config, &scenario, params.actuator);
        let (qp, _) = mpc.qp().active_set().expect("the default backend");
        qp.rows().has_ltr()
    };
    let config = MpcConfig::default();
    let off = MpcConfig {
        ocp: config.ocp.without_ltr(),
        ..config
    };
    assert!(has_rows(roll_plant(&params), &config));
    assert!(!has_rows(roll_plant(&params), &off));
    assert!(!has_rows(
        PlantKind::Planar.model(&params).unwrap(),
        &config
    ));
}

/// The roll-aware LL-MPC's solves allocate nothing on the active-set backend and only
/// Clarabel's own (at most two per solve) on Clarabel.
#[test]
fn roll_aware_ll_mpc_solves_allocate_nothing_of_ours() {
    let params = Params::hmmwv_roll_worst();
    let scenario = DoubleLaneChange::new(20.0, 15.0);
    for backend in [QpBackend::ActiveSet, QpBackend::Clarabel] {
        let mut config = MpcConfig::default();
        config.solver.backend = backend;
        let states = roll_states(&params, &config, &scenario);
        let model = LocalLinearModel::new(roll_plant(&params), config.ocp.dt);
        let mut mpc = LinearMpc::new(model, &config, &scenario, params.actuator);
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
            "{backend:?}: {allocs} allocations in {} solves",
            states.len()
        );
    }
}
