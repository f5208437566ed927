//! The robustness study of a perturbed sweep: success per formulation against each varied
//! mismatch knob (friction, delay, noise, ...), in equal-width bins of the knob's range, with
//! the failure kinds per bin (`robustness.csv`, `robustness-<knob>.svg`, printed).

use super::perturb::PerturbSpec;
use super::runs::RunRow;
use crate::plot::{line_plot, Axes, Series};
use anyhow::Result;
use kmpc_controller::methods::Formulation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Bins per knob range.
pub const BINS: usize = 5;

/// Success of one formulation at one T_update in one bin of one knob (a row of
/// `robustness.csv`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RobustnessBin {
    /// The knob.
    pub knob: String,
    /// Lower edge of the bin.
    pub lo: f64,
    /// Upper edge of the bin.
    pub hi: f64,
    /// Command-line name of the formulation.
    pub method: String,
    /// The paper's name.
    pub label: String,
    /// Execution horizon [s].
    pub t_update: f64,
    /// Runs whose knob value lies in the bin.
    pub runs: usize,
    /// Of which passed.
    pub passes: usize,
    /// Passed share [%].
    pub success_rate: f64,
    /// Failures by kind, `kind count` separated by `; ` (most frequent first).
    pub failures: String,
}

/// The bins of every varied knob of `spec`, per formulation and T_update, over the unbounded
/// `rows`.
pub fn summarise(
    rows: &[RunRow],
    spec: &PerturbSpec,
    methods: &[Formulation],
    t_updates: &[f64],
) -> Vec<RobustnessBin> {
    let mut out = Vec::new();
    for range in spec.varied() {
        let knob = range.knob();
        let width = (range.hi - range.lo) / BINS as f64;
        let bin_of = |v: f64| (((v - range.lo) / width).floor() as usize).min(BINS - 1);
        // Edge i of the bins, computed so that round edges print round (1.8, not 1.7999..).
        let edge = |i: usize| range.lo + (range.hi - range.lo) * i as f64 / BINS as f64;
        for m in methods {
            for &t in t_updates {
                let mut bins: Vec<(usize, usize, BTreeMap<String, usize>)> =
                    vec![(0, 0, BTreeMap::new()); BINS];
                for r in rows
                    .iter()
                    .filter(|r| &r.method == m && r.t_update == t && r.budget_ms.is_infinite())
                {
                    let bin = &mut bins[bin_of(r.mismatch.get(knob))];
                    bin.0 += 1;
                    if r.outcome.passed {
                        bin.1 += 1;
                    } else {
                        *bin.2.entry(r.outcome.failure.clone()).or_default() += 1;
                    }
                }
                for (i, (runs, passes, kinds)) in bins.into_iter().enumerate() {
                    out.push(RobustnessBin {
                        knob: range.knob.clone(),
                        lo: edge(i),
                        hi: edge(i + 1),
                        method: m.name().to_string(),
                        label: m.label(),
                        t_update: t,
                        runs,
                        passes,
                        success_rate: 100.0 * passes as f64 / runs.max(1) as f64,
                        failures: failure_list(kinds),
                    });
                }
            }
        }
    }
    out
}

/// `kind count; kind count` with the most frequent kind first.
fn failure_list(kinds: BTreeMap<String, usize>) -> String {
    let mut kinds: Vec<(String, usize)> = kinds.into_iter().collect();
    kinds.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    kinds
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The knobs the bins cover, in order.
pub fn knobs(bins: &[RobustnessBin]) -> Vec<String> {
    let mut names: Vec<String> = Vec::new();
    for b in bins {
        if !names.contains(&b.knob) {
            names.push(b.knob.clone());
        }
    }
    names
}

/// `robustness-<knob>.svg`: success against the knob's bin centres, one line per formulation
/// (and T_update when there are several); returns the SVG.
pub fn plot(dir: &Path, knob: &str, bins: &[RobustnessBin]) -> Result<String> {
    let mine: Vec<&RobustnessBin> = bins.iter().filter(|b| b.knob == knob).collect();
    let several_t = mine.iter().any(|b| b.t_update != mine[0].t_update);
    let mut series: Vec<Series> = Vec::new();
    for b in &mine {
        let label = if several_t {
            format!("{}, T_update {} s", b.label, b.t_update)
        } else {
            b.label.clone()
        };
        if b.runs == 0 {
            continue;
        }
        let point = ((b.lo + b.hi) / 2.0, b.success_rate);
        match series.iter_mut().find(|s| s.label == label) {
            Some(s) => s.points.push(point),
            None => series.push(Series {
                label,
                points: vec![point],
            }),
        }
    }
    let describe = kmpc_vehicle::mismatch::Knob::from_name(knob).map_or("", |k| k.describe());
    let title = format!("Success against {knob} ({BINS} bins of its range)");
    let x_label = format!("{knob}: {describe}");
    let axes = Axes {
        title: &title,
        x_label: &x_label,
        y_label: "success [%]",
        log_x: false,
        log_y: false,
    };
    line_plot(&dir.join(format!("robustness-{knob}.svg")), &axes, &series)
}

/// Prints the bins, one line per formulation and knob.
pub fn print(bins: &[RobustnessBin]) {
    println!("robustness (success per bin of each perturbed knob; runs in brackets):");
    let mut i = 0;
    while i < bins.len() {
        let first = &bins[i];
        let line: Vec<&RobustnessBin> = bins[i..]
            .iter()
            .take_while(|b| {
                b.knob == first.knob && b.method == first.method && b.t_update == first.t_update
            })
            .collect();
        let cells: Vec<String> = line
            .iter()
            .map(|b| {
                format!(
                    "{:.3}..{:.3}: {:>5.1}% ({})",
                    b.lo, b.hi, b.success_rate, b.runs
                )
            })
            .collect();
        println!(
            "  {:<10} {:<20} T_update {:.2} s  {}",
            first.knob,
            first.label,
            first.t_update,
            cells.join("  ")
        );
        i += line.len();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(mu: f64, passed: bool) -> RunRow {
        crate::sweep::runs::sample_row(0, mu, passed)
    }

    #[test]
    fn bins_count_runs_by_the_knob_value_and_name_the_failures() {
        let spec = PerturbSpec::parse("mu=0.5..1.0,mass=1.1").unwrap();
        let rows = vec![
            row(0.5, false),
            row(0.55, false),
            row(0.61, true),
            row(0.99, true),
            row(1.0, true),
        ];
        let method: Formulation = "lhs-cr70".parse().unwrap();
        let bins = summarise(&rows, &spec, &[method], &[0.1]);
        assert_eq!(bins.len(), BINS, "one knob varies");
        assert_eq!(bins[0].runs, 2);
        assert_eq!(bins[0].failures, "lane 2");
        assert_eq!(bins[0].success_rate, 0.0);
        assert_eq!((bins[1].runs, bins[1].passes), (1, 1));
        assert_eq!(
            (bins[4].runs, bins[4].passes),
            (2, 2),
            "the upper end is in the last bin"
        );
        assert!((bins[4].lo - 0.9).abs() < 1e-12 && (bins[4].hi - 1.0).abs() < 1e-12);
    }
}
