//! `controller.json`: what the controller process did ([`ControllerReport`], with its
//! [`DeadlineReport`]), written at the end of a run and read back by the same types (`kmpc run`,
//! `kmpc soak`, the tests).

use crate::pair::{ControllerEnd, DeadlineMiss};
use kmpc_link::ipc::Wake;
use kmpc_link::latency::LatencySummary;
use kmpc_link::rt::RtStatus;
use kmpc_link::sample_check::ValidationReport;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The controller's report file name in the run directory.
pub const CONTROLLER_REPORT_FILE: &str = "controller.json";

/// The deadline-miss report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeadlineReport {
    /// The deadline [ms].
    pub deadline_ms: f64,
    /// Cycles (plans published).
    pub cycles: u64,
    /// Cycles past the deadline.
    pub misses: u64,
    /// misses / cycles.
    pub miss_rate: f64,
    /// Largest response time minus deadline [ms] (0 without misses).
    pub worst_overrun_ms: f64,
    /// Each miss with its cycle (the state sequence number) and plant time.
    pub missed_cycles: Vec<DeadlineMiss>,
}

/// `controller.json`: what the controller did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerReport {
    /// Run id.
    pub run_id: String,
    /// Formulation name.
    pub method: String,
    /// The paper's name of the formulation.
    pub label: String,
    /// How it waited for states.
    pub wake: Wake,
    /// Which start of the controller within the run wrote this report (0: the first; a
    /// controller killed by a signal writes none).
    pub instance: u32,
    /// How the loop ended.
    pub end: ControllerEnd,
    /// Solves per status.
    pub optimal: u64,
    /// Solves to reduced accuracy.
    pub inaccurate: u64,
    /// Failed solves (previous plan kept).
    pub failed: u64,
    /// Solves stopped by the budget.
    pub over_budget: u64,
    /// States skipped because a newer one was waiting.
    pub skipped_states: u64,
    /// Solved states by the part of the wait that found them (`pending`, `spin`, `approach`,
    /// `event`): with `--wake hybrid` nearly all should be `spin`.
    pub found_by: BTreeMap<String, u64>,
    /// States rejected by validation (never solved on).
    pub state_validation: ValidationReport,
    /// Maneuvers flown (more than 1 when the plant flies a sequence, as in the soak).
    pub maneuvers: u64,
    /// Injected delay [ms] and its period, if any.
    pub injected_delay: Option<(f64, u64)>,
    /// The deadline monitor's report.
    pub deadline: DeadlineReport,
    /// What the system granted of pinning, SCHED_FIFO and mlockall.
    pub rt: RtStatus,
    /// Latency summaries (solve, IPC one way, response).
    pub latency: Vec<LatencySummary>,
}

impl ControllerReport {
    /// The latency summary named `name` (`solve`, `ipc`, `response`).
    pub fn latency(&self, name: &str) -> Option<&LatencySummary> {
        self.latency.iter().find(|s| s.name == name)
    }
}
