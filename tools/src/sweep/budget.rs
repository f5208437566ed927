//! The real-time budget study of `kmpc sweep --budget-ms`: success rate and deadline-miss rate
//! of every formulation against the per-solve budget, as CSV, a printed table and one SVG.

use super::RunRow;
use crate::plot::{line_plot_panels, Axes, Series};
use anyhow::Result;
use kmpc_controller::methods::Formulation;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Parses one `--budget-ms` value: a positive number of milliseconds, or `inf` for unbounded.
pub fn parse_budget_ms(text: &str) -> Result<f64, String> {
    let text = text.trim();
    if matches!(text, "inf" | "none" | "unbounded") {
        return Ok(f64::INFINITY);
    }
    match text.parse::<f64>() {
        Ok(ms) if ms.is_finite() && ms > 0.0 => Ok(ms),
        _ => Err(format!(
            "`{text}` is not a budget: expected a positive number of milliseconds or `inf`"
        )),
    }
}

/// One formulation at one T_update and one budget, over the grid (a row of `budget-study.csv`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BudgetEntry {
    /// Command-line name.
    pub method: String,
    /// The paper's name.
    pub label: String,
    /// Execution horizon [s].
    pub t_update: f64,
    /// Per-solve budget [ms] (infinite: unbounded).
    pub budget_ms: f64,
    /// Runs.
    pub runs: usize,
    /// Passed runs.
    pub passes: usize,
    /// Passed share [%].
    pub success_rate: f64,
    /// Solves over all runs.
    pub solves: usize,
    /// Solves that missed the budget.
    pub deadline_misses: usize,
    /// Missed share of the solves [%].
    pub deadline_miss_rate: f64,
}

/// Success and deadline misses per formulation, T_update and budget, in the order given.
pub fn summarise(
    rows: &[RunRow],
    methods: &[Formulation],
    t_updates: &[f64],
    budgets: &[f64],
) -> Vec<BudgetEntry> {
    let mut out = Vec::new();
    for m in methods {
        for &t in t_updates {
            for &b in budgets {
                let sel: Vec<&RunRow> = rows
                    .iter()
                    .filter(|r| &r.method == m && r.t_update == t && r.budget_ms == b)
                    .collect();
                let passes = sel.iter().filter(|r| r.outcome.passed).count();
                let solves: usize = sel.iter().map(|r| r.solve_times.len()).sum();
                let misses: usize = sel.iter().map(|r| r.deadline_misses).sum();
                out.push(BudgetEntry {
                    method: m.name().to_string(),
                    label: m.label(),
                    t_update: t,
                    budget_ms: b,
                    runs: sel.len(),
                    passes,
                    success_rate: 100.0 * passes as f64 / sel.len().max(1) as f64,
                    solves,
                    deadline_misses: misses,
                    deadline_miss_rate: 100.0 * misses as f64 / solves.max(1) as f64,
                });
            }
        }
    }
    out
}

/// One SVG: success rate (left) and deadline-miss rate (right) against the budget on a log axis,
/// a line per formulation and T_update; the unbounded result is given in the legend.
pub fn plot(path: &Path, study: &[BudgetEntry]) -> Result<String> {
    let mut keys: Vec<(&str, f64)> = Vec::new();
    for e in study {
        if !keys.contains(&(e.label.as_str(), e.t_update)) {
            keys.push((e.label.as_str(), e.t_update));
        }
    }
    let several_t = keys.iter().any(|k| k.1 != keys[0].1);
    let series = |value: fn(&BudgetEntry) -> f64| -> Vec<Series> {
        keys.iter()
            .map(|&(label, t)| {
                let sel = || {
                    study
                        .iter()
                        .filter(move |e| e.label == label && e.t_update == t)
                };
                let unbounded = sel()
                    .find(|e| e.budget_ms.is_infinite())
                    .map_or(String::new(), |e| format!(", unbounded {:.1}", value(e)));
                let t_text = if several_t {
                    format!(" T_update {t} s")
                } else {
                    String::new()
                };
                Series {
                    label: format!("{label}{t_text}{unbounded}"),
                    points: sel()
                        .filter(|e| e.budget_ms.is_finite())
                        .map(|e| (e.budget_ms, value(e)))
                        .collect(),
                }
            })
            .collect()
    };
    let success = series(|e| e.success_rate);
    let misses = series(|e| e.deadline_miss_rate);
    let success_axes = Axes {
        title: "Success rate under a per-solve budget",
        x_label: "budget [ms]",
        y_label: "success [%]",
        log_x: true,
        log_y: false,
    };
    let miss_axes = Axes {
        title: "Deadline misses under a per-solve budget",
        x_label: "budget [ms]",
        y_label: "missed solves [%]",
        log_x: true,
        log_y: false,
    };
    line_plot_panels(path, &[(&success_axes, &success), (&miss_axes, &misses)])
}

/// Prints the study as a table.
pub fn print(study: &[BudgetEntry]) {
    println!("real-time budget study (success over the grid, deadline misses over all solves):");
    for e in study {
        let budget = if e.budget_ms.is_finite() {
            format!("{:>7} ms", e.budget_ms)
        } else {
            "unbounded ".to_string()
        };
        println!(
            "  {:<20} T_update {:.2} s budget {budget}: success {:>5.1}% ({}/{}), missed {:>5.1}% ({}/{} solves)",
            e.label,
            e.t_update,
            e.success_rate,
            e.passes,
            e.runs,
            e.deadline_miss_rate,
            e.deadline_misses,
            e.solves
        );
    }
}
