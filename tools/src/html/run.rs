//! The report of a `kmpc run` directory: verdict, settings, deadline misses, watchdog, latency
//! percentiles and the run's plots; and of a `kmpc run --grid` directory: the grid's table.

use super::{fixed, Figure, Page};
use crate::run::report::RunReport;
use crate::run::GridSummary;
use anyhow::Result;
use std::path::{Path, PathBuf};

/// Figures of one run: the path with the gates, the controls and states against time, the
/// latency percentiles (absent when nothing was measured).
pub struct RunFigures {
    /// `trajectory.svg`.
    pub trajectory: Figure,
    /// `states.svg`.
    pub states: Figure,
    /// `latency.svg`.
    pub latency: Option<Figure>,
}

/// Writes `dir/report.html` for the run `report` with its `figures`; returns its path.
pub fn run_report(dir: &Path, report: &RunReport, figures: &RunFigures) -> Result<PathBuf> {
    let s = &report.settings;
    let mut page = Page::new(&format!("kmpc run {}", s.run_id));
    // One rule with the grid's page: PASS is the maneuver passed with no deadline miss and the
    // controller alive to the end.
    let crashed = s.controller_crashed == Some(true);
    let mut verdict = report.verdict.clone();
    if report.misses() > 0 {
        verdict.push_str(&format!("; {} deadline misses", report.misses()));
    }
    if crashed {
        verdict.push_str("; the controller was killed mid-run");
    }
    page.verdict(report.passed && report.misses() == 0 && !crashed, &verdict);
    if report.interrupted {
        page.paragraph("The run was interrupted before the verdict.");
    }
    let label = report.controller.report().map_or("?", |c| c.label.as_str());
    let core = |c: Option<usize>| c.map_or("not pinned".to_string(), |c| c.to_string());
    page.key_values(
        "Settings",
        &[
            ("formulation", format!("{label} ({})", s.method)),
            ("L_OBS1 [m]", fixed(s.l_obs1, 1)),
            ("U0 [m/s]", fixed(s.u0, 1)),
            ("clock", format!("{:?}", s.clock)),
            ("wake-ups", s.wake.to_string()),
            ("T_update [s]", s.t_update.to_string()),
            ("deadline [ms]", s.deadline_ms.to_string()),
            ("plant core", core(s.plant_core)),
            ("controller core", core(s.controller_core)),
            ("SCHED_FIFO", s.fifo.map_or("no".into(), |p| p.to_string())),
            ("mlockall", s.mlock.to_string()),
            ("keep awake", s.keep_awake.to_string()),
            ("programs", s.programs.clone()),
        ],
    );
    page.heading(2, "Path, gates and lane bounds");
    page.figure(&figures.trajectory);
    page.heading(2, "Controls and states against time");
    page.paragraph(
        "Dashed: the bounds (steering and acceleration limits, lowest speed, heading bound, lane \
         boundaries). Shaded: the watchdog's stretches (orange: following the rest of the last \
         plan, red: the fallback law).",
    );
    page.figure(&figures.states);
    deadline_section(&mut page, report);
    watchdog_section(&mut page, report);
    latency_section(&mut page, report);
    if let Some(latency) = &figures.latency {
        page.figure(latency);
    }
    page.heading(2, "Summary as printed");
    page.preformatted(&report.summary());
    page.write(dir)
}

/// The deadline report and the missed cycles.
fn deadline_section(page: &mut Page, report: &RunReport) {
    page.heading(2, "Deadline");
    let Some(d) = &report.deadline else {
        page.paragraph("No controller report, so no deadline report.");
        return;
    };
    page.paragraph(&format!(
        "Deadline {} ms: {} misses in {} cycles (rate {:.4}), worst overrun {:.3} ms.",
        d.deadline_ms, d.misses, d.cycles, d.miss_rate, d.worst_overrun_ms
    ));
    if d.missed_cycles.is_empty() {
        return;
    }
    let rows: Vec<Vec<String>> = d
        .missed_cycles
        .iter()
        .map(|m| {
            vec![
                m.cycle.to_string(),
                format!("{:.3}", m.t),
                format!("{:.3}", m.response_ms),
                format!("{:.3}", m.overrun_ms),
            ]
        })
        .collect();
    page.table(
        "Missed cycles",
        &["cycle", "t [s]", "response [ms]", "overrun [ms]"],
        &rows,
    );
}

/// The watchdog's totals and intervals.
fn watchdog_section(page: &mut Page, report: &RunReport) {
    let w = &report.plant.watchdog;
    page.heading(2, "Watchdog");
    page.paragraph(&format!(
        "Timeout {} ms: {} trips, {:.3} s without a fresh plan, {:.3} s in the fallback law.",
        w.timeout_ms, w.trips, w.time_tripped_s, w.time_in_fallback_s
    ));
    if w.intervals.is_empty() {
        return;
    }
    let rows: Vec<Vec<String>> = w
        .intervals
        .iter()
        .map(|i| {
            vec![
                format!("{:.3}", i.start),
                i.reason.name().to_string(),
                fixed(i.fallback_start, 3),
                fixed(i.end, 3),
            ]
        })
        .collect();
    page.table(
        "Watchdog intervals",
        &[
            "tripped at [s]",
            "reason",
            "fallback from [s]",
            "resumed at [s]",
        ],
        &rows,
    );
}

/// The latency percentiles of both processes.
fn latency_section(page: &mut Page, report: &RunReport) {
    page.heading(2, "Latency percentiles");
    let rows: Vec<Vec<String>> = report
        .latency
        .iter()
        .map(|m| {
            let h = &m.summary;
            let us = |v: f64| {
                if h.count == 0 {
                    "-".to_string()
                } else {
                    format!("{v:.1}")
                }
            };
            vec![
                h.name.clone(),
                m.measured_by.clone(),
                us(h.p50_us),
                us(h.p90_us),
                us(h.p99_us),
                us(h.p999_us),
                us(h.max_us),
                h.count.to_string(),
            ]
        })
        .collect();
    page.table(
        "Latency [us] (- : not measured with this clock)",
        &[
            "measured", "by", "p50", "p90", "p99", "p99.9", "max", "count",
        ],
        &rows,
    );
}

/// Writes `root/report.html` for a `kmpc run --grid` (`grid.json`'s `summary`); the points' run
/// directories are linked; returns its path.
pub fn grid_report(root: &Path, summary: &GridSummary) -> Result<PathBuf> {
    let mut page = Page::new(&format!("kmpc run --grid: {}", summary.method));
    page.verdict(
        summary.misses == 0 && summary.passed == summary.runs,
        &format!(
            "{}/{} maneuvers passed, {} deadline misses in {} cycles (deadline {} ms, T_update {} s)",
            summary.passed,
            summary.runs,
            summary.misses,
            summary.cycles,
            summary.deadline_ms,
            summary.t_update
        ),
    );
    page.paragraph(&format!(
        "Worst response {:.3} ms, worst solve {:.3} ms, plant step overruns {}.",
        summary.worst_response_ms, summary.worst_solve_ms, summary.plant_step_overruns
    ));
    let rows: Vec<Vec<String>> = summary
        .rows
        .iter()
        .map(|r| {
            vec![
                r.dir.clone(),
                r.l_obs1.to_string(),
                r.u0.to_string(),
                if r.passed { "pass" } else { "fail" }.to_string(),
                r.cycles.to_string(),
                r.misses.to_string(),
                format!("{:.3}", r.worst_response_ms),
                format!("{:.3}", r.p99_response_ms),
                format!("{:.3}", r.worst_solve_ms),
                r.step_overruns.to_string(),
            ]
        })
        .collect();
    let links: Vec<(String, String)> = summary
        .rows
        .iter()
        .map(|r| {
            (
                format!("{}/{}", super::href(&r.dir), super::REPORT_FILE),
                r.dir.clone(),
            )
        })
        .collect();
    page.link_list("Reports of the runs", "runs", &links);
    page.table(
        "Runs",
        &[
            "directory",
            "L_OBS1 [m]",
            "U0 [m/s]",
            "result",
            "cycles",
            "misses",
            "worst response [ms]",
            "p99 response [ms]",
            "worst solve [ms]",
            "step overruns",
        ],
        &rows,
    );
    page.write(root)
}
