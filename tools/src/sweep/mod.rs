//! `kmpc sweep`: closed-loop runs of MPC formulations over the scenario grid of Table III (or
//! the frontier grid), on both cores, with success maps (Fig. 3, Fig. 4), the success rate across
//! T_update (Fig. 3D) and a solve-time table (Table IV).

mod budget;
mod plots;
mod report;

use crate::formulation_args::FormulationArgs;
use crate::output::write_atomically;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use kmpc_controller::closed_loop::{
    run_closed_loop, run_closed_loop_with_budget, ClosedLoopOptions,
};
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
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

/// Runs `kmpc sweep`.
pub fn run(args: &SweepArgs) -> Result<()> {
    let (config, params) = args.controller.load()?;
    let (n_l, n_u) = parse_resolution(&args.resolution)?;
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let mut configs = Vec::new();
    for &t_update in &args.t_update {
        let mut c = config;
        c.ocp.t_update = t_update;
        c.validate("--t-update")
            .with_context(|| format!("--t-update {t_update}"))?;
        configs.push(c);
    }
    let prepared: Vec<Prepared> = args
        .controller
        .methods
        .iter()
        .map(|m| m.prepare().with_context(|| format!("method `{m}`")))
        .collect::<Result<_>>()?;
    let grid = GridKind::from(args.grid);
    let points = grid.points(n_l, n_u);
    let budgets = if args.budget_ms.is_empty() {
        vec![f64::INFINITY]
    } else {
        args.budget_ms.clone()
    };
    let mut jobs = Vec::new();
    for (mi, _) in args.controller.methods.iter().enumerate() {
        for (ci, _) in configs.iter().enumerate() {
            for &budget_ms in &budgets {
                for &(l, u0) in &points {
                    jobs.push((mi, ci, budget_ms, l, u0));
                }
            }
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} runs ({eta} left) {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let next = AtomicUsize::new(0);
    let rows = Mutex::new(Vec::with_capacity(jobs.len()));
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let plant = Vehicle::new(params, TireKind::Ntf);
    std::thread::scope(|scope| {
        for worker in 0..args.jobs {
            let (jobs, next, rows, bar, prepared, configs, args) =
                (&jobs, &next, &rows, &bar, &prepared, &configs, args);
            let core = cores.get(worker % cores.len().max(1)).copied();
            scope.spawn(move || {
                if let Some(core) = core {
                    core_affinity::set_for_current(core);
                }
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(mi, ci, budget_ms, l, u0)) = jobs.get(i) else {
                        break;
                    };
                    let config = &configs[ci];
                    let scenario = DoubleLaneChange::new(l, u0);
                    let mut controller = prepared[mi].build(config, &scenario, &params);
                    let opts = ClosedLoopOptions {
                        plant_dt: DEFAULT_PLANT_DT,
                        t_update: config.ocp.t_update,
                        record_every: usize::MAX,
                    };
                    let result = if budget_ms.is_finite() {
                        let budget = Duration::from_secs_f64(budget_ms * 1e-3);
                        run_closed_loop_with_budget(
                            &plant,
                            controller.as_mut(),
                            &scenario,
                            opts,
                            budget,
                        )
                    } else {
                        run_closed_loop(&plant, controller.as_mut(), &scenario, opts)
                    };
                    let row = RunRow {
                        method: args.controller.methods[mi].clone(),
                        t_update: config.ocp.t_update,
                        budget_ms,
                        deadline_misses: result.deadline_misses(),
                        l_obs1: l,
                        u0,
                        verdict: result.verdict,
                        solve_times: result.solves.iter().map(|s| s.solve_time).collect(),
                        iterations: result.solves.iter().map(|s| s.iterations).collect(),
                        failed_solves: result
                            .solves
                            .iter()
                            .filter(|s| !s.status.has_plan())
                            .count(),
                    };
                    rows.lock().expect("no worker panicked").push((i, row));
                    bar.inc(1);
                }
            });
        }
    });
    bar.finish_and_clear();
    let mut rows = rows.into_inner().expect("no worker panicked");
    rows.sort_by_key(|(i, _)| *i);
    let rows: Vec<RunRow> = rows.into_iter().map(|(_, r)| r).collect();

    let out = &args.out;
    write_atomically(&out.join("runs.csv"), |w| report::write_runs_csv(w, &rows))?;
    if !args.budget_ms.is_empty() {
        let study = budget::summarise(&rows, &args.controller.methods, &args.t_update, &budgets);
        write_atomically(&out.join("budget-study.csv"), |w| {
            budget::write_csv(w, &study)
        })?;
        budget::plot(&out.join("budget-study.svg"), &study)?;
        budget::print(&study);
    }
    // The plain outputs describe the unbounded runs (all of them without --budget-ms).
    let rows: Vec<RunRow> = rows
        .into_iter()
        .filter(|r| r.budget_ms.is_infinite())
        .collect();
    if rows.is_empty() {
        println!("wrote the budget study to {}", out.display());
        return Ok(());
    }
    let summary = report::summarise(&rows, &args.controller.methods, &args.t_update, grid);
    write_atomically(&out.join("summary.json"), |w| {
        serde_json::to_writer_pretty(&mut *w, &summary)?;
        Ok(())
    })?;
    let (easy, hard) = report::easy_and_hard(&points, &rows);
    let table = report::solve_time_table(&rows, easy, hard);
    write_atomically(&out.join("solve-times.csv"), |w| {
        report::write_solve_time_csv(w, &table)
    })?;
    for m in &args.controller.methods {
        for &t in &args.t_update {
            let name = format!("map-{}-tu{t}.svg", m.name());
            let cells: Vec<_> = rows
                .iter()
                .filter(|r| &r.method == m && r.t_update == t)
                .collect();
            plots::success_map(&out.join(name), &m.label(), t, grid, &cells)?;
        }
    }
    plots::success_vs_t_update(&out.join("success-vs-tupdate.svg"), &summary)?;
    report::print_summary(&summary, &table, grid);
    println!("wrote {} runs to {}", rows.len(), out.display());
    Ok(())
}
