//! Diagnostic (issue #21): a roll-aware MPC with the load-transfer bound on a roll set at
//! `L U0 METHOD SET` (default `20 15 ll worst`; METHOD `ll` or `lhs-cr100`, SET `worst` or
//! `nominal`). Per solve it prints the status, the first steer, the roll states, the predicted
//! LTRs of the first step and the largest over the horizon, the LTR slack, then the plant's
//! largest |LTR| over the following T_update; at the end the verdict.
//!
//!     cargo run --release -p kmpc-controller --example ltr_trace -- 40 15 lhs-cr100 worst
use kmpc_controller::config::MpcConfig;
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::predict::koopman::KoopmanPredictor;
use kmpc_controller::predict::local::LocalLinearModel;
use kmpc_controller::predict::PredictionModel;
use kmpc_koopman::{roll_model_name, standard_model};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::stepper::ManeuverStepper;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let l: f64 = args.get(1).map_or(20.0, |s| s.parse().unwrap());
    let u0: f64 = args.get(2).map_or(15.0, |s| s.parse().unwrap());
    let method = args.get(3).map_or("ll", |s| s.as_str());
    let params = match args.get(4).map_or("worst", |s| s.as_str()) {
        "worst" => Params::hmmwv_roll_worst(),
        "nominal" => Params::hmmwv(),
        other => panic!("unknown set `{other}` (worst or nominal)"),
    };
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(l, u0);
    let plant = PlantKind::Roll.model(&params).unwrap();
    let (dt, steps) = (config.ocp.dt, config.steps());
    match method {
        "ll" => {
            let model = LocalLinearModel::new(plant, dt);
            trace(
                LinearMpc::new(model, &config, &scenario, params.actuator),
                plant,
                &scenario,
            )
        }
        base => {
            let name = roll_model_name(base, &params.roll.unwrap()).expect("a shipped roll model");
            let model = KoopmanPredictor::new(name, standard_model(name).unwrap(), dt, steps);
            trace(
                LinearMpc::new(model, &config, &scenario, params.actuator),
                plant,
                &scenario,
            )
        }
    }
}

fn trace<M: PredictionModel>(
    mut mpc: LinearMpc<M>,
    plant: PlantModel,
    scenario: &DoubleLaneChange,
) {
    let config = MpcConfig::default();
    let mut st = ManeuverStepper::new(plant, scenario, 0.001, config.ocp.t_update);
    let mut worst_actual: f64 = 0.0;
    loop {
        if st.is_update_step() {
            if st.step() > 0 {
                println!("   actual max |LTR| over the interval {worst_actual:.3}");
            }
            worst_actual = 0.0;
            let mut plan = *st.plan();
            let m = st.measured_state();
            let r = mpc.solve(st.t(), &m, st.control(), &mut plan);
            let d = mpc.data();
            let mut pred: f64 = 0.0;
            let mut first = [0.0; 4];
            for k in 1..=plan.len {
                let mut lk = d.ltr_free[k - 1];
                for j in 0..k {
                    let e = d.ltr_markov[k - 1 - j];
                    let u = plan.controls[j];
                    for a in 0..4 {
                        lk[a] += e[(a, 0)] * u[0] + e[(a, 1)] * u[1];
                    }
                }
                if k == 1 {
                    first = lk;
                }
                pred = lk.iter().fold(pred, |p, v| p.max(v.abs()));
            }
            println!(
                "t {:.2} {:?} delta0 {:+.3} roll {:?} pred l1 [{:+.3} {:+.3}] end [{:+.3} {:+.3}] pred max {:.3} slack {:.3}",
                st.t(),
                r.status,
                plan.controls[0][1],
                m.roll,
                first[0],
                first[1],
                first[2],
                first[3],
                pred,
                mpc.qp().ltr_slack()
            );
            st.adopt(plan);
        }
        let v = st.apply();
        if let Some(rd) = st.roll_reading() {
            worst_actual = worst_actual.max(rd.ltr[0].abs()).max(rd.ltr[1].abs());
        }
        if let Some(v) = v.or_else(|| st.advance()) {
            println!("{v:?}");
            break;
        }
    }
}
