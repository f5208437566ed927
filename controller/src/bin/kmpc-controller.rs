//! `kmpc-controller`: the controller process of the kmpc pair (see `kmpc_controller::process`).

use clap::Parser;
use kmpc_controller::args::ControllerProcessArgs;
use kmpc_controller::process::run;
use kmpc_link::rt::eprint_line;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = ControllerProcessArgs::parse();
    match run(&args) {
        Ok(report) => {
            let d = &report.deadline;
            eprint_line(&format!(
                "kmpc-controller: {} cycles, {} deadline misses",
                d.cycles, d.misses
            ));
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprint_line(&format!("kmpc-controller: error: {err}"));
            ExitCode::FAILURE
        }
    }
}
