//! The scheduled KMPC's grid of exact maps: how far the blended (and the nearest) map's
//! prediction lies from the exact map of the interpolated model `K(c)` (eq. (29)), per grid
//! resolution, on real closed-loop states and plans (docs/scheduled-kmpc.md).
//!
//! For each `subdivisions` value: the maps at the grid, and at the midpoint of every grid
//! interval (where linear blending errs most) the exact map of `K(c)`; over the states of
//! `lhs-sched` closed-loop runs, each with the plan solved from it, the outputs
//! `o = G u + h` over the 3 s horizon of the blend and of the exact map. For scale, the same
//! outputs of the two neighbouring family models (10 % CR apart).
//!
//! `cargo run --release -p kmpc-controller --example sched_grid`

use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::{MpcConfig, ScheduleConfig};
use kmpc_controller::methods::Formulation;
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::scheduled::ScheduledPredictor;
use kmpc_controller::predict::PredictionModel;
use kmpc_controller::qp::QpData;
use kmpc_koopman::{lhs_name, standard_model};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, State, Vehicle};

/// A closed-loop state with the plan solved from it.
type Case = (State, Vec<[f64; 2]>);

/// Every solve state of `lhs-sched` runs at a few grid points, with its plan.
fn cases(config: &MpcConfig, params: &Params) -> Vec<Case> {
    let prepared = Formulation::Scheduled(None)
        .prepare()
        .expect("shipped models");
    let plant = Vehicle::new(*params, TireKind::Ntf);
    let mut out = Vec::new();
    for (l, u0) in [(30.0, 22.0), (20.0, 30.0), (15.0, 35.0), (45.0, 15.0)] {
        let scenario = DoubleLaneChange::new(l, u0);
        let mut c = prepared.build(config, &scenario, params);
        let opts = ClosedLoopOptions {
            plant_dt: 1e-3,
            t_update: config.ocp.t_update,
            record_every: 100,
        };
        let run = run_closed_loop(plant, c.as_mut(), &scenario, opts);
        let mut solver = prepared.build(config, &scenario, params);
        let mut plan = Plan::constant(0.0, config.ocp.dt, Control::zeros());
        for p in run.trajectory.iter().step_by(3) {
            if solver
                .solve(p.t, &p.state.into(), &p.control, &mut plan)
                .status
                .has_plan()
            {
                out.push((p.state, plan.controls[..plan.len].to_vec()));
            }
        }
    }
    out
}

/// The outputs `o_k = h_k + sum_j E_{k-1-j} u_j`.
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

/// The largest `|dy|`, `|dpsi|` between two predictions over all cases.
fn worst(
    a: &mut dyn FnMut(&State, &mut QpData),
    b: &mut dyn FnMut(&State, &mut QpData),
    cases: &[Case],
    steps: usize,
) -> (f64, f64) {
    let (mut da, mut db) = (QpData::new(steps), QpData::new(steps));
    let (mut dy, mut dpsi) = (0.0f64, 0.0f64);
    for (xi, u) in cases {
        a(xi, &mut da);
        b(xi, &mut db);
        for (p, q) in outputs(&da, u).iter().zip(outputs(&db, u)) {
            dy = dy.max((p[0] - q[0]).abs());
            dpsi = dpsi.max((p[1] - q[1]).abs());
        }
    }
    (dy, dpsi)
}

fn main() {
    let config = MpcConfig::default();
    let params = Params::hmmwv();
    let (dt, steps) = (config.ocp.dt, config.steps());
    let cases = cases(&config, &params);
    println!("{} closed-loop states with their plans", cases.len());
    let la = params.vehicle.la;
    // Scale: two neighbouring family models.
    let fixed = |cr: f64| {
        KoopmanPredictor::new(
            "f",
            standard_model(lhs_name(cr).unwrap()).unwrap(),
            dt,
            steps,
        )
    };
    for (lo, hi) in [(40.0, 50.0), (90.0, 100.0)] {
        let (mut a, mut b) = (fixed(lo), fixed(hi));
        let (dy, dpsi) = worst(
            &mut |x, d| a.predict(&(*x).into(), &Control::zeros(), d),
            &mut |x, d| b.predict(&(*x).into(), &Control::zeros(), d),
            &cases,
            steps,
        );
        println!("scale: lhs-cr{lo} vs lhs-cr{hi}: worst |dy| {dy:.3e} m, |dpsi| {dpsi:.3e} rad");
    }
    println!("subdivisions  maps  blend |dy| [m]  blend |dpsi| [rad]  nearest |dy| [m]  nearest |dpsi| [rad]");
    for subdivisions in [1, 2, 4, 8] {
        let mut row = Vec::new();
        let mut maps = 0;
        for blend in [true, false] {
            let schedule = ScheduleConfig {
                subdivisions,
                blend,
                ..config.schedule
            };
            let family = schedule
                .family()
                .into_iter()
                .map(|cr| (cr, standard_model(lhs_name(cr).unwrap()).unwrap()))
                .collect();
            let mut sched =
                ScheduledPredictor::new("s", family, schedule, la, config.ocp.u_min, dt, steps)
                    .expect("family");
            maps = sched.grid().len();
            let grid = sched.grid().to_vec();
            let (mut dy, mut dpsi) = (0.0f64, 0.0f64);
            for pair in grid.windows(2) {
                // Just below the midpoint: the nearest map is then the lower one.
                let c = 0.5 * (pair[0] + pair[1]) - 1e-9;
                let mut exact = KoopmanPredictor::new("e", sched.model_at(c), dt, steps);
                let (y, p) = worst(
                    &mut |x, d| {
                        sched.predict_at(c, &Measurement::planar(*x), d);
                    },
                    &mut |x, d| exact.predict(&(*x).into(), &Control::zeros(), d),
                    &cases,
                    steps,
                );
                (dy, dpsi) = (dy.max(y), dpsi.max(p));
            }
            row.push((dy, dpsi));
        }
        println!(
            "{subdivisions:>12}  {maps:>4}  {:>14.3e}  {:>18.3e}  {:>16.3e}  {:>20.3e}",
            row[0].0, row[0].1, row[1].0, row[1].1
        );
    }
}
