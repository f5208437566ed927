//! The report of a `kmpc bench` directory: the solve-time table per formulation and backend,
//! with the machine's load and steal time during the timing.

use super::Page;
use crate::bench::BenchRow;
use crate::machine::MachineState;
use anyhow::Result;
use std::path::{Path, PathBuf};

/// Writes `dir/report.html` for a benchmark: `description` (what was timed, one line), the
/// `machine`'s state and the `rows`; returns its path.
pub fn bench_report(
    dir: &Path,
    description: &str,
    machine: &MachineState,
    rows: &[BenchRow],
) -> Result<PathBuf> {
    let mut page = Page::new("kmpc bench");
    page.paragraph(description);
    let load = |l: Option<f64>| l.map_or("?".to_string(), |l| format!("{l:.2}"));
    let steal: Vec<String> = machine
        .steal_pct
        .iter()
        .enumerate()
        .map(|(cpu, s)| format!("cpu{cpu} {s:.2} %"))
        .collect();
    page.heading(2, "Machine");
    page.key_values(
        "The machine during the timing (a figure measured while the host steals measures the host)",
        &[
            ("load average at the start", load(machine.load_start)),
            ("load average at the end", load(machine.load_end)),
            (
                "host steal time per CPU",
                if steal.is_empty() {
                    "?".to_string()
                } else {
                    steal.join(", ")
                },
            ),
        ],
    );
    page.heading(2, "Solve times");
    let f = |v: f64| format!("{v:.3}");
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.label.clone(),
                r.backend.clone(),
                r.solves.to_string(),
                f(r.mean_ms),
                f(r.p50_ms),
                f(r.p90_ms),
                f(r.p99_ms),
                f(r.max_ms),
                format!("{:.2}", r.iterations_mean),
                format!("{}", r.iterations_max),
                format!("{:.2}", r.iterations_cold_mean),
                r.cap_hits.to_string(),
                r.failed.to_string(),
                format!("{:.3}", r.p50_ratio),
            ]
        })
        .collect();
    page.table(
        "Solve time per formulation and backend [ms]",
        &[
            "method",
            "backend",
            "solves",
            "mean",
            "p50",
            "p90",
            "p99",
            "max",
            "iterations mean",
            "iterations max",
            "cold iterations mean",
            "cap hits",
            "failed",
            "p50 / first p50",
        ],
        &table,
    );
    page.write(dir)
}
