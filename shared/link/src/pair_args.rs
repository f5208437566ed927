//! Command-line options both processes of the pair take (`kmpc-plant`, `kmpc-controller`), so
//! `kmpc run` passes one set to both.

use crate::ipc::Wake;
use crate::rt::RtRequest;
use clap::Args;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::scenario::{DoubleLaneChange, ScenarioConfig};
use std::path::PathBuf;
use std::time::Duration;

/// Options common to the plant and the controller process.
#[derive(Debug, Clone, Args)]
pub struct PairArgs {
    /// Run id: part of every iceoryx2 service name, so runs do not meet (letters, digits, `-`,
    /// `_`).
    #[arg(long)]
    pub run_id: String,
    /// Run directory the process writes its report, histograms and logs to (created if missing).
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Scenario `L_OBS1:U0` [m:m/s].
    #[arg(long, default_value = "30:22")]
    pub scenario: String,
    /// Override of the scenario's time limit [s] (default 12 s): a real-time run lasts at most
    /// this long.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// How the process waits for the peer's samples: `event` (iceoryx2 event, sleeps), `poll`
    /// (spins; see `kmpc run --help` for its cost under SCHED_FIFO on 2 cores) or `hybrid`
    /// (the controller sleeps on the event until shortly before the next state is due, then
    /// spins).
    #[arg(long, value_enum, default_value = "event")]
    pub wake: Wake,
    /// Core to pin the control loop to (the plant's default is 0, the controller's 1).
    #[arg(long)]
    pub core: Option<usize>,
    /// Do not pin the control loop to a core.
    #[arg(long, conflicts_with = "core")]
    pub no_pin: bool,
    /// Run the control loop under SCHED_FIFO at this priority (1..=99); a refusal is reported and
    /// the process goes on under the default scheduler.
    #[arg(long, value_name = "PRIORITY")]
    pub fifo: Option<i32>,
    /// Lock the process's memory (mlockall) before the loop; a refusal is reported.
    #[arg(long)]
    pub mlock: bool,
    /// Keep the pinned core from idling with a `SCHED_IDLE` spinner thread, which cuts the
    /// event wake-up latency on this virtual machine from p99 about 300 us to about 35 us (an
    /// idle vCPU halts and is slow to wake); the core then shows 100 % busy.
    #[arg(long)]
    pub keep_awake: bool,
    /// How long to wait for the peer at start-up and for each answer [s].
    #[arg(long, default_value_t = 10.0)]
    pub peer_timeout: f64,
}

/// A bad value of a [`PairArgs`] option.
#[derive(Debug, thiserror::Error)]
#[error("--{option} `{value}`: {reason}")]
pub struct PairArgError {
    /// The option.
    pub option: &'static str,
    /// Its value.
    pub value: String,
    /// What is wrong.
    pub reason: String,
}

fn bad(option: &'static str, value: impl ToString, reason: &str) -> PairArgError {
    PairArgError {
        option,
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

/// Parses `L_OBS1:U0` (both positive and finite).
pub fn parse_scenario_point(text: &str) -> Result<(f64, f64), PairArgError> {
    let reason = "expected L_OBS1:U0 with both positive, e.g. 30:22";
    let (l, u) = text
        .split_once(':')
        .ok_or_else(|| bad("scenario", text, reason))?;
    let parse = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    match (parse(l), parse(u)) {
        (Some(l), Some(u)) => Ok((l, u)),
        _ => Err(bad("scenario", text, reason)),
    }
}

impl PairArgs {
    /// Checks the options.
    pub fn validate(&self) -> Result<(), PairArgError> {
        let ok = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
        if self.run_id.is_empty() || self.run_id.len() > 64 || !self.run_id.chars().all(ok) {
            return Err(bad(
                "run-id",
                &self.run_id,
                "use 1 to 64 letters, digits, `-` or `_`",
            ));
        }
        parse_scenario_point(&self.scenario)?;
        if let Some(t) = self.time_limit {
            if !(t.is_finite() && t > 0.0) {
                return Err(bad("time-limit", t, "must be positive"));
            }
        }
        if !(self.peer_timeout.is_finite() && self.peer_timeout > 0.0) {
            return Err(bad("peer-timeout", self.peer_timeout, "must be positive"));
        }
        if let Some(p) = self.fifo {
            if !(1..=99).contains(&p) {
                return Err(bad("fifo", p, "SCHED_FIFO priorities are 1..=99"));
            }
        }
        Ok(())
    }

    /// The scenario (default geometry, the time limit overridden if asked).
    pub fn scenario(&self) -> Result<DoubleLaneChange, PairArgError> {
        let (l, u0) = parse_scenario_point(&self.scenario)?;
        let mut config = ScenarioConfig::default();
        if let Some(t) = self.time_limit {
            config.time_limit = t;
        }
        Ok(DoubleLaneChange::with_config(l, u0, config))
    }

    /// The vehicle parameters.
    pub fn params(&self) -> Result<Params, kmpc_vehicle::config_file::ConfigFileError> {
        match &self.params {
            Some(path) => Params::load(path),
            None => Ok(Params::hmmwv()),
        }
    }

    /// The real-time request, with `default_core` when no core is given.
    pub fn rt_request(&self, default_core: usize) -> RtRequest {
        RtRequest {
            core: if self.no_pin {
                None
            } else {
                Some(self.core.unwrap_or(default_core))
            },
            fifo_priority: self.fifo,
            lock_memory: self.mlock,
            keep_awake: self.keep_awake,
        }
    }

    /// The peer timeout.
    pub fn peer_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.peer_timeout)
    }
}
