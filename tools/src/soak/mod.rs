//! `kmpc soak`: one plant process and one controller process, pinned to the two cores, fly the
//! scenario grid back to back on the real-time clock for a given duration; the launcher samples
//! both processes' resident memory, then buckets the streamed records by minute and gives the
//! verdict (lost samples, deadline misses, memory growth after the warm-up, p99 drift).

pub mod chaos;
mod files;
mod minutes;
mod records;
pub mod summary;
mod verdict;

pub use minutes::MinuteRow;
pub use verdict::{Criteria, Drift, RssGrowth};

use crate::run::launch::{run_pair_watched, PairExit, Programs};
use crate::run::{fresh_run_id, load_config, pair_arguments, run_settings, PairOptions};
use crate::sweep::{parse_resolution, GridArg};
use anyhow::{bail, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use kmpc_link::rt::monotonic_ns;
use kmpc_vehicle::scenario::GridKind;
use records::{read_rss, read_steal, ProcSample};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Notes printed under `kmpc soak --help`.
const SOAK_NOTES: &str = "\
What runs: ONE kmpc-plant and ONE kmpc-controller process for the whole soak (so their memory \
is measured over many maneuvers), the plant flying the grid's points one after the other, cycled \
until --duration has passed; the maneuver in progress then finishes, so the soak lasts up to one \
maneuver (at most the 12 s time limit) longer. Each new maneuver restarts plant time; the \
controller starts it from the sample's scenario (Controller::start_maneuver, no allocation).

Verdict (printed last; exit status 1 on FAIL): FAIL on any lost sample (a state the controller \
never received: a sequence gap not explained by the states it skipped), any deadline miss (at \
--deadline-ms, default T_update), resident memory (VmRSS) of either process growing more than \
--max-rss-growth-mib from the first sample after --warmup to the largest later one, or the \
response-time p99 (state published -> plan published) of the last full minute differing from the \
first full minute's by more than --max-p99-drift times, over the minutes in which the host stole \
at most --max-host-steal-pct of either pinned core (the others are named and left out). The \
success rate is reported, not judged.

Output: <out>/<run-id>/ with soak.csv (one row per minute: maneuvers, successes, cycles, deadline \
misses, lost, rejected, IPC / end-to-end / solve / response p50, p99, max [ms], RSS of both \
processes [KiB], the share of the minute the host stole from each pinned core [%], from \
/proc/stat, and the plant's step overruns: 1 ms steps that woke more than a step late, counted in \
the minute their maneuver ended), soak.json (settings, totals, memory, drift, verdict, the minutes), soak.svg \
(per-minute p99 and RSS over time), report.html (verdict, tables, plots, links), rss.csv (every memory sample), maneuver-results.csv (each \
maneuver's verdict, cycles, deadline misses and step overruns), and the processes' own files (maneuvers.csv, \
controller-cycles.csv, plant-plans.csv, trajectory.csv every --record-every plant steps, \
plant.json, controller.json, *.hgrm). Ctrl-C stops both processes and still writes the report of \
what was done (exit status 130).

Chaos (--chaos): faults while the pair flies, one at a time, from a seeded schedule (one per \
--chaos-every slot at a random time inside it, the kinds of --chaos-faults in shuffled rounds) or \
a --chaos-schedule file: `kill` (kill -9 of the controller, restarted by the launcher after the \
fault's 0.1-1.5 s), `bad-plans` / `bad-states` (0.1-1 s of NaN, out-of-range, replayed and \
forged samples sent to the plant / the controller by a third publisher: the pair's services \
then admit one, pair.toml `admit_injector = true`), `hog` (0.5-3 s of a SCHED_FIFO thread above \
the controller's priority, busy on its core; needs root or CAP_SYS_NICE), `stop` (SIGSTOP for \
0.2-2 s, then SIGCONT). Each fault is in force from its start to the first plan the plant \
adopts after it ended, plus --chaos-grace; every deadline miss, lost state, watchdog trip, \
rejected sample and failed maneuver is attributed to the fault in force or to none. FAIL on \
anything no fault explains (a failed maneuver is explained also when its point fails in the \
deterministic reference closed loop, or when the host stole more than --max-host-steal-pct while \
it flew), on a fault whose checks break (a restart rejoining later than --max-rejoin-ms, an \
injected sample not rejected for its reason by its target), on memory growth of the plant or of \
any controller instance after its own warm-up, and on iceoryx2 files left in /dev/shm or \
/tmp/iceoryx2. Extra output: faults.csv (what was done, when), chaos-schedule.csv (replays \
with --chaos-schedule), chaos-faults.csv (each fault and what it caused), chaos-timeline.svg, \
plant-rejections.csv, controller-rejections*.csv, plant-watchdog.csv, and the chaos section of \
soak.json and report.html. See docs/chaos.md.

CI: tests/tests/soak.rs runs `kmpc soak --duration 60s` and asserts the verdict criteria; \
tests/tests/chaos.rs runs a 75 s chaos soak and one of a deliberately broken controller.";

/// Options of `kmpc soak` (see [`SOAK_NOTES`]).
#[derive(Debug, Clone, Args)]
#[command(after_long_help = SOAK_NOTES)]
pub struct SoakArgs {
    /// Options of the pair (as `kmpc run`).
    #[command(flatten)]
    pub pair: PairOptions,
    /// How long to fly maneuvers back to back: seconds, or with a unit, e.g. `90`, `60s`, `10m`,
    /// `1h`.
    #[arg(long, default_value = "1h", value_parser = parse_duration)]
    pub duration: Duration,
    /// The scenario grid (`paper` or `frontier`) whose points are flown in order, cycled.
    #[arg(long, value_enum, default_value = "paper")]
    pub grid: GridArg,
    /// Grid resolution `N_LxN_U`. The default 4x4 (16 maneuvers, about 95 s a pass) makes
    /// every minute fly a similar mix, so minutes compare.
    #[arg(long, default_value = "4x4")]
    pub resolution: String,
    /// Warm-up before memory growth is measured: seconds or with a unit (`30s`, `1m`).
    #[arg(long, default_value = "30s", value_parser = parse_duration)]
    pub warmup: Duration,
    /// Sample both processes' resident memory every this many seconds.
    #[arg(long, default_value_t = 2.0)]
    pub rss_every: f64,
    /// Largest allowed resident-memory growth of either process after the warm-up [MiB].
    #[arg(long, default_value_t = 1.0)]
    pub max_rss_growth_mib: f64,
    /// Largest allowed ratio of the response p99 between the first and the last full minute.
    #[arg(long, default_value_t = 2.0)]
    pub max_p99_drift: f64,
    /// Leave a full minute out of the drift when the host stole more than this share of either
    /// pinned core in it [%] (the steal time of /proc/stat): such a minute measures the host.
    #[arg(long, default_value_t = 1.0)]
    pub max_host_steal_pct: f64,
    /// Plant: write every N-th plant step to trajectory.csv (100: every 0.1 s at the 1 ms step;
    /// an hour then takes 36 000 rows).
    #[arg(long, default_value_t = 100)]
    pub record_every: usize,
    /// Directory the run directory goes into.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
    /// Run id (part of the service names and the run directory's name); a fresh one by default.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Faults while the pair flies.
    #[command(flatten)]
    pub chaos: chaos::ChaosArgs,
}

/// Parses `90`, `90s`, `10m`, `1h`, `1.5h` into a duration.
pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let (number, scale) = match t.char_indices().last() {
        Some((i, 's')) => (&t[..i], 1.0),
        Some((i, 'm')) => (&t[..i], 60.0),
        Some((i, 'h')) => (&t[..i], 3600.0),
        _ => (t, 1.0),
    };
    match number.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(Duration::from_secs_f64(v * scale)),
        _ => Err(format!(
            "`{text}`: expected a positive duration like 90, 60s, 10m or 1h"
        )),
    }
}

/// Runs `kmpc soak`.
pub fn run(args: &SoakArgs) -> Result<()> {
    kmpc_link::rt::install_termination_handler();
    check_args(args)?;
    crate::run::check_plant(&args.pair)?;
    let config = load_config(&args.pair)?;
    let mut programs = Programs::locate()?;
    if let Some(program) = &args.chaos.controller_program {
        programs.controller = (program.clone(), Vec::new());
    }
    let chaos = prepare_chaos(args, &config)?;
    let run_id = args.run_id.clone().unwrap_or_else(|| fresh_run_id("soak"));
    let (n_l, n_u) = parse_resolution(&args.resolution)?;
    let points = GridKind::from(args.grid).points(n_l, n_u);
    let dir = args.out.join(&run_id);
    let list: Vec<String> = points.iter().map(|(l, u)| format!("{l}:{u}")).collect();
    let (mut plant, controller) = pair_arguments(
        &args.pair,
        &config,
        (&run_id, &list[0]),
        chaos.is_some(),
        &dir,
    )?;
    plant.extend([
        "--scenarios".into(),
        list.join(","),
        "--repeat-for".into(),
        args.duration.as_secs_f64().to_string(),
        "--record-every".into(),
        args.record_every.to_string(),
    ]);
    let reference = match &chaos {
        Some(_) => {
            let pair: kmpc_link::pair_config::PairConfig =
                kmpc_link::run_dir::read_toml(&dir.join(kmpc_link::pair_config::PAIR_CONFIG_FILE))?;
            chaos::reference_passes(&args.pair.method, &config, &pair, &points)?
        }
        None => Vec::new(),
    };
    let shm_before = chaos::shared_memory_entries();
    let start_ns = monotonic_ns();
    let flown = fly(args, &programs, (&plant, &controller), chaos, &run_id);
    let Flown {
        exit,
        rss,
        chaos: chaos_run,
        elapsed_s,
    } = flown;
    let (interrupted, pair_failure) = outcome(exit, chaos_run.is_some(), &run_id, &dir)?;
    let criteria = criteria(args);
    let limits = chaos::AttributionLimits {
        t_update: config.ocp.t_update,
        grace_s: args.chaos.chaos_grace.as_secs_f64(),
        max_rejoin_ms: args.chaos.max_rejoin_ms,
        max_host_steal_pct: args.max_host_steal_pct,
    };
    let chaos_run = chaos_run.map(|c| c.into_run(limits, reference, shm_before, pair_failure));
    let settings = summary::SoakSettings {
        run: run_settings(&args.pair, &config, &run_id, &programs),
        duration_s: args.duration.as_secs_f64(),
        grid: format!("{:?}", args.grid).to_lowercase(),
        resolution: args.resolution.clone(),
        grid_points: points.len(),
        criteria,
    };
    let report = files::Soak {
        dir: &dir,
        settings,
        criteria,
        start_ns,
        elapsed_s,
        interrupted,
        rss: &rss,
        chaos: chaos_run.as_ref(),
    }
    .write()?;
    println!("{}", report.summary);
    println!(
        "run directory: {} (report.html, soak.csv, soak.json, soak.svg{})",
        dir.display(),
        if chaos_run.is_some() {
            ", chaos-faults.csv, chaos-timeline.svg"
        } else {
            ""
        }
    );
    println!("{}", report.verdict_line);
    if interrupted {
        std::process::exit(130);
    }
    if !report.pass {
        bail!("the soak failed");
    }
    Ok(())
}

/// How the pair ended: interrupted or not, and (under chaos, where a failing pair is a finding:
/// the report is written and the soak FAILs) how it failed.
fn outcome(
    exit: Result<PairExit>,
    chaos: bool,
    run_id: &str,
    dir: &std::path::Path,
) -> Result<(bool, Option<String>)> {
    Ok(match exit {
        Ok(PairExit::Done) => (false, None),
        Ok(PairExit::Interrupted) => (true, None),
        Ok(PairExit::ControllerCrashed) if chaos => (
            false,
            Some("the controller kept dying; the supervisor stopped restarting it".to_string()),
        ),
        Ok(PairExit::ControllerCrashed) => anyhow::bail!(
            "soak {run_id}: the controller was killed by a signal; the plant finished in its \
             safe behaviour (see {}/plant.json)",
            dir.display()
        ),
        Err(e) if chaos => (false, Some(format!("the pair failed: {e:#}"))),
        Err(e) => return Err(e.context(format!("soak {run_id}: the pair failed"))),
    })
}

/// Refuses options out of range.
fn check_args(args: &SoakArgs) -> Result<()> {
    if !(args.rss_every.is_finite() && args.rss_every > 0.0) || args.record_every == 0 {
        bail!("--rss-every must be positive and --record-every at least 1");
    }
    if !(args.max_rss_growth_mib >= 0.0 && args.max_p99_drift >= 1.0) {
        bail!("--max-rss-growth-mib must be >= 0 and --max-p99-drift >= 1");
    }
    if args.max_host_steal_pct.is_nan() || args.max_host_steal_pct < 0.0 {
        bail!("--max-host-steal-pct must be >= 0");
    }
    if !(args.chaos.max_rejoin_ms.is_finite() && args.chaos.max_rejoin_ms > 0.0) {
        bail!("--max-rejoin-ms must be positive");
    }
    Ok(())
}

/// The verdict's limits from the options.
fn criteria(args: &SoakArgs) -> Criteria {
    Criteria {
        warmup_s: args.warmup.as_secs_f64(),
        max_rss_growth_kib: (args.max_rss_growth_mib * 1024.0) as u64,
        max_p99_drift: args.max_p99_drift,
        max_host_steal_pct: args.max_host_steal_pct,
    }
}

/// The chaos schedule and how faults reach the pair, when `--chaos` is on (checked before
/// anything starts: a bad schedule file or a hog without SCHED_FIFO rights is refused).
fn prepare_chaos(
    args: &SoakArgs,
    config: &kmpc_controller::config::MpcConfig,
) -> Result<Option<(Vec<chaos::PlannedFault>, chaos::ChaosTargets)>> {
    if !args.chaos.chaos {
        if args.chaos.chaos_schedule.is_some() {
            bail!("--chaos-schedule needs --chaos");
        }
        return Ok(None);
    }
    let schedule = args.chaos.schedule(args.duration)?;
    let hog_priority = args.pair.fifo.map_or(50, |p| p + 1);
    if schedule.iter().any(|f| f.kind == chaos::FaultKind::Hog) {
        if hog_priority > 99 || args.pair.no_pin {
            bail!(
                "the `hog` fault needs a SCHED_FIFO priority above the controller's on the \
                 controller's core: not with --fifo 99 or --no-pin (leave `hog` out of \
                 --chaos-faults)"
            );
        }
        chaos::faults::check_hog_allowed(hog_priority)?;
    }
    let t_update = config.ocp.t_update;
    let targets = chaos::ChaosTargets {
        run_id: String::new(),
        controller_core: (!args.pair.no_pin).then_some(args.pair.controller_core),
        hog_priority,
        // Plans ten plant steps apart (the plant drains every step); states half a period apart
        // (the controller drains each period: its buffer of 8 overflows only after a stall of
        // about three periods).
        periods: [
            Duration::from_millis(10),
            Duration::from_secs_f64(t_update / 2.0).max(Duration::from_millis(5)),
        ],
        linger: Duration::from_secs_f64(2.0 * t_update + 0.1),
    };
    Ok(Some((schedule, targets)))
}

/// The chaos part as flown.
struct ChaosFlown {
    settings: chaos::ChaosSettings,
    schedule: Vec<chaos::PlannedFault>,
    log: Vec<chaos::FaultRecord>,
    /// Controller deaths nobody asked for [monotonic ns].
    unexpected_deaths: Vec<u64>,
    /// Controller instances started.
    instances: u32,
}

impl ChaosFlown {
    /// The chaos run to report, with what the soak knew before and after.
    fn into_run(
        self,
        limits: chaos::AttributionLimits,
        reference: Vec<([f64; 2], bool)>,
        shm_before: std::collections::BTreeSet<String>,
        pair_failure: Option<String>,
    ) -> chaos::ChaosRun {
        chaos::ChaosRun {
            settings: self.settings,
            schedule: self.schedule,
            log: self.log,
            unexpected_deaths: self.unexpected_deaths,
            instances: self.instances,
            shm_before,
            limits,
            reference,
            pair_failure,
        }
    }
}

/// What flying the pair left.
struct Flown {
    /// How the pair ended.
    exit: Result<PairExit>,
    /// The memory samples.
    rss: Vec<ProcSample>,
    /// The chaos part, if any.
    chaos: Option<ChaosFlown>,
    /// Seconds from the start to the end.
    elapsed_s: f64,
}

/// Flies the pair for the soak, sampling memory (and running the chaos, if any).
fn fly(
    args: &SoakArgs,
    programs: &Programs,
    (plant, controller): (&[String], &[String]),
    chaos: Option<(Vec<chaos::PlannedFault>, chaos::ChaosTargets)>,
    run_id: &str,
) -> Flown {
    let bar = ProgressBar::new(args.duration.as_secs());
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} s {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let mut rss: Vec<ProcSample> = Vec::new();
    let start = Instant::now();
    let mut next_sample = 0.0;
    let cores = (!args.pair.no_pin).then_some([args.pair.plant_core, args.pair.controller_core]);
    let schedule = chaos.as_ref().map(|c| c.0.clone());
    let mut driver = chaos.map(|(schedule, mut targets)| {
        targets.run_id = run_id.to_string();
        chaos::ChaosDriver::new(schedule, targets, start)
    });
    let mut deaths: Vec<u64> = Vec::new();
    let mut instances = 1;
    // A supervisor restarts a controller that died unasked (counted against the soak).
    let restarts = if driver.is_some() { 100 } else { 0 };
    let exit = run_pair_watched(programs, plant, controller, restarts, &mut |pair| {
        if let Some(d) = driver.as_mut() {
            d.tick(pair);
        }
        deaths.clear();
        deaths.extend(
            pair.deaths
                .iter()
                .filter(|d| !d.on_purpose)
                .map(|d| d.at_ns),
        );
        instances = pair.instance() + 1;
        let t_s = start.elapsed().as_secs_f64();
        bar.set_position(t_s as u64);
        if t_s < next_sample {
            return;
        }
        next_sample = t_s + args.rss_every;
        let Some(controller_pid) = pair.controller_pid() else {
            return;
        };
        if let (Some(p), Some(c)) = (read_rss(pair.plant_pid()), read_rss(controller_pid)) {
            rss.push(ProcSample {
                t_s,
                rss_kib: [p.0, c.0],
                hwm_kib: [p.1, c.1],
                steal_s: cores.and_then(read_steal),
                instance: pair.instance(),
            });
            bar.set_message(format!(
                "RSS plant {:.1} MiB, controller {:.1} MiB",
                p.0 as f64 / 1024.0,
                c.0 as f64 / 1024.0
            ));
        }
    });
    bar.finish_and_clear();
    let elapsed_s = start.elapsed().as_secs_f64();
    let flown = driver.map(|mut d| {
        d.finish(None);
        ChaosFlown {
            settings: args.chaos.settings(),
            schedule: schedule.unwrap_or_default(),
            log: d.log,
            unexpected_deaths: deaths,
            instances,
        }
    });
    Flown {
        exit,
        rss,
        chaos: flown,
        elapsed_s,
    }
}

#[cfg(test)]
mod tests {
    use super::parse_duration;
    use std::time::Duration;

    #[test]
    fn durations_take_seconds_minutes_and_hours() {
        assert_eq!(parse_duration("90"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("60s"), Ok(Duration::from_secs(60)));
        assert_eq!(parse_duration("10m"), Ok(Duration::from_secs(600)));
        assert_eq!(parse_duration("1.5h"), Ok(Duration::from_secs(5400)));
        for bad in ["", "h", "-1m", "0s", "tens", "1d"] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
    }
}
