//! The report of a `kmpc soak` directory: the verdict and its reasons, the totals, the
//! per-minute plots and table, and the failed maneuvers.

use super::{fixed, Figure, Page};
use crate::soak::summary::{SoakSummary, SoakVerdict};
use crate::soak::MinuteRow;
use anyhow::Result;
use std::path::{Path, PathBuf};

/// Writes `dir/report.html` for the soak `summary` (as `soak.json` has it), with its per-minute
/// plot (the first of `figures`; the second, of a chaos soak, is its timeline) and the
/// `printed` totals; returns its path.
pub fn soak_report(
    dir: &Path,
    summary: &SoakSummary,
    figures: &[&Figure],
    printed: &str,
) -> Result<PathBuf> {
    let s = summary;
    let mut page = Page::new(&format!("kmpc soak {}", s.settings.run.run_id));
    page.verdict(s.verdict == SoakVerdict::Pass, &s.verdict_line);
    for reason in &s.reasons {
        page.paragraph(&format!("Failed: {reason}"));
    }
    let drift = s.p99_drift.as_ref().map_or("not judged".to_string(), |d| {
        format!(
            "{:.2}x (minute {} to {}, {} minutes left out for host steal)",
            d.ratio,
            d.minutes[0],
            d.minutes[1],
            d.left_out.len()
        )
    });
    page.key_values(
        "Totals",
        &[
            ("formulation", s.settings.run.method.clone()),
            (
                "grid",
                format!("{} {}", s.settings.grid, s.settings.resolution),
            ),
            ("requested [s]", format!("{:.0}", s.settings.duration_s)),
            ("elapsed [s]", format!("{:.1}", s.elapsed_s)),
            ("interrupted", s.interrupted.to_string()),
            ("maneuvers", s.maneuvers.to_string()),
            (
                "passed",
                format!("{} ({:.1} %)", s.successes, 100.0 * s.success_rate),
            ),
            ("controller cycles", s.cycles.to_string()),
            ("deadline misses", s.deadline_misses.to_string()),
            ("lost samples", s.lost_samples.to_string()),
            ("rejected samples", s.rejected_samples.to_string()),
            (
                "memory growth after the warm-up [KiB]",
                format!(
                    "plant {}, controller {}",
                    s.rss.plant.growth_kib, s.rss.controller.growth_kib
                ),
            ),
            ("response p99 drift", drift),
        ],
    );
    if let Some(chaos) = &s.chaos {
        super::chaos::chaos_section(&mut page, chaos, figures.get(1).copied());
    }
    page.heading(2, "Per minute");
    if let Some(figure) = figures.first() {
        page.figure(figure);
    }
    minutes_table(&mut page, &s.per_minute);
    failed_table(&mut page, s);
    page.heading(2, "Summary as printed");
    page.preformatted(printed);
    page.write(dir)
}

/// The per-minute table (as `soak.csv`, the latencies' p99 and max).
fn minutes_table(page: &mut Page, minutes: &[MinuteRow]) {
    let ms = |v: [f64; 3]| format!("{:.3} / {:.3}", v[1], v[2]);
    let rows: Vec<Vec<String>> = minutes
        .iter()
        .map(|m| {
            vec![
                m.minute.to_string(),
                format!("{:.1}", m.seconds),
                format!("{}/{}", m.successes, m.maneuvers),
                m.cycles.to_string(),
                m.deadline_misses.to_string(),
                m.lost.to_string(),
                ms(m.response_ms),
                ms(m.solve_ms),
                ms(m.end_to_end_ms),
                ms(m.ipc_ms),
                format!("{} / {}", m.rss_kib[0], m.rss_kib[1]),
                m.steal_pct.map_or("-".to_string(), |s| {
                    format!("{} / {}", fixed(Some(s[0]), 2), fixed(Some(s[1]), 2))
                }),
                m.plant_step_overruns.to_string(),
            ]
        })
        .collect();
    page.table(
        "Minutes (latencies p99 / max in ms; plant / controller)",
        &[
            "minute",
            "seconds",
            "passed",
            "cycles",
            "misses",
            "lost",
            "response",
            "solve",
            "end to end",
            "IPC",
            "VmRSS [KiB]",
            "host steal [%]",
            "step overruns",
        ],
        &rows,
    );
}

/// The maneuvers that failed (or a sentence saying none did).
fn failed_table(page: &mut Page, s: &SoakSummary) {
    page.heading(2, "Failed maneuvers");
    if s.failed_maneuvers.is_empty() {
        page.paragraph("None: every maneuver passed.");
        return;
    }
    let rows: Vec<Vec<String>> = s
        .failed_maneuvers
        .iter()
        .map(|m| {
            vec![
                m.maneuver.to_string(),
                m.l_obs1.to_string(),
                m.u0.to_string(),
                m.verdict.clone(),
                m.cycles.to_string(),
                m.deadline_misses.to_string(),
                format!("{:.3}", m.worst_response_ms),
                m.step_overruns.to_string(),
            ]
        })
        .collect();
    page.table(
        "Failed maneuvers (all maneuvers: maneuver-results.csv)",
        &[
            "maneuver",
            "L_OBS1 [m]",
            "U0 [m/s]",
            "verdict",
            "cycles",
            "misses",
            "worst response [ms]",
            "step overruns",
        ],
        &rows,
    );
}
