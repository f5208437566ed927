//! NL-MPC on the roll plant (issue #21): the quasi-static model's shooting map equals the roll
//! plant's own RK4 and its LTRs' Jacobians match central differences (the dynamic model's map:
//! `nl_roll_dynamic`); on both roll models, in closed loop, the bound keeps the wheels down
//! where the unbounded NL-MPC lifts one, on both subproblem solvers.

use kmpc_controller::config::MpcConfig;
use kmpc_controller::nlmpc::shooting::{
    expand, measured, reduce, shoot_state, ShootState, ShootingMap, NZU_PLANAR, NZU_ROLL,
    NZ_PLANAR, NZ_ROLL,
};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::{DoubleLaneChange, ScenarioConfig};
use kmpc_vehicle::vehicle::{Control, NU};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn the_quasi_static_shooting_map_is_the_roll_plants_rk4_with_exact_ltr_jacobians() {
    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let (dt, substeps) = (0.1, 4);
    let map: ShootingMap = ShootingMap::on_plant(plant, dt, substeps).unwrap();
    assert!(map.predicts_ltr());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..50 {
        let z = ShootState::from([
            rng.random_range(-2.0..2.0),
            rng.random_range(-0.3..0.3),
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.3..0.3),
            rng.random_range(10.0..30.0),
        ]);
        let u = Control::new(rng.random_range(-2.0..2.0), rng.random_range(-0.1..0.1));
        // The roll plant's RK4 over the same substeps.
        let mut xi = expand(&z, 0.0);
        let mut roll = [0.0; 2];
        for _ in 0..substeps {
            (xi, roll) = plant.rk4_step(&xi, roll, &u, dt / f64::from(substeps));
        }
        let step = map.step(&z, &u);
        assert!(
            (step - reduce(&xi)).amax() < 1e-12,
            "{step} vs {}",
            reduce(&xi)
        );
        assert_eq!(roll, [0.0; 2], "the quasi-static model has no roll states");
        let (l, c, d) = map.ltr_with_jacobians(&z, &u).unwrap();
        let reading = plant
            .roll_reading(&expand(&z, 0.0), [0.0; 2], &u)
            .unwrap()
            .0;
        assert!((l[0] - reading.ltr[0]).abs() < 1e-12 && (l[1] - reading.ltr[1]).abs() < 1e-12);
        let ltr = |z: &ShootState, u: &Control| map.ltr_with_jacobians(z, u).unwrap().0;
        let h = 1e-6;
        for i in 0..NZ_PLANAR {
            let mut e = ShootState::zeros();
            e[i] = h;
            let fd = (ltr(&(z + e), &u) - ltr(&(z - e), &u)) / (2.0 * h);
            for a in 0..2 {
                assert!(
                    (fd[a] - c[(a, i)]).abs() < 1e-5 * (1.0 + c[(a, i)].abs()),
                    "dLTR_{a}/dz_{i}"
                );
            }
        }
        for j in 0..NU {
            let mut e = Control::zeros();
            e[j] = h;
            let fd = (ltr(&z, &(u + e)) - ltr(&z, &(u - e))) / (2.0 * h);
            for a in 0..2 {
                assert!(
                    (fd[a] - d[(a, j)]).abs() < 1e-5 * (1.0 + d[(a, j)].abs()),
                    "dLTR_{a}/du_{j}"
                );
            }
        }
    }
    let nominal = PlantKind::Roll.model(&Params::hmmwv()).unwrap();
    let err = ShootingMap::<NZ_PLANAR, 7>::on_plant(nominal, dt, substeps).unwrap_err();
    assert!(err.contains("shoots on 7 states, not 5"), "{err}");
}

/// NL-MPC on the worst case's quasi-static roll model (5 shooting states): at (25 m, 24 m/s) it
/// lifts a wheel without the bound and passes with it; every solve's iterate keeps its LTR
/// outputs equal to the model's (to the usable defect) and within the bound plus the slack; its
/// solves allocate only inside Clarabel (at most one per QP).
#[test]
fn nl_mpc_on_the_quasi_static_roll_model_keeps_the_wheels_down() {
    keeps_the_wheels_down::<NZ_PLANAR, NZU_PLANAR>(Params::hmmwv_roll_worst(), &WORST_LIFT);
}

/// The same on the nominal set's dynamic roll model (7 shooting states, the roll angle and rate
/// among them). Its wheels lift rarely, so the test tightens both thresholds: at (25 m, 27 m/s)
/// the unbounded NL-MPC reaches |LTR| = 0.7 (counted as a lift here) and the bound 0.6 keeps it
/// below (recorded on the paper grid: 30/36 passes and 6 such lifts unbounded, 36/36 and none
/// with the bound, largest |LTR| 0.61).
#[test]
fn nl_mpc_on_the_dynamic_roll_model_keeps_the_wheels_down() {
    keeps_the_wheels_down::<NZ_ROLL, NZU_ROLL>(Params::hmmwv(), &NOMINAL_LIFT);
}

/// A point where NL-MPC without the bound lifts a wheel and with it does not.
struct LiftCase {
    /// `(L_obs1, U0)`.
    point: (f64, f64),
    /// The bound `ocp.ltr_max`.
    ltr_max: f64,
    /// The lift threshold of the success rule.
    wheel_lift_ltr: f64,
}

/// The worst case at (25 m, 24 m/s) with the default bound and rule.
const WORST_LIFT: LiftCase = LiftCase {
    point: (25.0, 24.0),
    ltr_max: 0.8,
    wheel_lift_ltr: 1.0,
};

/// The nominal set at (25 m, 27 m/s), bound 0.6, lift at 0.7.
const NOMINAL_LIFT: LiftCase = LiftCase {
    point: (25.0, 27.0),
    ltr_max: 0.6,
    wheel_lift_ltr: 0.7,
};

/// The scenario of `case` and the configuration with its bound.
fn lift_case(case: &LiftCase) -> (DoubleLaneChange, MpcConfig) {
    let rule = ScenarioConfig {
        wheel_lift_ltr: case.wheel_lift_ltr,
        ..ScenarioConfig::default()
    };
    let (l, u0) = case.point;
    let mut config = MpcConfig::default();
    config.ocp.ltr_max = case.ltr_max;
    (DoubleLaneChange::with_config(l, u0, rule), config)
}

/// NL-MPC with `NZ` shooting states on the roll plant of `params` in `case`: a wheel lift
/// without the bound, a pass with it, the bounded iterates' LTR outputs equal to the model's
/// and within the bound plus slack, at most one allocation per QP (inside Clarabel).
fn keeps_the_wheels_down<const NZ: usize, const NZU: usize>(params: Params, case: &LiftCase) {
    use kmpc_alloc_count::count_allocations;
    use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
    use kmpc_controller::mpc::Controller;
    use kmpc_controller::nlmpc::NonlinearMpc;
    use kmpc_vehicle::plan::Plan;
    use kmpc_vehicle::scenario::{FailureKind, Verdict};

    let plant = PlantKind::Roll.model(&params).unwrap();
    let (scenario, bounded) = lift_case(case);
    let unbounded = MpcConfig {
        ocp: bounded.ocp.without_ltr(),
        ..bounded
    };
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: bounded.ocp.t_update,
        record_every: 100,
    };
    let fly = |config: &MpcConfig| {
        let mut nl = NonlinearMpc::<NZ, NZU>::on_plant(config, &scenario, plant).unwrap();
        run_closed_loop(plant, &mut nl, &scenario, opts)
    };
    let free = fly(&unbounded);
    assert!(
        matches!(&free.verdict, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. })),
        "unbounded: {:?}",
        free.verdict
    );
    let kept = fly(&bounded);
    assert!(kept.verdict.passed(), "bounded: {:?}", kept.verdict);

    // The iterate of every solve along the bounded run.
    let mut nl = NonlinearMpc::<NZ, NZU>::on_plant(&bounded, &scenario, plant).unwrap();
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    let ltr_max = bounded.ocp.ltr_max;
    let map = *nl.sqp().map();
    let first = &kept.trajectory[0];
    nl.solve(first.t, &first.measurement(), &first.control, &mut plan); // warm-up
    nl.start_maneuver(&scenario);
    let mut qps = 0;
    let mut allocations = 0;
    for p in &kept.trajectory {
        let m = p.measurement();
        let (report, allocs) = count_allocations(|| nl.solve(p.t, &m, &p.control, &mut plan));
        allocations += allocs;
        qps += report.iterations as u64;
        if !report.status.has_plan() {
            continue;
        }
        let (l, w) = (nl.sqp().layout(), nl.sqp().iterate());
        assert!(l.ltr, "the subproblem has the LTR rows");
        for k in 1..=l.n {
            let u = Control::new(w[l.u(k - 1, 0)], w[l.u(k - 1, 1)]);
            for (sample, j) in [k - 1, k].into_iter().enumerate() {
                let z = l.state(w, &measured::<NZ>(&m), j);
                let model = map.ltr_with_jacobians(&z, &u).unwrap().0;
                for axle in 0..2 {
                    let v = w[l.l(k, 2 * sample + axle)];
                    assert!(
                        (v - model[axle]).abs() <= bounded.sqp.usable_defect,
                        "t {}",
                        p.t
                    );
                    assert!(
                        v.abs() <= ltr_max + w[l.s_ltr()] + 1e-6,
                        "t {}: |LTR| {v}",
                        p.t
                    );
                }
            }
        }
    }
    assert!(allocations <= qps, "{allocations} allocations in {qps} QPs");
}

/// NL-MPC's condensed active-set subproblem with the LTR rows (issue #21): on the states of a
/// bounded worst-case run, each subproblem solved by the active-set solver and by Clarabel on
/// the multiple-shooting QP has the same objective, and the active-set step with its recovered
/// multipliers is a KKT point of the full sparse QP (checked by code that does not condense);
/// the bound is active in some of them. Then whole closed loops: with active-set subproblems
/// NL-MPC lifts a wheel without the bound and keeps every wheel down with it, and it allocates
/// nothing in a solve.
#[test]
fn the_active_set_subproblem_has_the_ltr_rows() {
    active_set_subproblem_with_ltr_rows::<NZ_PLANAR, NZU_PLANAR>(
        Params::hmmwv_roll_worst(),
        &WORST_LIFT,
    );
}

/// The same on the nominal set's dynamic roll model (7 shooting states) in [`NOMINAL_LIFT`].
#[test]
fn the_active_set_subproblem_has_the_ltr_rows_on_the_dynamic_model() {
    active_set_subproblem_with_ltr_rows::<NZ_ROLL, NZU_ROLL>(Params::hmmwv(), &NOMINAL_LIFT);
}

/// [`the_active_set_subproblem_has_the_ltr_rows`] with `NZ` shooting states on the roll plant
/// of `params` in `case`.
fn active_set_subproblem_with_ltr_rows<const NZ: usize, const NZU: usize>(
    params: Params,
    case: &LiftCase,
) {
    use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
    use kmpc_controller::config::QpBackend;
    use kmpc_controller::mpc::Controller;
    use kmpc_controller::nlmpc::sqp::Sqp;
    use kmpc_controller::nlmpc::NonlinearMpc;
    use kmpc_controller::qp::rows::Block;
    use kmpc_vehicle::plan::Plan;

    let inf = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let plant = PlantKind::Roll.model(&params).unwrap();
    let (scenario, mut tight) = lift_case(case);
    let mut active = tight;
    tight.sqp.qp_solver = QpBackend::Clarabel;
    tight.sqp.qp_tol = 1e-11;
    active.sqp.qp_solver = QpBackend::ActiveSet;
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: tight.ocp.t_update,
        record_every: 100,
    };
    let fly = |config: &MpcConfig| {
        let mut nl = NonlinearMpc::<NZ, NZU>::on_plant(config, &scenario, plant).unwrap();
        run_closed_loop(plant, &mut nl, &scenario, opts)
    };
    let run = fly(&tight);
    let z_ref = shoot_state::<NZ>(&scenario.initial_state(), [0.0; 2]);
    let map = || -> ShootingMap<NZ, NZU> {
        ShootingMap::on_plant(plant, tight.ocp.dt, tight.sqp.rk4_substeps).unwrap()
    };
    let mut pair = [
        Sqp::<NZ, NZU>::new(&tight, map(), &z_ref),
        Sqp::<NZ, NZU>::new(&active, map(), &z_ref),
    ];
    assert!(pair.iter().all(|s| s.layout().ltr));
    let mut mpc = NonlinearMpc::<NZ, NZU>::on_plant(&tight, &scenario, plant).unwrap();
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    let (mut checked, mut at_bound, mut priced) = (0, 0, 0);
    for p in run.trajectory.iter().step_by(3) {
        let m = p.measurement();
        mpc.solve(p.t, &m, &p.control, &mut plan);
        let (w, y) = (
            mpc.sqp().iterate().to_vec(),
            mpc.sqp().multipliers().to_vec(),
        );
        let mut objectives = [0.0; 2];
        for (sqp, objective) in pair.iter_mut().zip(&mut objectives) {
            sqp.iterate_mut().copy_from_slice(&w);
            sqp.multipliers_mut().copy_from_slice(&y);
            let o = sqp.solve_subproblem(&measured::<NZ>(&m), mpc.data());
            assert!(o.usable(), "t {}: {o:?}", p.t);
            *objective = o.objective;
        }
        let [oc, oa] = objectives;
        assert!(
            (oc - oa).abs() <= 1e-6 * (1.0 + oc.abs()),
            "t {}: objective {oc} vs {oa}",
            p.t
        );
        let act = &pair[1];
        let kkt = act
            .subproblem()
            .qp_kkt(act.subproblem_primal(), act.subproblem_dual());
        let scale = 1.0 + inf(act.subproblem_dual());
        for (what, r) in [
            ("stationarity", kkt.stationarity),
            ("equality", kkt.equality),
            ("inequality", kkt.inequality),
            ("dual", kkt.dual),
            ("complementarity", kkt.complementarity),
        ] {
            assert!(r <= 1e-7 * scale, "t {}: {what} residual {r}: {kkt:?}", p.t);
        }
        let l = act.layout();
        let step = act.subproblem_primal();
        let largest = (1..=l.n)
            .flat_map(|k| (0..4).map(move |c| (k, c)))
            .fold(0.0f64, |m, (k, c)| m.max(step[l.l(k, c)].abs()));
        at_bound += usize::from(largest > tight.ocp.ltr_max - 1e-6);
        // The definitions' multipliers (recovered from stationarity in l) are not all zero:
        // the KKT check above then covers their -C' y_def in the shooting multipliers.
        let definitions = act.subproblem().rows().rows(Block::LtrDefinition);
        let y_def = inf(&act.subproblem_dual()[definitions]);
        priced += usize::from(y_def > 1e-6);
        checked += 1;
    }
    assert!(
        checked >= 10 && at_bound >= 2 && priced >= 2,
        "{checked} subproblems, {at_bound} at the bound, {priced} with LTR multipliers"
    );

    flies_on_active_set_subproblems::<NZ, NZU>(plant, &scenario, &active);
}

/// With active-set subproblems and `active`'s bound, NL-MPC lifts a wheel in `scenario` without
/// the bound and passes with it, and its solves allocate nothing.
fn flies_on_active_set_subproblems<const NZ: usize, const NZU: usize>(
    plant: kmpc_vehicle::plant::PlantModel,
    scenario: &DoubleLaneChange,
    active: &MpcConfig,
) {
    use kmpc_alloc_count::count_allocations;
    use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
    use kmpc_controller::mpc::Controller;
    use kmpc_controller::nlmpc::NonlinearMpc;
    use kmpc_vehicle::plan::Plan;
    use kmpc_vehicle::scenario::{FailureKind, Verdict};

    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: active.ocp.t_update,
        record_every: 100,
    };
    let fly = |config: &MpcConfig| {
        let mut nl = NonlinearMpc::<NZ, NZU>::on_plant(config, scenario, plant).unwrap();
        run_closed_loop(plant, &mut nl, scenario, opts)
    };
    let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
    let unbounded = MpcConfig {
        ocp: active.ocp.without_ltr(),
        ..*active
    };
    let free = fly(&unbounded);
    assert!(
        matches!(&free.verdict, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. })),
        "unbounded: {:?}",
        free.verdict
    );
    let kept = fly(active);
    assert!(kept.verdict.passed(), "bounded: {:?}", kept.verdict);
    let mut nl = NonlinearMpc::<NZ, NZU>::on_plant(active, scenario, plant).unwrap();
    let first = &kept.trajectory[0];
    nl.solve(first.t, &first.measurement(), &first.control, &mut plan);
    nl.start_maneuver(scenario);
    let mut allocations = 0;
    for p in &kept.trajectory {
        let m = p.measurement();
        allocations += count_allocations(|| nl.solve(p.t, &m, &p.control, &mut plan)).1;
    }
    assert_eq!(allocations, 0, "allocations in the active-set solves");
}

/// The worst case's hardest corner of the paper grid, L = 20 m at 24, 27 and 30 m/s (issue #21),
/// where NL-MPC's SQP often stops at its iteration cap. With the default LTR-slack weights (100
/// times the tube's) NL-MPC keeps every wheel down at all three (at 27 and 30 m/s it misses a
/// gate instead), and every plan it sends, rolled out on the nonlinear model from the measured
/// state, keeps each sampled |LTR| within the bound plus 0.01. Some of those plans come from
/// solves stopped at the cap that planned an earlier iterate than their last (their reported KKT
/// residual is not the last iterate's): the last broke the bound the start kept. With the
/// tube's own weights on the LTR slack (the default before 2026-12-24) the run at 24 m/s lifts
/// a wheel.
#[test]
fn nl_mpc_leaves_the_tube_rather_than_the_ground_in_the_hardest_corner() {
    use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
    use kmpc_controller::mpc::Controller;
    use kmpc_controller::nlmpc::sqp::SqpExit;
    use kmpc_controller::nlmpc::NonlinearMpc;
    use kmpc_vehicle::plan::Plan;
    use kmpc_vehicle::scenario::{FailureKind, Verdict};

    let params = Params::hmmwv_roll_worst();
    let plant = PlantKind::Roll.model(&params).unwrap();
    let config = MpcConfig::default();
    let ltr_max = config.ocp.ltr_max;
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: config.ocp.t_update,
        record_every: 100,
    };
    let lifted = |verdict: &Verdict| matches!(verdict, Verdict::Fail(f) if matches!(f.kind, FailureKind::WheelLift { .. }));
    let (mut capped_plans, mut restored) = (0, 0);
    for u0 in [24.0, 27.0, 30.0] {
        let scenario = DoubleLaneChange::new(20.0, u0);
        let mut nl: NonlinearMpc = NonlinearMpc::on_plant(&config, &scenario, plant).unwrap();
        let run = run_closed_loop(plant, &mut nl, &scenario, opts);
        assert!(!lifted(&run.verdict), "{u0} m/s: {:?}", run.verdict);

        // Every plan along the run, re-solved from its recorded states, on the model itself.
        let mut nl: NonlinearMpc = NonlinearMpc::on_plant(&config, &scenario, plant).unwrap();
        let map = *nl.sqp().map();
        let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
        for p in &run.trajectory {
            let m = p.measurement();
            if !nl.solve(p.t, &m, &p.control, &mut plan).status.has_plan() {
                continue;
            }
            let summary = nl.last_summary().unwrap();
            let exit = summary.exit;
            if exit == SqpExit::IterationCap {
                capped_plans += 1;
                let last = nl.sqp().history().last().unwrap().kkt_residual;
                restored += usize::from(summary.kkt_residual != last);
            }
            let mut z = measured::<NZ_PLANAR>(&m);
            for (k, c) in plan.controls[..plan.len].iter().enumerate() {
                let u = Control::new(c[0], c[1]);
                let next = map.step(&z, &u);
                for at in [z, next] {
                    let ltr = map.ltr_with_jacobians(&at, &u).unwrap().0;
                    assert!(
                        ltr.amax() <= ltr_max + 0.01,
                        "{u0} m/s, t {}: step {k} |LTR| {} ({exit:?})",
                        p.t,
                        ltr.amax()
                    );
                }
                z = next;
            }
        }
    }
    assert!(
        capped_plans > 0 && restored > 0,
        "{capped_plans} plans at the cap, {restored} of an earlier iterate"
    );

    let mut tube_weights = config;
    tube_weights.ocp.weights.ltr_slack = tube_weights.ocp.weights.slack;
    tube_weights.ocp.weights.ltr_slack_linear = tube_weights.ocp.weights.slack_linear;
    let scenario = DoubleLaneChange::new(20.0, 24.0);
    let mut nl: NonlinearMpc = NonlinearMpc::on_plant(&tube_weights, &scenario, plant).unwrap();
    let run = run_closed_loop(plant, &mut nl, &scenario, opts);
    assert!(lifted(&run.verdict), "tube weights: {:?}", run.verdict);
}
