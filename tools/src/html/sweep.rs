//! The report of a `kmpc sweep` directory: the success summary, the success maps per method,
//! the success rate across T_update, Table IV (solve times at the easy and hard points) and,
//! with `--budget-ms`, the budget study.

use super::{fixed, Figure, Page};
use crate::sweep::budget::BudgetEntry;
use crate::sweep::report::{SolveTimeRow, SummaryEntry};
use crate::sweep::robustness::RobustnessBin;
use anyhow::Result;
use std::path::{Path, PathBuf};

/// The tables of a sweep; each is empty when the sweep did not make it (the plain tables
/// without unbounded runs, the budget study without `--budget-ms`).
pub struct SweepTables<'a> {
    /// What was swept (grid, resolution, methods), one line.
    pub description: String,
    /// Success per formulation and T_update.
    pub summary: &'a [SummaryEntry],
    /// Table IV: the solve times at the easy and hard points.
    pub solve_times: &'a [SolveTimeRow],
    /// The budget study.
    pub budget: &'a [BudgetEntry],
    /// The robustness study (with `--perturb`).
    pub robustness: &'a [RobustnessBin],
}

/// Writes `dir/report.html` for a sweep: `tables`, the success maps `maps`, the other plots
/// `figures` (success across T_update, the budget curves); returns its path.
pub fn sweep_report(
    dir: &Path,
    tables: &SweepTables,
    maps: &[Figure],
    figures: &[Figure],
) -> Result<PathBuf> {
    let mut page = Page::new("kmpc sweep");
    page.paragraph(&tables.description);
    if !tables.summary.is_empty() {
        summary_table(&mut page, tables.summary);
    }
    if !maps.is_empty() {
        page.heading(2, "Success maps");
        page.paragraph(
            "Green: the maneuver passed; red: it failed (under plant mismatch, the shade between \
             them is the share of the plant draws that passed). One map per method and T_update.",
        );
        for map in maps {
            page.figure(map);
        }
    }
    for figure in figures {
        page.heading(2, &figure.caption);
        page.figure(figure);
    }
    if !tables.solve_times.is_empty() {
        table_iv(&mut page, tables.solve_times);
    }
    if !tables.budget.is_empty() {
        budget_table(&mut page, tables.budget);
    }
    if !tables.robustness.is_empty() {
        robustness_table(&mut page, tables.robustness);
    }
    page.write(dir)
}

/// Success per formulation and T_update, ours beside the paper's.
fn summary_table(page: &mut Page, summary: &[SummaryEntry]) {
    page.heading(2, "Success rate");
    let roll = summary.iter().any(|e| e.wheel_lifts.is_some());
    let rows: Vec<Vec<String>> = summary
        .iter()
        .map(|e| {
            let mut row = vec![
                e.label.clone(),
                format!("{:.2}", e.t_update),
                format!("{:.1}%", e.success_rate),
                format!("{}/{}", e.passes, e.runs),
                e.paper_success_rate
                    .map_or("-".to_string(), |p| format!("{p:.0}%")),
                format!("{:.3}", e.solve_median_ms),
                format!("{:.3}", e.solve_max_ms),
            ];
            if roll {
                row.push(e.wheel_lifts.map_or("-".into(), |n| n.to_string()));
                row.push(e.ltr_max.map_or("-".into(), |x| format!("{x:.3}")));
            }
            row
        })
        .collect();
    let mut header = vec![
        "method",
        "T_update [s]",
        "success",
        "passed",
        "paper",
        "solve median [ms]",
        "solve max [ms]",
    ];
    if roll {
        header.extend(["wheel lifts", "largest |LTR|"]);
    }
    page.table(
        "Success over the grid (the paper's figure: Table III grid at T_update 0.1 s; on the \
         roll plant, the runs that failed on wheel lift and the largest load transfer ratio)",
        &header,
        &rows,
    );
}

/// Table IV: solve times per trajectory at the easy and hard points [ms], the paper's beside.
fn table_iv(page: &mut Page, table: &[SolveTimeRow]) {
    page.heading(2, "Table IV: solve times per trajectory");
    let ms = |v: f64| format!("{:.3}", v * 1e3);
    let paper = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.0}", v * 1e3));
    let rows: Vec<Vec<String>> = table
        .iter()
        .map(|r| {
            vec![
                r.difficulty.to_string(),
                format!("{:.1}", r.l_obs1),
                format!("{:.1}", r.u0),
                r.label.clone(),
                if r.passed { "pass" } else { "fail" }.to_string(),
                r.solves.to_string(),
                ms(r.mean),
                ms(r.p50),
                ms(r.p99),
                ms(r.max),
                format!("{:.2}", r.total * 1e3),
                fixed(r.mean_vs_kmpc, 1),
                paper(r.paper_mean),
                paper(r.paper_max),
                paper(r.paper_total),
            ]
        })
        .collect();
    page.table(
        "Ours in ms; the paper's (Table IV) in ms",
        &[
            "point",
            "L_OBS1 [m]",
            "U0 [m/s]",
            "method",
            "result",
            "solves",
            "mean",
            "p50",
            "p99",
            "max",
            "total",
            "mean / KMPC",
            "paper mean",
            "paper max",
            "paper total",
        ],
        &rows,
    );
}

/// The budget study: success and deadline misses per formulation, T_update and budget.
fn budget_table(page: &mut Page, study: &[BudgetEntry]) {
    page.heading(2, "Real-time budget study");
    let rows: Vec<Vec<String>> = study
        .iter()
        .map(|e| {
            vec![
                e.label.clone(),
                format!("{:.2}", e.t_update),
                if e.budget_ms.is_finite() {
                    e.budget_ms.to_string()
                } else {
                    "unbounded".to_string()
                },
                format!("{:.1}%", e.success_rate),
                format!("{}/{}", e.passes, e.runs),
                format!("{:.1}%", e.deadline_miss_rate),
                format!("{}/{}", e.deadline_misses, e.solves),
            ]
        })
        .collect();
    page.table(
        "Success over the grid, deadline misses over all solves",
        &[
            "method",
            "T_update [s]",
            "budget [ms]",
            "success",
            "passed",
            "missed",
            "missed solves",
        ],
        &rows,
    );
}

/// The robustness study: success and failure kinds per bin of each perturbed knob.
fn robustness_table(page: &mut Page, bins: &[RobustnessBin]) {
    page.heading(2, "Robustness under plant mismatch");
    page.paragraph(
        "The controllers keep the nominal vehicle; the plant is perturbed per run. Each row is one \
         bin of one knob's range: the runs whose value fell in it, over every scenario point and \
         the other knobs' draws.",
    );
    let rows: Vec<Vec<String>> = bins
        .iter()
        .map(|b| {
            vec![
                b.knob.clone(),
                format!("{:.3} .. {:.3}", b.lo, b.hi),
                b.label.clone(),
                format!("{:.2}", b.t_update),
                format!("{:.1}%", b.success_rate),
                format!("{}/{}", b.passes, b.runs),
                b.failures.clone(),
            ]
        })
        .collect();
    page.table(
        "Success per bin of each perturbed knob",
        &[
            "knob",
            "bin",
            "method",
            "T_update [s]",
            "success",
            "passed",
            "failures",
        ],
        &rows,
    );
}
