//! What a finished sweep writes beside `runs.csv`: the budget study (with `--budget-ms`),
//! `summary.json`, the solve-time table, the success maps and curves, the CR study, the
//! robustness study (with `--perturb`) and `report.html`. The same for a sweep run in one piece
//! and for one merged from shards (`kmpc sweep merge`), from the sweep's settings and rows.

use super::budget::{self, BudgetEntry};
use super::perturb::{Design, PerturbSpec};
use super::runs::RunRow;
use super::shard::SweepSettings;
use super::{cr_study, parse_resolution, plots, report, robustness};
use crate::html::{self, Figure};
use crate::output::{write_atomically, write_csv};
use anyhow::{anyhow, Context, Result};
use kmpc_controller::methods::Formulation;
use kmpc_vehicle::scenario::GridKind;
use std::path::Path;

/// A sweep's shape, as its outputs need it: formulations, T_update, budgets, grid and points,
/// perturbations.
pub struct Layout {
    /// Formulations, in order.
    pub methods: Vec<Formulation>,
    /// Execution horizons [s].
    pub t_update: Vec<f64>,
    /// Budgets [ms] (`[inf]` for the plain sweep).
    pub budgets: Vec<f64>,
    /// True when `--budget-ms` was given (a budget study).
    pub budget_study: bool,
    /// The grid.
    pub grid: GridKind,
    /// `N_LxN_U`.
    pub resolution: String,
    /// Its points (L_OBS1, U0).
    pub points: Vec<(f64, f64)>,
    /// The plant perturbations.
    pub perturb: PerturbSpec,
    /// `--draws` (with `perturb`): draws per scenario point, or levels per knob of a grid.
    pub draws: usize,
    /// How the draws cover the ranges.
    pub design: Design,
    /// The plant: `planar`, `roll (dynamic)` or `roll (quasi-static)`.
    pub plant: String,
    /// The wheel-lift threshold |LTR| on the roll plant.
    pub wheel_lift_ltr: f64,
}

impl Layout {
    /// The layout of the sweep `settings` describe (checked: they may come from a file).
    pub fn from_settings(s: &SweepSettings) -> Result<Self> {
        let methods = s
            .methods
            .iter()
            .map(|m| {
                m.parse::<Formulation>()
                    .map_err(|e| anyhow!("sweep.json: {e}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let (n_l, n_u) = parse_resolution(&s.resolution)?;
        let budgets = s
            .budget_ms
            .iter()
            .map(|b| budget::parse_budget_ms(b).map_err(|e| anyhow!("sweep.json: {e}")))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            methods,
            t_update: s.t_update.clone(),
            budget_study: !budgets.is_empty(),
            budgets: if budgets.is_empty() {
                vec![f64::INFINITY]
            } else {
                budgets
            },
            grid: s.grid,
            resolution: s.resolution.clone(),
            points: s.grid.points(n_l, n_u),
            perturb: s.perturb.clone(),
            draws: s.draws,
            design: s.design,
            plant: s.plant.clone(),
            wheel_lift_ltr: s.wheel_lift_ltr,
        })
    }

    /// One line on what the sweep ran: formulations, grid, resolution, T_update, budgets,
    /// perturbations.
    pub fn describe(&self) -> String {
        let labels: Vec<String> = self.methods.iter().map(|m| m.label()).collect();
        let budgets = if self.budget_study {
            format!(", budgets {:?} ms", self.budgets)
        } else {
            String::new()
        };
        let perturb = if self.perturb.is_empty() {
            String::new()
        } else {
            let ranges: Vec<String> = self
                .perturb
                .ranges
                .iter()
                .map(|r| format!("{} {}..{}", r.knob, r.lo, r.hi))
                .collect();
            let count = self
                .perturb
                .draw_count(self.design, self.draws)
                .unwrap_or(0);
            let design = match self.design {
                Design::LatinHypercube => "Latin hypercube".to_string(),
                Design::Grid => format!("grid of {} levels per varied knob", self.draws),
            };
            format!(
                ", plant perturbed ({}), {count} draws per point ({design})",
                ranges.join(", "),
            )
        };
        let plant = if self.plant == "planar" {
            String::new()
        } else {
            format!(
                " on the {} plant (wheel lift at |LTR| {})",
                self.plant, self.wheel_lift_ltr
            )
        };
        format!(
            "{} over the {:?} grid at {} ({} points){plant}, T_update {:?} s{budgets}{perturb}",
            labels.join(", "),
            self.grid,
            self.resolution,
            self.points.len(),
            self.t_update,
        )
    }
}

/// The budget study of `rows` (`budget-study.csv`, `budget-study.svg`, printed); its entries and
/// its figure.
fn write_budget_study(
    out: &Path,
    layout: &Layout,
    rows: &[RunRow],
) -> Result<(Vec<BudgetEntry>, Figure)> {
    let study = budget::summarise(rows, &layout.methods, &layout.t_update, &layout.budgets);
    write_atomically(&out.join("budget-study.csv"), |w| write_csv(w, &study))?;
    let svg = budget::plot(&out.join("budget-study.svg"), &study)?;
    budget::print(&study);
    let figure = Figure::new(
        "Success and deadline misses against the per-solve budget",
        "budget-study.svg",
        svg,
    );
    Ok((study, figure))
}

/// `map-<method>-tu<T>.svg` of the unbounded `rows`, one per formulation and T_update (Fig. 3
/// and Fig. 4), as written and as figures of the report.
fn success_maps(out: &Path, layout: &Layout, rows: &[RunRow]) -> Result<Vec<Figure>> {
    let mut maps = Vec::new();
    for m in &layout.methods {
        for &t in &layout.t_update {
            let name = format!("map-{}-tu{t}.svg", m.name());
            let cells: Vec<_> = rows
                .iter()
                .filter(|r| &r.method == m && r.t_update == t)
                .collect();
            let svg = plots::success_map(&out.join(&name), &m.label(), t, layout.grid, &cells)?;
            maps.push(Figure::new(
                format!("{}, T_update = {t} s", m.label()),
                &name,
                svg,
            ));
        }
    }
    Ok(maps)
}

/// The robustness study of the unbounded `rows` (`robustness.csv`, one plot per varied knob,
/// printed); its bins and figures.
fn write_robustness(
    out: &Path,
    layout: &Layout,
    rows: &[RunRow],
) -> Result<(Vec<robustness::RobustnessBin>, Vec<Figure>)> {
    let bins = robustness::summarise(rows, &layout.perturb, &layout.methods, &layout.t_update);
    remove_stale_robustness(out)?;
    if bins.is_empty() {
        return Ok((bins, Vec::new()));
    }
    write_atomically(&out.join("robustness.csv"), |w| write_csv(w, &bins))?;
    let mut figures = Vec::new();
    for knob in robustness::knobs(&bins) {
        let svg = robustness::plot(out, &knob, &bins)?;
        figures.push(Figure::new(
            format!("Success against {knob} under plant mismatch"),
            &format!("robustness-{knob}.svg"),
            svg,
        ));
    }
    robustness::print(&bins);
    Ok((bins, figures))
}

/// Removes the robustness files an earlier sweep left in `out` (`--restart`, a merge into a
/// used directory), so the report never shows another sweep's study.
fn remove_stale_robustness(out: &Path) -> Result<()> {
    let entries =
        std::fs::read_dir(out).with_context(|| format!("cannot list {}", out.display()))?;
    for entry in entries.filter_map(|e| e.ok()) {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == "robustness.csv" || (name.starts_with("robustness-") && name.ends_with(".svg")) {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("cannot remove {}", entry.path().display()))?;
        }
    }
    Ok(())
}

/// Writes everything but `runs.csv` for the finished sweep `layout` with `rows` into `out`, and
/// prints the summary.
pub fn write_outputs(out: &Path, layout: &Layout, rows: &[RunRow]) -> Result<()> {
    let mut figures = Vec::new();
    let mut study = Vec::new();
    if layout.budget_study {
        let figure;
        (study, figure) = write_budget_study(out, layout, rows)?;
        figures.push(figure);
    }
    let description = layout.describe();
    // The plain outputs describe the unbounded runs (all of them without --budget-ms).
    let rows: Vec<RunRow> = rows
        .iter()
        .filter(|r| r.budget_ms.is_infinite())
        .cloned()
        .collect();
    if rows.is_empty() {
        let tables = html::SweepTables {
            description,
            summary: &[],
            solve_times: &[],
            budget: &study,
            robustness: &[],
        };
        html::sweep_report(out, &tables, &[], &figures)?;
        println!("wrote the budget study to {}", out.display());
        return Ok(());
    }
    let summary = report::summarise(&rows, &layout.methods, &layout.t_update, layout.grid);
    write_atomically(&out.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        Ok(())
    })?;
    let (easy, hard) = report::easy_and_hard(&layout.points, &rows);
    let table = report::solve_time_table(&rows, easy, hard);
    write_atomically(&out.join("solve-times.csv"), |w| write_csv(w, &table))?;
    let maps = success_maps(out, layout, &rows)?;
    let svg = plots::success_vs_t_update(&out.join("success-vs-tupdate.svg"), &summary)?;
    figures.insert(
        0,
        Figure::new(
            "Success rate against T_update",
            "success-vs-tupdate.svg",
            svg,
        ),
    );
    report::print_summary(&summary, &table, layout.grid);
    let (bins, robustness_figures) = write_robustness(out, layout, &rows)?;
    figures.extend(robustness_figures);
    let cr_rows = cr_study::summarise(&summary);
    if !cr_rows.is_empty() {
        write_atomically(&out.join("cr-study.csv"), |w| write_csv(w, &cr_rows))?;
        let svg = cr_study::plot(&out.join("cr-study.svg"), &cr_rows)?;
        figures.push(Figure::new(
            "Success of the fixed LHS models against their CR, per T_update",
            "cr-study.svg",
            svg,
        ));
        for line in cr_study::best_lines(&cr_rows) {
            println!("{line}");
        }
    }
    let tables = html::SweepTables {
        description,
        summary: &summary,
        solve_times: &table,
        budget: &study,
        robustness: &bins,
    };
    html::sweep_report(out, &tables, &maps, &figures)?;
    println!(
        "wrote {} runs and report.html to {}",
        rows.len(),
        out.display()
    );
    Ok(())
}
