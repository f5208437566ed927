//! `kmpc report DIR`: (re)writes `report.html` of an output directory from the files in it,
//! read through their serde types: a run (`report.json`), a grid run (`grid.json`, and each
//! point's directory), a soak (`soak.json`), a benchmark (`bench.json`) or a sweep
//! (`summary.json`, `solve-times.csv`, `budget-study.csv`). The plots made from those files are
//! drawn again (in today's colours); the others (success maps, `soak.svg`) are inlined as found.

use super::{bench_report, grid_report, soak_report, sweep_report, Figure, SweepTables};
use crate::bench::{BenchReport, BENCH_REPORT_FILE};
use crate::output::read_csv;
use crate::run::report::{RunReport, RUN_REPORT_FILE};
use crate::run::GridSummary;
use crate::soak::summary::{SoakSummary, SOAK_REPORT_FILE};
use crate::sweep::budget::{self, BudgetEntry};
use crate::sweep::report::{SolveTimeRow, SummaryEntry};
use crate::sweep::robustness::RobustnessBin;
use anyhow::{bail, Context, Result};
use clap::Args;
use kmpc_controller::config::MpcConfig;
use kmpc_link::pair_config::{PairConfig, PAIR_CONFIG_FILE};
use kmpc_link::run_dir::{read_json, read_toml};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// Options of `kmpc report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Output directories of `kmpc run`, `run --grid`, `sweep`, `soak` or `bench`.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
}

/// Runs `kmpc report`.
pub fn run(args: &ReportArgs) -> Result<()> {
    for dir in &args.dirs {
        let path = rebuild(dir)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// Writes `dir/report.html` from the files of `dir`; returns its path.
pub fn rebuild(dir: &Path) -> Result<PathBuf> {
    let has = |name: &str| dir.join(name).is_file();
    if has(RUN_REPORT_FILE) {
        rebuild_run(dir)?;
        Ok(dir.join(super::REPORT_FILE))
    } else if has("grid.json") {
        rebuild_grid(dir)
    } else if has(SOAK_REPORT_FILE) {
        let summary: SoakSummary = read_json(&dir.join(SOAK_REPORT_FILE))?;
        let figure = inlined(
            dir,
            "soak.svg",
            "Response, solve, end-to-end and IPC p99 per minute; resident memory",
        )?;
        let mut figures = vec![figure];
        let records = [
            "faults.csv",
            "plant-watchdog.csv",
            "plant-plans.csv",
            "maneuvers.csv",
        ];
        if summary.chaos.is_some() && records.iter().all(|f| has(f)) {
            // The records are all there (a run directory, not a copy without them): redraw.
            crate::soak::chaos::redraw_timeline(dir, &summary)?;
        }
        if has("chaos-timeline.svg") {
            figures.push(inlined(
                dir,
                "chaos-timeline.svg",
                "Faults and what followed them",
            )?);
        }
        let figures: Vec<&Figure> = figures.iter().collect();
        soak_report(dir, &summary, &figures, &summary.verdict_line)
    } else if has(BENCH_REPORT_FILE) {
        let report: BenchReport = read_json(&dir.join(BENCH_REPORT_FILE))?;
        let text = format!("Rebuilt from {}.", dir.join(BENCH_REPORT_FILE).display());
        bench_report(dir, &text, &report.machine, &report.rows)
    } else if has("summary.json") || has("budget-study.csv") {
        rebuild_sweep(dir)
    } else {
        bail!(
            "{}: no report.json, grid.json, soak.json, bench.json, summary.json or \
             budget-study.csv: not an output directory of kmpc run, sweep, soak or bench",
            dir.display()
        )
    }
}

/// The run directory `dir`: its plots again and its page.
fn rebuild_run(dir: &Path) -> Result<()> {
    let report: RunReport = read_json(&dir.join(RUN_REPORT_FILE))?;
    let pair: PairConfig = read_toml(&dir.join(PAIR_CONFIG_FILE))?;
    let config: MpcConfig = read_toml(&dir.join("controller.toml"))?;
    let params = pair.params()?;
    crate::run::write_run_report(
        dir,
        &report,
        pair.scenario_config(),
        &params,
        config.ocp.u_min,
    )
}

/// The grid root `dir`: every point's page, then the grid's.
fn rebuild_grid(dir: &Path) -> Result<PathBuf> {
    let summary: GridSummary = read_json(&dir.join("grid.json"))?;
    for row in &summary.rows {
        let run = dir.join(&row.dir);
        if !run.join(RUN_REPORT_FILE).is_file() {
            bail!(
                "{}: grid.json names the point directory `{}`, which has no {RUN_REPORT_FILE}",
                dir.display(),
                row.dir
            );
        }
        rebuild_run(&run)?;
    }
    grid_report(dir, &summary)
}

/// The sweep directory `dir`: the tables it has, the curves drawn again, the maps as found.
fn rebuild_sweep(dir: &Path) -> Result<PathBuf> {
    let summary: Vec<SummaryEntry> = read_if_there(dir, "summary.json", read_json_file)?;
    let solve_times: Vec<SolveTimeRow> = read_if_there(dir, "solve-times.csv", read_csv)?;
    let study: Vec<BudgetEntry> = read_if_there(dir, "budget-study.csv", read_csv)?;
    let robustness: Vec<RobustnessBin> = read_if_there(dir, "robustness.csv", read_csv)?;
    let mut maps = Vec::new();
    for name in svg_files(dir, "map-")? {
        let caption = name.trim_end_matches(".svg").to_string();
        maps.push(inlined(dir, &name, &caption)?);
    }
    let mut figures = Vec::new();
    if !summary.is_empty() {
        let file = "success-vs-tupdate.svg";
        let svg = crate::sweep::plots::success_vs_t_update(&dir.join(file), &summary)?;
        figures.push(Figure::new("Success rate against T_update", file, svg));
    }
    if !study.is_empty() {
        let file = "budget-study.svg";
        let svg = budget::plot(&dir.join(file), &study)?;
        figures.push(Figure::new(
            "Success and deadline misses against the per-solve budget",
            file,
            svg,
        ));
    }
    for name in svg_files(dir, "robustness-")? {
        let knob = name
            .trim_start_matches("robustness-")
            .trim_end_matches(".svg");
        let caption = format!("Success against {knob} under plant mismatch");
        figures.push(inlined(dir, &name, &caption)?);
    }
    let tables = SweepTables {
        description: format!("Rebuilt from the files of {}.", dir.display()),
        summary: &summary,
        solve_times: &solve_times,
        budget: &study,
        robustness: &robustness,
    };
    sweep_report(dir, &tables, &maps, &figures)
}

/// The rows of `dir/name` read by `read`, or none when the file is not there.
fn read_if_there<T>(dir: &Path, name: &str, read: fn(&Path) -> Result<Vec<T>>) -> Result<Vec<T>> {
    let path = dir.join(name);
    if path.is_file() {
        read(&path)
    } else {
        Ok(Vec::new())
    }
}

/// A JSON array of `T`.
fn read_json_file<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>> {
    Ok(read_json(path)?)
}

/// The `.svg` files of `dir` whose names start with `prefix`, in name order.
fn svg_files(dir: &Path, prefix: &str) -> Result<Vec<String>> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot list {}", dir.display()))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.starts_with(prefix) && n.ends_with(".svg"))
        .collect();
    names.sort();
    Ok(names)
}

/// The SVG file `dir/name` as a figure; an error names the file.
fn inlined(dir: &Path, name: &str, caption: &str) -> Result<Figure> {
    let path = dir.join(name);
    let svg = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    if !svg.trim_start().starts_with("<svg") && !svg.trim_start().starts_with("<?xml") {
        bail!("{}: not an SVG file", path.display());
    }
    if let Some(active) = active_content(&svg) {
        bail!(
            "{}: the SVG holds active content ({active}); a report inlines only plain drawings",
            path.display()
        );
    }
    Ok(Figure::new(caption, name, svg))
}

/// The first construct of `svg` that a browser would run or load (a script, an event handler, a
/// foreign object, a `javascript:` link, an external reference), if any. The plots kmpc draws
/// have none; an SVG read back from a directory is checked before it is inlined.
fn active_content(svg: &str) -> Option<&'static str> {
    let lower = svg.to_ascii_lowercase();
    let tags = [
        ("<script", "a script"),
        ("<foreignobject", "a foreign object"),
    ];
    let refs = [
        ("javascript:", "a javascript: link"),
        ("href=\"http", "an external link"),
    ];
    if let Some((_, what)) = tags
        .iter()
        .chain(&refs)
        .find(|(needle, _)| lower.contains(needle))
    {
        return Some(what);
    }
    // Event handlers: ` onload=`, ` onclick =`, ... inside a tag.
    lower
        .match_indices(" on")
        .any(|(i, _)| {
            let rest = &lower[i + 3..];
            let name_len = rest.bytes().take_while(u8::is_ascii_alphabetic).count();
            name_len > 0 && rest[name_len..].trim_start().starts_with('=')
        })
        .then_some("an event handler")
}

#[cfg(test)]
mod tests {
    use super::active_content;

    #[test]
    fn active_svg_content_is_found() {
        let plain = r##"<svg width="10" height="10"><text x="1">success on the grid = 3</text>
            <polyline points="0,0 1,1" stroke="#000"/></svg>"##;
        assert_eq!(active_content(plain), None);
        for (svg, what) in [
            ("<svg><SCRIPT>alert(1)</SCRIPT></svg>", "a script"),
            ("<svg><foreignObject/></svg>", "a foreign object"),
            (
                r#"<svg><a href="javascript:x()"/></svg>"#,
                "a javascript: link",
            ),
            (
                r#"<svg><image href="https://x/y.png"/></svg>"#,
                "an external link",
            ),
            (r#"<svg onload="x()"></svg>"#, "an event handler"),
            (r#"<svg><rect onClick = "x()"/></svg>"#, "an event handler"),
        ] {
            assert_eq!(active_content(svg), Some(what), "{svg}");
        }
    }
}
