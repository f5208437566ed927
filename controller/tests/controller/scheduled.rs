//! The scheduled KMPC (`lhs-sched`): at the family's ends it predicts exactly as the fixed
//! models; between the grid points the blended maps stay close to the exact map of the
//! interpolated model; the horizon-max variable reads the slip of the previous plan; every solve
//! reports its scheduling variable and point; a reused controller forgets the last plan.

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::{MpcConfig, ScheduleConfig, ScheduleVariable};
use kmpc_controller::methods::Formulation;
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::scheduled::ScheduledPredictor;
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::QpData;
use kmpc_koopman::{lhs_name, standard_model, KoopmanModel, PHI0};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle, NU, PSI, R, U, V, Y};
use nalgebra::{DMatrix, DVector};
use std::sync::OnceLock;

const DT: f64 = 0.1;
const STEPS: usize = 30;

fn family(schedule: &ScheduleConfig) -> Vec<(f64, KoopmanModel)> {
    static ALL: OnceLock<Vec<(f64, KoopmanModel)>> = OnceLock::new();
    let all = ALL.get_or_init(|| {
        kmpc_koopman::LHS_CRS
            .iter()
            .map(|&cr| (cr, standard_model(lhs_name(cr).unwrap()).unwrap()))
            .collect()
    });
    all.iter()
        .filter(|(cr, _)| schedule.family().contains(cr))
        .cloned()
        .collect()
}

fn predictor(schedule: ScheduleConfig) -> ScheduledPredictor {
    let la = Params::hmmwv().vehicle.la;
    ScheduledPredictor::new("sched", family(&schedule), schedule, la, 1.0, DT, STEPS).unwrap()
}

fn state(v: f64, r: f64, psi: f64, u: f64) -> State {
    let mut xi = State::zeros();
    (xi[Y], xi[V], xi[R], xi[PSI], xi[U]) = (0.4, v, r, psi, u);
    xi
}

/// The outputs `o_k = h_k + sum_j E_{k-1-j} u_j` of a prediction for the controls `u`.
fn outputs(data: &QpData, u: &[[f64; 2]]) -> Vec<[f64; 2]> {
    (0..data.free.len())
        .map(|k| {
            let mut o = data.free[k];
            for (j, uj) in u.iter().enumerate().take(k + 1) {
                let e = data.markov[k - j];
                for (c, oc) in o.iter_mut().enumerate() {
                    *oc += e[(c, 0)] * uj[0] + e[(c, 1)] * uj[1];
                }
            }
            o
        })
        .collect()
}

#[test]
fn at_the_family_ends_it_predicts_exactly_as_the_fixed_models() {
    let mut sched = predictor(ScheduleConfig {
        variable: ScheduleVariable::Current,
        cr_lo: 40.0,
        cr_hi: 100.0,
        alpha_lo: 0.19,
        alpha_hi: 0.37,
        ..ScheduleConfig::default()
    });
    let mut data = QpData::new(STEPS);
    let mut fixed_data = QpData::new(STEPS);
    // Straight ahead: |alpha_f| = 0 < alpha_lo, CR 40 %; full steer: beyond alpha_hi, CR 100 %.
    for (delta, name) in [(0.0, "lhs-cr40"), (-0.5, "lhs-cr100")] {
        let xi = state(0.1, 0.05, 0.02, 22.0);
        sched.predict(&xi.into(), &Control::new(0.0, delta), &mut data);
        let mut fixed = KoopmanPredictor::new(name, standard_model(name).unwrap(), DT, STEPS);
        fixed.predict(&xi.into(), &Control::zeros(), &mut fixed_data);
        assert_eq!(data.markov, fixed_data.markov, "{name}");
        assert_eq!(data.free, fixed_data.free, "{name}");
        let point = sched.schedule_point().unwrap();
        let cr: f64 = name[6..].parse().unwrap();
        assert_eq!(point.cr, cr, "{name}");
        let alpha = ((0.1 + 1.5775 * 0.05) / 22.0f64).atan() - delta;
        assert!((point.alpha_f - alpha.abs()).abs() < 1e-12, "{point:?}");
    }
}

/// The largest deviation of the blended prediction from the exact map of `K(c)` over the
/// midpoints of every grid interval and a few states, for a steering-heavy control sequence:
/// `(|dy| [m], |dpsi| [rad])` over the 3 s horizon.
fn worst_blend_error(sched: &mut ScheduledPredictor) -> (f64, f64) {
    let grid = sched.grid().to_vec();
    let u: Vec<[f64; 2]> = (0..STEPS)
        .map(|k| [-1.0, 0.1 * (k as f64 * 0.4).sin()])
        .collect();
    let states = [state(0.0, 0.0, 0.0, 25.0), state(0.8, 0.3, 0.1, 30.0)];
    let (mut dy, mut dpsi) = (0.0f64, 0.0f64);
    let (mut blended, mut exact) = (QpData::new(STEPS), QpData::new(STEPS));
    for pair in grid.windows(2) {
        let c = 0.5 * (pair[0] + pair[1]);
        let mut reference = KoopmanPredictor::new("exact", sched.model_at(c), DT, STEPS);
        for xi in &states {
            let used = sched.predict_at(c, &Measurement::planar(*xi), &mut blended);
            assert!((used - c).abs() < 1e-9);
            reference.predict(&(*xi).into(), &Control::zeros(), &mut exact);
            for (b, e) in outputs(&blended, &u).iter().zip(outputs(&exact, &u)) {
                dy = dy.max((b[0] - e[0]).abs());
                dpsi = dpsi.max((b[1] - e[1]).abs());
            }
        }
    }
    (dy, dpsi)
}

#[test]
fn between_grid_points_the_blend_stays_close_to_the_exact_map() {
    let full = ScheduleConfig {
        cr_lo: 40.0,
        cr_hi: 100.0,
        blend: true,
        subdivisions: 2,
        ..ScheduleConfig::default()
    };
    let mut sched = predictor(full);
    let (dy, dpsi) = worst_blend_error(&mut sched);
    println!(
        "2 subdivisions ({} maps): worst |dy| {dy:.3e} m, |dpsi| {dpsi:.3e} rad",
        sched.grid().len()
    );
    assert!(dy < 5e-3 && dpsi < 1e-3, "dy {dy} dpsi {dpsi}");
    // A finer grid is closer still.
    let mut fine = predictor(ScheduleConfig {
        subdivisions: 4,
        ..full
    });
    let (fy, fpsi) = worst_blend_error(&mut fine);
    println!(
        "4 subdivisions ({} maps): worst |dy| {fy:.3e} m, |dpsi| {fpsi:.3e} rad",
        fine.grid().len()
    );
    assert!(fy <= dy && fpsi <= dpsi);
}

#[test]
fn without_blending_it_takes_the_nearest_map() {
    let mut sched = predictor(ScheduleConfig {
        cr_lo: 40.0,
        cr_hi: 100.0,
        subdivisions: 2,
        blend: false,
        ..ScheduleConfig::default()
    });
    let mut data = QpData::new(STEPS);
    let m = Measurement::planar(state(0.0, 0.0, 0.0, 20.0));
    assert_eq!(sched.predict_at(46.0, &m, &mut data), 45.0);
    assert_eq!(sched.predict_at(48.0, &m, &mut data), 50.0);
    assert_eq!(sched.predict_at(100.0, &m, &mut data), 100.0);
}

/// The horizon maximum equals the slip along a direct simulation of the model's LBK (17) for the
/// plan: `z_{k+1} = A_d z_k + Gamma B_lin u_k`, `q = V + la r` read off z, `U_k` integrated.
#[test]
fn horizon_max_is_the_largest_slip_along_the_previous_plan() {
    // The law pinned at CR 40 % (alpha_lo far above any slip): one exact map, lhs-cr40.
    let schedule = ScheduleConfig {
        variable: ScheduleVariable::HorizonMax,
        cr_lo: 40.0,
        cr_hi: 100.0,
        alpha_lo: 10.0,
        alpha_hi: 11.0,
        ..ScheduleConfig::default()
    };
    let mut sched = predictor(schedule);
    let la = Params::hmmwv().vehicle.la;
    let xi = state(0.3, 0.1, 0.05, 24.0);
    let mut data = QpData::new(STEPS);
    sched.predict(&xi.into(), &Control::new(0.0, 0.02), &mut data);
    let current = sched.schedule_point().unwrap().alpha_f;
    let mut plan = Plan::constant(0.0, DT, Control::zeros());
    plan.len = STEPS;
    for k in 0..STEPS {
        plan.controls[k] = [-0.5, 0.08 * (k as f64 * 0.3).cos()];
    }
    sched.observe_plan(&plan);
    sched.predict(&xi.into(), &Control::new(0.0, 0.02), &mut data);
    let from_plan = sched.schedule_point().unwrap().alpha_f;

    let model = standard_model("lhs-cr40").unwrap();
    let (a_d, gamma) = model.discretize(DT);
    let nz = model.nz();
    let mut z = vec![0.0; nz];
    model.basis.lift_into(&xi, &mut z);
    let mut b_lin = DMatrix::zeros(nz, NU);
    model.b_lin_into(&z, &mut b_lin);
    let b_d = &gamma * &b_lin;
    let sc = model.basis.scaling;
    let read = |z: &DVector<f64>, k: usize| {
        sc.center(k) + sc.half_width(k) * z[PHI0 + model.basis.linear_term(k)]
    };
    let mut z = DVector::from_vec(z);
    let (mut speed, mut worst) = (xi[U], 0.0f64);
    for k in 0..STEPS {
        let q = read(&z, 1) + la * read(&z, 0);
        worst = worst.max(((q / speed).atan() - plan.controls[k][1]).abs());
        let u = DVector::from_row_slice(&plan.controls[k]);
        z = &a_d * &z + &b_d * &u;
        speed += DT * plan.controls[k][0];
    }
    assert!(
        (from_plan - worst).abs() < 1e-9,
        "horizon max {from_plan} direct {worst}"
    );
    assert!(from_plan >= current - 1e-12);
    sched.start_maneuver();
    sched.predict(&xi.into(), &Control::new(0.0, 0.02), &mut data);
    assert_eq!(sched.schedule_point().unwrap().alpha_f, current);
}

#[test]
fn every_closed_loop_solve_reports_its_schedule_and_a_fixed_model_none() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let plant = Vehicle::new(params, TireKind::Ntf);
    let scenario = DoubleLaneChange::new(40.0, 20.0);
    let opts = ClosedLoopOptions {
        plant_dt: 1e-3,
        t_update: 0.1,
        record_every: 100,
    };
    for name in ["lhs-sched", "lhs-sched-max"] {
        let f: Formulation = name.parse().unwrap();
        let mut c = f.prepare().unwrap().build(&config, &scenario, &params);
        let run = run_closed_loop(plant, c.as_mut(), &scenario, opts);
        assert!(run.verdict.passed(), "{name}: {:?}", run.verdict);
        let points: Vec<_> = run.solves.iter().map(|s| s.schedule.unwrap()).collect();
        // At T_update 0.1 s the law of its own is in force (family 70-80 %).
        let s = config.schedule.law_for(opts.t_update);
        assert_eq!((s.cr_lo, s.cr_hi), (70.0, 80.0));
        assert!(points
            .iter()
            .all(|p| (s.cr_lo..=s.cr_hi).contains(&p.cr) && p.alpha_f >= 0.0));
        // Blending: the CR used is the law's; the nearest map: a grid point within half a step.
        let half_step = 0.5 * (s.grid()[1] - s.grid()[0]) + 1e-9;
        let tolerance = if s.blend { 1e-9 } else { half_step };
        assert!(points
            .iter()
            .all(|p| (p.cr - s.cr_of(p.alpha_f)).abs() <= tolerance));
        let top = points.iter().map(|p| p.alpha_f).fold(0.0, f64::max);
        println!(
            "{name}: {} solves, largest scheduling |alpha_f| {top:.3} rad",
            points.len()
        );
    }
    let f: Formulation = "lhs-cr70".parse().unwrap();
    let mut c = f.prepare().unwrap().build(&config, &scenario, &params);
    let run = run_closed_loop(plant, c.as_mut(), &scenario, opts);
    assert!(run.solves.iter().all(|s| s.schedule.is_none()));
}
