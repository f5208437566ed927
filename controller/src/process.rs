//! The `kmpc-controller` process: the formulation's controller and the [`ControllerLoop`] in the
//! pair's process shell ([`kmpc_link::process`]), and the files it leaves in the run directory:
//! `controller-cycles.csv`, `controller.json` ([`ControllerReport`]) and one `.hgrm` per
//! histogram.

use crate::args::ControllerProcessArgs;
use crate::config::MpcConfig;
use crate::pair::{ControllerLoop, ControllerLoopError, InjectedDelay, StateValidation};
use crate::report::{ControllerReport, DeadlineReport, CONTROLLER_REPORT_FILE};
use kmpc_link::ipc::{ControllerEndpoint, FoundBy, Side};
use kmpc_link::process::{Flush, ProcessError, ProcessShell, RecordStream};
use kmpc_link::record::{cycles_file_name, rejections_file_name, CycleRecord, RejectionRecord};
use kmpc_link::ring::ring_slots;
use kmpc_link::sample_check::ValidationReport;
use std::time::Duration;

/// The plant went silent mid-run (died or stopped).
#[derive(Debug, thiserror::Error)]
#[error(
    "the plant of run `{run_id}` sent no valid state for {waited_ms} ms (--plant-silence-ms; \
     last accepted state {last}; {rejected}): it died or stopped, so the controller exits"
)]
pub struct PlantGone {
    /// Rejected states so far, with the last reason.
    pub rejected: String,
    /// The run id.
    pub run_id: String,
    /// How long the controller waited [ms].
    pub waited_ms: f64,
    /// The last accepted state's sequence number.
    pub last: u64,
}

/// Upper bound on the cycles of a maneuver (for preallocation): one per control period up to the
/// time limit, with margin for the plant's rounding to whole steps.
pub fn max_cycles(time_limit: f64, t_update: f64) -> usize {
    (time_limit / t_update).ceil() as usize + 4
}

/// The controller's own options checked against T_update: the deadline [ms] and the injected
/// delay.
fn check_options(
    args: &ControllerProcessArgs,
    t_update: f64,
) -> Result<(f64, Option<InjectedDelay>), ProcessError> {
    let deadline_ms = args.deadline_ms.unwrap_or(t_update * 1e3);
    if !(deadline_ms.is_finite() && deadline_ms > 0.0) {
        return Err(ProcessError::Invalid(format!(
            "--deadline-ms {deadline_ms}: must be positive"
        )));
    }
    if !(args.plant_silence_ms.is_finite() && args.plant_silence_ms > t_update * 1e3) {
        return Err(ProcessError::Invalid(format!(
            "--plant-silence-ms {}: must exceed T_update ({} ms)",
            args.plant_silence_ms,
            t_update * 1e3
        )));
    }
    if !(args.inject_delay_ms.is_finite() && args.inject_delay_ms >= 0.0) || args.inject_every == 0
    {
        return Err(ProcessError::Invalid(format!(
            "--inject-delay-ms {} --inject-every {}: need a delay >= 0 and a period >= 1",
            args.inject_delay_ms, args.inject_every
        )));
    }
    let inject = (args.inject_delay_ms > 0.0).then(|| InjectedDelay {
        delay: Duration::from_secs_f64(args.inject_delay_ms * 1e-3),
        every: args.inject_every,
    });
    Ok((deadline_ms, inject))
}

/// The shell and the controller configuration, T_update from the pair (a `--config` whose
/// `ocp.t_update` disagrees with a pair configuration file is refused).
fn configure(args: &ControllerProcessArgs) -> Result<(ProcessShell, MpcConfig), ProcessError> {
    let mut config = match &args.config {
        Some(path) => MpcConfig::load(path)?,
        None => MpcConfig::default(),
    };
    let shell = ProcessShell::new(
        "kmpc-controller",
        &args.process_options(),
        config.ocp.t_update,
    )?;
    if let Some(path) = &args.config {
        let origin = format!("{}'s ocp.t_update", path.display());
        shell.agree_t_update(&origin, config.ocp.t_update)?;
    }
    config.ocp.t_update = shell.pair.t_update;
    config.validate("--t-update")?;
    Ok((shell, config))
}

/// Runs the controller process; returns its report (also written as `controller.json`).
pub fn run(args: &ControllerProcessArgs) -> Result<ControllerReport, ProcessError> {
    run_with(args, StateValidation::Checked)
}

/// [`run`] with the states validated as `validation` says ([`StateValidation::Ignored`] makes
/// the deliberately broken controller of the chaos soak's own test).
pub fn run_with(
    args: &ControllerProcessArgs,
    validation: StateValidation,
) -> Result<ControllerReport, ProcessError> {
    let (shell, config) = configure(args)?;
    let pair = &shell.pair;
    let scenario = pair.scenario()?;
    let params = pair.params()?;
    let t_update = config.ocp.t_update;
    let (deadline_ms, inject) = check_options(args, t_update)?;
    let prepared = args
        .method
        .prepare()
        .map_err(|source| ProcessError::Setup {
            what: format!("method `{}`", args.method),
            source: Box::new(source),
        })?;
    let controller = prepared
        .build_on(pair.plant, &config, &scenario, &params)
        .map_err(ProcessError::Invalid)?;
    let dir = shell.start()?;
    let name = cycles_file_name(args.instance);
    let (cycles_tx, cycles) =
        RecordStream::<CycleRecord>::spawn::<{ ring_slots(1024) }>(&dir, &name, Flush::EachRecord)?;
    let name = rejections_file_name("controller", args.instance);
    let (rejections_tx, rejections) = RecordStream::<RejectionRecord>::spawn::<{ ring_slots(1024) }>(
        &dir,
        &name,
        Flush::EachRecord,
    )?;

    let endpoint = ControllerEndpoint::connect_admitting(
        Side::Controller,
        &pair.run_id,
        pair.wake,
        pair.peer_timeout(),
        pair.admit(),
    )?;
    let rt = shell.go_realtime(1);
    let mut lp = ControllerLoop::new(
        endpoint,
        controller,
        t_update,
        Duration::from_secs_f64(deadline_ms * 1e-3),
        pair.peer_timeout(),
        inject,
        max_cycles(scenario.config.time_limit, t_update),
        cycles_tx,
    )
    .plant_silence(Duration::from_secs_f64(args.plant_silence_ms * 1e-3))
    .with_scenario_config(scenario.config)
    .with_rejections(rejections_tx)
    .with_validation(validation);
    let end = lp.run();
    cycles.finish()?;
    rejections.finish()?;
    let end = end.map_err(|e| loop_error(e, &lp, &pair.run_id))?;

    let s = lp.stats();
    let hists = [&s.solve, &s.ipc, &s.response];
    shell.write_histograms(&dir, "controller", &hists)?;
    let misses = s.miss_count();
    let report = ControllerReport {
        run_id: pair.run_id.clone(),
        method: args.method.to_string(),
        label: args.method.label(),
        wake: pair.wake,
        instance: args.instance,
        end,
        optimal: s.statuses[0],
        inaccurate: s.statuses[1],
        failed: s.statuses[2],
        over_budget: s.statuses[3],
        skipped_states: s.skipped_states,
        found_by: FoundBy::named_counts(&s.found_by)
            .into_iter()
            .map(|(k, n)| (k.to_string(), n))
            .collect(),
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
    shell.write_report(&dir, CONTROLLER_REPORT_FILE, &report)?;
    Ok(report)
}

/// The loop's error for the process: a plant that went silent after its first state is
/// [`PlantGone`], with the rejected states so far.
fn loop_error(e: ControllerLoopError, lp: &ControllerLoop, run_id: &str) -> ProcessError {
    let order = &lp.state_check().order;
    match e {
        ControllerLoopError::PlantSilent {
            waited,
            last: Some(last),
        } => ProcessError::Loop(Box::new(PlantGone {
            run_id: run_id.to_string(),
            waited_ms: waited.as_secs_f64() * 1e3,
            last,
            rejected: format!(
                "{} states rejected, last: {}",
                order.rejected.total(),
                order
                    .last_rejection
                    .map_or("none".to_string(), |r| r.to_string())
            ),
        })),
        e => ProcessError::Loop(Box::new(e)),
    }
}
