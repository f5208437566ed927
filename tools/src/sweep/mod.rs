//! `kmpc sweep`: closed-loop runs of MPC formulations over the scenario grid of Table III (or
//! the frontier grid), on both cores, with success maps (Fig. 3, Fig. 4), the success rate across
//! T_update (Fig. 3D), a solve-time table (Table IV) and, for two or more fixed LHS models, the
//! CR x T_update study ([`cr_study`]); under plant mismatch ([`perturb`]) the robustness study
//! ([`robustness`]); sharded, resumable and merged ([`shard`]) for clusters.
//!
//! Data path: the run list ([`job_list`]: formulation x T_update x budget x scenario point x
//! plant draw) -> closed-loop runs on the worker threads -> rows appended to `runs.csv`
//! ([`runs`]) -> the outputs of the finished sweep ([`outputs`]).

pub mod budget;
pub mod cr_study;
pub mod outputs;
pub mod perturb;
pub mod plant;
pub mod plots;
pub mod progress;
pub mod report;
pub mod robustness;
pub mod runs;
pub mod shard;

pub use self::runs::RunRow;

use self::outputs::Layout;
use self::perturb::{Design, PerturbSpec};
use self::progress::SweepProgress;
use self::runs::{round_to, Outcome, RunLog};
use self::shard::{fnv1a, Manifest, MergeArgs, Shard, SweepSettings};
use crate::formulation_args::{check_builds, FormulationArgs};
use crate::output::write_atomically;
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Subcommand};
use kmpc_controller::closed_loop::{run_closed_loop_perturbed, ClosedLoopOptions};
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::Prepared;
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::mismatch::PlantMismatch;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::{PlantKind, PlantModel};
use kmpc_vehicle::scenario::{DoubleLaneChange, GridKind, ScenarioConfig};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Duration;

/// Draws per scenario point when `--perturb` is given without `--draws`.
pub const DEFAULT_DRAWS: usize = 10;

/// Options of `kmpc sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Formulations, controller configuration and vehicle parameters.
    #[command(flatten)]
    pub controller: FormulationArgs,
    /// Comma-separated execution horizons T_update [s] (whole multiples of the prediction step).
    #[arg(long, value_delimiter = ',', default_value = "0.1")]
    pub t_update: Vec<f64>,
    /// The plant the runs fly: `planar` (the paper's 3-DOF vehicle) or `roll` (left/right wheel
    /// loads, roll states and the wheel-lift rule; the `[roll]` section of the parameters: the
    /// built-in set's is the nominal Chrono-calibrated body, `shared/vehicle/params/
    /// hmmwv-roll-worst.toml` the worst case; docs/rollover.md).
    #[arg(long, default_value = "planar")]
    pub plant: PlantKind,
    /// On `--plant roll`: a run fails on wheel lift when an axle's |LTR| reaches this, in (0, 1].
    #[arg(long, default_value_t = 1.0, value_name = "LTR")]
    pub wheel_lift_ltr: f64,
    /// On `--plant roll`: every formulation predicts with its planar model and has no
    /// load-transfer bound, as before the roll-aware models existed (the study of today's
    /// controllers on the roll plant, docs/rollover.md).
    #[arg(long)]
    pub planar_models: bool,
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
    /// Worker threads (one per core by default), each pinned to its own core of the ones the
    /// process may use (with --shard K/N, shard K starts at core (K-1) x jobs, so shards side
    /// by side on one machine do not share cores).
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Plant mismatch: comma-separated `name=lo..hi` ranges or `name=value` (the controllers
    /// keep the nominal vehicle). Names: mu (friction scale on the Pacejka peak), mass, izz
    /// (scales), cg_shift [m, towards the front], delay_ms (steering delay), steer_rate [deg/s],
    /// ax_lag_ms (a_x lag), noise (scale on the reference measurement noise), noise_x, noise_y,
    /// noise_r, noise_v, noise_psi, noise_u (sigma per state). Example:
    /// "mu=0.5..1.0,mass=0.9..1.3,delay_ms=0..40".
    #[arg(long, value_name = "RANGES")]
    pub perturb: Option<String>,
    /// Plant draws per scenario point with --perturb: a Latin hypercube over the ranges
    /// (default 10), or with --perturb-grid the levels per range.
    #[arg(long)]
    pub draws: Option<usize>,
    /// With --perturb: every combination of --draws evenly spaced levels per range (ends
    /// included) instead of a Latin hypercube.
    #[arg(long)]
    pub perturb_grid: bool,
    /// Seed of the plant draws and the measurement noise (a run's noise from its scenario point
    /// and draw, the same for every formulation).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run only part K of N of the run list (every run whose index is K-1 modulo N); merge the
    /// N shard directories with `kmpc sweep merge`. A shard writes runs.csv and sweep.json.
    #[arg(long, value_name = "K/N", value_parser = Shard::parse_arg)]
    pub shard: Option<Shard>,
    /// Start over in --out even if it holds rows of this or another sweep (by default a rerun
    /// resumes this sweep's rows and another sweep's directory is refused).
    #[arg(long)]
    pub restart: bool,
    /// `merge`: join shard directories.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
}

/// Subcommands of `kmpc sweep`.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Join the shard directories of one sweep (`--shard K/N`, all N of them) into OUT: runs.csv
    /// in run order, summary, maps, plots and report.html as an unsharded sweep writes them.
    /// Refuses shards of different sweeps, unfinished ones and missing ones.
    Merge(MergeArgs),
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

/// One closed-loop run to do: formulation, configuration (T_update), budget, scenario point
/// and plant draw.
#[derive(Debug, Clone, Copy)]
struct Job {
    /// Index in the run list.
    run: usize,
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
    /// Index of the scenario point.
    point: usize,
    /// Index of the plant draw at the point.
    draw: usize,
}

/// What every run of a sweep shares: the formulations with their data loaded, one controller
/// configuration per T_update, the nominal plant, the plant draws per scenario point, the
/// options.
struct Sweep<'a> {
    args: &'a SweepArgs,
    prepared: Vec<Prepared>,
    configs: Vec<MpcConfig>,
    plant: PlantModel,
    /// The plant the controllers are built for: the flown one, or the planar one with
    /// `--planar-models`.
    models: PlantKind,
    /// The scenario geometry and criteria (the wheel-lift threshold).
    scenario: ScenarioConfig,
    /// The plant draws of every scenario point.
    draws: Vec<Vec<PlantMismatch>>,
}

/// Runs `kmpc sweep` (or `kmpc sweep merge`).
pub fn run(args: &SweepArgs) -> Result<()> {
    if let Some(SweepCommand::Merge(merge_args)) = &args.command {
        return merge(merge_args);
    }
    let (mut config, params) = args.controller.load()?;
    if let Some(backend) = args.backend {
        config.solver.backend = backend;
        config.sqp.qp_solver = backend;
    }
    if args.jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    let (spec, design, draws) = perturbation_args(args)?;
    let mut settings = settings_of(args, &config, &params, (&spec, design, draws));
    let layout = Layout::from_settings(&settings)?;
    let plant_draws: Vec<Vec<PlantMismatch>> = (0..layout.points.len())
        .map(|p| spec.draws(design, draws, args.seed, p))
        .collect();
    let plant_model = args
        .plant
        .model(&params)
        .map_err(|e| anyhow!("{}: {e}", Params::origin(args.controller.params.as_deref())))?;
    plant::check_draws(&plant_draws, &plant_model)?;
    let sweep = Sweep {
        args,
        prepared: args
            .controller
            .methods
            .iter()
            .map(|m| m.prepare().with_context(|| format!("method `{m}`")))
            .collect::<Result<_>>()?,
        configs: configs_per_t_update(config, &args.t_update)?,
        plant: plant_model,
        models: plant::model_plant(args.plant, args.planar_models)?,
        scenario: plant::scenario_config(args.plant, args.wheel_lift_ltr)?,
        draws: plant_draws,
    };
    sweep.check_builds()?;
    let jobs = job_list(&sweep, &layout.budgets, &layout.points);
    settings.runs = jobs.len();
    let mine: Vec<Job> = jobs
        .into_iter()
        .filter(|j| args.shard.is_none_or(|s| s.includes(j.run)))
        .collect();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let manifest = Manifest::new(settings, args.shard, mine.len());
    let (log, mut rows) = shard::open_log(&args.out, &manifest, args.restart)?;
    let done: std::collections::HashSet<usize> = rows.iter().map(|r| r.run).collect();
    let todo: Vec<Job> = mine
        .into_iter()
        .filter(|j| !done.contains(&j.run))
        .collect();
    if !done.is_empty() {
        println!(
            "resuming in {}: {} runs done, {} to go",
            args.out.display(),
            done.len(),
            todo.len()
        );
    }
    rows.extend(sweep.run_all(&todo, log, done.len())?);
    rows.sort_by_key(|r| r.run);
    write_atomically(&args.out.join("runs.csv"), |w| {
        runs::write_runs_csv(w, &rows)
    })?;
    if let Some(shard) = args.shard {
        println!(
            "shard {shard}: {} runs in {}; join the shards with `kmpc sweep merge OUT DIR...`",
            rows.len(),
            args.out.display()
        );
        return Ok(());
    }
    outputs::write_outputs(&args.out, &layout, &rows)
}

/// The parsed `--perturb`, `--perturb-grid` and `--draws`.
fn perturbation_args(args: &SweepArgs) -> Result<(PerturbSpec, Design, usize)> {
    let spec = PerturbSpec::parse(args.perturb.as_deref().unwrap_or(""))?;
    if spec.is_empty() && (args.draws.is_some() || args.perturb_grid) {
        bail!("--draws and --perturb-grid need --perturb (the ranges to draw from)");
    }
    let draws = args.draws.unwrap_or(DEFAULT_DRAWS);
    if draws == 0 {
        bail!("--draws must be at least 1");
    }
    let design = if args.perturb_grid {
        Design::Grid
    } else {
        Design::LatinHypercube
    };
    let Some(count) = spec.draw_count(design, draws) else {
        bail!(
            "--draws {draws}{}: more than {} plant draws per scenario point",
            if args.perturb_grid {
                " with --perturb-grid"
            } else {
                ""
            },
            perturb::MAX_DRAWS
        );
    };
    // A grid's --draws are levels per knob; the draws per point are `count`.
    let draws = if design == Design::Grid { draws } else { count };
    Ok((spec, design, draws))
}

/// The settings that identify this sweep (`sweep.json`); `runs` is 0 until the run list is
/// made.
fn settings_of(
    args: &SweepArgs,
    config: &MpcConfig,
    params: &Params,
    (spec, design, draws): (&PerturbSpec, Design, usize),
) -> SweepSettings {
    SweepSettings {
        kmpc_version: env!("CARGO_PKG_VERSION").to_string(),
        methods: args
            .controller
            .methods
            .iter()
            .map(|m| m.name().to_string())
            .collect(),
        t_update: args.t_update.clone(),
        budget_ms: args.budget_ms.iter().map(|b| format!("{b}")).collect(),
        grid: GridKind::from(args.grid),
        resolution: args.resolution.clone(),
        backend: args.backend,
        perturb: spec.clone(),
        design,
        draws,
        seed: args.seed,
        plant: match (args.plant, &params.roll) {
            (PlantKind::Roll, Some(roll)) => format!(
                "roll ({}){}",
                roll.transfer_name(),
                if args.planar_models {
                    ", planar models"
                } else {
                    ""
                }
            ),
            (plant, _) => plant.name().to_string(),
        },
        wheel_lift_ltr: args.wheel_lift_ltr,
        // The planar plant ignores the roll section: leave it out, so the digest is the one of
        // a sweep from before the roll plant existed.
        config_digest: {
            let params = match args.plant {
                PlantKind::Planar => Params {
                    roll: None,
                    ..*params
                },
                PlantKind::Roll => *params,
            };
            format!(
                "{:016x}",
                fnv1a(format!("{config:?}|{params:?}").as_bytes())
            )
        },
        runs: 0,
    }
}

/// `kmpc sweep merge`: the shards' rows into one sweep directory with all its outputs.
fn merge(args: &MergeArgs) -> Result<()> {
    let (settings, rows) = shard::gather(&args.shards)?;
    if Manifest::read(&args.out)
        .ok()
        .flatten()
        .is_some_and(|m| m.shard.is_some())
    {
        bail!(
            "{} is a shard directory; merge into another one",
            args.out.display()
        );
    }
    let layout = Layout::from_settings(&settings)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let manifest = Manifest::new(settings, None, rows.len());
    write_atomically(&args.out.join("runs.csv"), |w| {
        runs::write_runs_csv(w, &rows)
    })?;
    manifest.write(&args.out)?;
    println!(
        "merged {} shards of sweep {} ({} runs)",
        args.shards.len(),
        manifest.sweep_id,
        rows.len()
    );
    outputs::write_outputs(&args.out, &layout, &rows)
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

/// Every run, in the order of the rows: formulation, then T_update, budget, scenario point,
/// plant draw; a run's index is its place in this list.
fn job_list(sweep: &Sweep, budgets: &[f64], points: &[(f64, f64)]) -> Vec<Job> {
    let mut jobs = Vec::new();
    for method in 0..sweep.prepared.len() {
        for config in 0..sweep.configs.len() {
            for &budget_ms in budgets {
                for (point, &(l_obs1, u0)) in points.iter().enumerate() {
                    for draw in 0..sweep.draws[point].len() {
                        jobs.push(Job {
                            run: jobs.len(),
                            method,
                            config,
                            budget_ms,
                            l_obs1,
                            u0,
                            point,
                            draw,
                        });
                    }
                }
            }
        }
    }
    jobs
}

impl Sweep<'_> {
    /// Runs every job on `--jobs` worker threads, each pinned to its own core, appending each
    /// row to `log` as its run ends; the rows come back in the order of `jobs`. `done` runs of
    /// the shard were finished before (for the progress bar).
    fn run_all(&self, jobs: &[Job], log: RunLog, done: usize) -> Result<Vec<RunRow>> {
        let label = self
            .args
            .shard
            .map_or(String::new(), |s| format!("shard {s}"));
        let bar = SweepProgress::new(jobs.len() + done, done, label);
        let next = AtomicUsize::new(0);
        let failed = AtomicBool::new(false);
        let log = Mutex::new((log, None::<anyhow::Error>));
        let rows = Mutex::new(Vec::with_capacity(jobs.len()));
        let cores = core_affinity::get_core_ids().unwrap_or_default();
        std::thread::scope(|scope| {
            for worker in 0..self.args.jobs {
                let (next, rows, bar, log, failed) = (&next, &rows, &bar, &log, &failed);
                // Shards side by side on one machine take different cores.
                let offset = self
                    .args
                    .shard
                    .map_or(0, |s| (s.index - 1) * self.args.jobs);
                let core = cores.get((worker + offset) % cores.len().max(1)).copied();
                scope.spawn(move || {
                    if let Some(core) = core {
                        core_affinity::set_for_current(core);
                    }
                    while !failed.load(Ordering::Relaxed) {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(job) = jobs.get(i) else {
                            break;
                        };
                        let row = self.run_one(job);
                        let mut log = log.lock().expect("no worker panicked");
                        if let Err(e) = log.0.append(&row) {
                            log.1.get_or_insert(e);
                            failed.store(true, Ordering::Relaxed);
                        }
                        drop(log);
                        rows.lock().expect("no worker panicked").push((i, row));
                        bar.inc();
                    }
                });
            }
        });
        bar.finish();
        if let (_, Some(e)) = log.into_inner().expect("no worker panicked") {
            return Err(e);
        }
        let mut rows = rows.into_inner().expect("no worker panicked");
        rows.sort_by_key(|(i, _)| *i);
        Ok(rows.into_iter().map(|(_, r)| r).collect())
    }

    /// Builds every formulation once for every configuration on the plant, before anything is
    /// written ([`check_builds`]).
    fn check_builds(&self) -> Result<()> {
        check_builds(
            (&self.args.controller.methods, &self.prepared),
            self.models,
            &self.configs,
            &DoubleLaneChange::with_config(30.0, 20.0, self.scenario),
            &self.plant.vehicle().params,
        )
    }

    /// One closed-loop run (with its budget, when finite) on the job's plant draw; the
    /// measurement noise is seeded by the scenario point and the draw, so every formulation
    /// sees the same noise.
    fn run_one(&self, job: &Job) -> RunRow {
        let config = &self.configs[job.config];
        let scenario = DoubleLaneChange::with_config(job.l_obs1, job.u0, self.scenario);
        let params = &self.plant.vehicle().params;
        let mut controller = self.prepared[job.method]
            .build_on(self.models, config, &scenario, params)
            .expect("the plant was built on these parameters");
        let opts = ClosedLoopOptions {
            plant_dt: DEFAULT_PLANT_DT,
            t_update: config.ocp.t_update,
            record_every: usize::MAX,
        };
        let budget = job
            .budget_ms
            .is_finite()
            .then(|| Duration::from_secs_f64(job.budget_ms * 1e-3));
        let mismatch = self.draws[job.point][job.draw];
        let noise_seed =
            perturb::point_seed(perturb::point_seed(self.args.seed, job.point), job.draw);
        let result = run_closed_loop_perturbed(
            self.plant,
            controller.as_mut(),
            &scenario,
            opts,
            &mismatch,
            noise_seed,
            budget,
        )
        .expect("the draws were checked");
        let solves = &result.solves;
        let n = solves.len().max(1) as f64;
        let schedule: Vec<(f64, f64)> = solves
            .iter()
            .filter_map(|s| s.schedule.map(|p| (p.alpha_f, p.cr)))
            .collect();
        RunRow {
            run: job.run,
            method: self.args.controller.methods[job.method].clone(),
            t_update: config.ocp.t_update,
            budget_ms: job.budget_ms,
            l_obs1: job.l_obs1,
            u0: job.u0,
            draw: job.draw,
            mismatch,
            outcome: Outcome::from(&result.verdict),
            // Rounded as runs.csv writes them, so a row read back equals the row of the run.
            solve_times: solves.iter().map(|s| round_to(s.solve_time, 7)).collect(),
            iterations_mean: round_to(
                solves.iter().map(|s| f64::from(s.iterations)).sum::<f64>() / n,
                2,
            ),
            iterations_max: solves.iter().map(|s| s.iterations).max().unwrap_or(0),
            failed_solves: solves.iter().filter(|s| !s.status.has_plan()).count(),
            deadline_misses: result.deadline_misses(),
            schedule: schedule_stats(&schedule),
            roll: result
                .roll_peaks
                .map(|p| [p.ltr[0], p.ltr[1], p.phi].map(|x| round_to(x, 4))),
        }
    }
}

/// The scheduled KMPC's largest scheduling |alpha_f| [rad], mean and largest CR [%] over a run;
/// `None` for the other formulations.
fn schedule_stats(schedule: &[(f64, f64)]) -> Option<[f64; 3]> {
    if schedule.is_empty() {
        return None;
    }
    let alpha_max = schedule.iter().map(|p| p.0).fold(0.0, f64::max);
    let cr_mean = schedule.iter().map(|p| p.1).sum::<f64>() / schedule.len() as f64;
    let cr_max = schedule.iter().map(|p| p.1).fold(0.0, f64::max);
    Some([
        round_to(alpha_max, 4),
        round_to(cr_mean, 2),
        round_to(cr_max, 2),
    ])
}
