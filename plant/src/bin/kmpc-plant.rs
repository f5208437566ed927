//! `kmpc-plant`: the plant process of the kmpc pair (see `kmpc_plant::process`).

use clap::Parser;
use kmpc_link::rt::eprint_line;
use kmpc_plant::args::PlantArgs;
use kmpc_plant::process::run;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = PlantArgs::parse();
    match run(&args) {
        Ok(report) => {
            eprint_line(&format!("kmpc-plant: {}", report.verdict));
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprint_line(&format!("kmpc-plant: error: {err}"));
            ExitCode::FAILURE
        }
    }
}
