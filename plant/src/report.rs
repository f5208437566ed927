//! `plant.json`: what the plant process did ([`PlantReport`], with its [`WatchdogReport`]),
//! written at the end of a run and read back by the same types (`kmpc run`, the tests).

use crate::pair::{Clock, PlantCounters};
use crate::watchdog::{Watchdog, WatchdogConfig, WatchdogInterval};
use kmpc_link::latency::LatencySummary;
use kmpc_link::rt::RtStatus;
use kmpc_link::sample_check::ValidationReport;
use serde::{Deserialize, Serialize};

/// The plant's report file name in the run directory.
pub const PLANT_REPORT_FILE: &str = "plant.json";

/// The watchdog's part of `plant.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WatchdogReport {
    /// Trip time without a valid plan [ms].
    pub timeout_ms: f64,
    /// Longest open-loop stretch on the last plan [ms].
    pub open_loop_max_ms: f64,
    /// Times the watchdog tripped.
    pub trips: u64,
    /// Trips in which the fallback law took over.
    pub fallbacks: u64,
    /// Plant time spent out of normal control [s].
    pub time_tripped_s: f64,
    /// Plant time spent in the fallback law [s].
    pub time_in_fallback_s: f64,
    /// The intervals (an interval still open at the end has no `end`).
    pub intervals: Vec<WatchdogInterval>,
    /// Intervals beyond the listed ones.
    pub unlisted: u64,
}

impl WatchdogReport {
    /// The watchdog's report; an interval still open counts up to `t_end`.
    pub fn new(config: &WatchdogConfig, watchdog: &Watchdog, t_end: f64) -> Self {
        let (intervals, unlisted) = watchdog.all_intervals();
        let tripped = |i: &WatchdogInterval| i.end.unwrap_or(t_end) - i.start;
        let fallback =
            |i: &WatchdogInterval| i.fallback_start.map_or(0.0, |f| i.end.unwrap_or(t_end) - f);
        Self {
            timeout_ms: config.timeout * 1e3,
            open_loop_max_ms: config.open_loop_max * 1e3,
            trips: intervals.len() as u64 + unlisted,
            fallbacks: intervals
                .iter()
                .filter(|i| i.fallback_start.is_some())
                .count() as u64,
            // `+ 0.0`: the sum of no f64 is -0.0, which would print as "-0.000 s".
            time_tripped_s: intervals.iter().map(tripped).sum::<f64>() + 0.0,
            time_in_fallback_s: intervals.iter().map(fallback).sum::<f64>() + 0.0,
            intervals,
            unlisted,
        }
    }
}

/// `plant.json`: what the plant did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantReport {
    /// Run id.
    pub run_id: String,
    /// Clock.
    pub clock: Clock,
    /// Scenario L_OBS1 [m].
    pub l_obs1: f64,
    /// Scenario U0 [m/s].
    pub u0: f64,
    /// True when every maneuver passed.
    pub passed: bool,
    /// The verdict of the last maneuver, in words.
    pub verdict: String,
    /// Maneuvers flown (1 without `--scenarios`); each one's result is in `maneuvers.csv`.
    pub maneuvers: u64,
    /// Maneuvers that passed.
    pub maneuvers_passed: u64,
    /// Interrupted by SIGINT/SIGTERM before the verdict.
    pub interrupted: bool,
    /// Plant time at the end [s].
    pub t_end: f64,
    /// Plant steps integrated.
    pub steps: usize,
    /// What the plant loop counted: states published, plans received, skipped, late, flagged
    /// late, stale, and the real-time step overruns.
    pub counters: PlantCounters,
    /// Trajectory rows lost to a full ring (0 unless the writer stalled).
    pub rows_dropped: u64,
    /// Plans rejected by validation (never applied).
    pub plan_validation: ValidationReport,
    /// The watchdog (real time).
    pub watchdog: WatchdogReport,
    /// What the system granted of pinning, SCHED_FIFO and mlockall.
    pub rt: RtStatus,
    /// Latency summaries (end-to-end, plan IPC, wake-up jitter).
    pub latency: Vec<LatencySummary>,
}

impl PlantReport {
    /// The latency summary named `name` (`state_send`, `end_to_end`, `plan_ipc`,
    /// `wakeup_jitter`).
    pub fn latency(&self, name: &str) -> Option<&LatencySummary> {
        self.latency.iter().find(|s| s.name == name)
    }
}
