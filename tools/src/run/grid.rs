//! `kmpc run --grid`: the pair over every point of a scenario grid, one run after the other, and
//! the deadline misses over all of them (`grid.csv`, `grid.json`, `report.html`).

use super::launch::Programs;
use super::report::RunReport;
use super::{run_one, RunArgs};
use crate::output::write_atomically;
use crate::sweep::parse_resolution;
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use kmpc_controller::config::MpcConfig;
use kmpc_link::latency::LatencySummary;
use kmpc_vehicle::scenario::GridKind;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One grid point's run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridRow {
    /// The point's run directory, under the grid's (`003-L20-U30`).
    pub dir: String,
    /// L_OBS1 [m].
    pub l_obs1: f64,
    /// U0 [m/s].
    pub u0: f64,
    /// Maneuver passed.
    pub passed: bool,
    /// Controller cycles.
    pub cycles: u64,
    /// Deadline misses.
    pub misses: u64,
    /// Worst response time (state published -> plan published) [ms].
    pub worst_response_ms: f64,
    /// 99th percentile of the response time [ms].
    pub p99_response_ms: f64,
    /// Worst solve time [ms].
    pub worst_solve_ms: f64,
    /// Real-time plant steps that began more than one step late.
    pub step_overruns: u64,
}

/// `grid.json`: the totals over the grid and every point's row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSummary {
    /// Formulation name.
    pub method: String,
    /// T_update [s].
    pub t_update: f64,
    /// The controller's deadline [ms].
    pub deadline_ms: f64,
    /// Runs (grid points).
    pub runs: usize,
    /// Runs whose maneuver passed.
    pub passed: usize,
    /// Controller cycles over all runs.
    pub cycles: u64,
    /// Deadline misses over all runs.
    pub misses: u64,
    /// Worst response time of all runs [ms].
    pub worst_response_ms: f64,
    /// Worst solve time of all runs [ms].
    pub worst_solve_ms: f64,
    /// The plant's step overruns over all runs.
    pub plant_step_overruns: u64,
    /// One row per run.
    pub rows: Vec<GridRow>,
}

impl GridRow {
    /// The row of the point at (`l_obs1`, `u0`) whose run in directory `dir` gave `report`.
    fn new(dir: String, l_obs1: f64, u0: f64, report: &RunReport) -> Self {
        let ms = |name: &str, pick: fn(&LatencySummary) -> f64| {
            report.latency(name).map_or(0.0, pick) / 1e3
        };
        GridRow {
            dir,
            l_obs1,
            u0,
            passed: report.passed(),
            cycles: report.cycles(),
            misses: report.misses(),
            worst_response_ms: ms("response", |h| h.max_us),
            p99_response_ms: ms("response", |h| h.p99_us),
            worst_solve_ms: ms("solve", |h| h.max_us),
            step_overruns: report.plant.counters.step_overruns,
        }
    }
}

impl GridSummary {
    /// The totals over `rows`.
    fn new(method: String, t_update: f64, deadline_ms: f64, rows: Vec<GridRow>) -> Self {
        let worst = |pick: fn(&GridRow) -> f64| rows.iter().map(pick).fold(0.0, f64::max);
        GridSummary {
            method,
            t_update,
            deadline_ms,
            runs: rows.len(),
            passed: rows.iter().filter(|r| r.passed).count(),
            cycles: rows.iter().map(|r| r.cycles).sum(),
            misses: rows.iter().map(|r| r.misses).sum(),
            worst_response_ms: worst(|r| r.worst_response_ms),
            worst_solve_ms: worst(|r| r.worst_solve_ms),
            plant_step_overruns: rows.iter().map(|r| r.step_overruns).sum(),
            rows,
        }
    }

    /// The totals as printed, for the formulation `label`, written under `root`.
    fn print(&self, label: &str, root: &Path) {
        println!(
            "kmpc run --grid: {label} on {} points, T_update {} s, deadline {} ms",
            self.runs, self.t_update, self.deadline_ms
        );
        println!("  passed {}/{}", self.passed, self.runs);
        println!(
            "  deadline misses: {} in {} cycles",
            self.misses, self.cycles
        );
        println!(
            "  worst response {:.3} ms, worst solve {:.3} ms, plant step overruns {}",
            self.worst_response_ms, self.worst_solve_ms, self.plant_step_overruns
        );
        println!(
            "  wrote {}/grid.csv, grid.json and report.html",
            root.display()
        );
    }
}

/// Writes `grid.csv`: one line per point.
fn write_grid_csv(path: &Path, rows: &[GridRow]) -> Result<()> {
    write_atomically(path, |w| {
        writeln!(
            w,
            "l_obs1,u0,passed,cycles,misses,worst_response_ms,p99_response_ms,worst_solve_ms,step_overruns"
        )?;
        for r in rows {
            writeln!(
                w,
                "{},{},{},{},{},{:.4},{:.4},{:.4},{}",
                r.l_obs1,
                r.u0,
                r.passed,
                r.cycles,
                r.misses,
                r.worst_response_ms,
                r.p99_response_ms,
                r.worst_solve_ms,
                r.step_overruns
            )?;
        }
        Ok(())
    })
}

/// Runs the grid; prints and writes the totals.
pub fn run_grid(
    args: &RunArgs,
    programs: &Programs,
    config: &MpcConfig,
    run_id: &str,
    grid: GridKind,
) -> Result<()> {
    let (n_l, n_u) = parse_resolution(&args.resolution)?;
    let points = grid.points(n_l, n_u);
    let root = args.out.join(run_id);
    let bar = ProgressBar::new(points.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs ({eta} left) {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let mut rows: Vec<GridRow> = Vec::with_capacity(points.len());
    for (i, &(l, u0)) in points.iter().enumerate() {
        let id = format!("{run_id}-{i}");
        let scenario = format!("{l}:{u0}");
        let name = format!("{i:03}-L{l}-U{u0}");
        let dir = root.join(&name);
        let Some(report) = bar.suspend(|| run_one(args, programs, config, &id, &scenario, &dir))?
        else {
            bar.abandon_with_message("interrupted");
            eprintln!("kmpc run --grid: interrupted after {i} runs");
            std::process::exit(130);
        };
        rows.push(GridRow::new(name, l, u0, &report));
        let misses: u64 = rows.iter().map(|r| r.misses).sum();
        bar.set_message(format!("{misses} misses so far"));
        bar.inc(1);
    }
    bar.finish_and_clear();
    write_grid_csv(&root.join("grid.csv"), &rows)?;
    let deadline = args.pair.deadline_ms.unwrap_or(config.ocp.t_update * 1e3);
    let summary = GridSummary::new(
        args.pair.method.to_string(),
        config.ocp.t_update,
        deadline,
        rows,
    );
    write_atomically(&root.join("grid.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        Ok(())
    })?;
    crate::html::grid_report(&root, &summary)?;
    summary.print(&args.pair.method.label(), &root);
    Ok(())
}
