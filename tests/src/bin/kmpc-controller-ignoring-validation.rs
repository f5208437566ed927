//! A deliberately broken `kmpc-controller`: it checks and counts the states it receives, but
//! solves on the rejected ones too ([`StateValidation::Ignored`]). Never part of the product: the
//! chaos soak's own test (`tests/tests/chaos.rs`) runs it to show that the soak's verdict fails
//! a controller that ignores validation.

use clap::Parser;
use kmpc_controller::args::ControllerProcessArgs;
use kmpc_controller::pair::StateValidation;
use kmpc_controller::process::run_with;
use kmpc_link::rt::eprint_line;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = ControllerProcessArgs::parse();
    match run_with(&args, StateValidation::Ignored) {
        Ok(_) => ExitCode::SUCCESS,
        Err(err) => {
            eprint_line(&format!(
                "kmpc-controller-ignoring-validation: error: {err}"
            ));
            ExitCode::FAILURE
        }
    }
}
