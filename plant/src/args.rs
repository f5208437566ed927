//! The command line of `kmpc-plant` (also `kmpc plant`): the pair values (which must agree with
//! a pair configuration when there is one), the real-time options, and the plant's own.

use crate::pair::Clock;
use kmpc_link::ipc::Wake;
use kmpc_link::pair_config::PairValues;
use kmpc_link::process::{ProcessOptions, RtOptions};
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use std::path::PathBuf;

/// T_update without a pair configuration or `--t-update` [s].
pub const DEFAULT_T_UPDATE: f64 = 0.1;

/// Options of `kmpc-plant`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "kmpc-plant",
    version,
    about = "The plant process of the kmpc pair: integrates the ntf vehicle at the plant step, \
             publishes a state every control period over iceoryx2, applies the controller's plans \
             by zero-order hold, writes the trajectory. Normally started by `kmpc run`."
)]
pub struct PlantArgs {
    /// Run directory the process writes its report, histograms and logs to (created if missing).
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Pair configuration (TOML; `kmpc run` writes `<run dir>/pair.toml`): run id, scenario,
    /// T_update, wake mode, time limit, parameters, peer timeout. Default: the run directory's
    /// `pair.toml` if present. A pair option below that disagrees with it is refused.
    #[arg(long, value_name = "FILE.toml")]
    pub pair_config: Option<PathBuf>,
    /// Run id: part of every iceoryx2 service name (letters, digits, `-`, `_`).
    #[arg(long)]
    pub run_id: Option<String>,
    /// Scenario `L_OBS1:U0` [m:m/s] (default 30:22).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Control period T_update [s] (default 0.1; the controller's `ocp.t_update`).
    #[arg(long)]
    pub t_update: Option<f64>,
    /// Override of the scenario's time limit [s] (default 12 s).
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// How the process waits for the peer's samples: `event` (default), `poll` or `hybrid`.
    #[arg(long)]
    pub wake: Option<Wake>,
    /// How long to wait for the peer at start-up and for each answer [s] (default 10).
    #[arg(long)]
    pub peer_timeout: Option<f64>,
    /// Core to pin the control loop to (default 0).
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
    /// Clock: `lockstep` (wait for the plan answering each state; deterministic) or `real-time`
    /// (wall clock; a late plan is applied late).
    #[arg(long, value_enum, default_value = "real-time")]
    pub clock: Clock,
    /// Plant integration step [s].
    #[arg(long, default_value_t = DEFAULT_PLANT_DT)]
    pub plant_dt: f64,
    /// Real time: spin this many microseconds before each step instead of sleeping through it
    /// (lower wake-up jitter, more CPU).
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Write every N-th plant step to the trajectory (1: every step).
    #[arg(long, default_value_t = 1)]
    pub record_every: usize,
    /// Real time: the watchdog trips when no valid plan came for this long [ms]; default
    /// 2 x T_update. Then the plant follows the rest of the last plan, then the safe fallback
    /// (maximum braking, lane-holding steering; see the README's Faults section).
    #[arg(long, value_name = "MS")]
    pub watchdog_ms: Option<f64>,
    /// Real time: longest time the plant follows the rest of the last plan after the watchdog
    /// tripped, before the fallback takes over [ms] (the plan's end comes first if sooner).
    #[arg(long, value_name = "MS", default_value_t = 1000.0)]
    pub open_loop_max_ms: f64,
    /// Fly these scenarios `L:U0,L:U0,...` back to back on one link instead of `--scenario`
    /// (the first should equal the pair's scenario; later ones reach the controller in the
    /// state samples). Used by `kmpc soak`.
    #[arg(long, value_name = "L:U0,...")]
    pub scenarios: Option<String>,
    /// With `--scenarios`: cycle through them until this many seconds have passed (the
    /// maneuver in progress then finishes); 0 flies each once.
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    pub repeat_for: f64,
}

impl PlantArgs {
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
