//! `kmpc sweep`: closed-loop runs of MPC formulations over the scenario grid of Table III (or
//! the frontier grid), on both cores, with success maps (Fig. 3, Fig. 4), the success rate across
//! T_update (Fig. 3D), a solve-time table (Table IV) and, for two or more fixed LHS models, the
//! CR x T_update study ([`cr_study`]).

pub mod budget;
pub mod cr_study;
pub mod plots;
pub mod report;

use self::budget::BudgetEntry;
use crate::formulation_args::FormulationArgs;
use crate::html::{self, Figure};
use crate::output::write_atomically;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use kmpc_controller::closed_loop::{
    run_closed_loop, run_closed_loop_with_budget, ClosedLoopOptions,
};
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::scenario::{DoubleLaneChange, GridKind, Verdict};
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::Vehicle;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

/// Options of `kmpc sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Formulations, controller configuration and vehicle parameters.
    #[command(flatten)]
    pub controller: FormulationArgs,
    /// Comma-separated execution horizons T_update [s] (whole multiples of the prediction step).
    #[arg(long, value_delimiter = ',', default_value = "0.1")]
    pub t_update: Vec<f64>,
    /// Scenario grid: `paper` (Table III) or `frontier`.
    #[arg(long, value_enum, default_value = "paper")]
    pub grid: GridArg,
    /// Grid resolution `N_LxN_U` (points along L_OBS1 and U0, ends included).
    #[arg(long, default_value = "11x11")]
    pub resolution: String,
    /// Output directory (created if missing).
    #[arg(long, default_value = "sweep-out")]
    pub out: PathBuf,
    /// Real-time budget study: comma-separated per-solve budgets [ms] (`inf` for unbounded).
    /// Under a budget, a plan takes effect only after its measured solve time, a solve is stopped
    /// at the budget and counts as a deadline miss; `inf` is the plain sweep (plans take effect
    /// at once). Writes budget-study.csv and budget-study.svg besides the per-run rows.
    #[arg(long, value_delimiter = ',', value_parser = budget::parse_budget_ms)]
    pub budget_ms: Vec<f64>,
    /// QP backend of every formulation, overriding the configuration: `active-set` or
    /// `clarabel` (the linear MPCs' `solver.backend`; for NL-MPC its subproblems' `sqp.qp_solver`).
    #[arg(long)]
    pub backend: Option<QpBackend>,
    /// Worker threads (one per core by default), each pinned to its own core.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
}

/// The scenario grid, as a command-line value.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum GridArg {
    /// Table III: L_OBS1 20..45 m, U0 15..30 m/s.
    Paper,
    /// L_OBS1 10..45 m, U0 15..40 m/s.
    Frontier,
}

impl From<GridArg> for GridKind {
    fn from(g: GridArg) -> Self {
        match g {
            GridArg::Paper => GridKind::Paper,
            GridArg::Frontier => GridKind::Frontier,
        }
    }
}

/// The result of one closed-loop run of the sweep.
#[derive(Debug, Clone)]
pub struct RunRow {
    /// Formulation.
    pub method: Formulation,
    /// Execution horizon [s].
    pub t_update: f64,
    /// Per-solve budget [ms] (infinite: unbounded, plans take effect at once).
    pub budget_ms: f64,
    /// Solves that missed the budget.
    pub deadline_misses: usize,
    /// L_OBS1 [m].
    pub l_obs1: f64,
    /// U0 [m/s].
    pub u0: f64,
    /// Pass or the failure.
    pub verdict: Verdict,
    /// Solve times [s].
    pub solve_times: Vec<f64>,
    /// Iterations per solve.
    pub iterations: Vec<u32>,
    /// Solves without a usable solution.
    pub failed_solves: usize,
    /// The scheduled KMPC's (scheduling |alpha_f| [rad], CR [%]) per solve; empty for the other
    /// formulations.
    pub schedule: Vec<(f64, f64)>,
}

/// Parses `NLxNU`.
pub fn parse_resolution(text: &str) -> Result<(usize, usize)> {
    let parse = |s: &str| s.trim().parse::<usize>().ok().filter(|&n| n >= 1);
    match text.split_once('x') {
        Some((a, b)) => match (parse(a), parse(b)) {
            (Some(nl), Some(nu)) => Ok((nl, nu)),
            _ => bail!("--resolution `{text}`: expected two positive whole numbers like 11x11"),
        },
        None => bail!("--resolution `{text}`: expected N_LxN_U like 11x11"),
    }
}

/// One closed-loop run to do: formulation, configuration (T_update), budget and scenario point.
#[derive(Debug, Clone, Copy)]
struct Job {
    /// Index into the formulations.
    method: usize,
    /// Index into the configurations (one per T_update).
    config: usize,
    /// Per-solve budget [ms] (infinite: unbounded).
    budget_ms: f64,
    /// L_OBS1 [m].
    l_obs1: f64,
    /// U0 [m/s].
    u0: f64,
}

/// What every run of a sweep shares: the formulations with their data loaded, one controller
/// configuration per T_update, the plant and the options.
struct Sweep<'a> {
    args: &'a SweepArgs,
    prepared: Vec<Prepared>,
    configs: Vec<MpcConfig>,
    params: Params,
    plant: Vehicle,
}

/// Runs `kmpc sweep`.
pub fn run(args: &SweepArgs) -> Result<()> {
    let (mut config, params) = args.controller.load()?;
    if let Some(backend) = args.backend {
        config.solver.backend = backend;
        config.sqp.qp_solver = backend;
    }
    let (n_l, n_u) = parse_resolution(&args.resolution)?;
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let sweep = Sweep {
        args,
        prepared: args
            .controller
            .methods
            .iter()
            .map(|m| m.prepare().with_context(|| format!("method `{m}`")))
            .collect::<Result<_>>()?,
        configs: configs_per_t_update(config, &args.t_update)?,
        params,
        plant: Vehicle::new(params, TireKind::Ntf),
    };
    let grid = GridKind::from(args.grid);
    let points = grid.points(n_l, n_u);
    let budgets = if args.budget_ms.is_empty() {
        vec![f64::INFINITY]
    } else {
        args.budget_ms.clone()
    };
    let jobs = job_list(
        args.controller.methods.len(),
        sweep.configs.len(),
        &budgets,
        &points,
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let rows = sweep.run_all(&jobs);
    write_outputs(args, &rows, &budgets, grid, &points)
}

/// One configuration per T_update, each validated.
fn configs_per_t_update(config: MpcConfig, t_updates: &[f64]) -> Result<Vec<MpcConfig>> {
    t_updates
        .iter()
        .map(|&t_update| {
            let mut c = config;
            c.ocp.t_update = t_update;
            c.validate("--t-update")
                .with_context(|| format!("--t-update {t_update}"))?;
            Ok(c)
        })
        .collect()
}

/// Every run, in the order of the rows: formulation, then T_update, budget, scenario point.
fn job_list(methods: usize, configs: usize, budgets: &[f64], points: &[(f64, f64)]) -> Vec<Job> {
    let mut jobs = Vec::new();
    for method in 0..methods {
        for config in 0..configs {
            for &budget_ms in budgets {
                for &(l_obs1, u0) in points {
                    jobs.push(Job {
                        method,
                        config,
                        budget_ms,
                        l_obs1,
                        u0,
                    });
                }
            }
        }
    }
    jobs
}

/// The progress bar of a sweep of `len` runs.
fn progress_bar(len: usize) -> ProgressBar {
    let bar = ProgressBar::new(len as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs ({eta} left) {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar
}

impl Sweep<'_> {
    /// Runs every job on `--jobs` worker threads, each pinned to its own core; the rows come
    /// back in the order of `jobs`.
    fn run_all(&self, jobs: &[Job]) -> Vec<RunRow> {
        let bar = progress_bar(jobs.len());
        let next = AtomicUsize::new(0);
        let rows = Mutex::new(Vec::with_capacity(jobs.len()));
        let cores = core_affinity::get_core_ids().unwrap_or_default();
        std::thread::scope(|scope| {
            for worker in 0..self.args.jobs {
                let (next, rows, bar) = (&next, &rows, &bar);
                let core = cores.get(worker % cores.len().max(1)).copied();
                scope.spawn(move || {
                    if let Some(core) = core {
                        core_affinity::set_for_current(core);
                    }
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(job) = jobs.get(i) else {
                            break;
                        };
                        let row = self.run_one(job);
                        rows.lock().expect("no worker panicked").push((i, row));
                        bar.inc(1);
                    }
                });
            }
        });
        bar.finish_and_clear();
        let mut rows = rows.into_inner().expect("no worker panicked");
        rows.sort_by_key(|(i, _)| *i);
        rows.into_iter().map(|(_, r)| r).collect()
    }

    /// One closed-loop run (with its budget, when finite).
    fn run_one(&self, job: &Job) -> RunRow {
        let config = &self.configs[job.config];
        let scenario = DoubleLaneChange::new(job.l_obs1, job.u0);
        let mut controller = self.prepared[job.method].build(config, &scenario, &self.params);
        let opts = ClosedLoopOptions {
            plant_dt: DEFAULT_PLANT_DT,
            t_update: config.ocp.t_update,
            record_every: usize::MAX,
        };
        let result = if job.budget_ms.is_finite() {
            let budget = Duration::from_secs_f64(job.budget_ms * 1e-3);
            run_closed_loop_with_budget(&self.plant, controller.as_mut(), &scenario, opts, budget)
        } else {
            run_closed_loop(&self.plant, controller.as_mut(), &scenario, opts)
        };
        RunRow {
            method: self.args.controller.methods[job.method].clone(),
            t_update: config.ocp.t_update,
            budget_ms: job.budget_ms,
            deadline_misses: result.deadline_misses(),
            l_obs1: job.l_obs1,
            u0: job.u0,
            verdict: result.verdict,
            solve_times: result.solves.iter().map(|s| s.solve_time).collect(),
            iterations: result.solves.iter().map(|s| s.iterations).collect(),
            failed_solves: result
                .solves
                .iter()
                .filter(|s| !s.status.has_plan())
                .count(),
            schedule: result
                .solves
                .iter()
                .filter_map(|s| s.schedule.map(|p| (p.alpha_f, p.cr)))
                .collect(),
        }
    }
}

/// Writes `runs.csv`, the budget study (with `--budget-ms`), `summary.json`, the solve-time
/// table, the plots and `report.html`, and prints the summary.
/// The budget study of `rows` (`budget-study.csv`, `budget-study.svg`, printed); its entries and
/// its figure.
fn write_budget_study(
    args: &SweepArgs,
    rows: &[RunRow],
    budgets: &[f64],
) -> Result<(Vec<BudgetEntry>, Figure)> {
    let out = &args.out;
    let study = budget::summarise(rows, &args.controller.methods, &args.t_update, budgets);
    write_atomically(&out.join("budget-study.csv"), |w| {
        budget::write_csv(w, &study)
    })?;
    let svg = budget::plot(&out.join("budget-study.svg"), &study)?;
    budget::print(&study);
    let figure = Figure::new(
        "Success and deadline misses against the per-solve budget",
        "budget-study.svg",
        svg,
    );
    Ok((study, figure))
}

/// One line on what the sweep ran: formulations, grid, resolution, T_update, budgets.
fn describe(args: &SweepArgs, grid: GridKind, points: usize) -> String {
    let labels: Vec<String> = args.controller.methods.iter().map(|m| m.label()).collect();
    let budgets = if args.budget_ms.is_empty() {
        String::new()
    } else {
        format!(", budgets {:?} ms", args.budget_ms)
    };
    format!(
        "{} over the {grid:?} grid at {} ({points} points), T_update {:?} s{budgets}",
        labels.join(", "),
        args.resolution,
        args.t_update,
    )
}

/// `map-<method>-tu<T>.svg` of the unbounded `rows`, one per formulation and T_update (Fig. 3
/// and Fig. 4), as written and as figures of the report.
fn success_maps(args: &SweepArgs, grid: GridKind, rows: &[RunRow]) -> Result<Vec<Figure>> {
    let mut maps = Vec::new();
    for m in &args.controller.methods {
        for &t in &args.t_update {
            let name = format!("map-{}-tu{t}.svg", m.name());
            let cells: Vec<_> = rows
                .iter()
                .filter(|r| &r.method == m && r.t_update == t)
                .collect();
            let svg = plots::success_map(&args.out.join(&name), &m.label(), t, grid, &cells)?;
            maps.push(Figure::new(
                format!("{}, T_update = {t} s", m.label()),
                &name,
                svg,
            ));
        }
    }
    Ok(maps)
}

fn write_outputs(
    args: &SweepArgs,
    rows: &[RunRow],
    budgets: &[f64],
    grid: GridKind,
    points: &[(f64, f64)],
) -> Result<()> {
    let out = &args.out;
    let methods = &args.controller.methods;
    write_atomically(&out.join("runs.csv"), |w| report::write_runs_csv(w, rows))?;
    let mut figures = Vec::new();
    let mut study = Vec::new();
    if !args.budget_ms.is_empty() {
        let figure;
        (study, figure) = write_budget_study(args, rows, budgets)?;
        figures.push(figure);
    }
    let description = describe(args, grid, points.len());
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
        };
        html::sweep_report(out, &tables, &[], &figures)?;
        println!("wrote the budget study to {}", out.display());
        return Ok(());
    }
    let summary = report::summarise(&rows, methods, &args.t_update, grid);
    write_atomically(&out.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        Ok(())
    })?;
    let (easy, hard) = report::easy_and_hard(points, &rows);
    let table = report::solve_time_table(&rows, easy, hard);
    write_atomically(&out.join("solve-times.csv"), |w| {
        report::write_solve_time_csv(w, &table)
    })?;
    let maps = success_maps(args, grid, &rows)?;
    let svg = plots::success_vs_t_update(&out.join("success-vs-tupdate.svg"), &summary)?;
    figures.insert(
        0,
        Figure::new(
            "Success rate against T_update",
            "success-vs-tupdate.svg",
            svg,
        ),
    );
    report::print_summary(&summary, &table, grid);
    let cr_rows = cr_study::summarise(&summary);
    if !cr_rows.is_empty() {
        write_atomically(&out.join("cr-study.csv"), |w| {
            cr_study::write_csv(w, &cr_rows)
        })?;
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
    };
    html::sweep_report(out, &tables, &maps, &figures)?;
    println!(
        "wrote {} runs and report.html to {}",
        rows.len(),
        out.display()
    );
    Ok(())
}
