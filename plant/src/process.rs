//! The `kmpc-plant` process: options, set-up (run directory, ring writers, link, pinning,
//! SCHED_FIFO, mlockall), the [`PlantLoop`], and the report files it leaves in the run
//! directory: `trajectory.csv`, `plant-plans.csv`, `maneuvers.csv`, `plant.json` and one `.hgrm`
//! per histogram. With `--scenarios` it flies many maneuvers back to back on one link.

use crate::pair::{Clock, PlanEvent, PlantEnd, PlantLoop, PlantTiming, TrajectoryRow};
use crate::sequence::{ManeuverResult, ManeuverSequence};
use crate::watchdog::{WatchdogConfig, WatchdogInterval};
use kmpc_link::ipc::{PlantEndpoint, Side};
use kmpc_link::latency::{write_histogram_files, LatencySummary};
use kmpc_link::pair_args::{parse_scenario_point, PairArgs};
use kmpc_link::ring::{ring, ring_slots, spawn_writer};
use kmpc_link::rt::{install_termination_handler, monotonic_ns, RtStatus};
use kmpc_link::sample_check::ValidationReport;
use kmpc_vehicle::integrate::DEFAULT_PLANT_DT;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::Vehicle;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::time::Duration;

/// Options of `kmpc-plant`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "kmpc-plant",
    version,
    about = "The plant process of the kmpc pair: integrates the ntf vehicle at the plant step, \
             publishes a state every control period over iceoryx2, applies the controller's plans \
             by zero-order hold, writes the trajectory. Normally started by `kmpc run`."
)]
pub struct PlantArgs {
    /// Options shared with the controller process.
    #[command(flatten)]
    pub pair: PairArgs,
    /// Clock: `lockstep` (wait for the plan answering each state; deterministic) or `real-time`
    /// (wall clock; a late plan is applied late).
    #[arg(long, value_enum, default_value = "real-time")]
    pub clock: Clock,
    /// Control period T_update [s] (the controller configuration's `ocp.t_update`).
    #[arg(long, default_value_t = 0.1)]
    pub t_update: f64,
    /// Plant integration step [s].
    #[arg(long, default_value_t = DEFAULT_PLANT_DT)]
    pub plant_dt: f64,
    /// Real time: spin this many microseconds before each step instead of sleeping through it
    /// (lower wake-up jitter, more CPU).
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// Write every N-th plant step to the trajectory (1: every step).
    #[arg(long, default_value_t = 1)]
    pub record_every: usize,
    /// Real time: the watchdog trips when no valid plan came for this long [ms]; default
    /// 2 x T_update. Then the plant follows the rest of the last plan, then the safe fallback
    /// (maximum braking, lane-holding steering; see the README's Faults section).
    #[arg(long, value_name = "MS")]
    pub watchdog_ms: Option<f64>,
    /// Real time: longest time the plant follows the rest of the last plan after the watchdog
    /// tripped, before the fallback takes over [ms] (the plan's end comes first if sooner).
    #[arg(long, value_name = "MS", default_value_t = 1000.0)]
    pub open_loop_max_ms: f64,
    /// Fly these scenarios `L:U0,L:U0,...` back to back on one link instead of `--scenario`
    /// (the first should equal the controller's `--scenario`; later ones reach it in the state
    /// samples). Used by `kmpc soak`.
    #[arg(long, value_name = "L:U0,...")]
    pub scenarios: Option<String>,
    /// With `--scenarios`: cycle through them until this many seconds have passed (the
    /// maneuver in progress then finishes); 0 flies each once.
    #[arg(long, default_value_t = 0.0, value_name = "SECONDS")]
    pub repeat_for: f64,
}

/// The watchdog's part of `plant.json`.
#[derive(Debug, Clone, Serialize)]
pub struct WatchdogReport {
    /// Trip time without a valid plan [ms].
    pub timeout_ms: f64,
    /// Longest open-loop stretch on the last plan [ms].
    pub open_loop_max_ms: f64,
    /// Times the watchdog tripped.
    pub trips: u64,
    /// Trips in which the fallback law took over.
    pub fallbacks: u64,
    /// Plant time spent out of normal control [s].
    pub time_tripped_s: f64,
    /// Plant time spent in the fallback law [s].
    pub time_in_fallback_s: f64,
    /// The intervals (an interval still open at the end has no `end`).
    pub intervals: Vec<WatchdogInterval>,
    /// Intervals beyond the listed ones.
    pub unlisted: u64,
}

/// `plant.json`: what the plant did.
#[derive(Debug, Clone, Serialize)]
pub struct PlantReport {
    /// Run id.
    pub run_id: String,
    /// Clock.
    pub clock: Clock,
    /// Scenario L_OBS1 [m].
    pub l_obs1: f64,
    /// Scenario U0 [m/s].
    pub u0: f64,
    /// True when every maneuver passed.
    pub passed: bool,
    /// The verdict of the last maneuver, in words.
    pub verdict: String,
    /// Maneuvers flown (1 without `--scenarios`); each one's result is in `maneuvers.csv`.
    pub maneuvers: u64,
    /// Maneuvers that passed.
    pub maneuvers_passed: u64,
    /// Interrupted by SIGINT/SIGTERM before the verdict.
    pub interrupted: bool,
    /// Plant time at the end [s].
    pub t_end: f64,
    /// Plant steps integrated.
    pub steps: usize,
    /// State samples published.
    pub states_published: u64,
    /// Plans received.
    pub plans_received: u64,
    /// Plans overtaken by a newer one before the plant saw them.
    pub plans_skipped: u64,
    /// Control periods that began before the previous state's plan had arrived.
    pub plans_late: u64,
    /// Plans the controller flagged as past the deadline.
    pub plans_flagged_late: u64,
    /// Plans of an earlier maneuver that arrived after the next had started (ignored).
    pub plans_stale: u64,
    /// Real-time plant steps that began more than one plant step late.
    pub step_overruns: u64,
    /// Trajectory rows lost to a full ring (0 unless the writer stalled).
    pub rows_dropped: u64,
    /// Plans rejected by validation (never applied).
    pub plan_validation: ValidationReport,
    /// The watchdog (real time).
    pub watchdog: WatchdogReport,
    /// What the system granted of pinning, SCHED_FIFO and mlockall.
    pub rt: RtStatus,
    /// Latency summaries (end-to-end, plan IPC, wake-up jitter).
    pub latency: Vec<LatencySummary>,
}

/// Failure of the plant process.
#[derive(Debug, thiserror::Error)]
pub enum PlantProcessError {
    /// A bad option.
    #[error(transparent)]
    Args(#[from] kmpc_link::pair_args::PairArgError),
    /// A bad parameter file.
    #[error(transparent)]
    Params(#[from] kmpc_vehicle::config_file::ConfigFileError),
    /// The link could not be set up.
    #[error(transparent)]
    Ipc(#[from] kmpc_link::ipc::IpcError),
    /// The loop failed.
    #[error(transparent)]
    Loop(#[from] crate::pair::PlantLoopError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A bad value.
    #[error("{0}")]
    Invalid(String),
}

fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> PlantProcessError + '_ {
    move |source| PlantProcessError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn write_row(w: &mut BufWriter<File>, r: &TrajectoryRow) -> std::io::Result<()> {
    // `{}` prints the shortest text that parses back to the same f64: the CSV is exact.
    write!(w, "{}", r.t)?;
    for v in r.state.iter().chain(r.control.iter()) {
        write!(w, ",{v}")?;
    }
    writeln!(w, ",{}", r.watchdog)
}

fn write_event(w: &mut BufWriter<File>, e: &PlanEvent) -> std::io::Result<()> {
    writeln!(
        w,
        "{},{},{},{},{},{},{},{},{}",
        e.maneuver,
        e.received_ns,
        e.t_applied,
        e.sequence,
        e.answers,
        e.status,
        u8::from(e.deadline_missed),
        e.end_to_end_ns,
        e.plan_ipc_ns
    )
}

fn write_result(w: &mut BufWriter<File>, r: &ManeuverResult) -> std::io::Result<()> {
    let (passed, verdict) = match &r.verdict {
        Some(v) => (v.passed(), v.to_string()),
        None => (false, "interrupted".to_string()),
    };
    writeln!(
        w,
        "{},{},{},{},{},{},{},{},\"{}\"",
        r.index,
        r.l_obs1,
        r.u0,
        u8::from(passed),
        r.t_end,
        r.wall_ns[0],
        r.wall_ns[1],
        r.step_overruns,
        verdict.replace('"', "'")
    )
}

/// Header of `maneuvers.csv`: one row per maneuver (wall times on the monotonic clock;
/// `step_overruns`: its real-time steps that woke more than a step late).
pub const MANEUVERS_HEADER: &str =
    "maneuver,l_obs1,u0,passed,t_end,start_ns,end_ns,step_overruns,verdict";

/// Header of `plant-plans.csv`.
pub const PLANS_HEADER: &str =
    "maneuver,received_ns,t_applied,sequence,answers,status,deadline_missed,end_to_end_ns,plan_ipc_ns";

/// The scenarios to fly: `--scenarios` or the one `--scenario`, with the shared geometry.
fn scenarios(args: &PlantArgs) -> Result<Vec<DoubleLaneChange>, PlantProcessError> {
    let base = args.pair.scenario()?;
    let Some(list) = &args.scenarios else {
        return Ok(vec![base]);
    };
    let points = list
        .split(',')
        .map(|p| {
            parse_scenario_point(p).map(|(l, u0)| DoubleLaneChange::with_config(l, u0, base.config))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if !(args.repeat_for.is_finite() && args.repeat_for >= 0.0) {
        return Err(PlantProcessError::Invalid(format!(
            "--repeat-for {}: must be a number of seconds >= 0",
            args.repeat_for
        )));
    }
    Ok(points)
}

/// Header of `trajectory.csv`.
/// (`watchdog`: 0 normal, 1 following the rest of the last plan, 2 fallback law).
pub const TRAJECTORY_HEADER: &str = "t,x,y,r,V,psi,U,a_x,delta_f,watchdog";

/// Runs the plant process; returns its report (also written as `plant.json`).
pub fn run(args: &PlantArgs) -> Result<PlantReport, PlantProcessError> {
    args.pair.validate()?;
    let dt_ok = |v: f64| v.is_finite() && v > 0.0;
    if !dt_ok(args.t_update) || !dt_ok(args.plant_dt) || args.plant_dt > args.t_update {
        return Err(PlantProcessError::Invalid(format!(
            "--t-update {} and --plant-dt {} must be positive with plant-dt <= t-update",
            args.t_update, args.plant_dt
        )));
    }
    let watchdog = watchdog_config(args)?;
    let scenarios = scenarios(args)?;
    let scenario = scenarios[0];
    let params = args.pair.params()?;
    let dir = &args.pair.run_dir;
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    install_termination_handler();

    let mut sequence = ManeuverSequence {
        scenarios,
        vehicle: Vehicle::new(params, TireKind::Ntf),
        plant_dt: args.plant_dt,
        t_update: args.t_update,
        until_ns: None,
    };
    let traj_path = dir.join("trajectory.csv");
    let mut traj = BufWriter::new(File::create(&traj_path).map_err(io_err(&traj_path))?);
    writeln!(traj, "{TRAJECTORY_HEADER}").map_err(io_err(&traj_path))?;
    let plans_path = dir.join("plant-plans.csv");
    let mut plans = BufWriter::new(File::create(&plans_path).map_err(io_err(&plans_path))?);
    writeln!(plans, "{PLANS_HEADER}").map_err(io_err(&plans_path))?;
    let results_path = dir.join("maneuvers.csv");
    let mut results = BufWriter::new(File::create(&results_path).map_err(io_err(&results_path))?);
    writeln!(results, "{MANEUVERS_HEADER}").map_err(io_err(&results_path))?;
    // The writers start before the loop thread turns SCHED_FIFO, so they stay below it.
    let period = Duration::from_millis(10);
    let (rows_tx, rows_rx) = ring::<_, { ring_slots(8192) }>();
    let (events_tx, events_rx) = ring::<_, { ring_slots(1024) }>();
    let rows_writer = spawn_writer(rows_rx, traj, period, write_row);
    let events_writer = spawn_writer(events_rx, plans, period, write_event);
    let (mut results_tx, results_rx) = ring::<_, { ring_slots(256) }>();
    let results_writer = spawn_writer(results_rx, results, period, write_result);

    let endpoint = PlantEndpoint::connect(
        Side::Plant,
        &args.pair.run_id,
        args.pair.wake,
        args.pair.peer_timeout(),
    )?;
    let rt = args.pair.rt_request(0).apply("kmpc-plant");
    let timing = PlantTiming {
        clock: args.clock,
        spin_ns: args.spin_us * 1000,
        peer_timeout: args.pair.peer_timeout(),
        record_every: args.record_every,
        watchdog,
    };
    let mut plant = PlantLoop::new(
        endpoint,
        sequence.first(),
        args.t_update,
        timing,
        rows_tx,
        events_tx,
    );
    if args.scenarios.is_some() && args.repeat_for > 0.0 {
        sequence.until_ns = Some(monotonic_ns() + (args.repeat_for * 1e9) as u64);
    }
    let end = sequence
        .run(&mut plant, &mut results_tx)
        .and_then(|end| plant.finish().map(|()| end));

    let finish = |w: kmpc_link::ring::Writer<BufWriter<File>>, path: &std::path::Path| {
        let (mut sink, written, dropped) = w.finish();
        written
            .and_then(|_| sink.flush())
            .map_err(io_err(path))
            .map(|()| dropped)
    };
    let rows_dropped = finish(rows_writer, &traj_path)?;
    finish(events_writer, &plans_path)?;
    finish(results_writer, &results_path)?;
    let end = end?;
    let stats = plant.stats();
    let all_passed = end.passed == end.maneuvers;
    let (passed, verdict, interrupted, t_end) = match end.last {
        PlantEnd::Decided(v) => (
            all_passed,
            v.to_string(),
            false,
            plant.steps_done() as f64 * args.plant_dt,
        ),
        PlantEnd::Interrupted { t } => (false, "interrupted".to_string(), true, t),
    };
    let hists = [
        &stats.state_send,
        &stats.end_to_end,
        &stats.plan_ipc,
        &stats.wakeup_jitter,
    ];
    write_histogram_files(dir, "plant", &hists).map_err(io_err(dir))?;
    let report = PlantReport {
        run_id: args.pair.run_id.clone(),
        clock: args.clock,
        l_obs1: scenario.l_obs1,
        u0: scenario.u0,
        passed,
        verdict,
        maneuvers: end.maneuvers,
        maneuvers_passed: end.passed,
        interrupted,
        t_end,
        steps: plant.steps_done(),
        states_published: stats.states_published,
        plans_received: stats.plans_received,
        plans_skipped: stats.plans_skipped,
        plans_late: stats.plans_late,
        plans_flagged_late: stats.plans_flagged_late,
        plans_stale: stats.plans_stale,
        step_overruns: stats.step_overruns,
        rows_dropped,
        plan_validation: ValidationReport::new(&plant.plan_check().order),
        watchdog: watchdog_report(&watchdog, plant.watchdog(), t_end),
        rt,
        latency: hists.iter().map(|h| h.summary()).collect(),
    };
    let json_path = dir.join("plant.json");
    let text = serde_json::to_string_pretty(&report).expect("the report serialises");
    std::fs::write(&json_path, text + "\n").map_err(io_err(&json_path))?;
    Ok(report)
}

/// The watchdog settings from the options (defaults: 2 x T_update, 1 s open loop).
fn watchdog_config(args: &PlantArgs) -> Result<WatchdogConfig, PlantProcessError> {
    let mut config = WatchdogConfig::for_t_update(args.t_update);
    if let Some(ms) = args.watchdog_ms {
        config.timeout = ms * 1e-3;
    }
    config.open_loop_max = args.open_loop_max_ms * 1e-3;
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let open_loop_ok = config.open_loop_max.is_finite() && config.open_loop_max >= 0.0;
    if !(positive(config.timeout) && open_loop_ok) {
        return Err(PlantProcessError::Invalid(format!(
            "--watchdog-ms {:?} must be positive and --open-loop-max-ms {} at least 0",
            args.watchdog_ms, args.open_loop_max_ms
        )));
    }
    Ok(config)
}

/// The watchdog's report; an interval still open counts up to `t_end`.
fn watchdog_report(
    config: &WatchdogConfig,
    watchdog: &crate::watchdog::Watchdog,
    t_end: f64,
) -> WatchdogReport {
    let (intervals, unlisted) = watchdog.all_intervals();
    let tripped = |i: &WatchdogInterval| i.end.unwrap_or(t_end) - i.start;
    let fallback =
        |i: &WatchdogInterval| i.fallback_start.map_or(0.0, |f| i.end.unwrap_or(t_end) - f);
    WatchdogReport {
        timeout_ms: config.timeout * 1e3,
        open_loop_max_ms: config.open_loop_max * 1e3,
        trips: intervals.len() as u64 + unlisted,
        fallbacks: intervals
            .iter()
            .filter(|i| i.fallback_start.is_some())
            .count() as u64,
        // `+ 0.0`: the sum of no f64 is -0.0, which would print as "-0.000 s".
        time_tripped_s: intervals.iter().map(tripped).sum::<f64>() + 0.0,
        time_in_fallback_s: intervals.iter().map(fallback).sum::<f64>() + 0.0,
        intervals,
        unlisted,
    }
}
