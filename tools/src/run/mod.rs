//! `kmpc run`: the plant and the controller as two processes pinned to the two cores, exchanging
//! samples over iceoryx2 shared memory; one double lane change (or a whole grid of them), with
//! pass/fail, the deadline-miss report, latency histograms and a run directory.

mod grid;
pub(crate) mod launch;
mod plots;
pub mod report;

pub use grid::{GridRow, GridSummary};

use crate::html::{Figure, RunFigures};
use anyhow::{anyhow, bail, Result};
use clap::Args;
use kmpc_controller::config::{MpcConfig, QpBackend};
use kmpc_controller::methods::Formulation;
use kmpc_link::ipc::Wake;
use kmpc_link::pair_config::{parse_scenario_point, PairConfig, PAIR_CONFIG_FILE};
use kmpc_link::run_dir::RunDir;
use kmpc_plant::pair::Clock;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::FULL_LIFT_LTR;
use kmpc_vehicle::scenario::{DoubleLaneChange, ScenarioConfig};
use launch::{PairExit, Programs};
use report::{RunReport, RunSettings, RUN_REPORT_FILE};
use std::path::{Path, PathBuf};

/// Notes printed under `kmpc run --help`.
const RUN_NOTES: &str = "\
Programs: runs the binaries kmpc-plant and kmpc-controller next to kmpc (`cargo build --release` \
builds all three into target/release/); when they are missing, or more than 2 minutes older than \
kmpc (stale), it runs the same code as `kmpc plant` and `kmpc controller` instead, so \
`cargo run --release -p kmpc-tools -- run` works on a fresh clone too. report.json names the \
programs that ran.

Real time: plant on core 0, controller on core 1 by default; add `--fifo 80 --mlock` for \
SCHED_FIFO and locked memory (root; refusals are reported and the run goes on), and \
`--keep-awake` so that an idle vCPU of this virtual machine does not halt (it burns both cores). \
When any of the three is not in effect, the summary ends with a note that says so.

Wake-ups: `--wake hybrid` (default) sleeps on an iceoryx2 event until shortly before the next \
state is due and spins only around that time (at most 1.5 ms per period): at the pair's 100 ms \
rhythm, state IPC p50 about 6 us and p99 about 21 us instead of 60 and 110 us with `event` \
(`kmpc bench-ipc --period-us 100000 --keep-awake --fifo 80`). `--wake event` sleeps on the event \
between samples. `--wake poll` spins, which burns both cores of this 2-core machine, and under \
--fifo the kernel's real-time throttling (sched_rt_runtime_us = 950000) stalls a thread that \
spins more than 0.95 s of every second for about 50 ms: use poll without --fifo, or only for \
short runs.

Faults: in real time the plant's watchdog trips when no valid plan came for --watchdog-ms \
(default 2 x T_update): it follows the rest of the last plan for at most 1 s, then a safe \
fallback (maximum braking, lane-holding steering) until valid plans return. Every received \
sample is validated; rejections are counted in the summary. A controller killed by a signal is \
reported and the plant finishes in its safe behaviour; --restart-controller N restarts it (it \
rejoins the running plant). The controller exits with an error when the plant is silent for \
--plant-silence-ms. See docs/faults.md.

Output: <out>/<run-id>/ with report.json (merged reports, deadline misses, latency percentiles), \
report.html (verdict, tables, plots, links), trajectory.csv, trajectory.svg (path and gates), \
states.svg (controls and states against time, bounds, watchdog stretches), latency.svg, one .hgrm percentile distribution \
per histogram, the processes' own reports and logs. Ctrl-C stops both processes cleanly.";

/// Options of the pair that `kmpc run` and `kmpc soak` share: the formulation, the clock and
/// timing, the cores and scheduling, the configuration files.
#[derive(Debug, Clone, Args)]
pub struct PairOptions {
    /// MPC formulation: `lhs-cr100` (LHS-KMPC), `ll` (LL-MPC), `ltf`, `ol1-cr70`, ...
    #[arg(long, default_value = "lhs-cr100")]
    pub method: Formulation,
    /// Clock: `real-time` (the plant runs on the wall clock; a late plan is applied late) or
    /// `lockstep` (the plant waits for each plan: deterministic, equals `kmpc sweep`'s harness).
    #[arg(long, value_enum, default_value = "real-time")]
    pub clock: Clock,
    /// Execution horizon T_update [s] (overrides the configuration's `ocp.t_update`).
    #[arg(long)]
    pub t_update: Option<f64>,
    /// Deadline of a controller cycle, state published -> plan published [ms]; default T_update.
    #[arg(long)]
    pub deadline_ms: Option<f64>,
    /// How both processes wait for the peer's samples: `hybrid`, `event` or `poll` (see
    /// `kmpc run --help`).
    #[arg(long, default_value = "hybrid")]
    pub wake: Wake,
    /// Core of the plant process.
    #[arg(long, default_value_t = 0)]
    pub plant_core: usize,
    /// Core of the controller process.
    #[arg(long, default_value_t = 1)]
    pub controller_core: usize,
    /// Do not pin the processes.
    #[arg(long)]
    pub no_pin: bool,
    /// Run both control loops under SCHED_FIFO at this priority (1..=99; needs root or
    /// CAP_SYS_NICE; a refusal is reported and the run goes on).
    #[arg(long, value_name = "PRIORITY")]
    pub fifo: Option<i32>,
    /// Lock both processes' memory (mlockall); a refusal is reported.
    #[arg(long)]
    pub mlock: bool,
    /// Keep both pinned cores from idling (a `SCHED_IDLE` spinner thread in each process): an
    /// idle vCPU of this virtual machine halts and takes tens of microseconds to wake, so event
    /// wake-ups measured one way p99 about 300 us without it and about 35 us with it
    /// (`kmpc bench-ipc [--keep-awake]`). Both cores then show 100 % busy.
    #[arg(long)]
    pub keep_awake: bool,
    /// Plant: spin this many microseconds before each step instead of sleeping through it.
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Override of the scenario's time limit [s].
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Controller configuration (TOML); the built-in defaults when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// QP backend, overriding the configuration: `active-set` or `clarabel` (the linear MPCs'
    /// `solver.backend`; for NL-MPC its subproblems' `sqp.qp_solver`).
    #[arg(long)]
    pub backend: Option<QpBackend>,
    /// Vehicle parameter file (TOML); the built-in HMMWV set when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub params: Option<PathBuf>,
    /// The plant: `planar` (the paper's 3-DOF vehicle) or `roll` (left/right wheel loads, roll
    /// and the wheel-lift rule, from the parameters' `[roll]` section; docs/rollover.md). The
    /// trajectory then has the roll angle, rate and both axles' LTR.
    #[arg(long, default_value = "planar")]
    pub plant: PlantKind,
    /// On `--plant roll`: a run fails on wheel lift when an axle's |LTR| reaches this, in (0, 1].
    #[arg(long, default_value_t = 1.0, value_name = "LTR")]
    pub wheel_lift_ltr: f64,
    /// Test/diagnostic: add this delay [ms] to every `--inject-every`-th solve.
    #[arg(long, default_value_t = 0.0)]
    pub inject_delay_ms: f64,
    /// Test/diagnostic: period of the injected delay in solves.
    #[arg(long, default_value_t = 1)]
    pub inject_every: u64,
    /// Plant watchdog: trip when no valid plan came for this long [ms] (real-time clock);
    /// default 2 x T_update. Then the rest of the last plan (at most 1 s), then the safe fallback.
    #[arg(long, value_name = "MS")]
    pub watchdog_ms: Option<f64>,
    /// Controller: exit with an error when the plant sent no valid state for this long [ms].
    #[arg(long, value_name = "MS", default_value_t = 1000.0)]
    pub plant_silence_ms: f64,
}

/// Options of `kmpc run` (see [`RUN_NOTES`]).
#[derive(Debug, Clone, Args)]
#[command(after_long_help = RUN_NOTES)]
pub struct RunArgs {
    /// Options of the pair.
    #[command(flatten)]
    pub pair: PairOptions,
    /// Scenario `L_OBS1:U0` [m:m/s].
    #[arg(long, default_value = "30:22")]
    pub scenario: String,
    /// Directory the run directories go into.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// Run id (part of the service names and the run directory's name); a fresh one by default.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Instead of one scenario, run every point of a grid (`paper` or `frontier`) one after the
    /// other and report the deadline misses over all of them.
    #[arg(long, value_enum)]
    pub grid: Option<crate::sweep::GridArg>,
    /// Grid resolution `N_LxN_U` for `--grid`.
    #[arg(long, default_value = "11x11")]
    pub resolution: String,
    /// Restart a controller killed by a signal up to this many times (it rejoins the running
    /// plant); 0: report the crash and let the plant finish in its safe behaviour.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub restart_controller: u32,
}

/// A fresh run id: `<prefix>-<unix seconds>-<pid>`.
pub(crate) fn fresh_run_id(prefix: &str) -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    format!("{prefix}-{secs}-{}", std::process::id())
}

/// The effective controller configuration (the file or the defaults, T_update and the QP
/// backend overridden).
pub(crate) fn load_config(args: &PairOptions) -> Result<MpcConfig> {
    let mut config = match &args.config {
        Some(path) => MpcConfig::load(path)?,
        None => MpcConfig::default(),
    };
    if let Some(backend) = args.backend {
        config.solver.backend = backend;
        config.sqp.qp_solver = backend;
    }
    if let Some(t) = args.t_update {
        config.ocp.t_update = t;
        config.validate("--t-update")?;
    }
    Ok(config)
}

/// The pair configuration of one run of `scenario` (`L:U0`) with run id `run_id`: what both
/// processes must agree on, written as `<run dir>/pair.toml`.
pub(crate) fn pair_config(
    args: &PairOptions,
    config: &MpcConfig,
    run_id: &str,
    scenario: &str,
) -> PairConfig {
    PairConfig {
        run_id: run_id.to_string(),
        scenario: scenario.to_string(),
        t_update: config.ocp.t_update,
        wake: args.wake,
        time_limit: args.time_limit,
        // Absolute, so that `pair.toml` means the same file from any directory (`kmpc report`);
        // a path that does not resolve stays as given and fails where it is loaded.
        params: args
            .params
            .as_ref()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone())),
        peer_timeout: 10.0,
        admit_injector: false,
        plant: args.plant,
        wheel_lift_ltr: (args.wheel_lift_ltr != FULL_LIFT_LTR).then_some(args.wheel_lift_ltr),
    }
}

/// The command lines of both processes for one pair run of `scenario` (`L:U0`) into `dir` with
/// run id `run_id`: `(plant, controller)`. Writes the pair configuration `dir/pair.toml` (its
/// services admitting an injector when `admit_injector`) and the effective controller
/// configuration `dir/controller.toml`, which the processes read.
pub(crate) fn pair_arguments(
    args: &PairOptions,
    config: &MpcConfig,
    (run_id, scenario): (&str, &str),
    admit_injector: bool,
    dir: &Path,
) -> Result<(Vec<String>, Vec<String>)> {
    let run_dir = RunDir::create(dir)?;
    let pair = PairConfig {
        admit_injector,
        ..pair_config(args, config, run_id, scenario)
    };
    run_dir.write_toml(PAIR_CONFIG_FILE, &pair)?;
    run_dir.write_toml("controller.toml", config)?;
    let mut common: Vec<String> = vec![
        "--run-dir".into(),
        dir.display().to_string(),
        "--pair-config".into(),
        run_dir.file(PAIR_CONFIG_FILE).display().to_string(),
    ];
    if let Some(p) = args.fifo {
        common.extend(["--fifo".into(), p.to_string()]);
    }
    if args.mlock {
        common.push("--mlock".into());
    }
    if args.keep_awake {
        common.push("--keep-awake".into());
    }
    let with_core = |core: usize| -> Vec<String> {
        let mut v = common.clone();
        if args.no_pin {
            v.push("--no-pin".into());
        } else {
            v.extend(["--core".into(), core.to_string()]);
        }
        v
    };
    let mut plant = with_core(args.plant_core);
    plant.extend([
        "--clock".into(),
        clock_name(args.clock).into(),
        "--spin-us".into(),
        args.spin_us.to_string(),
    ]);
    if let Some(ms) = args.watchdog_ms {
        plant.extend(["--watchdog-ms".into(), ms.to_string()]);
    }
    let mut controller = with_core(args.controller_core);
    controller.extend([
        "--method".into(),
        args.method.to_string(),
        "--config".into(),
        run_dir.file("controller.toml").display().to_string(),
        "--inject-delay-ms".into(),
        args.inject_delay_ms.to_string(),
        "--inject-every".into(),
        args.inject_every.to_string(),
        "--plant-silence-ms".into(),
        args.plant_silence_ms.to_string(),
    ]);
    if let Some(d) = args.deadline_ms {
        controller.extend(["--deadline-ms".into(), d.to_string()]);
    }
    Ok((plant, controller))
}

/// The command-line name of a clock.
fn clock_name(clock: Clock) -> &'static str {
    match clock {
        Clock::Lockstep => "lockstep",
        Clock::RealTime => "real-time",
    }
}

/// The run's settings as written into `report.json` (the scenario and the crash fields are
/// set by `kmpc run` for one run).
pub(crate) fn run_settings(
    args: &PairOptions,
    config: &MpcConfig,
    run_id: &str,
    programs: &Programs,
) -> RunSettings {
    RunSettings {
        run_id: run_id.to_string(),
        method: args.method.to_string(),
        clock: args.clock,
        wake: args.wake,
        t_update: config.ocp.t_update,
        deadline_ms: args.deadline_ms.unwrap_or(config.ocp.t_update * 1e3),
        plant_core: (!args.no_pin).then_some(args.plant_core),
        controller_core: (!args.no_pin).then_some(args.controller_core),
        fifo: args.fifo,
        mlock: args.mlock,
        keep_awake: args.keep_awake,
        programs: programs.describe(),
        l_obs1: None,
        u0: None,
        controller_crashed: None,
        restart_controller: None,
    }
}

/// One pair run of `scenario` (`L:U0`) into `dir` with run id `run_id`: the merged report, the
/// plots and `report.html`; returns the merged report.
fn run_one(
    args: &RunArgs,
    programs: &Programs,
    config: &MpcConfig,
    run_id: &str,
    scenario: &str,
    dir: &Path,
) -> Result<Option<RunReport>> {
    let (plant, controller) = pair_arguments(&args.pair, config, (run_id, scenario), false, dir)?;
    let exit = launch::run_pair(programs, &plant, &controller, args.restart_controller)?;
    if exit == PairExit::Interrupted {
        return Ok(None);
    }
    let (l, u0) = parse_scenario_point(scenario)?;
    let settings = RunSettings {
        l_obs1: Some(l),
        u0: Some(u0),
        controller_crashed: Some(exit == PairExit::ControllerCrashed),
        restart_controller: Some(args.restart_controller),
        ..run_settings(&args.pair, config, run_id, programs)
    };
    let report = RunReport::merge(dir, settings)?;
    RunDir::create(dir)?.write_json(RUN_REPORT_FILE, &report)?;
    let params = Params::load_or_builtin(args.pair.params.as_deref())?;
    let pair = pair_config(&args.pair, config, run_id, scenario);
    write_run_report(
        dir,
        &report,
        pair.scenario_config(),
        &params,
        config.ocp.u_min,
    )?;
    Ok(Some(report))
}

/// The plots of the run directory `dir` and its `report.html`, from its `report` (which must
/// name the scenario), `trajectory.csv` and `.hgrm` files; the scenario's criteria (the pair's
/// time limit and wheel-lift threshold), the vehicle `params` and the lowest speed `u_min` give
/// the bounds.
pub(crate) fn write_run_report(
    dir: &Path,
    report: &RunReport,
    scenario_config: ScenarioConfig,
    params: &Params,
    u_min: f64,
) -> Result<()> {
    let s = &report.settings;
    let (Some(l), Some(u0)) = (s.l_obs1, s.u0) else {
        bail!(
            "{}: the settings name no scenario (l_obs1, u0)",
            dir.join(RUN_REPORT_FILE).display()
        );
    };
    let scenario = DoubleLaneChange::with_config(l, u0, scenario_config);
    let label = report
        .controller
        .report()
        .map_or(s.method.as_str(), |c| c.label.as_str());
    let title = format!(
        "{label} on L_OBS1 = {l} m, U0 = {u0} m/s: {}",
        if report.passed() { "pass" } else { "fail" }
    );
    let bounds = plots::Bounds {
        actuator: params.actuator,
        u_min,
        psi_max: scenario.config.psi_max,
        lane_y: scenario.config.lane_y,
        wheel_lift_ltr: scenario.config.wheel_lift_ltr,
    };
    let figures = plot_run(dir, &title, &scenario, &bounds)?;
    crate::html::run_report(dir, report, &figures)?;
    Ok(())
}

/// The plots of one run directory, written to their files and returned for the report.
fn plot_run(
    dir: &Path,
    title: &str,
    scenario: &DoubleLaneChange,
    bounds: &plots::Bounds,
) -> Result<RunFigures> {
    let rows = plots::read_trajectory(&dir.join("trajectory.csv"))?;
    let trajectory =
        plots::trajectory_with_gates(&dir.join("trajectory.svg"), title, scenario, &rows)?;
    let states = plots::states_and_controls(&dir.join("states.svg"), title, &rows, bounds)?;
    let files = [
        ("solve time", "controller-solve.hgrm"),
        ("IPC one way (state)", "controller-ipc.hgrm"),
        ("response (state -> plan sent)", "controller-response.hgrm"),
        ("IPC one way (plan)", "plant-plan_ipc.hgrm"),
        ("end to end", "plant-end_to_end.hgrm"),
        ("plant wake-up jitter", "plant-wakeup_jitter.hgrm"),
    ];
    let paths: Vec<(&str, PathBuf)> = files.iter().map(|(l, f)| (*l, dir.join(f))).collect();
    let refs: Vec<(&str, &Path)> = paths.iter().map(|(l, p)| (*l, p.as_path())).collect();
    let latency = plots::latency_percentiles(&dir.join("latency.svg"), title, &refs)?;
    Ok(RunFigures {
        trajectory: Figure::new("The path through the gates", "trajectory.svg", trajectory),
        states: Figure::new(
            if rows.first().is_some_and(|r| r.ltr_front.is_some()) {
                "delta_f, a_x, U, psi, y, the roll angle and both axles' LTR against time, with \
                 their bounds"
            } else {
                "delta_f, a_x, U, psi and y against time, with their bounds"
            },
            "states.svg",
            states,
        ),
        latency: latency.map(|svg| Figure::new("Latency percentiles", "latency.svg", svg)),
    })
}

/// Refuses a plant the pair could not fly before anything starts: `--plant roll` on parameters
/// without a `[roll]` section, a wheel-lift threshold outside (0, 1] or on the planar plant.
pub(crate) fn check_plant(args: &PairOptions) -> Result<()> {
    let origin = Params::origin(args.params.as_deref());
    let params = Params::load_or_builtin(args.params.as_deref())?;
    args.plant
        .model(&params)
        .map_err(|e| anyhow!("{origin}: {e}"))?;
    crate::sweep::plant::scenario_config(args.plant, args.wheel_lift_ltr)?;
    Ok(())
}

/// Runs `kmpc run`.
pub fn run(args: &RunArgs) -> Result<()> {
    kmpc_link::rt::install_termination_handler();
    check_plant(&args.pair)?;
    let config = load_config(&args.pair)?;
    let programs = Programs::locate()?;
    let run_id = args.run_id.clone().unwrap_or_else(|| fresh_run_id("run"));
    if let Some(grid) = args.grid {
        return grid::run_grid(args, &programs, &config, &run_id, grid.into());
    }
    parse_scenario_point(&args.scenario)?;
    let dir = args.out.join(&run_id);
    let Some(report) = run_one(args, &programs, &config, &run_id, &args.scenario, &dir)? else {
        eprintln!("kmpc run: interrupted; both processes stopped");
        std::process::exit(130);
    };
    print!("{}", report.summary());
    println!(
        "run directory: {} (report.html, report.json, trajectory.csv, trajectory.svg, states.svg, \
         latency.svg, *.hgrm)",
        dir.display()
    );
    if report.settings.controller_crashed == Some(true) {
        bail!("the controller was killed mid-run (see above); the plant finished on its own");
    }
    if !report.passed() {
        bail!("the maneuver failed");
    }
    Ok(())
}
