//! `soak.json`: the soak's settings, totals, memory, drift, verdict and per-minute table
//! ([`SoakSummary`]), written by `kmpc soak` and read back by the same types (the tests).

use super::minutes::MinuteRow;
use super::verdict::{Criteria, Drift, RssGrowth};
use crate::run::report::RunSettings;
use kmpc_controller::report::ControllerReport;
use kmpc_plant::report::PlantReport;
use serde::{Deserialize, Serialize};

/// The soak's report file name in the run directory.
pub const SOAK_REPORT_FILE: &str = "soak.json";

/// The settings of a soak, as `soak.json` has them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SoakSettings {
    /// The pair's settings.
    #[serde(flatten)]
    pub run: RunSettings,
    /// Requested length [s].
    pub duration_s: f64,
    /// The scenario grid.
    pub grid: String,
    /// Its resolution `N_LxN_U`.
    pub resolution: String,
    /// Points of the grid flown in turn.
    pub grid_points: usize,
    /// Verdict limits.
    pub criteria: Criteria,
}

/// Lost and rejected samples as the processes' validation counted them (`plan_validation` in
/// `plant.json`, `state_validation` in `controller.json`; zeros from a build without them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessCounts {
    /// States lost in sequence gaps, seen by the controller.
    pub states_lost: u64,
    /// States rejected by the controller.
    pub states_rejected: u64,
    /// Plans lost in sequence gaps, seen by the plant.
    pub plans_lost: u64,
    /// Plans rejected by the plant.
    pub plans_rejected: u64,
    /// True when both reports had the counters.
    pub reported: bool,
}

impl ProcessCounts {
    /// The counts of the processes' reports (a missing report counts zeros).
    pub fn read(plant: Option<&PlantReport>, controller: Option<&ControllerReport>) -> Self {
        let p = plant.map(|p| &p.plan_validation);
        let c = controller.map(|c| &c.state_validation);
        Self {
            states_lost: c.map_or(0, |c| c.lost),
            states_rejected: c.map_or(0, |c| c.rejected),
            plans_lost: p.map_or(0, |p| p.lost),
            plans_rejected: p.map_or(0, |p| p.rejected),
            reported: p.is_some() && c.is_some(),
        }
    }

    /// Rejected samples of both kinds.
    pub fn rejected(&self) -> u64 {
        self.states_rejected + self.plans_rejected
    }
}

/// One maneuver's verdict with its cycles, misses, worst response time and the plant's step
/// overruns (a row of `maneuver-results.csv`, an entry of `failed_maneuvers` in `soak.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManeuverResult {
    /// Index of the maneuver in the soak (0 for the first).
    pub maneuver: u64,
    /// Scenario L_OBS1 [m].
    pub l_obs1: f64,
    /// Scenario U0 [m/s].
    pub u0: f64,
    /// The maneuver passed.
    pub passed: bool,
    /// The plant's verdict in words.
    pub verdict: String,
    /// Controller cycles.
    pub cycles: u64,
    /// Cycles past the deadline.
    pub deadline_misses: u64,
    /// Largest response time [ms].
    pub worst_response_ms: f64,
    /// The plant's real-time steps that woke more than a step late.
    pub step_overruns: u64,
}

/// The soak's verdict, `"PASS"` or `"FAIL"` in `soak.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SoakVerdict {
    /// Every criterion held.
    #[serde(rename = "PASS")]
    Pass,
    /// At least one criterion failed (see `reasons`).
    #[serde(rename = "FAIL")]
    Fail,
}

impl SoakVerdict {
    /// `Pass` when `pass`.
    pub fn from_pass(pass: bool) -> Self {
        if pass {
            Self::Pass
        } else {
            Self::Fail
        }
    }
}

/// Resident memory of both processes over the soak.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RssByProcess {
    /// The plant's.
    pub plant: RssGrowth,
    /// The controller's.
    pub controller: RssGrowth,
}

/// `soak.json`: what the soak did and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SoakSummary {
    /// The soak's settings.
    pub settings: SoakSettings,
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
    /// Length [s].
    pub elapsed_s: f64,
    /// Minutes in the per-minute table.
    pub minutes: usize,
    /// Maneuvers that ended with a verdict (not interrupted).
    pub maneuvers: u64,
    /// Of which passed.
    pub successes: u64,
    /// successes / maneuvers (0 without maneuvers).
    pub success_rate: f64,
    /// The maneuvers that failed.
    pub failed_maneuvers: Vec<ManeuverResult>,
    /// Controller cycles.
    pub cycles: u64,
    /// Cycles past the deadline.
    pub deadline_misses: u64,
    /// Lost samples: the states lost (the larger of the records' and the controller's count)
    /// and the plans the plant saw lost.
    pub lost_samples: u64,
    /// States lost as the controller's cycle records show them (sequence gaps).
    pub lost_states_in_records: u64,
    /// Samples rejected by validation, both kinds.
    pub rejected_samples: u64,
    /// The processes' own lost and rejected counts.
    pub validation: ProcessCounts,
    /// Plans of an earlier maneuver the plant ignored (`None`: no `plant.json`).
    pub plans_stale: Option<u64>,
    /// States the controller skipped for a newer one (`None`: no `controller.json`).
    pub skipped_states: Option<u64>,
    /// The plant's step overruns (`None`: no `plant.json`).
    pub plant_step_overruns: Option<u64>,
    /// Resident memory after the warm-up.
    pub rss: RssByProcess,
    /// Response p99 drift (`None`: not judged).
    pub p99_drift: Option<Drift>,
    /// PASS or FAIL.
    pub verdict: SoakVerdict,
    /// Why it failed (empty on PASS).
    pub reasons: Vec<String>,
    /// The verdict line `kmpc soak` printed last.
    pub verdict_line: String,
    /// One row per minute (as `soak.csv`).
    pub per_minute: Vec<MinuteRow>,
    /// The faults and their attribution (`kmpc soak --chaos`; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chaos: Option<super::chaos::ChaosSummary>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use kmpc_link::ipc::Wake;
    use kmpc_plant::pair::Clock;

    fn summary() -> SoakSummary {
        let rss = RssGrowth {
            baseline_kib: Some(10_240),
            max_after_warmup_kib: 10_300,
            growth_kib: 60,
            hwm_kib: 10_400,
        };
        SoakSummary {
            settings: SoakSettings {
                run: RunSettings {
                    run_id: "soak".to_string(),
                    method: "lhs-cr100".to_string(),
                    clock: Clock::RealTime,
                    wake: Wake::Hybrid,
                    t_update: 0.1,
                    deadline_ms: 100.0,
                    plant_core: Some(0),
                    controller_core: Some(1),
                    fifo: None,
                    mlock: false,
                    keep_awake: false,
                    programs: "kmpc-plant, kmpc-controller".to_string(),
                    l_obs1: None,
                    u0: None,
                    controller_crashed: None,
                    restart_controller: None,
                },
                duration_s: 60.0,
                grid: "paper".to_string(),
                resolution: "4x4".to_string(),
                grid_points: 16,
                criteria: Criteria {
                    warmup_s: 20.0,
                    max_rss_growth_kib: 1024,
                    max_p99_drift: 2.0,
                    max_host_steal_pct: 1.0,
                },
            },
            interrupted: false,
            elapsed_s: 61.5,
            minutes: 0,
            maneuvers: 10,
            successes: 9,
            success_rate: 0.9,
            failed_maneuvers: vec![ManeuverResult {
                maneuver: 3,
                l_obs1: 25.0,
                u0: 30.0,
                passed: false,
                verdict: "fail (left the road)".to_string(),
                cycles: 60,
                deadline_misses: 0,
                worst_response_ms: 3.5,
                step_overruns: 1,
            }],
            cycles: 600,
            deadline_misses: 0,
            lost_samples: 0,
            lost_states_in_records: 0,
            rejected_samples: 0,
            validation: ProcessCounts::default(),
            plans_stale: Some(0),
            skipped_states: None,
            plant_step_overruns: Some(4),
            rss: RssByProcess {
                plant: rss,
                controller: rss,
            },
            p99_drift: None,
            verdict: SoakVerdict::Pass,
            reasons: Vec::new(),
            verdict_line: "kmpc soak: PASS".to_string(),
            per_minute: Vec::new(),
            chaos: None,
        }
    }

    #[test]
    fn the_summary_reads_back_as_written() {
        let text = serde_json::to_string_pretty(&summary()).unwrap();
        assert!(text.contains("\"verdict\": \"PASS\""), "{text}");
        assert!(
            text.contains("\"deadline_ms\": 100.0"),
            "flattened run settings: {text}"
        );
        let back: SoakSummary = serde_json::from_str(&text).unwrap();
        assert_eq!(back, summary());
    }

    #[test]
    fn a_renamed_field_is_an_error_naming_it() {
        let text = serde_json::to_string_pretty(&summary()).unwrap();
        let renamed = text.replace("\"lost_samples\"", "\"lost\"");
        let err = serde_json::from_str::<SoakSummary>(&renamed)
            .unwrap_err()
            .to_string();
        assert!(err.contains("`lost`"), "{err}");
    }
}
