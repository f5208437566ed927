//! The command line of `kmpc-controller` (also `kmpc controller`): the pair values (which must
//! agree with a pair configuration when there is one), the real-time options, and the
//! controller's own.

use crate::methods::Formulation;
use kmpc_link::process::ProcessOptions;
use std::path::PathBuf;

/// Options of the `kmpc-controller` process.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "kmpc-controller",
    version,
    about = "The controller process of the kmpc pair: wakes on each state sample from the plant, \
             solves the MPC of the chosen formulation, publishes the plan over iceoryx2, monitors \
             the deadline. Normally started by `kmpc run`."
)]
pub struct ControllerProcessArgs {
    /// The run directory, the pair configuration and values, and the real-time options (a
    /// `--config` whose `ocp.t_update` disagrees with the pair configuration is refused).
    #[command(flatten)]
    pub process: ProcessOptions,
    /// MPC formulation: `lhs-cr100` (LHS-KMPC), `ll` (LL-MPC), `ltf`, `ol1-cr70`, ... (any name
    /// `kmpc sweep --methods` takes).
    #[arg(long, default_value = "lhs-cr100")]
    pub method: Formulation,
    /// Controller configuration (TOML); the built-in defaults (`config/kmpc.toml`) when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Deadline of a cycle, state published -> plan published [ms]; default T_update.
    #[arg(long)]
    pub deadline_ms: Option<f64>,
    /// Test/diagnostic: add this delay [ms] to every `--inject-every`-th solve (a deliberately
    /// slow controller, to exercise the deadline monitor).
    #[arg(long, default_value_t = 0.0)]
    pub inject_delay_ms: f64,
    /// Test/diagnostic: period of the injected delay in solves (the N-th, 2N-th, ... solve).
    #[arg(long, default_value_t = 1)]
    pub inject_every: u64,
    /// Plant death: after the first state, exit with an error (code 1) when no valid state came
    /// for this long [ms]. Must exceed T_update.
    #[arg(long, value_name = "MS", default_value_t = 1000.0)]
    pub plant_silence_ms: f64,
    /// Which start of the controller within one run this is: 0 for the first, N for the N-th
    /// restart (`kmpc run --restart-controller` passes it). A restart writes its cycles to
    /// `controller-cycles-restart-N.csv`, so the rows of the instance it replaces survive.
    #[arg(long, default_value_t = 0)]
    pub instance: u32,
}

impl ControllerProcessArgs {
    /// The options of the process shell.
    pub fn process_options(&self) -> ProcessOptions {
        self.process.clone()
    }
}
