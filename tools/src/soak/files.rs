//! The soak's report files: `soak.csv` (per minute), `rss.csv`, `maneuver-results.csv`,
//! `soak.json` (settings, totals, verdict) and `soak.svg`; and the printed summary.

use super::minutes::{per_minute, worst_steal, MinuteRow, CSV_HEADER};
use super::records::{read_cycles, read_maneuvers, read_plans, Cycle, ManeuverRow, ProcSample};
use super::verdict::{judge, Criteria, Drift};
use crate::output::write_atomically;
use crate::plot::{line_plot_panels, Axes, Series};
use crate::run::report::RunSettings;
use anyhow::Result;
use kmpc_controller::report::{ControllerReport, CONTROLLER_REPORT_FILE};
use kmpc_link::run_dir::read_json;
use kmpc_plant::report::{PlantReport, PLANT_REPORT_FILE};
use serde_json::json;
use std::path::Path;

/// The settings of a soak, as `soak.json` has them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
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

/// A report a process may not have written (stopped by a signal): `None` when the file is
/// missing, an error when it is there but not the type.
fn read_if_written<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>> {
    if !path.exists() {
        return Ok(None);
    }
    Ok(Some(read_json(path)?))
}

/// A finished soak, to be reported.
pub struct Soak<'a> {
    /// Run directory.
    pub dir: &'a Path,
    /// Settings for `soak.json`.
    pub settings: SoakSettings,
    /// Verdict limits.
    pub criteria: Criteria,
    /// Start (monotonic clock) [ns].
    pub start_ns: u64,
    /// Length [s].
    pub elapsed_s: f64,
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
    /// Memory samples.
    pub rss: &'a [ProcSample],
}

/// What the caller prints and decides on.
pub struct SoakReport {
    /// Totals, several lines.
    pub summary: String,
    /// `kmpc soak: PASS ...` or `kmpc soak: FAIL: ...`.
    pub verdict_line: String,
    /// True on PASS.
    pub pass: bool,
}

/// Lost and rejected samples as the processes' validation counted them (`plan_validation` in
/// `plant.json`, `state_validation` in `controller.json`; zeros from a build without them).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
struct ProcessCounts {
    /// States lost in sequence gaps, seen by the controller.
    states_lost: u64,
    /// States rejected by the controller.
    states_rejected: u64,
    /// Plans lost in sequence gaps, seen by the plant.
    plans_lost: u64,
    /// Plans rejected by the plant.
    plans_rejected: u64,
    /// True when both reports had the counters.
    reported: bool,
}

impl ProcessCounts {
    fn read(plant: Option<&PlantReport>, controller: Option<&ControllerReport>) -> Self {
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
}

/// One maneuver's verdict with its cycles, misses, worst response time and the plant's step
/// overruns (a row of `maneuver-results.csv`, an entry of `failed_maneuvers` in `soak.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
struct ManeuverResult {
    maneuver: u64,
    l_obs1: f64,
    u0: f64,
    passed: bool,
    verdict: String,
    cycles: u64,
    deadline_misses: u64,
    worst_response_ms: f64,
    step_overruns: u64,
}

/// Each maneuver's [`ManeuverResult`].
fn maneuver_results(maneuvers: &[ManeuverRow], cycles: &[Cycle]) -> Vec<ManeuverResult> {
    let mut per: Vec<(u64, u64, u64)> = vec![(0, 0, 0); maneuvers.len()];
    for c in cycles {
        if let Some(p) = per.get_mut(c.maneuver as usize) {
            p.0 += 1;
            p.1 += u64::from(c.missed);
            p.2 = p.2.max(c.response_ns);
        }
    }
    maneuvers
        .iter()
        .zip(per)
        .map(|(m, (n, misses, worst))| ManeuverResult {
            maneuver: m.maneuver,
            l_obs1: m.l_obs1,
            u0: m.u0,
            passed: m.passed,
            verdict: m.verdict.clone(),
            cycles: n,
            deadline_misses: misses,
            worst_response_ms: worst as f64 / 1e6,
            step_overruns: m.step_overruns,
        })
        .collect()
}

fn write_csv(path: &Path, header: &str, lines: impl Iterator<Item = String>) -> Result<()> {
    write_atomically(path, |w| {
        writeln!(w, "{header}")?;
        for l in lines {
            writeln!(w, "{l}")?;
        }
        Ok(())
    })
}

fn plot(path: &Path, minutes: &[MinuteRow], rss: &[ProcSample], title: &str) -> Result<()> {
    let per_minute = |name: &str, f: fn(&MinuteRow) -> f64| Series {
        label: name.to_string(),
        points: minutes
            .iter()
            .filter(|m| m.cycles > 0)
            .map(|m| (m.minute as f64, f(m)))
            .collect(),
    };
    let p99 = [
        per_minute("response", |m| m.response_ms[1]),
        per_minute("solve", |m| m.solve_ms[1]),
        per_minute("end to end", |m| m.end_to_end_ms[1]),
        per_minute("IPC one way", |m| m.ipc_ms[1]),
    ];
    let memory = ["plant", "controller"].map(|who| Series {
        label: format!("{who} VmRSS"),
        points: rss
            .iter()
            .map(|s| {
                let kib = if who == "plant" {
                    s.rss_kib[0]
                } else {
                    s.rss_kib[1]
                };
                (s.t_s / 60.0, kib as f64 / 1024.0)
            })
            .collect(),
    });
    let title_p99 = format!("{title}: p99 per minute");
    let title_rss = format!("{title}: resident memory");
    let a = Axes {
        title: &title_p99,
        x_label: "minute",
        y_label: "p99 [ms]",
        log_x: false,
        log_y: true,
    };
    let b = Axes {
        title: &title_rss,
        x_label: "time [min]",
        y_label: "VmRSS [MiB]",
        log_x: false,
        log_y: false,
    };
    line_plot_panels(path, &[(&a, &p99), (&b, &memory)])
}

impl Soak<'_> {
    /// Reads the records, writes the files, judges.
    pub fn write(self) -> Result<SoakReport> {
        let dir = self.dir;
        let cycles = read_cycles(dir)?;
        let plans = read_plans(dir)?;
        let maneuvers = read_maneuvers(dir)?;
        let minutes = per_minute(
            self.start_ns,
            self.elapsed_s,
            &cycles,
            &plans,
            &maneuvers,
            self.rss,
        );
        let plant: Option<PlantReport> = read_if_written(&dir.join(PLANT_REPORT_FILE))?;
        let controller: Option<ControllerReport> =
            read_if_written(&dir.join(CONTROLLER_REPORT_FILE))?;
        let lost_in_records: u64 = minutes.iter().map(|m| m.lost).sum();
        let counted = ProcessCounts::read(plant.as_ref(), controller.as_ref());
        let lost = lost_in_records.max(counted.states_lost) + counted.plans_lost;
        let misses: u64 = minutes.iter().map(|m| m.deadline_misses).sum();
        let verdict = judge(&self.criteria, &minutes, self.rss, lost, misses);
        let done: Vec<&ManeuverRow> = maneuvers
            .iter()
            .filter(|m| m.verdict != "interrupted")
            .collect();
        let successes = done.iter().filter(|m| m.passed).count();
        let rate = successes as f64 / done.len().max(1) as f64;

        write_csv(
            &dir.join("soak.csv"),
            CSV_HEADER,
            minutes.iter().map(MinuteRow::csv_line),
        )?;
        write_csv(
            &dir.join("rss.csv"),
            "t_s,rss_plant_kib,rss_controller_kib,hwm_plant_kib,hwm_controller_kib",
            self.rss.iter().map(|s| {
                format!(
                    "{:.3},{},{},{},{}",
                    s.t_s, s.rss_kib[0], s.rss_kib[1], s.hwm_kib[0], s.hwm_kib[1]
                )
            }),
        )?;
        let results = maneuver_results(&maneuvers, &cycles);
        write_csv(
            &dir.join("maneuver-results.csv"),
            "maneuver,l_obs1,u0,passed,cycles,deadline_misses,worst_response_ms,step_overruns,verdict",
            results.iter().map(|r| {
                format!(
                    "{},{},{},{},{},{},{:.4},{},\"{}\"",
                    r.maneuver,
                    r.l_obs1,
                    r.u0,
                    r.passed,
                    r.cycles,
                    r.deadline_misses,
                    r.worst_response_ms,
                    r.step_overruns,
                    r.verdict
                )
            }),
        )?;
        let failed: Vec<&ManeuverResult> = results.iter().filter(|r| !r.passed).collect();
        let verdict_line = if verdict.pass {
            format!(
                "kmpc soak: PASS ({} maneuvers, {} cycles in {:.0} s: no lost sample, no deadline \
                 miss, memory growth {} / {} KiB, p99 drift {})",
                done.len(),
                cycles.len(),
                self.elapsed_s,
                verdict.rss[0].growth_kib,
                verdict.rss[1].growth_kib,
                drift_text(verdict.drift.as_ref(), self.criteria.max_host_steal_pct)
            )
        } else {
            format!("kmpc soak: FAIL: {}", verdict.reasons.join("; "))
        };
        let summary = json!({
            "settings": self.settings,
            "interrupted": self.interrupted,
            "elapsed_s": self.elapsed_s,
            "minutes": minutes.len(),
            "maneuvers": done.len(),
            "successes": successes,
            "success_rate": rate,
            "failed_maneuvers": failed,
            "cycles": cycles.len(),
            "deadline_misses": misses,
            "lost_samples": lost,
            "lost_states_in_records": lost_in_records,
            "rejected_samples": counted.states_rejected + counted.plans_rejected,
            "validation": counted,
            "plans_stale": plant.as_ref().map(|p| p.plans_stale),
            "skipped_states": controller.as_ref().map(|c| c.skipped_states),
            "plant_step_overruns": plant.as_ref().map(|p| p.step_overruns),
            "rss": { "plant": verdict.rss[0], "controller": verdict.rss[1] },
            "p99_drift": verdict.drift,
            "verdict": if verdict.pass { "PASS" } else { "FAIL" },
            "reasons": verdict.reasons,
            "verdict_line": verdict_line,
            "per_minute": minutes,
        });
        write_atomically(&dir.join("soak.json"), |w| {
            serde_json::to_writer_pretty(&mut *w, &summary)?;
            Ok(())
        })?;
        let method = self.settings.run.method.clone();
        plot(
            &dir.join("soak.svg"),
            &minutes,
            self.rss,
            &format!("soak {method}"),
        )?;
        let text = format!(
            "kmpc soak: {method}, {:.0} s{}: {} maneuvers, {successes} passed ({:.1} %), {} cycles, \
             {misses} deadline misses, {lost} lost samples, {} rejected\n  resident memory after the {:.0} s \
             warm-up: plant +{} KiB, controller +{} KiB; response p99 drift {}",
            self.elapsed_s,
            if self.interrupted { " (interrupted)" } else { "" },
            done.len(),
            rate * 100.0,
            cycles.len(),
            counted.states_rejected + counted.plans_rejected,
            self.criteria.warmup_s,
            verdict.rss[0].growth_kib,
            verdict.rss[1].growth_kib,
            drift_text(verdict.drift.as_ref(), self.criteria.max_host_steal_pct)
        );
        let text = match worst_steal(&minutes) {
            Some((minute, pct)) => format!(
                "{text}\n  host steal time on the pinned cores: at most {pct:.1} % of a minute \
                 (minute {minute}; soak.csv)"
            ),
            None => text,
        };
        Ok(SoakReport {
            summary: text,
            verdict_line,
            pass: verdict.pass,
        })
    }
}

/// `1.34x (minute 0 to 58; 30 minutes with host steal over 1 % left out)`, or `not judged`.
fn drift_text(drift: Option<&Drift>, max_steal_pct: f64) -> String {
    let Some(d) = drift else {
        return "not judged".to_string();
    };
    let left_out = match d.left_out.len() {
        0 => String::new(),
        n => format!("; {n} minutes with host steal over {max_steal_pct} % left out"),
    };
    format!(
        "{:.2}x (minute {} to {}{left_out})",
        d.ratio, d.minutes[0], d.minutes[1]
    )
}
