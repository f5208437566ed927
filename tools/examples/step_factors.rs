//! Diagnostic (issue #21, docs/rollover.md "What is not done yet"): the LTR calibration's
//! least-squares factor per prediction step, for the shipped roll models named on the command
//! line, of their fitted read-outs (the calibration undone): how the transfer the model predicts
//! shrinks along the horizon, which one factor per axle ([`kmpc_koopman::calibrate`]) covers
//! with its weighted mean.
//!
//!     cargo run --release -p kmpc-tools --example step_factors -- lhs-cr70-roll-worst
use kmpc_koopman::calibrate::{transfer_factor, transfer_factor_by_step, DT};
use kmpc_koopman::{standard_model, ROLL_MODELS};
use kmpc_vehicle::plant::PlantKind;

fn main() {
    for name in std::env::args().skip(1) {
        let Some(spec) = ROLL_MODELS.iter().find(|m| m.name == name) else {
            eprintln!("`{name}` is not a shipped roll model");
            std::process::exit(2);
        };
        let plant = PlantKind::Roll
            .model(&(spec.params)())
            .expect("the shipped roll sets are valid");
        let model = standard_model(&name)
            .expect("the shipped models load")
            .with_fitted_readout();
        let overall = transfer_factor(&model, &plant).expect("a roll model");
        println!(
            "{name}: the factor over the horizon {:.2} / {:.2} (front / rear)",
            overall[0], overall[1]
        );
        for (k, f) in transfer_factor_by_step(&model, &plant)
            .expect("a roll model")
            .iter()
            .enumerate()
        {
            match f {
                Some([front, rear]) => {
                    println!("  t = {:.1} s: {front:.2} / {rear:.2}", (k + 1) as f64 * DT)
                }
                None => println!("  t = {:.1} s: no predicted transfer", (k + 1) as f64 * DT),
            }
        }
    }
}
