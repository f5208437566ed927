//! `kmpc-plant`: the plant process of the kmpc pair (see `kmpc_plant::process`).

use clap::Parser;
use kmpc_plant::process::{run, PlantArgs};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args = PlantArgs::parse();
    match run(&args) {
        Ok(report) => {
            eprintln!("kmpc-plant: {}", report.verdict);
            ExitCode::SUCCESS
        }
        Err(err) => {
            eprintln!("kmpc-plant: error: {err}");
            ExitCode::FAILURE
        }
    }
}
