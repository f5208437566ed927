//! Diagnostic (issue #21): the roll-aware LL-MPC with the load-transfer bound on the worst-case
//! roll set at `L U0` (default 20 15). Per solve it prints the status, the first steer, the roll
//! states, the predicted LTRs of the first step and the largest over the horizon, the LTR slack,
//! then the plant's largest |LTR| over the following T_update; at the end the verdict.
//!
//!     cargo run --release -p kmpc-controller --example ltr_trace -- 40 15
use kmpc_controller::config::MpcConfig;
use kmpc_controller::mpc::{Controller, LinearMpc};
use kmpc_controller::predict::local::LocalLinearModel;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::stepper::ManeuverStepper;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let l: f64 = args.get(1).map_or(20.0, |s| s.parse().unwrap());
    let u0: f64 = args.get(2).map_or(15.0, |s| s.parse().unwrap());
    let params = Params::hmmwv_roll_worst();
    let config = MpcConfig::default();
    let scenario = DoubleLaneChange::new(l, u0);
    let plant = PlantKind::Roll.model(&params).unwrap();
    let model = LocalLinearModel::new(plant, config.ocp.dt);
    let mut mpc = LinearMpc::new(model, &config, &scenario, params.actuator);
    let mut st = ManeuverStepper::new(plant, &scenario, 0.001, config.ocp.t_update);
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
            let mut first = [0.0; 2];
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
                    first = [lk[0], lk[1]];
                }
                pred = lk.iter().fold(pred, |p, v| p.max(v.abs()));
            }
            println!(
                "t {:.2} {:?} delta0 {:+.3} roll {:?} pred l1 [{:+.3} {:+.3}] pred max {:.3} slack {:.3}",
                st.t(),
                r.status,
                plan.controls[0][1],
                m.roll,
                first[0],
                first[1],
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
