//! The CR x T_update study (docs/scheduled-kmpc.md): when a sweep runs two or more fixed LHS
//! models, their success against the training CR of eq. (18), one curve per T_update, and the
//! best CR per T_update (the paper's closing suggestion: "selecting the Koopman representation
//! with the optimal CR for the given T_update"). Written as `cr-study.csv` and `cr-study.svg`.

use super::report::SummaryEntry;
use crate::plot::{line_plot, Axes, Series};
use anyhow::Result;
use kmpc_koopman::{lhs_name, LHS_CRS};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Success of one fixed LHS model at one T_update (a row of `cr-study.csv`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CrStudyRow {
    /// Execution horizon [s].
    pub t_update: f64,
    /// Training control range CR [%].
    pub cr: f64,
    /// Command-line name (`lhs-cr70`).
    pub method: String,
    /// Passed runs.
    pub passes: usize,
    /// Runs.
    pub runs: usize,
    /// Passed share [%].
    pub success_rate: f64,
    /// This CR passes the most points at this T_update (ties: every CR that does).
    pub best: bool,
}

/// The CR of a shipped LHS model's name (`lhs-cr70` -> 70), by the models' own naming.
fn lhs_cr(method: &str) -> Option<f64> {
    LHS_CRS.into_iter().find(|&cr| lhs_name(cr) == Some(method))
}

/// The study's rows from the sweep summary, sorted by T_update and CR; empty unless the sweep ran
/// at least two fixed LHS models.
pub fn summarise(summary: &[SummaryEntry]) -> Vec<CrStudyRow> {
    let mut rows: Vec<CrStudyRow> = summary
        .iter()
        .filter_map(|e| {
            Some(CrStudyRow {
                t_update: e.t_update,
                cr: lhs_cr(&e.method)?,
                method: e.method.clone(),
                passes: e.passes,
                runs: e.runs,
                success_rate: e.success_rate,
                best: false,
            })
        })
        .collect();
    let mut crs: Vec<f64> = rows.iter().map(|r| r.cr).collect();
    crs.sort_by(f64::total_cmp);
    crs.dedup();
    if crs.len() < 2 {
        return Vec::new();
    }
    rows.sort_by(|a, b| {
        a.t_update
            .total_cmp(&b.t_update)
            .then(a.cr.total_cmp(&b.cr))
    });
    for t in t_updates(&rows) {
        let most = rows
            .iter()
            .filter(|r| r.t_update == t)
            .map(|r| r.passes)
            .max()
            .unwrap_or(0);
        for r in rows.iter_mut().filter(|r| r.t_update == t) {
            r.best = r.passes == most;
        }
    }
    rows
}

/// The distinct T_update values of `rows`, ascending.
fn t_updates(rows: &[CrStudyRow]) -> Vec<f64> {
    let mut ts: Vec<f64> = rows.iter().map(|r| r.t_update).collect();
    ts.sort_by(f64::total_cmp);
    ts.dedup();
    ts
}

/// Success [%] against CR, one line per T_update; returns the SVG.
pub fn plot(path: &Path, rows: &[CrStudyRow]) -> Result<String> {
    let series: Vec<Series> = t_updates(rows)
        .into_iter()
        .map(|t| Series {
            label: format!("T_update {t} s"),
            points: rows
                .iter()
                .filter(|r| r.t_update == t)
                .map(|r| (r.cr, r.success_rate))
                .collect(),
        })
        .collect();
    let axes = Axes {
        title: "Success of the fixed LHS models against their CR, per T_update",
        x_label: "training CR [%]",
        y_label: "success [%]",
        log_x: false,
        log_y: false,
    };
    line_plot(path, &axes, &series)
}

/// The best CRs at each T_update, as printed lines (`T_update 0.1 s: best CR 70 % (34/48)`).
pub fn best_lines(rows: &[CrStudyRow]) -> Vec<String> {
    t_updates(rows)
        .into_iter()
        .map(|t| {
            let best: Vec<&CrStudyRow> =
                rows.iter().filter(|r| r.t_update == t && r.best).collect();
            let crs: Vec<String> = best.iter().map(|r| format!("{}", r.cr)).collect();
            format!(
                "T_update {t} s: best CR {} % ({}/{})",
                crs.join(", "),
                best[0].passes,
                best[0].runs
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(method: &str, t_update: f64, passes: usize) -> SummaryEntry {
        SummaryEntry {
            method: method.into(),
            label: method.into(),
            t_update,
            runs: 48,
            passes,
            success_rate: passes as f64 / 48.0 * 100.0,
            paper_success_rate: None,
            solve_median_ms: 1.0,
            solve_max_ms: 2.0,
            wheel_lifts: None,
            ltr_max: None,
        }
    }

    #[test]
    fn the_best_cr_per_t_update_keeps_ties_and_ignores_other_methods() {
        let summary = [
            entry("lhs-cr40", 0.1, 23),
            entry("lhs-cr70", 0.1, 34),
            entry("lhs-cr100", 0.1, 29),
            entry("lhs-cr40", 0.2, 20),
            entry("lhs-cr70", 0.2, 30),
            entry("lhs-cr100", 0.2, 30),
            entry("nl", 0.1, 36),
            entry("lhs-sched", 0.1, 35),
        ];
        let rows = summarise(&summary);
        assert_eq!(rows.len(), 6);
        let best: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.best)
            .map(|r| (r.t_update, r.cr))
            .collect();
        assert_eq!(best, vec![(0.1, 70.0), (0.2, 70.0), (0.2, 100.0)]);
        let lines = best_lines(&rows);
        assert_eq!(lines[0], "T_update 0.1 s: best CR 70 % (34/48)");
        assert_eq!(lines[1], "T_update 0.2 s: best CR 70, 100 % (30/48)");
        assert!(summarise(&summary[..1]).is_empty());
    }
}
