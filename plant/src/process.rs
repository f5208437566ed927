//! The `kmpc-plant` process: the [`PlantLoop`] in the pair's process shell
//! ([`kmpc_link::process`]), and the files it leaves in the run directory: `trajectory.csv`,
//! `plant-plans.csv`, `maneuvers.csv`, `plant.json` ([`PlantReport`]) and one `.hgrm` per
//! histogram. With `--scenarios` it flies many maneuvers back to back on one link.

use crate::args::{PlantArgs, DEFAULT_T_UPDATE};
use crate::pair::{PlantEnd, PlantLoop, PlantRecords, PlantTiming, TrajectoryRow};
use crate::report::{PlantReport, WatchdogReport, PLANT_REPORT_FILE};
use crate::sequence::{ManeuverResult, ManeuverSequence, SequenceEnd};
use crate::watchdog::WatchdogConfig;
use kmpc_link::ipc::{PlantEndpoint, Side};
use kmpc_link::pair_config::{parse_scenario_point, PairConfig};
use kmpc_link::process::{Flush, ProcessError, ProcessShell, RecordStream};
use kmpc_link::record::{
    rejections_file_name, CsvRecord, ManeuverRecord, PlanEvent, RejectionRecord, WatchdogRecord,
};
use kmpc_link::ring::{ring_slots, Producer};
use kmpc_link::rt::{monotonic_ns, RtStatus};
use kmpc_link::run_dir::RunDir;
use kmpc_link::sample_check::ValidationReport;
use kmpc_vehicle::plant::PlantKind;
use kmpc_vehicle::scenario::DoubleLaneChange;
use std::fs::File;

/// Header of `trajectory.csv`.
/// (`watchdog`: 0 normal, 1 following the rest of the last plan, 2 fallback law).
pub const TRAJECTORY_HEADER: &str = "t,x,y,r,V,psi,U,a_x,delta_f,watchdog";

/// Header of `trajectory.csv` on the roll plant: [`TRAJECTORY_HEADER`], then the roll angle
/// [rad], rate [rad/s] and the front and rear load transfer ratios.
pub const ROLL_TRAJECTORY_HEADER: &str =
    "t,x,y,r,V,psi,U,a_x,delta_f,watchdog,phi,p,ltr_front,ltr_rear";

/// One trajectory row; `{}` prints the shortest text that parses back to the same f64, so the
/// CSV is exact. A roll-plant row has the roll columns.
fn write_row(w: &mut csv::Writer<File>, r: &TrajectoryRow) -> csv::Result<()> {
    let values = std::iter::once(r.t).chain(r.state).chain(r.control);
    let roll = r.roll.map(|g| [g.phi, g.p, g.ltr[0], g.ltr[1]]);
    w.write_record(
        values
            .map(|v| v.to_string())
            .chain([r.watchdog.to_string()])
            .chain(roll.into_iter().flatten().map(|v| v.to_string())),
    )
}

fn write_result(w: &mut csv::Writer<File>, r: &ManeuverResult) -> csv::Result<()> {
    w.serialize(ManeuverRecord::from(r))
}

/// The scenarios to fly: `--scenarios` or the pair's one, with the pair's geometry.
fn scenarios(args: &PlantArgs, pair: &PairConfig) -> Result<Vec<DoubleLaneChange>, ProcessError> {
    let base = pair.scenario()?;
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
        return Err(ProcessError::Invalid(format!(
            "--repeat-for {}: must be a number of seconds >= 0",
            args.repeat_for
        )));
    }
    Ok(points)
}

/// Runs the plant process; returns its report (also written as `plant.json`).
pub fn run(args: &PlantArgs) -> Result<PlantReport, ProcessError> {
    let shell = ProcessShell::new("kmpc-plant", &args.process_options(), DEFAULT_T_UPDATE)?;
    let t_update = shell.pair.t_update;
    if !(args.plant_dt.is_finite() && args.plant_dt > 0.0 && args.plant_dt <= t_update) {
        return Err(ProcessError::Invalid(format!(
            "--t-update {t_update} and --plant-dt {} must be positive with plant-dt <= t-update",
            args.plant_dt
        )));
    }
    let watchdog = watchdog_config(args, t_update)?;
    let scenarios = scenarios(args, &shell.pair)?;
    let scenario = scenarios[0];
    let params = shell.pair.params()?;
    let plant_model = shell
        .pair
        .plant
        .model(&params)
        .map_err(ProcessError::Invalid)?;
    let dir = shell.start()?;

    let mut sequence = ManeuverSequence {
        scenarios,
        plant: plant_model,
        plant_dt: args.plant_dt,
        t_update,
        until_ns: None,
    };
    // The writers start before the loop thread turns SCHED_FIFO, so they stay below it.
    let header = match shell.pair.plant {
        PlantKind::Planar => TRAJECTORY_HEADER,
        PlantKind::Roll => ROLL_TRAJECTORY_HEADER,
    };
    let (files, (rows_tx, events_tx, mut results_tx, records)) = PlantFiles::open(&dir, header)?;
    let pair = &shell.pair;
    let (wake, timeout) = (pair.wake, pair.peer_timeout());
    let endpoint =
        PlantEndpoint::connect_admitting(Side::Plant, &pair.run_id, wake, timeout, pair.admit())?;
    let rt = shell.go_realtime(0);
    let timing = PlantTiming {
        clock: args.clock,
        spin_ns: args.spin_us * 1000,
        peer_timeout: pair.peer_timeout(),
        record_every: args.record_every,
        watchdog,
    };
    let first = sequence.first();
    let mut plant =
        PlantLoop::new(endpoint, first, t_update, timing, rows_tx, events_tx).with_records(records);
    if args.scenarios.is_some() && args.repeat_for > 0.0 {
        sequence.until_ns = Some(monotonic_ns() + (args.repeat_for * 1e9) as u64);
    }
    let end = sequence
        .run(&mut plant, &mut results_tx)
        .and_then(|end| plant.finish().map(|()| end));

    let rows_dropped = files.finish()?;
    let end = end.map_err(|e| ProcessError::Loop(Box::new(e)))?;
    let stats = plant.stats();
    let hists = [
        &stats.state_send,
        &stats.end_to_end,
        &stats.plan_ipc,
        &stats.wakeup_jitter,
    ];
    shell.write_histograms(&dir, "plant", &hists)?;
    let mut report = report(args, &plant, &watchdog, end, rt);
    report.run_id = pair.run_id.clone();
    (report.l_obs1, report.u0, report.rows_dropped) = (scenario.l_obs1, scenario.u0, rows_dropped);
    shell.write_report(&dir, PLANT_REPORT_FILE, &report)?;
    Ok(report)
}

/// The report of the finished `plant` (the run id, the scenario and the dropped rows are the
/// caller's to set).
fn report(
    args: &PlantArgs,
    plant: &PlantLoop,
    watchdog: &WatchdogConfig,
    end: SequenceEnd,
    rt: RtStatus,
) -> PlantReport {
    let stats = plant.stats();
    let (passed, verdict, interrupted, t_end) = match end.last {
        PlantEnd::Decided(v) => (
            end.passed == end.maneuvers,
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
    PlantReport {
        run_id: String::new(),
        clock: args.clock,
        l_obs1: 0.0,
        u0: 0.0,
        passed,
        verdict,
        maneuvers: end.maneuvers,
        maneuvers_passed: end.passed,
        interrupted,
        t_end,
        steps: plant.steps_done(),
        counters: stats.counters,
        rows_dropped: 0,
        plan_validation: ValidationReport::new(&plant.plan_check().order),
        watchdog: WatchdogReport::new(watchdog, plant.watchdog(), t_end),
        rt,
        latency: hists.iter().map(|h| h.summary()).collect(),
    }
}

/// The record files of the plant and their writer threads.
struct PlantFiles {
    rows: RecordStream<TrajectoryRow>,
    events: RecordStream<PlanEvent>,
    results: RecordStream<ManeuverResult>,
    rejections: RecordStream<RejectionRecord>,
    modes: RecordStream<WatchdogRecord>,
}

/// The producer ends of [`PlantFiles`] for the loop: trajectory rows, plan events, results,
/// and the rejection and watchdog-mode records.
type PlantProducers = (
    Producer<TrajectoryRow>,
    Producer<PlanEvent>,
    Producer<ManeuverResult>,
    PlantRecords,
);

impl PlantFiles {
    /// Creates `trajectory.csv` (with `header`), `plant-plans.csv`, `maneuvers.csv`, `plant-rejections.csv`
    /// and `plant-watchdog.csv` with their writers.
    fn open(dir: &RunDir, header: &str) -> Result<(Self, PlantProducers), ProcessError> {
        let (rows_tx, rows) = RecordStream::spawn_with::<{ ring_slots(8192) }>(
            dir,
            "trajectory.csv",
            header,
            Flush::AtEnd,
            write_row,
        )?;
        let (events_tx, events) =
            RecordStream::spawn::<{ ring_slots(1024) }>(dir, "plant-plans.csv", Flush::AtEnd)?;
        let (results_tx, results) = RecordStream::spawn_with::<{ ring_slots(256) }>(
            dir,
            "maneuvers.csv",
            ManeuverRecord::HEADER,
            Flush::AtEnd,
            write_result,
        )?;
        let (rejections_tx, rejections) = RecordStream::spawn::<{ ring_slots(4096) }>(
            dir,
            &rejections_file_name("plant", 0),
            Flush::AtEnd,
        )?;
        let (modes_tx, modes) =
            RecordStream::spawn::<{ ring_slots(1024) }>(dir, "plant-watchdog.csv", Flush::AtEnd)?;
        let files = Self {
            rows,
            events,
            results,
            rejections,
            modes,
        };
        let records = PlantRecords {
            rejections: rejections_tx,
            modes: modes_tx,
        };
        Ok((files, (rows_tx, events_tx, results_tx, records)))
    }

    /// Drains and closes the files; returns the trajectory rows dropped on a full ring.
    fn finish(self) -> Result<u64, ProcessError> {
        let rows_dropped = self.rows.finish()?;
        self.events.finish()?;
        self.results.finish()?;
        self.rejections.finish()?;
        self.modes.finish()?;
        Ok(rows_dropped)
    }
}

/// The watchdog settings from the options (defaults: 2 x T_update, 1 s open loop).
fn watchdog_config(args: &PlantArgs, t_update: f64) -> Result<WatchdogConfig, ProcessError> {
    let mut config = WatchdogConfig::for_t_update(t_update);
    if let Some(ms) = args.watchdog_ms {
        config.timeout = ms * 1e-3;
    }
    config.open_loop_max = args.open_loop_max_ms * 1e-3;
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let open_loop_ok = config.open_loop_max.is_finite() && config.open_loop_max >= 0.0;
    if !(positive(config.timeout) && open_loop_ok) {
        return Err(ProcessError::Invalid(format!(
            "--watchdog-ms {:?} must be positive and --open-loop-max-ms {} at least 0",
            args.watchdog_ms, args.open_loop_max_ms
        )));
    }
    Ok(config)
}
