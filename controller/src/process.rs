//! The `kmpc-controller` process: options, set-up (the formulation's controller, ring writer,
//! link, pinning, SCHED_FIFO, mlockall), the [`ControllerLoop`], and the report files it leaves in
//! the run directory: `controller-cycles.csv`, `controller.json` and one `.hgrm` per histogram.

use crate::config::MpcConfig;
use crate::methods::Formulation;
use crate::pair::{ControllerEnd, ControllerLoop, CycleRecord, DeadlineMiss, InjectedDelay};
use kmpc_link::ipc::{ControllerEndpoint, FoundBy, Side, Wake};
use kmpc_link::latency::{write_histogram_files, LatencySummary};
use kmpc_link::pair_args::PairArgs;
use kmpc_link::ring::{ring, ring_slots, spawn_writer};
use kmpc_link::rt::{install_termination_handler, RtStatus};
use kmpc_link::sample_check::ValidationReport;
use serde::Serialize;
use std::fs::File;
use std::io::{LineWriter, Write};
use std::path::PathBuf;
use std::time::Duration;

/// Options of `kmpc-controller`.
#[derive(Debug, Clone, clap::Parser)]
#[command(
    name = "kmpc-controller",
    version,
    about = "The controller process of the kmpc pair: wakes on each state sample from the plant, \
             solves the MPC of the chosen formulation, publishes the plan over iceoryx2, monitors \
             the deadline. Normally started by `kmpc run`."
)]
pub struct ControllerArgs {
    /// Options shared with the plant process.
    #[command(flatten)]
    pub pair: PairArgs,
    /// MPC formulation: `lhs-cr100` (LHS-KMPC), `ll` (LL-MPC), `ltf`, `ol1-cr70`, ... (any name
    /// `kmpc sweep --methods` takes).
    #[arg(long, default_value = "lhs-cr100")]
    pub method: Formulation,
    /// Controller configuration (TOML); the built-in defaults (`config/kmpc.toml`) when absent.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// Deadline of a cycle, state published -> plan published [ms]; default T_update.
    #[arg(long)]
    pub deadline_ms: Option<f64>,
    /// Test/diagnostic: add this delay [ms] to every `--inject-every`-th solve (a deliberately
    /// slow controller, to exercise the deadline monitor).
    #[arg(long, default_value_t = 0.0)]
    pub inject_delay_ms: f64,
    /// Test/diagnostic: period of the injected delay in solves (the N-th, 2N-th, ... solve).
    #[arg(long, default_value_t = 1)]
    pub inject_every: u64,
    /// Plant death: after the first state, exit with an error (code 1) when no valid state came
    /// for this long [ms]. Must exceed T_update.
    #[arg(long, value_name = "MS", default_value_t = 1000.0)]
    pub plant_silence_ms: f64,
    /// Which start of the controller within one run this is: 0 for the first, N for the N-th
    /// restart (`kmpc run --restart-controller` passes it). A restart writes its cycles to
    /// `controller-cycles-restart-N.csv`, so the rows of the instance it replaces survive.
    #[arg(long, default_value_t = 0)]
    pub instance: u32,
}

/// The per-cycle file of controller instance `instance` (see [`ControllerArgs::instance`]).
pub fn cycles_file_name(instance: u32) -> String {
    match instance {
        0 => "controller-cycles.csv".to_string(),
        n => format!("controller-cycles-restart-{n}.csv"),
    }
}

/// The deadline-miss report.
#[derive(Debug, Clone, Serialize)]
pub struct DeadlineReport {
    /// The deadline [ms].
    pub deadline_ms: f64,
    /// Cycles (plans published).
    pub cycles: u64,
    /// Cycles past the deadline.
    pub misses: u64,
    /// misses / cycles.
    pub miss_rate: f64,
    /// Largest response time minus deadline [ms] (0 without misses).
    pub worst_overrun_ms: f64,
    /// Each miss with its cycle (the state sequence number) and plant time.
    pub missed_cycles: Vec<DeadlineMiss>,
}

/// `controller.json`: what the controller did.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerReport {
    /// Run id.
    pub run_id: String,
    /// Formulation name.
    pub method: String,
    /// The paper's name of the formulation.
    pub label: String,
    /// How it waited for states.
    pub wake: Wake,
    /// Which start of the controller within the run wrote this report (0: the first; a
    /// controller killed by a signal writes none).
    pub instance: u32,
    /// How the loop ended.
    pub end: ControllerEnd,
    /// Solves per status.
    pub optimal: u64,
    /// Solves to reduced accuracy.
    pub inaccurate: u64,
    /// Failed solves (previous plan kept).
    pub failed: u64,
    /// Solves stopped by the budget.
    pub over_budget: u64,
    /// States skipped because a newer one was waiting.
    pub skipped_states: u64,
    /// Solved states by the part of the wait that found them (`pending`, `spin`, `approach`,
    /// `event`): with `--wake hybrid` nearly all should be `spin`.
    pub found_by: std::collections::BTreeMap<&'static str, u64>,
    /// States rejected by validation (never solved on).
    pub state_validation: ValidationReport,
    /// Maneuvers flown (more than 1 when the plant flies a sequence, as in the soak).
    pub maneuvers: u64,
    /// Injected delay [ms] and its period, if any.
    pub injected_delay: Option<(f64, u64)>,
    /// The deadline monitor's report.
    pub deadline: DeadlineReport,
    /// What the system granted of pinning, SCHED_FIFO and mlockall.
    pub rt: RtStatus,
    /// Latency summaries (solve, IPC one way, response).
    pub latency: Vec<LatencySummary>,
}

/// Failure of the controller process.
#[derive(Debug, thiserror::Error)]
pub enum ControllerProcessError {
    /// A bad option.
    #[error(transparent)]
    Args(#[from] kmpc_link::pair_args::PairArgError),
    /// A bad configuration or parameter file.
    #[error(transparent)]
    Config(#[from] kmpc_vehicle::config_file::ConfigFileError),
    /// The Koopman model could not be loaded.
    #[error("method `{method}`: {source}")]
    Model {
        /// The formulation.
        method: String,
        /// The error.
        source: kmpc_koopman::ModelFileError,
    },
    /// The link could not be set up.
    #[error(transparent)]
    Ipc(#[from] kmpc_link::ipc::IpcError),
    /// The loop failed.
    #[error(transparent)]
    Loop(#[from] crate::pair::ControllerLoopError),
    /// The plant went silent mid-run (died or stopped).
    #[error(
        "the plant of run `{run_id}` sent no valid state for {waited_ms} ms (--plant-silence-ms; \
         last accepted state {last}; {rejected}): it died or stopped, so the controller exits"
    )]
    PlantGone {
        /// Rejected states so far, with the last reason.
        rejected: String,
        /// The run id.
        run_id: String,
        /// How long the controller waited [ms].
        waited_ms: f64,
        /// The last accepted state's sequence number, or `none`.
        last: String,
    },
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

fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> ControllerProcessError + '_ {
    move |source| ControllerProcessError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Header of `controller-cycles.csv`.
pub const CYCLES_HEADER: &str =
    "maneuver,cycle,published_ns,t,ipc_ns,found_by,solve_ns,response_ns,status,iterations,missed,\
     skipped";

fn write_cycle(w: &mut LineWriter<File>, c: &CycleRecord) -> std::io::Result<()> {
    writeln!(
        w,
        "{},{},{},{},{},{},{},{},{},{},{},{}",
        c.maneuver,
        c.cycle,
        c.published_ns,
        c.t,
        c.ipc_ns,
        c.found_by.name(),
        c.solve_ns,
        c.response_ns,
        c.status,
        c.iterations,
        u8::from(c.missed),
        c.skipped
    )
}

/// Upper bound on the cycles of a maneuver (for preallocation): one per control period up to the
/// time limit, with margin for the plant's rounding to whole steps.
pub fn max_cycles(time_limit: f64, t_update: f64) -> usize {
    (time_limit / t_update).ceil() as usize + 4
}

/// Runs the controller process; returns its report (also written as `controller.json`).
pub fn run(args: &ControllerArgs) -> Result<ControllerReport, ControllerProcessError> {
    args.pair.validate()?;
    let config = match &args.config {
        Some(path) => MpcConfig::load(path)?,
        None => MpcConfig::default(),
    };
    let scenario = args.pair.scenario()?;
    let params = args.pair.params()?;
    let t_update = config.ocp.t_update;
    let deadline_ms = args.deadline_ms.unwrap_or(t_update * 1e3);
    if !(deadline_ms.is_finite() && deadline_ms > 0.0) {
        return Err(ControllerProcessError::Invalid(format!(
            "--deadline-ms {deadline_ms}: must be positive"
        )));
    }
    if !(args.plant_silence_ms.is_finite() && args.plant_silence_ms > t_update * 1e3) {
        return Err(ControllerProcessError::Invalid(format!(
            "--plant-silence-ms {}: must exceed T_update ({} ms)",
            args.plant_silence_ms,
            t_update * 1e3
        )));
    }
    if !(args.inject_delay_ms.is_finite() && args.inject_delay_ms >= 0.0) || args.inject_every == 0
    {
        return Err(ControllerProcessError::Invalid(format!(
            "--inject-delay-ms {} --inject-every {}: need a delay >= 0 and a period >= 1",
            args.inject_delay_ms, args.inject_every
        )));
    }
    let inject = (args.inject_delay_ms > 0.0).then(|| InjectedDelay {
        delay: Duration::from_secs_f64(args.inject_delay_ms * 1e-3),
        every: args.inject_every,
    });
    let prepared = args
        .method
        .prepare()
        .map_err(|source| ControllerProcessError::Model {
            method: args.method.to_string(),
            source,
        })?;
    let controller = prepared.build(&config, &scenario, &params);
    let dir = &args.pair.run_dir;
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    install_termination_handler();

    let cycles_path = dir.join(cycles_file_name(args.instance));
    // Line-buffered (one write per cycle, by the writer thread): a controller killed by a
    // signal leaves every cycle it finished in the file.
    let mut cycles = LineWriter::new(File::create(&cycles_path).map_err(io_err(&cycles_path))?);
    writeln!(cycles, "{CYCLES_HEADER}").map_err(io_err(&cycles_path))?;
    let (cycles_tx, cycles_rx) = ring::<_, { ring_slots(1024) }>();
    let writer = spawn_writer(cycles_rx, cycles, Duration::from_millis(10), write_cycle);

    let endpoint = ControllerEndpoint::connect(
        Side::Controller,
        &args.pair.run_id,
        args.pair.wake,
        args.pair.peer_timeout(),
    )?;
    let rt = args.pair.rt_request(1).apply("kmpc-controller");
    let mut lp = ControllerLoop::new(
        endpoint,
        controller,
        t_update,
        Duration::from_secs_f64(deadline_ms * 1e-3),
        args.pair.peer_timeout(),
        inject,
        max_cycles(scenario.config.time_limit, t_update),
        cycles_tx,
    )
    .plant_silence(Duration::from_secs_f64(args.plant_silence_ms * 1e-3))
    .with_scenario_config(scenario.config);
    let end = lp.run();
    let (mut sink, written, _) = writer.finish();
    written
        .and_then(|_| sink.flush())
        .map_err(io_err(&cycles_path))?;
    let order = &lp.state_check().order;
    let rejected = format!(
        "{} states rejected, last: {}",
        order.rejected.total(),
        order
            .last_rejection
            .map_or("none".to_string(), |r| r.to_string())
    );
    let end = end.map_err(|e| match e {
        crate::pair::ControllerLoopError::PlantSilent {
            waited,
            last: Some(last),
        } => ControllerProcessError::PlantGone {
            run_id: args.pair.run_id.clone(),
            waited_ms: waited.as_secs_f64() * 1e3,
            last: last.to_string(),
            rejected,
        },
        e => e.into(),
    })?;

    let s = lp.stats();
    let hists = [&s.solve, &s.ipc, &s.response];
    write_histogram_files(dir, "controller", &hists).map_err(io_err(dir))?;
    let misses = s.miss_count();
    let report = ControllerReport {
        run_id: args.pair.run_id.clone(),
        method: args.method.to_string(),
        label: args.method.label(),
        wake: args.pair.wake,
        instance: args.instance,
        end,
        optimal: s.statuses[0],
        inaccurate: s.statuses[1],
        failed: s.statuses[2],
        over_budget: s.statuses[3],
        skipped_states: s.skipped_states,
        found_by: FoundBy::named_counts(&s.found_by),
        state_validation: ValidationReport::new(&lp.state_check().order),
        maneuvers: s.maneuvers,
        injected_delay: inject.map(|i| (i.delay.as_secs_f64() * 1e3, i.every)),
        deadline: DeadlineReport {
            deadline_ms,
            cycles: s.solves,
            misses,
            miss_rate: if s.solves > 0 {
                misses as f64 / s.solves as f64
            } else {
                0.0
            },
            worst_overrun_ms: s.misses.iter().map(|m| m.overrun_ms).fold(0.0, f64::max),
            missed_cycles: s.misses.to_vec(),
        },
        rt,
        latency: hists.iter().map(|h| h.summary()).collect(),
    };
    let json_path = dir.join("controller.json");
    let text = serde_json::to_string_pretty(&report).expect("the report serialises");
    std::fs::write(&json_path, text + "\n").map_err(io_err(&json_path))?;
    Ok(report)
}
