//! `kmpc soak --chaos`: faults while the pair flies. A seeded schedule (or a schedule file)
//! brings one fault at a time: kill -9 of the controller with a restart, bursts of bad plans and
//! bad states from a third publisher, a SCHED_FIFO CPU hog on the controller's core, SIGSTOP /
//! SIGCONT of the controller. Afterwards every miss, lost state, watchdog stretch, rejected
//! sample and failed maneuver is attributed to the fault in force or to none
//! ([`attribution`]); what no fault explains fails the soak, as does a fault whose own checks
//! break, a controller instance whose memory grew, and shared memory left behind.

pub mod attribution;
pub mod faults;
pub mod inject;
mod reference;
mod report;
pub mod schedule;
mod timeline;

pub use attribution::{Attribution, AttributionLimits, ChaosRecords, FaultRow, Unexplained};
pub use faults::{ChaosDriver, ChaosTargets, FaultRecord};
pub use reference::reference_passes;
pub use report::{ChaosReport, ChaosRun};
pub use schedule::{FaultKind, PlannedFault};

use super::verdict::InstanceMemory;
use anyhow::Result;
use clap::Args;
use kmpc_link::record::rejections_file_name;
use kmpc_link::run_dir::read_csv;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Options of `kmpc soak --chaos`.
#[derive(Debug, Clone, Args)]
pub struct ChaosArgs {
    /// Inject faults while the pair flies (see "Chaos" below).
    #[arg(long)]
    pub chaos: bool,
    /// One fault per this long, at a random time inside each slot: seconds or with a unit
    /// (`2m`, `30s`); at least the longest fault drawn plus 4 s.
    #[arg(long, default_value = "2m", value_parser = super::parse_duration)]
    pub chaos_every: Duration,
    /// The fault kinds drawn, comma-separated: kill, bad-plans, bad-states, hog, stop.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "kill,bad-plans,bad-states,hog,stop"
    )]
    pub chaos_faults: Vec<FaultKind>,
    /// Seed of the schedule's draws.
    #[arg(long, default_value_t = 1)]
    pub chaos_seed: u64,
    /// No fault before this time: the pair settles first.
    #[arg(long, default_value = "10s", value_parser = super::parse_duration)]
    pub chaos_after: Duration,
    /// A schedule file instead of the draws: CSV `at_s,kind,duration_s` (as the soak writes
    /// `chaos-schedule.csv`), faults in time order, 2 s apart at least.
    #[arg(long, value_name = "FILE.csv")]
    pub chaos_schedule: Option<PathBuf>,
    /// Time a fault's consequences may take after its recovery (the first plan the plant
    /// adopts after it) and still be the fault's.
    #[arg(long, default_value = "2s", value_parser = super::parse_duration)]
    pub chaos_grace: Duration,
    /// Longest time from a controller's restart to its first plan adopted by the plant [ms].
    #[arg(long, default_value_t = 1000.0)]
    pub max_rejoin_ms: f64,
    /// For the soak's own tests: run this controller program instead of kmpc-controller (for
    /// instance a deliberately broken build, which the verdict must catch).
    #[arg(long, value_name = "PROGRAM")]
    pub controller_program: Option<PathBuf>,
}

/// The chaos settings as `soak.json` has them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChaosSettings {
    /// Slot length of a drawn schedule [s] (`None`: a schedule file).
    pub every_s: Option<f64>,
    /// The schedule file, if one was given.
    pub schedule_file: Option<PathBuf>,
    /// The kinds drawn.
    pub kinds: Vec<FaultKind>,
    /// Seed of the draws.
    pub seed: u64,
    /// Grace after a recovery [s].
    pub grace_s: f64,
    /// Rejoin limit [ms].
    pub max_rejoin_ms: f64,
    /// The controller program, when not kmpc-controller.
    pub controller_program: Option<PathBuf>,
}

/// Shared memory and iceoryx2 files before and after the soak.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SharedMemoryCheck {
    /// Entries before.
    pub before: usize,
    /// Entries after.
    pub after: usize,
    /// Entries after that were not there before (must be none).
    pub left_behind: Vec<String>,
}

/// The chaos part of `soak.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChaosSummary {
    /// Settings.
    pub settings: ChaosSettings,
    /// Faults by kind.
    pub faults_by_kind: Vec<(FaultKind, usize)>,
    /// Controller restarts.
    pub restarts: u64,
    /// Longest rejoin after a restart [ms].
    pub worst_rejoin_ms: Option<f64>,
    /// Bad samples injected, and of them rejected.
    pub injected: [u64; 2],
    /// Each fault and what it caused.
    pub faults: Vec<FaultRow>,
    /// What no fault explains.
    pub unexplained: Unexplained,
    /// Failed maneuvers outside the faults that the reference or the host explains.
    pub other_failures: attribution::OtherFailures,
    /// Memory of each controller instance over its life.
    pub controller_instances: Vec<InstanceMemory>,
    /// Shared memory before and after.
    pub shared_memory: SharedMemoryCheck,
}

impl ChaosArgs {
    /// The schedule for a soak of `duration`: the file's, or drawn.
    pub fn schedule(&self, duration: Duration) -> Result<Vec<PlannedFault>> {
        let duration_s = duration.as_secs_f64();
        match &self.chaos_schedule {
            Some(path) => schedule::read_schedule(path, duration_s),
            None => schedule::ScheduleSpec {
                every_s: self.chaos_every.as_secs_f64(),
                after_s: self.chaos_after.as_secs_f64(),
                duration_s,
                kinds: self.chaos_faults.clone(),
                seed: self.chaos_seed,
            }
            .generate(),
        }
    }

    /// The settings for `soak.json`.
    pub fn settings(&self) -> ChaosSettings {
        let mut kinds = self.chaos_faults.clone();
        kinds.sort();
        kinds.dedup();
        ChaosSettings {
            every_s: self
                .chaos_schedule
                .is_none()
                .then_some(self.chaos_every.as_secs_f64()),
            schedule_file: self.chaos_schedule.clone(),
            kinds,
            seed: self.chaos_seed,
            grace_s: self.chaos_grace.as_secs_f64(),
            max_rejoin_ms: self.max_rejoin_ms,
            controller_program: self.controller_program.clone(),
        }
    }
}

/// The iceoryx2 entries on this machine: `/dev/shm/iox2_*` and every file under
/// `/tmp/iceoryx2`.
pub fn shared_memory_entries() -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with("iox2_") {
                out.insert(format!("/dev/shm/{name}"));
            }
        }
    }
    let mut stack = vec![PathBuf::from("/tmp/iceoryx2")];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(path.display().to_string());
            }
        }
    }
    out
}

/// The check of `after` against `before`.
pub fn shared_memory_check(
    before: &BTreeSet<String>,
    after: &BTreeSet<String>,
) -> SharedMemoryCheck {
    SharedMemoryCheck {
        before: before.len(),
        after: after.len(),
        left_behind: after.difference(before).cloned().collect(),
    }
}

/// Reads every instance's file of `name(instance)` in `dir` (instances 0..=last), in order.
fn read_instances<T: serde::de::DeserializeOwned>(
    dir: &Path,
    last: u32,
    name: impl Fn(u32) -> String,
) -> Result<Vec<T>> {
    let mut out = Vec::new();
    for instance in 0..=last {
        let path = dir.join(name(instance));
        if path.exists() {
            out.extend(read_csv::<T>(&path)?);
        }
    }
    Ok(out)
}

/// Reads the records of a chaos soak in `dir` whose controller ran `instances` times.
pub fn read_records(
    dir: &Path,
    instances: u32,
    faults: Vec<FaultRecord>,
    unexpected_deaths: Vec<u64>,
) -> Result<ChaosRecords> {
    let last = instances.saturating_sub(1);
    let mut cycles: Vec<super::records::Cycle> =
        read_instances(dir, last, kmpc_link::record::cycles_file_name)?;
    cycles.sort_by_key(|c| c.published_ns);
    Ok(ChaosRecords {
        faults,
        plans: super::records::read_plans(dir)?,
        modes: read_csv(&dir.join("plant-watchdog.csv"))?,
        plant_rejections: read_csv(&dir.join(rejections_file_name("plant", 0)))?,
        controller_rejections: read_instances(dir, last, |i| {
            rejections_file_name("controller", i)
        })?,
        cycles,
        maneuvers: super::records::read_maneuvers(dir)?,
        unexpected_deaths,
        reference: Vec::new(),
        steal: Vec::new(),
    })
}

/// Writes `faults.csv` (what happened), as [`FaultRecord`]s.
pub fn write_fault_log(dir: &Path, log: &[FaultRecord]) -> Result<()> {
    crate::output::write_atomically(&dir.join("faults.csv"), |w| {
        crate::output::write_csv(w, log)
    })
}

/// Writes `chaos-faults.csv`, one row per fault with what it caused.
pub fn write_fault_table(dir: &Path, rows: &[FaultRow]) -> Result<()> {
    let path = dir.join("chaos-faults.csv");
    crate::output::write_atomically(&path, |w| crate::output::write_csv(w, rows))
}

pub use timeline::timeline;

/// Redraws `chaos-timeline.svg` of the chaos soak in `dir` (summarised by `summary`) from its
/// records, as the soak drew it (`kmpc report` does, in today's drawing).
pub fn redraw_timeline(dir: &Path, summary: &super::summary::SoakSummary) -> Result<()> {
    let Some(chaos) = &summary.chaos else {
        return Ok(());
    };
    let faults: Vec<FaultRecord> = read_csv(&dir.join("faults.csv"))?;
    let (Some(first), Some(row)) = (faults.first(), chaos.faults.first()) else {
        return Ok(());
    };
    // The soak's start on the records' clock, from the first fault's start and its offset.
    let start_ns = first.start_ns.saturating_sub((row.at_s * 1e9) as u64);
    let end_ns = start_ns + (summary.elapsed_s * 1e9) as u64;
    let instances = chaos.restarts as u32 + 1;
    let records = read_records(dir, instances, faults, Vec::new())?;
    let title = format!("chaos soak: {} faults", records.faults.len());
    timeline(
        &dir.join("chaos-timeline.svg"),
        &records,
        [start_ns, end_ns],
        &title,
    )?;
    Ok(())
}
