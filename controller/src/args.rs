//! The command line of `kmpc-controller` (also `kmpc controller`): the pair values (which must
//! agree with a pair configuration when there is one), the real-time options, and the
//! controller's own.

use crate::methods::Formulation;
use kmpc_link::ipc::Wake;
use kmpc_link::pair_config::PairValues;
use kmpc_link::process::{ProcessOptions, RtOptions};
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
    /// Run directory the process writes its report, histograms and logs to (created if missing).
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Pair configuration (TOML; `kmpc run` writes `<run dir>/pair.toml`): run id, scenario,
    /// T_update, wake mode, time limit, parameters, peer timeout. Default: the run directory's
    /// `pair.toml` if present. A pair option below, or a `--config` whose `ocp.t_update`
    /// disagrees with it, is refused.
    #[arg(long, value_name = "FILE.toml")]
    pub pair_config: Option<PathBuf>,
    /// Run id: part of every iceoryx2 service name (letters, digits, `-`, `_`).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Scenario `L_OBS1:U0` [m:m/s] (default 30:22).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Control period T_update [s] (default: the configuration's `ocp.t_update`).
    #[arg(long)]
    pub t_update: Option<f64>,
    /// Override of the scenario's time limit [s] (default 12 s).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// How the process waits for the peer's samples: `event` (default), `poll` or `hybrid`
    /// (sleeps on the event until shortly before the next state is due, then spins).
    #[arg(long)]
    pub wake: Option<Wake>,
    /// How long to wait for the peer at start-up and for each answer [s] (default 10).
    #[arg(long)]
    pub peer_timeout: Option<f64>,
    /// Core to pin the control loop to (default 1).
    #[arg(long)]
    pub core: Option<usize>,
    /// Do not pin the control loop to a core.
    #[arg(long, conflicts_with = "core")]
    pub no_pin: bool,
    /// Run the control loop under SCHED_FIFO at this priority (1..=99); a refusal is reported.
    #[arg(long, value_name = "PRIORITY")]
    pub fifo: Option<i32>,
    /// Lock the process's memory (mlockall) before the loop; a refusal is reported.
    #[arg(long)]
    pub mlock: bool,
    /// Keep the pinned core from idling with a `SCHED_IDLE` spinner thread (lower event
    /// wake-up latency; the core then shows 100 % busy).
    #[arg(long)]
    pub keep_awake: bool,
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
        ProcessOptions {
            run_dir: self.run_dir.clone(),
            pair_config: self.pair_config.clone(),
            given: PairValues {
                run_id: self.run_id.clone(),
                scenario: self.scenario.clone(),
                t_update: self.t_update,
                wake: self.wake,
                time_limit: self.time_limit,
                params: self.params.clone(),
                peer_timeout: self.peer_timeout,
            },
            rt: RtOptions {
                core: self.core,
                no_pin: self.no_pin,
                fifo: self.fifo,
                mlock: self.mlock,
                keep_awake: self.keep_awake,
            },
        }
    }
}
