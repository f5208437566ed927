//! The soak's report files: `soak.csv` (per minute), `rss.csv`, `maneuver-results.csv`,
//! `soak.json` (settings, totals, verdict), `soak.svg` and `report.html`; and the printed summary.

use super::chaos::{ChaosReport, ChaosRun};
use super::minutes::{per_minute, worst_steal, MinuteRow, CSV_HEADER};
use super::records::{read_cycles, read_maneuvers, read_plans, Cycle, ManeuverRow, ProcSample};
use super::summary::{
    ManeuverResult, ProcessCounts, RssByProcess, SoakSettings, SoakSummary, SoakVerdict,
    SOAK_REPORT_FILE,
};
use super::verdict::{judge, Criteria, Drift};
use crate::html::{soak_report, Figure};
use crate::output::write_atomically;
use crate::plot::{line_plot_panels, Axes, Series};
use crate::real_time_note::real_time_note;
use anyhow::Result;
use kmpc_controller::report::{ControllerReport, CONTROLLER_REPORT_FILE};
use kmpc_link::rt::RealTimeMeasure;
use kmpc_link::run_dir::read_json;
use kmpc_plant::report::{PlantReport, PLANT_REPORT_FILE};
use std::path::Path;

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
    /// The chaos part, when the soak injected faults.
    pub chaos: Option<&'a ChaosRun>,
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

/// The per-minute plot `soak.svg` (p99 per minute, resident memory); returns the SVG.
fn plot(path: &Path, minutes: &[MinuteRow], rss: &[ProcSample], title: &str) -> Result<String> {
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

/// Writes `soak.csv`, `rss.csv` and `maneuver-results.csv` into `dir`.
fn write_tables(
    dir: &Path,
    minutes: &[MinuteRow],
    rss: &[ProcSample],
    results: &[ManeuverResult],
) -> Result<()> {
    write_csv(
        &dir.join("soak.csv"),
        CSV_HEADER,
        minutes.iter().map(MinuteRow::csv_line),
    )?;
    write_csv(
        &dir.join("rss.csv"),
        "t_s,rss_plant_kib,rss_controller_kib,hwm_plant_kib,hwm_controller_kib,controller_instance",
        rss.iter().map(|s| {
            format!(
                "{:.3},{},{},{},{},{}",
                s.t_s, s.rss_kib[0], s.rss_kib[1], s.hwm_kib[0], s.hwm_kib[1], s.instance
            )
        }),
    )?;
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
    )
}

impl Soak<'_> {
    /// Reads the records, writes the files, judges.
    pub fn write(self) -> Result<SoakReport> {
        let dir = self.dir;
        let span = [self.start_ns, self.start_ns + (self.elapsed_s * 1e9) as u64];
        let chaos = match self.chaos {
            Some(run) => Some(run.report(dir, span, self.rss, self.criteria.warmup_s)?),
            None => None,
        };
        let cycles = match &chaos {
            Some(c) => c.records.cycles.clone(),
            None => read_cycles(dir)?,
        };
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
        let results = maneuver_results(&maneuvers, &cycles);
        write_tables(dir, &minutes, self.rss, &results)?;
        let plant: Option<PlantReport> = read_if_written(&dir.join(PLANT_REPORT_FILE))?;
        let controller: Option<ControllerReport> =
            read_if_written(&dir.join(CONTROLLER_REPORT_FILE))?;
        let processes = (plant.as_ref(), controller.as_ref());
        let summary = self.summarize(
            minutes,
            &results,
            cycles.len() as u64,
            processes,
            chaos.as_ref(),
        )?;
        write_atomically(&dir.join(SOAK_REPORT_FILE), |w| {
            serde_json::to_writer_pretty(&mut *w, &summary)?;
            Ok(())
        })?;
        let svg = plot(
            &dir.join("soak.svg"),
            &summary.per_minute,
            self.rss,
            &format!("soak {}", summary.settings.run.method),
        )?;
        let mut text = self.text(&summary);
        let statuses = [
            plant.as_ref().map(|p| &p.rt),
            controller.as_ref().map(|c| &c.rt),
        ];
        if let Some(note) = real_time_note(statuses.into_iter().flatten(), &RealTimeMeasure::ALL) {
            text = format!("{text}\n  {note}");
        }
        let figure = Figure::new(
            "Response, solve, end-to-end and IPC p99 per minute; resident memory",
            "soak.svg",
            svg,
        );
        let mut figures = vec![&figure];
        figures.extend(chaos.as_ref().map(|c| &c.figure));
        soak_report(dir, &summary, &figures, &text)?;
        Ok(SoakReport {
            summary: text,
            verdict_line: summary.verdict_line.clone(),
            pass: summary.verdict == SoakVerdict::Pass,
        })
    }

    /// Totals and verdict of the soak from its `minutes`, maneuver `results` and `cycles`, with
    /// the plant's and the controller's reports (if they wrote them).
    fn summarize(
        &self,
        minutes: Vec<MinuteRow>,
        results: &[ManeuverResult],
        cycles: u64,
        (plant, controller): (Option<&PlantReport>, Option<&ControllerReport>),
        chaos: Option<&ChaosReport>,
    ) -> Result<SoakSummary> {
        let lost_in_records: u64 = minutes.iter().map(|m| m.lost).sum();
        let counted = ProcessCounts::read(plant, controller);
        let lost = lost_in_records.max(counted.states_lost) + counted.plans_lost;
        let misses: u64 = minutes.iter().map(|m| m.deadline_misses).sum();
        // Under chaos, losses and misses count against the soak only when no fault explains
        // them (the attribution's reasons say so).
        let judged = if chaos.is_some() {
            [0, 0]
        } else {
            [lost, misses]
        };
        let mut verdict = judge(&self.criteria, &minutes, self.rss, judged[0], judged[1]);
        if let Some(c) = chaos {
            verdict.reasons.extend(c.reasons.iter().cloned());
            verdict.pass = verdict.reasons.is_empty();
        }
        let done = results
            .iter()
            .filter(|r| r.verdict != "interrupted")
            .count() as u64;
        let successes = results.iter().filter(|r| r.passed).count() as u64;
        let verdict_line = if let (true, Some(c)) = (verdict.pass, chaos) {
            let c = &c.summary;
            format!(
                "kmpc soak: PASS ({done} maneuvers in {:.0} s under {} faults, each explained \
                 and survived: {} restarts rejoined within {:.0} ms, {} of {} injected samples \
                 rejected; memory growth plant {} KiB, controller instances at most {} KiB)",
                self.elapsed_s,
                c.faults.len(),
                c.restarts,
                c.worst_rejoin_ms.unwrap_or(0.0),
                c.injected[1],
                c.injected[0],
                verdict.rss[0].growth_kib,
                verdict.rss[1].growth_kib,
            )
        } else if verdict.pass {
            format!(
                "kmpc soak: PASS ({done} maneuvers, {cycles} cycles in {:.0} s: no lost sample, \
                 no deadline miss, memory growth {} / {} KiB, p99 drift {})",
                self.elapsed_s,
                verdict.rss[0].growth_kib,
                verdict.rss[1].growth_kib,
                drift_text(verdict.drift.as_ref(), self.criteria.max_host_steal_pct)
            )
        } else {
            format!("kmpc soak: FAIL: {}", verdict.reasons.join("; "))
        };
        Ok(SoakSummary {
            settings: self.settings.clone(),
            interrupted: self.interrupted,
            elapsed_s: self.elapsed_s,
            minutes: minutes.len(),
            maneuvers: done,
            successes,
            success_rate: successes as f64 / done.max(1) as f64,
            failed_maneuvers: results.iter().filter(|r| !r.passed).cloned().collect(),
            cycles,
            deadline_misses: misses,
            lost_samples: lost,
            lost_states_in_records: lost_in_records,
            rejected_samples: counted.rejected(),
            validation: counted,
            plans_stale: plant.map(|p| p.counters.plans_stale),
            skipped_states: controller.map(|c| c.skipped_states),
            plant_step_overruns: plant.map(|p| p.counters.step_overruns),
            rss: RssByProcess {
                plant: verdict.rss[0],
                controller: verdict.rss[1],
            },
            p99_drift: verdict.drift,
            verdict: SoakVerdict::from_pass(verdict.pass),
            reasons: verdict.reasons,
            verdict_line,
            per_minute: minutes,
            chaos: chaos.map(|c| c.summary.clone()),
        })
    }

    /// The totals printed after the soak.
    fn text(&self, s: &SoakSummary) -> String {
        let text = format!(
            "kmpc soak: {}, {:.0} s{}: {} maneuvers, {} passed ({:.1} %), {} cycles, {} deadline \
             misses, {} lost samples, {} rejected\n  resident memory after the {:.0} s warm-up: \
             plant +{} KiB, controller +{} KiB; response p99 drift {}",
            s.settings.run.method,
            s.elapsed_s,
            if s.interrupted { " (interrupted)" } else { "" },
            s.maneuvers,
            s.successes,
            s.success_rate * 100.0,
            s.cycles,
            s.deadline_misses,
            s.lost_samples,
            s.rejected_samples,
            self.criteria.warmup_s,
            s.rss.plant.growth_kib,
            s.rss.controller.growth_kib,
            drift_text(s.p99_drift.as_ref(), self.criteria.max_host_steal_pct)
        );
        match worst_steal(&s.per_minute) {
            Some((minute, pct)) => format!(
                "{text}\n  host steal time on the pinned cores: at most {pct:.1} % of a minute \
                 (minute {minute}; soak.csv)"
            ),
            None => text,
        }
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
