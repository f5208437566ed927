//! `kmpc bench`: solve-time distribution per formulation on one fixed set of states taken from
//! real closed-loop runs, on one pinned core. Every formulation solves the same states, so the
//! ratios between them are measured in one run on the same machine.

use crate::formulation_args::{check_builds, FormulationArgs};
use crate::machine::{MachineState, MachineWatch};
use crate::output::write_atomically;
use crate::stats::{mean, quantile};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use kmpc_controller::closed_loop::{run_closed_loop, ClosedLoopOptions};
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::{Formulation, Prepared};
use kmpc_controller::mpc::Controller;
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::{Measurement, PlantKind, PlantModel};
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::vehicle::Control;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Options of `kmpc bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Formulations, controller configuration and vehicle parameters.
    #[command(flatten)]
    pub controller: FormulationArgs,
    /// Formulation whose closed-loop runs provide the states.
    #[arg(long, default_value = "lhs-cr100")]
    pub reference: Formulation,
    /// Scenario points `L:U0` the states come from (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "45:15,30:22,20:30")]
    pub scenarios: Vec<String>,
    /// QP backends to time every formulation with (comma-separated): `active-set` and
    /// `clarabel` (the linear MPCs' `solver.backend`; for NL-MPC its subproblems' `sqp.qp_solver`).
    #[arg(long, value_delimiter = ',', default_value = "active-set,clarabel")]
    pub backends: Vec<QpBackend>,
    /// Times each state is solved per formulation.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// The plant the reference runs fly and the controllers are built for: `planar` or `roll`
    /// (the rollover-aware plant, which needs a `[roll]` section in the parameters). On `roll`
    /// each formulation, roll-aware there (LL-MPC, NL-MPC, every KMPC with its roll model), is
    /// timed twice:
    /// with the configuration's load-transfer bound `ocp.ltr_max` and without it, for the cost
    /// of its rows.
    #[arg(long, default_value = "planar")]
    pub plant: PlantKind,
    /// Core to pin the benchmark to (`none` to leave it unpinned).
    #[arg(long, default_value = "1")]
    pub core: String,
    /// Output directory for `bench.csv`, `bench.json` and `report.html`.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
}

/// The benchmark's report file name in the output directory.
pub const BENCH_REPORT_FILE: &str = "bench.json";

/// `bench.json`: the machine's state during the timing and the rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BenchReport {
    /// The machine during the timing.
    pub machine: MachineState,
    /// One row per formulation and backend.
    pub rows: Vec<BenchRow>,
}

/// Solve-time statistics of one formulation over all states and repeats.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchRow {
    /// Command-line name.
    pub method: String,
    /// The paper's name.
    pub label: String,
    /// The QP backend (`active-set` or `clarabel`).
    pub backend: String,
    /// Solves timed.
    pub solves: usize,
    /// Mean [ms].
    pub mean_ms: f64,
    /// Median [ms].
    pub p50_ms: f64,
    /// 90th percentile [ms].
    pub p90_ms: f64,
    /// 99th percentile [ms].
    pub p99_ms: f64,
    /// Worst [ms].
    pub max_ms: f64,
    /// Mean interior-point iterations.
    pub iterations_mean: f64,
    /// Median interior-point iterations.
    pub iterations_p50: f64,
    /// Most interior-point iterations of one solve.
    pub iterations_max: f64,
    /// Mean iterations of the same solves started cold (no warm start; equal to the mean above
    /// for a solver without one).
    pub iterations_cold_mean: f64,
    /// Solves that hit the iteration cap.
    pub cap_hits: usize,
    /// Solves without a usable solution.
    pub failed: usize,
    /// Median relative to the first row's median.
    pub p50_ratio: f64,
    /// The load-transfer bound the formulation's QP had (`--plant roll`, roll-aware
    /// formulations); 0 for none.
    #[serde(default)]
    pub ltr_max: f64,
}

/// The solve times [ms], iterations and failures of one formulation over every pass.
struct Timed {
    times: Vec<f64>,
    iterations: Vec<f64>,
    cap_hits: usize,
    failed: usize,
}

impl BenchRow {
    /// The statistics of `timed` for `method` (the ratio is filled in later).
    fn new(
        method: &Formulation,
        backend: QpBackend,
        ltr_max: f64,
        timed: &Timed,
        cold: &Timed,
    ) -> Self {
        let (times, iterations) = (&timed.times, &timed.iterations);
        Self {
            method: method.name().to_string(),
            label: if ltr_max > 0.0 {
                format!("{} (LTR <= {ltr_max})", method.label())
            } else {
                method.label()
            },
            backend: backend.name().to_string(),
            solves: times.len(),
            mean_ms: mean(times),
            p50_ms: quantile(times, 0.5),
            p90_ms: quantile(times, 0.9),
            p99_ms: quantile(times, 0.99),
            max_ms: quantile(times, 1.0),
            iterations_mean: mean(iterations),
            iterations_p50: quantile(iterations, 0.5),
            iterations_max: quantile(iterations, 1.0),
            iterations_cold_mean: mean(&cold.iterations),
            cap_hits: timed.cap_hits,
            failed: timed.failed,
            p50_ratio: 0.0,
            ltr_max,
        }
    }
}

/// Solves every state `repeats` times with `prepared`'s controllers: each pass goes through the
/// states in trajectory order (one controller per scenario, started afresh at each scenario),
/// so a solver that warm-starts from the previous solve sees what it sees in closed loop.
fn time_method(
    prepared: &Prepared,
    plant: PlantKind,
    config: &MpcConfig,
    params: &Params,
    states: &[BenchState],
    repeats: usize,
    bar: &ProgressBar,
) -> Timed {
    let mut timed = Timed {
        times: Vec::with_capacity(states.len() * repeats),
        iterations: Vec::with_capacity(states.len() * repeats),
        cap_hits: 0,
        failed: 0,
    };
    let mut plan = Plan::constant(0.0, config.ocp.dt, Control::zeros());
    for _ in 0..repeats {
        let mut current: Option<(DoubleLaneChange, Box<dyn Controller>)> = None;
        for (scenario, t, xi, u) in states {
            if current.as_ref().is_none_or(|(s, _)| s != scenario) {
                let controller = prepared
                    .build_on(plant, config, scenario, params)
                    .expect("the plant was built on these parameters");
                current = Some((*scenario, controller));
            }
            let controller = &mut current.as_mut().expect("just built").1;
            let report = controller.solve(*t, xi, u, &mut plan);
            timed.times.push(report.solve_time * 1e3);
            timed.iterations.push(f64::from(report.iterations));
            timed.failed += usize::from(!report.status.has_plan());
            timed.cap_hits += usize::from(report.hit_iteration_cap());
            bar.inc(1);
        }
    }
    timed
}

/// Pins this thread to core `core` (`none`: leaves it unpinned).
fn pin_to(core: &str) -> Result<()> {
    if core == "none" {
        return Ok(());
    }
    let index: usize = core
        .parse()
        .with_context(|| format!("--core `{core}`: a core number or `none`"))?;
    let cores = core_affinity::get_core_ids().unwrap_or_default();
    let id = cores
        .get(index)
        .with_context(|| format!("--core {index}: this machine has {} cores", cores.len()))?;
    if !core_affinity::set_for_current(*id) {
        bail!("--core {index}: the system refused to pin this thread");
    }
    Ok(())
}

/// The fixed states: every solve instant of the reference formulation's closed-loop runs at
/// `points` on `plant`.
fn reference_states(
    args: &BenchArgs,
    config: &MpcConfig,
    params: &Params,
    plant: &PlantModel,
    points: &[(f64, f64)],
) -> Result<Vec<BenchState>> {
    // The fixed states: every solve instant of the reference formulation's closed-loop runs.
    let reference = args
        .reference
        .prepare()
        .with_context(|| format!("reference `{}`", args.reference))?;
    let mut states: Vec<BenchState> = Vec::new();
    for &(l, u0) in points {
        let scenario = DoubleLaneChange::new(l, u0);
        let mut controller = reference
            .build_on(args.plant, config, &scenario, params)
            .map_err(|e| anyhow::anyhow!(e))?;
        let opts = ClosedLoopOptions {
            plant_dt: DEFAULT_PLANT_DT,
            t_update: config.ocp.t_update,
            record_every: (config.ocp.t_update / DEFAULT_PLANT_DT).round() as usize,
        };
        let run = run_closed_loop(*plant, controller.as_mut(), &scenario, opts);
        states.extend(
            run.trajectory
                .iter()
                .map(|p| (scenario, p.t, p.measurement(), p.control)),
        );
    }
    Ok(states)
}

/// `config` with every QP on `backend` (the linear MPCs' and NL-MPC's subproblems), warm-started
/// or not.
fn with_backend(config: &MpcConfig, backend: QpBackend, warm_start: bool) -> MpcConfig {
    let mut c = *config;
    c.solver.backend = backend;
    c.sqp.qp_solver = backend;
    c.active_set.warm_start = warm_start;
    c
}

/// One row per formulation, backend and bound variant ([`bound_variants`]): warm-started
/// timings over `args.repeats` passes and the iterations of one cold pass.
fn time_all(
    args: &BenchArgs,
    config: &MpcConfig,
    (params, plant_model): (&Params, &PlantModel),
    states: &[BenchState],
    prepared: &[Prepared],
    bar: &ProgressBar,
) -> Vec<BenchRow> {
    let (plant, reps) = (args.plant, args.repeats);
    let mut rows = Vec::new();
    for (method, prepared) in args.controller.methods.iter().zip(prepared) {
        for &backend in &args.backends {
            let on_backend = with_backend(config, backend, true);
            for config in bound_variants(&on_backend, plant_model, prepared) {
                bar.set_message(format!("{} on {backend}", method.label()));
                let warm = with_backend(&config, backend, true);
                let timed = time_method(prepared, plant, &warm, params, states, reps, bar);
                let cold = with_backend(&config, backend, false);
                let cold = time_method(prepared, plant, &cold, params, states, 1, bar);
                rows.push(BenchRow::new(
                    method,
                    backend,
                    config.ocp.ltr_max,
                    &timed,
                    &cold,
                ));
            }
        }
    }
    rows
}

/// The configurations a formulation is timed with: on the roll plant a roll-aware formulation
/// with its load-transfer bound and without it; otherwise `config` alone, without the bound
/// (which such a formulation's QP does not have).
fn bound_variants(config: &MpcConfig, plant: &PlantModel, prepared: &Prepared) -> Vec<MpcConfig> {
    let without = config.without_ltr();
    if prepared.bounds_ltr(plant, config) {
        vec![*config, without]
    } else {
        vec![without]
    }
}

/// One benchmark state: the scenario it came from, the time, the measurement and the control in
/// force.
type BenchState = (DoubleLaneChange, f64, Measurement, Control);

fn parse_point(text: &str) -> Result<(f64, f64)> {
    let bad = || format!("--scenarios: `{text}` is not L:U0 (e.g. 30:22)");
    let (l, u) = text.split_once(':').with_context(bad)?;
    let (l, u): (f64, f64) = (
        l.trim().parse().with_context(bad)?,
        u.trim().parse().with_context(bad)?,
    );
    if !(l > 0.0 && u > 0.0 && l.is_finite() && u.is_finite()) {
        bail!("--scenarios: `{text}` needs a positive L and U0");
    }
    Ok((l, u))
}

/// Runs `kmpc bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let (config, params) = args.controller.load()?;
    if args.repeats == 0 {
        bail!("--repeats must be at least 1");
    }
    let points: Vec<(f64, f64)> = args
        .scenarios
        .iter()
        .map(|s| parse_point(s))
        .collect::<Result<_>>()?;
    let plant_model = args.plant.model(&params).map_err(|e| anyhow::anyhow!(e))?;
    pin_to(&args.core)?;
    let states = reference_states(args, &config, &params, &plant_model, &points)?;
    if args.backends.is_empty() {
        bail!("--backends: name at least one of active-set, clarabel");
    }
    let prepared: Vec<Prepared> = args
        .controller
        .methods
        .iter()
        .map(|m| m.prepare().with_context(|| format!("method `{m}`")))
        .collect::<Result<_>>()?;
    // Every formulation must build on the plant (a KMPC's roll model must load) before the
    // timing starts.
    check_builds(
        (&args.controller.methods, &prepared),
        args.plant,
        std::slice::from_ref(&config),
        &DoubleLaneChange::new(30.0, 20.0),
        &params,
    )?;
    let variants: usize = prepared
        .iter()
        .map(|p| bound_variants(&config, &plant_model, p).len())
        .sum();
    let total = (variants * args.backends.len() * states.len() * (args.repeats + 1)) as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} solves {msg}")
            .expect("valid template"),
    );
    let watch = MachineWatch::start();
    let mut rows = time_all(
        args,
        &config,
        (&params, &plant_model),
        &states,
        &prepared,
        &bar,
    );
    let machine = watch.finish();
    bar.finish_and_clear();
    let base = rows.first().map_or(1.0, |r| r.p50_ms);
    for r in &mut rows {
        r.p50_ratio = r.p50_ms / base;
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    write_atomically(&args.out.join("bench.csv"), |w| {
        let mut csv = csv::Writer::from_writer(w);
        for r in &rows {
            csv.serialize(r)?;
        }
        csv.flush()?;
        Ok(())
    })?;
    let report = BenchReport { machine, rows };
    write_atomically(&args.out.join(BENCH_REPORT_FILE), |w| {
        Ok(serde_json::to_writer_pretty(w, &report)?)
    })?;
    let BenchReport { machine, rows } = report;
    let description = format!(
        "{} states from {} closed-loop runs of {} on the {} plant, {} repeats, core {}",
        states.len(),
        points.len(),
        args.reference.label(),
        args.plant,
        args.repeats,
        args.core
    );
    crate::html::bench_report(&args.out, &description, &machine, &rows)?;
    println!("{description}:");
    println!("machine: {machine}");
    for r in &rows {
        println!(
            "  {:<20} {:<10} mean {:>7.3} p50 {:>7.3} p90 {:>7.3} p99 {:>7.3} max {:>7.3} ms  it {:>5.2} (max {:>3}, cold {:>5.2})  cap {:>3}  failed {:>3}  p50 x{:.3}",
            r.label, r.backend, r.mean_ms, r.p50_ms, r.p90_ms, r.p99_ms, r.max_ms, r.iterations_mean, r.iterations_max, r.iterations_cold_mean, r.cap_hits, r.failed, r.p50_ratio
        );
    }
    println!(
        "wrote bench.csv, bench.json and report.html to {}",
        args.out.display()
    );
    Ok(())
}
