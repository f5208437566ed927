//! The command line of `kmpc-plant` (also `kmpc plant`): the pair values (which must agree with
//! a pair configuration when there is one), the real-time options, and the plant's own.

use crate::pair::Clock;
use kmpc_link::process::ProcessOptions;
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;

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
    /// The run directory, the pair configuration and values, and the real-time options.
    #[command(flatten)]
    pub process: ProcessOptions,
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
    /// (maximum braking, lane-holding steering; see docs/faults.md).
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
        self.process.clone()
    }
}
