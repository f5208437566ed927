//! `kmpc`: the command-line front end of the Koopman-MPC emergency-maneuver product.
//!
//! Each subcommand lives in its own module; `main` only parses the command line and reports
//! errors (with a non-zero exit code).

use clap::{Parser, Subcommand};
use kmpc_tools::html::rebuild;
use kmpc_tools::{analyze, bench, bench_ipc, run, simulate, soak, sweep, train};
use std::process::ExitCode;

/// Koopman-operator MPC for high-speed emergency maneuvers, proven on a real-time process pair.
#[derive(Debug, Parser)]
#[command(name = "kmpc", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The real-time pair: plant and controller as two pinned processes over iceoryx2 shared
    /// memory, one double lane change (or a grid); pass/fail, deadline misses, latencies.
    Run(run::RunArgs),
    /// The plant process of the pair (what `kmpc-plant` runs; started by `kmpc run`).
    Plant(kmpc_plant::args::PlantArgs),
    /// The controller process of the pair (what `kmpc-controller` runs; started by `kmpc run`).
    Controller(kmpc_controller::args::ControllerProcessArgs),
    /// Soak test: one plant and one controller process fly the scenario grid back to back for
    /// a duration; per-minute latency, memory, lost samples, misses, and a PASS/FAIL verdict.
    Soak(soak::SoakArgs),
    /// Replay a control sequence open loop through the plant model (CSV in, CSV out).
    Simulate(simulate::SimulateArgs),
    /// Generate training data (OL1, OL2, LHS at a control range) and fit bilinear Koopman models.
    Train(train::TrainArgs),
    /// Closed-loop runs of MPC formulations over the scenario grid: success maps, solve times.
    Sweep(sweep::SweepArgs),
    /// Solve-time distribution per formulation on fixed states from closed-loop runs, pinned.
    Bench(bench::BenchArgs),
    /// One-way latency of the pair's iceoryx2 link across the two cores, per wake-up mode.
    BenchIpc(bench_ipc::BenchIpcArgs),
    /// (Re)write report.html of output directories of run, sweep, soak or bench from their files.
    Report(rebuild::ReportArgs),
    /// The modelling study of Fig. 2 (NRMSE vs alpha_f) and multi-step validation of the models.
    Analyze(analyze::AnalyzeArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(&args),
        Command::Plant(args) => kmpc_plant::process::run(&args)
            .map(|r| eprintln!("kmpc plant: {}", r.verdict))
            .map_err(Into::into),
        Command::Controller(args) => kmpc_controller::process::run(&args)
            .map(|r| eprintln!("kmpc controller: {} deadline misses", r.deadline.misses))
            .map_err(Into::into),
        Command::Soak(args) => soak::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::BenchIpc(args) => bench_ipc::run(&args),
        Command::Analyze(args) => analyze::run(&args),
        Command::Report(args) => rebuild::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
