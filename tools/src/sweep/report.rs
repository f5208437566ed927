//! Sweep reports: per-run CSV, success summary (with the paper's figures beside ours) and the
//! Table IV style solve-time table.

use super::RunRow;
use crate::stats::quantile;
use kmpc_controller::methods::Formulation;
use kmpc_vehicle::scenario::GridKind;
use serde::{Deserialize, Serialize};

/// Success rate the paper reports for a formulation at T_update = 0.1 s (Fig. 3, Fig. 4).
pub fn paper_success_rate(method: &Formulation) -> Option<f64> {
    match method.name() {
        "lhs-cr100" => Some(63.0),
        "ll" => Some(56.0),
        "ltf" => Some(36.0),
        "ol1-cr100" => Some(27.0),
        "ol2-cr100" => Some(17.0),
        _ => None,
    }
}

/// Table IV of the paper: (difficulty, our method name, mean, max, total) in seconds.
pub const PAPER_TABLE_IV: [(&str, &str, f64, f64, f64); 6] = [
    ("easy", "ll", 0.033, 0.077, 2.27),
    ("easy", "lhs-cr100", 0.018, 0.066, 1.27),
    ("easy", "nl", 0.107, 0.165, 7.35),
    ("hard", "ll", 0.020, 0.066, 1.38),
    ("hard", "lhs-cr100", 0.015, 0.034, 1.03),
    ("hard", "nl", 0.124, 0.394, 8.59),
];

/// The paper's Table IV (mean, max, total) [s] for `method` at `difficulty`, if it has one.
pub fn paper_table_iv(difficulty: &str, method: &str) -> Option<(f64, f64, f64)> {
    PAPER_TABLE_IV
        .iter()
        .find(|row| row.0 == difficulty && row.1 == method)
        .map(|row| (row.2, row.3, row.4))
}

/// Success of one formulation at one T_update over the grid (an entry of `summary.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SummaryEntry {
    /// Command-line name.
    pub method: String,
    /// The paper's name.
    pub label: String,
    /// Execution horizon [s].
    pub t_update: f64,
    /// Runs.
    pub runs: usize,
    /// Passed runs.
    pub passes: usize,
    /// Passed share [%].
    pub success_rate: f64,
    /// The paper's figure at T_update = 0.1 s [%], where it gives one.
    pub paper_success_rate: Option<f64>,
    /// Median solve time over all solves [ms].
    pub solve_median_ms: f64,
    /// Worst solve time [ms].
    pub solve_max_ms: f64,
    /// On the roll plant: runs that failed on wheel lift; absent on the planar plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel_lifts: Option<usize>,
    /// On the roll plant: the largest |LTR| of any axle in any run [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ltr_max: Option<f64>,
}

/// One line of the solve-time table (a row of `solve-times.csv`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SolveTimeRow {
    /// `easy` or `hard`.
    pub difficulty: String,
    /// Command-line name.
    pub method: String,
    /// The paper's name.
    pub label: String,
    /// Scenario L_OBS1 [m].
    pub l_obs1: f64,
    /// Scenario U0 [m/s].
    pub u0: f64,
    /// Pass or fail of that run.
    pub passed: bool,
    /// Solves in the run.
    pub solves: usize,
    /// Mean solve time [s].
    pub mean: f64,
    /// Median [s].
    pub p50: f64,
    /// 99th percentile [s].
    pub p99: f64,
    /// Worst [s].
    pub max: f64,
    /// Sum over the run [s].
    pub total: f64,
    /// Mean solve time relative to the first KMPC formulation's at the same point (e.g. the
    /// NL-MPC / KMPC ratio); absent when the sweep has no KMPC formulation.
    pub mean_vs_kmpc: Option<f64>,
    /// The paper's mean (Table IV) [s], where it gives one.
    pub paper_mean: Option<f64>,
    /// The paper's worst [s].
    pub paper_max: Option<f64>,
    /// The paper's total per trajectory [s].
    pub paper_total: Option<f64>,
}

/// Success per formulation and T_update, in the order given.
/// The paper's figures are given beside ours only on the paper grid, where the paper measured them.
pub fn summarise(
    rows: &[RunRow],
    methods: &[Formulation],
    t_updates: &[f64],
    grid: GridKind,
) -> Vec<SummaryEntry> {
    let mut out = Vec::new();
    for m in methods {
        for &t in t_updates {
            let sel: Vec<&RunRow> = rows
                .iter()
                .filter(|r| &r.method == m && r.t_update == t)
                .collect();
            let passes = sel.iter().filter(|r| r.outcome.passed).count();
            let times: Vec<f64> = sel
                .iter()
                .flat_map(|r| r.solve_times.iter().copied())
                .collect();
            out.push(SummaryEntry {
                method: m.name().to_string(),
                label: m.label(),
                t_update: t,
                runs: sel.len(),
                passes,
                success_rate: 100.0 * passes as f64 / sel.len().max(1) as f64,
                paper_success_rate: if (t - 0.1).abs() < 1e-9 && grid == GridKind::Paper {
                    paper_success_rate(m)
                } else {
                    None
                },
                solve_median_ms: quantile(&times, 0.5) * 1e3,
                solve_max_ms: times.iter().copied().fold(0.0, f64::max) * 1e3,
                wheel_lifts: sel.iter().any(|r| r.roll.is_some()).then(|| {
                    sel.iter()
                        .filter(|r| r.outcome.failure == "wheel-lift")
                        .count()
                }),
                ltr_max: sel
                    .iter()
                    .filter_map(|r| r.roll.map(|p| p[0].max(p[1])))
                    .reduce(f64::max),
            });
        }
    }
    out
}

/// The easy point (longest distance, lowest speed) and the hard point: the shortest
/// time-to-gate L_OBS1 / U0 that the first formulation still passes at the first T_update (a
/// failed run stops early, so its solve times would not describe a whole maneuver); the hardest
/// corner when it passes nowhere.
pub fn easy_and_hard(points: &[(f64, f64)], rows: &[RunRow]) -> ((f64, f64), (f64, f64)) {
    let l_max = points.iter().map(|p| p.0).fold(f64::MIN, f64::max);
    let l_min = points.iter().map(|p| p.0).fold(f64::MAX, f64::min);
    let u_max = points.iter().map(|p| p.1).fold(f64::MIN, f64::max);
    let u_min = points.iter().map(|p| p.1).fold(f64::MAX, f64::min);
    let first = rows.first().map(|r| (r.method.clone(), r.t_update));
    let hard = rows
        .iter()
        .filter(|r| Some((r.method.clone(), r.t_update)) == first && r.outcome.passed)
        .map(|r| (r.l_obs1, r.u0))
        .min_by(|a, b| (a.0 / a.1).total_cmp(&(b.0 / b.1)))
        .unwrap_or((l_min, u_max));
    ((l_max, u_min), hard)
}

/// Table IV style statistics of the runs at the easy and hard points (first T_update only; the
/// first plant draw under `--perturb`).
pub fn solve_time_table(rows: &[RunRow], easy: (f64, f64), hard: (f64, f64)) -> Vec<SolveTimeRow> {
    let first_t = rows.first().map_or(0.0, |r| r.t_update);
    let mut out = Vec::new();
    for (difficulty, (l, u0)) in [("easy", easy), ("hard", hard)] {
        for r in rows
            .iter()
            .filter(|r| r.t_update == first_t && r.l_obs1 == l && r.u0 == u0 && r.draw == 0)
        {
            let t = &r.solve_times;
            let total: f64 = t.iter().sum();
            let paper = paper_table_iv(difficulty, r.method.name());
            out.push(SolveTimeRow {
                difficulty: difficulty.to_string(),
                method: r.method.name().to_string(),
                label: r.method.label(),
                l_obs1: l,
                u0,
                passed: r.outcome.passed,
                solves: t.len(),
                mean: total / t.len().max(1) as f64,
                p50: quantile(t, 0.5),
                p99: quantile(t, 0.99),
                max: t.iter().copied().fold(0.0, f64::max),
                total,
                mean_vs_kmpc: None,
                paper_mean: paper.map(|p| p.0),
                paper_max: paper.map(|p| p.1),
                paper_total: paper.map(|p| p.2),
            });
        }
    }
    let kmpc_mean = |difficulty: &str| {
        rows.iter()
            .find(|r| matches!(r.method, Formulation::Koopman(_)))
            .and_then(|k| {
                out.iter()
                    .find(|o| o.difficulty == difficulty && o.method == k.method.name())
            })
            .map(|o| o.mean)
    };
    let reference: Vec<Option<f64>> = out.iter().map(|o| kmpc_mean(&o.difficulty)).collect();
    for (row, kmpc) in out.iter_mut().zip(reference) {
        row.mean_vs_kmpc = kmpc.filter(|&k| k > 0.0).map(|k| row.mean / k);
    }
    out
}

/// Prints the success summary and the solve-time table with the paper's figures beside ours.
pub fn print_summary(summary: &[SummaryEntry], table: &[SolveTimeRow], grid: GridKind) {
    println!("success over the {grid:?} grid (ours | paper, Table III grid at T_update 0.1 s):");
    for e in summary {
        let paper = e
            .paper_success_rate
            .map_or("-".to_string(), |p| format!("{p:.0}%"));
        println!(
            "  {:<20} T_update {:.2} s: {:>5.1}% ({}/{}) | {:>4}   solve median {:.3} ms, max {:.3} ms",
            e.label, e.t_update, e.success_rate, e.passes, e.runs, paper, e.solve_median_ms, e.solve_max_ms
        );
        if let (Some(lifts), Some(ltr)) = (e.wheel_lifts, e.ltr_max) {
            println!(
                "  {:<20} wheel lifts {lifts}/{}, largest |LTR| {ltr:.3}",
                "", e.runs
            );
        }
    }
    println!("solve times per trajectory (Table IV style; ours in ms, the paper's in brackets):");
    for r in table {
        let ratio = r
            .mean_vs_kmpc
            .map_or(String::new(), |x| format!(" {x:>5.1}x KMPC"));
        let paper = match (r.paper_mean, r.paper_max, r.paper_total) {
            (Some(mean), Some(max), Some(total)) => format!(
                " [paper mean {:.0} max {:.0} total {:.0}]",
                mean * 1e3,
                max * 1e3,
                total * 1e3
            ),
            _ => String::new(),
        };
        println!(
            "  {:<4} L {:>4.1} m U0 {:>4.1} m/s {:<20} mean {:>7.3} p50 {:>7.3} p99 {:>7.3} max {:>7.3} total {:>8.2} ({}){ratio}{paper}",
            r.difficulty,
            r.l_obs1,
            r.u0,
            r.label,
            r.mean * 1e3,
            r.p50 * 1e3,
            r.p99 * 1e3,
            r.max * 1e3,
            r.total * 1e3,
            if r.passed { "pass" } else { "fail" }
        );
    }
}
