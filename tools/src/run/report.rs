//! The run report: the two processes' reports merged into `report.json` ([`RunReport`], read
//! and written by the same types), and the summary printed after a run (pass/fail, the
//! deadline-miss report, the latency percentiles).

use crate::real_time_note::real_time_note;
use anyhow::{Context, Result};
use kmpc_controller::report::{ControllerReport, DeadlineReport, CONTROLLER_REPORT_FILE};
use kmpc_link::ipc::Wake;
use kmpc_link::latency::LatencySummary;
use kmpc_link::rt::RealTimeMeasure;
use kmpc_link::run_dir::read_json;
use kmpc_link::sample_check::ValidationReport;
use kmpc_plant::pair::Clock;
use kmpc_plant::report::{PlantReport, PLANT_REPORT_FILE};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The merged report's file name in the run directory.
pub const RUN_REPORT_FILE: &str = "report.json";

/// The settings of a run, as `kmpc run` and `kmpc soak` write them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSettings {
    /// Run id.
    pub run_id: String,
    /// Formulation name.
    pub method: String,
    /// The plant's clock.
    pub clock: Clock,
    /// How both processes waited for samples.
    pub wake: Wake,
    /// T_update [s].
    pub t_update: f64,
    /// The controller's deadline [ms].
    pub deadline_ms: f64,
    /// Core of the plant (`None`: not pinned).
    pub plant_core: Option<usize>,
    /// Core of the controller (`None`: not pinned).
    pub controller_core: Option<usize>,
    /// SCHED_FIFO priority asked for.
    pub fifo: Option<i32>,
    /// mlockall asked for.
    pub mlock: bool,
    /// Keep-awake spinners asked for.
    pub keep_awake: bool,
    /// The programs that ran.
    pub programs: String,
    /// Scenario L_OBS1 [m] (one run of `kmpc run`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub l_obs1: Option<f64>,
    /// Scenario U0 [m/s] (one run of `kmpc run`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u0: Option<f64>,
    /// The controller was killed by a signal and not restarted (one run of `kmpc run`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller_crashed: Option<bool>,
    /// `--restart-controller` (one run of `kmpc run`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart_controller: Option<u32>,
}

/// The controller's part of the merged report: its report, or why there is none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ControllerPart {
    /// `controller.json`.
    Report(Box<ControllerReport>),
    /// A controller killed mid-run (and not restarted) leaves no report.
    Missing {
        /// Why.
        missing: String,
    },
}

/// A latency summary with the process that measured it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredLatency {
    /// The summary.
    #[serde(flatten)]
    pub summary: LatencySummary,
    /// `plant` or `controller`.
    pub measured_by: String,
}

/// The merged report of one run (`report.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunReport {
    /// The run's settings.
    pub settings: RunSettings,
    /// The maneuver passed.
    pub passed: bool,
    /// The plant's verdict in words.
    pub verdict: String,
    /// Interrupted before the verdict.
    pub interrupted: bool,
    /// The controller's deadline report (none without a controller report).
    pub deadline: Option<DeadlineReport>,
    /// Every latency summary of both processes.
    pub latency: Vec<MeasuredLatency>,
    /// `plant.json`.
    pub plant: PlantReport,
    /// `controller.json`, or why it is missing.
    pub controller: ControllerPart,
}

impl RunReport {
    /// Merges the reports `plant.json` and `controller.json` of `dir` with the run's `settings`.
    pub fn merge(dir: &Path, settings: RunSettings) -> Result<Self> {
        let plant: PlantReport = read_json(&dir.join(PLANT_REPORT_FILE))
            .context("cannot read the plant's report (did the process finish?)")?;
        let controller_path = dir.join(CONTROLLER_REPORT_FILE);
        let controller = if controller_path.exists() {
            ControllerPart::Report(Box::new(read_json(&controller_path)?))
        } else {
            ControllerPart::Missing {
                missing: "kmpc-controller did not finish (killed), so it wrote no report"
                    .to_string(),
            }
        };
        let measured = |who: &str, all: &[LatencySummary]| {
            all.iter()
                .map(|s| MeasuredLatency {
                    summary: s.clone(),
                    measured_by: who.to_string(),
                })
                .collect::<Vec<_>>()
        };
        let mut latency = Vec::new();
        if let ControllerPart::Report(c) = &controller {
            latency.extend(measured("controller", &c.latency));
        }
        latency.extend(measured("plant", &plant.latency));
        Ok(Self {
            settings,
            passed: plant.passed,
            verdict: plant.verdict.clone(),
            interrupted: plant.interrupted,
            deadline: controller.report().map(|c| c.deadline.clone()),
            latency,
            plant,
            controller,
        })
    }

    /// True when the maneuver passed.
    pub fn passed(&self) -> bool {
        self.passed
    }

    /// Deadline misses.
    pub fn misses(&self) -> u64 {
        self.deadline.as_ref().map_or(0, |d| d.misses)
    }

    /// Controller cycles.
    pub fn cycles(&self) -> u64 {
        self.deadline.as_ref().map_or(0, |d| d.cycles)
    }

    /// A latency summary by name (`solve`, `ipc`, `state_send`, `response`, `end_to_end`,
    /// `plan_ipc`, `wakeup_jitter`).
    pub fn latency(&self, name: &str) -> Option<&LatencySummary> {
        self.latency
            .iter()
            .map(|m| &m.summary)
            .find(|s| s.name == name)
    }

    /// The summary printed after a run.
    pub fn summary(&self) -> String {
        let mut out = Vec::new();
        let s = &self.settings;
        let show = |v: Option<f64>| v.map_or("?".to_string(), |v| v.to_string());
        let label = self.controller.report().map_or("?", |c| c.label.as_str());
        out.push(format!(
            "kmpc run {}: {label} on L_OBS1 = {} m, U0 = {} m/s, {} clock, {} wake-ups",
            s.run_id,
            show(s.l_obs1),
            show(s.u0),
            clock_name(s.clock),
            s.wake
        ));
        let verdict = self
            .verdict
            .replacen("pass", "PASS", 1)
            .replacen("fail", "FAIL", 1);
        out.push(format!("result: {verdict}"));
        if let Some(d) = &self.deadline {
            deadline_lines(&mut out, d);
        }
        let p = &self.plant;
        let n = &p.counters;
        out.push(format!(
            "plant: {} states, {} plans received, {} periods began before their plan, {} step overruns",
            n.states_published, n.plans_received, n.plans_late, n.step_overruns
        ));
        out.push(validation_line("plant", "plans", &p.plan_validation));
        match &self.controller {
            ControllerPart::Missing { missing } => out.push(format!("controller: {missing}")),
            ControllerPart::Report(c) => controller_lines(&mut out, c),
        }
        watchdog_lines(&mut out, p);
        self.latency_lines(&mut out);
        let mut rt = vec![("plant", &p.rt)];
        if let Some(c) = self.controller.report() {
            rt.push(("controller", &c.rt));
        }
        for (who, rt) in &rt {
            out.push(format!(
                "{who}: pinning {}, SCHED_FIFO {}, mlockall {}, keep-awake {}",
                rt.pinned, rt.fifo, rt.mlock, rt.keep_awake
            ));
        }
        out.extend(real_time_note(
            rt.iter().map(|(_, s)| *s),
            &RealTimeMeasure::ALL,
        ));
        out.iter().map(|l| format!("{l}\n")).collect()
    }

    fn latency_lines(&self, out: &mut Vec<String>) {
        out.push(format!(
            "{:<34} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
            "latency [us]", "p50", "p90", "p99", "p99.9", "max", "count"
        ));
        let names = [
            ("solve", "solve time"),
            ("ipc", "IPC one way (state -> controller)"),
            ("state_send", "  of it: plant stamp -> sent"),
            ("response", "response (state -> plan sent)"),
            ("plan_ipc", "IPC one way (plan -> plant) *"),
            ("end_to_end", "end to end (state -> plan back)"),
            ("wakeup_jitter", "plant wake-up jitter"),
        ];
        for (name, label) in names {
            let Some(h) = self.latency(name) else {
                continue;
            };
            if h.count == 0 {
                out.push(format!("{label:<34} (not measured with this clock)"));
                continue;
            }
            out.push(format!(
                "{label:<34} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>7}",
                h.p50_us, h.p90_us, h.p99_us, h.p999_us, h.max_us, h.count
            ));
        }
        if self.settings.clock == Clock::RealTime {
            out.push("* real time: seen by the plant at its next 1 ms step".to_string());
        }
    }
}

impl ControllerPart {
    /// The controller's report, if it wrote one.
    pub fn report(&self) -> Option<&ControllerReport> {
        match self {
            ControllerPart::Report(c) => Some(c),
            ControllerPart::Missing { .. } => None,
        }
    }
}

fn clock_name(clock: Clock) -> &'static str {
    match clock {
        Clock::Lockstep => "lockstep",
        Clock::RealTime => "real-time",
    }
}

fn deadline_lines(out: &mut Vec<String>, d: &DeadlineReport) {
    out.push(format!(
        "deadline {} ms: {} misses in {} cycles (rate {:.4}), worst overrun {:.3} ms",
        d.deadline_ms, d.misses, d.cycles, d.miss_rate, d.worst_overrun_ms
    ));
    for m in d.missed_cycles.iter().take(10) {
        out.push(format!(
            "  missed cycle {} (t = {:.3} s): response {:.3} ms, overrun {:.3} ms",
            m.cycle, m.t, m.response_ms, m.overrun_ms
        ));
    }
    if d.missed_cycles.len() > 10 {
        out.push(format!(
            "  ... {} more in report.json",
            d.missed_cycles.len() - 10
        ));
    }
}

fn controller_lines(out: &mut Vec<String>, c: &ControllerReport) {
    out.push(validation_line("controller", "states", &c.state_validation));
    let parts: Vec<String> = c.found_by.iter().map(|(k, v)| format!("{k} {v}")).collect();
    out.push(format!("controller: states found by {}", parts.join(", ")));
    if c.instance > 0 {
        out.push(format!(
            "controller: this report is restart {}'s; every instance's cycles are in \
             controller-cycles*.csv",
            c.instance
        ));
    }
}

fn watchdog_lines(out: &mut Vec<String>, p: &PlantReport) {
    let w = &p.watchdog;
    out.push(format!(
        "watchdog (timeout {} ms): {} trips, {:.3} s without a fresh plan, {:.3} s in the fallback law",
        w.timeout_ms, w.trips, w.time_tripped_s, w.time_in_fallback_s
    ));
    for i in w.intervals.iter().take(5) {
        let t = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
        out.push(format!(
            "  tripped at t = {} s ({}), fallback from {} s, resumed at {} s",
            t(Some(i.start)),
            i.reason.name(),
            t(i.fallback_start),
            t(i.end)
        ));
    }
}

/// One line of received-sample validation: rejections by kind and lost samples.
fn validation_line(who: &str, what: &str, v: &ValidationReport) -> String {
    let kinds: Vec<String> = v
        .by_kind
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    let detail = if kinds.is_empty() {
        String::new()
    } else {
        format!(
            " ({}; last: {})",
            kinds.join(", "),
            v.last.as_deref().unwrap_or("-")
        )
    };
    format!(
        "{who}: {} {what} rejected{detail}, {} lost",
        v.rejected, v.lost
    )
}
