//! Carrying out the schedule while the pair flies: the launcher's watcher calls
//! [`ChaosDriver::tick`] about every 10 ms; it starts the next fault when it is due, ends the
//! one in force when its time is up, and logs each as a [`FaultRecord`] (`faults.csv`) with
//! its start and end on the records' clock. One fault at a time.

use super::inject::{burst, Injected, Target};
use super::schedule::{FaultKind, PlannedFault};
use crate::run::launch::PairHandle;
use anyhow::Result;
use kmpc_link::record::CsvRecord;
use kmpc_link::rt::{monotonic_ns, pin_to_core, set_fifo};
use serde::{Deserialize, Serialize};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One fault as it happened (a row of `faults.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// Index in the schedule.
    pub index: usize,
    /// What it did (the kind's name).
    pub kind: String,
    /// Planned start, from the start of the soak [s].
    pub planned_at_s: f64,
    /// Planned duration [s].
    pub duration_s: f64,
    /// Start (monotonic clock, as the processes' records) [ns].
    pub start_ns: u64,
    /// End: the restart, the SIGCONT, the hog's or the burst's last instant [ns].
    pub end_ns: u64,
    /// The controller instance in force at the start (the one a kill killed).
    pub instance: u32,
    /// Bad samples sent by variant (bursts only).
    pub injected_nonfinite: u64,
    /// Out-of-range samples sent.
    pub injected_range: u64,
    /// Replayed samples sent.
    pub injected_replay: u64,
    /// Forged samples sent.
    pub injected_forged: u64,
    /// What went wrong carrying it out (empty when nothing did).
    pub problem: String,
}

impl CsvRecord for FaultRecord {
    const HEADER: &'static str = "index,kind,planned_at_s,duration_s,start_ns,end_ns,instance,\
                                  injected_nonfinite,injected_range,injected_replay,\
                                  injected_forged,problem";
}

impl FaultRecord {
    /// The kind.
    pub fn fault_kind(&self) -> Option<FaultKind> {
        FaultKind::parse(&self.kind)
    }

    /// The samples injected.
    pub fn injected(&self) -> Injected {
        Injected {
            nonfinite: self.injected_nonfinite,
            range: self.injected_range,
            replay: self.injected_replay,
            forged: self.injected_forged,
        }
    }
}

/// How faults reach the pair.
#[derive(Debug, Clone)]
pub struct ChaosTargets {
    /// The run id (the injector joins its services).
    pub run_id: String,
    /// The controller's core (the hog pins there); `None` when the pair is not pinned.
    pub controller_core: Option<usize>,
    /// The hog's SCHED_FIFO priority (above the controller's).
    pub hog_priority: i32,
    /// How often a burst sends a plan, and a state.
    pub periods: [Duration; 2],
    /// How long an injector stays after its burst, so the receivers drain it.
    pub linger: Duration,
}

/// The fault in force.
enum Active {
    Kill {
        restart_at: Instant,
    },
    Burst {
        thread: JoinHandle<Result<Injected, String>>,
    },
    Hog {
        thread: JoinHandle<Result<(), String>>,
    },
    Stop {
        until: Instant,
    },
}

/// Runs the schedule.
pub struct ChaosDriver {
    schedule: Vec<PlannedFault>,
    targets: ChaosTargets,
    started: Instant,
    next: usize,
    active: Option<(Active, FaultRecord)>,
    /// The faults carried out so far.
    pub log: Vec<FaultRecord>,
}

impl ChaosDriver {
    /// A driver of `schedule` whose times count from `started`.
    pub fn new(schedule: Vec<PlannedFault>, targets: ChaosTargets, started: Instant) -> Self {
        Self {
            schedule,
            targets,
            started,
            next: 0,
            active: None,
            log: Vec::new(),
        }
    }

    /// Ends the fault in force when its time is up, then starts the next one when it is due.
    pub fn tick(&mut self, pair: &mut PairHandle) {
        if let Some((active, record)) = self.active.take() {
            match self.try_end(active, record, pair) {
                Ok(record) => self.log.push(record),
                Err(still) => {
                    self.active = Some(*still);
                    return;
                }
            }
        }
        let Some(fault) = self.schedule.get(self.next).copied() else {
            return;
        };
        if self.started.elapsed().as_secs_f64() < fault.at_s {
            return;
        }
        self.next += 1;
        let mut record = FaultRecord {
            index: self.next - 1,
            kind: fault.kind.name().to_string(),
            planned_at_s: fault.at_s,
            duration_s: fault.duration_s,
            instance: pair.instance(),
            start_ns: monotonic_ns(),
            ..FaultRecord::default()
        };
        match self.start(fault, pair) {
            Ok(active) => self.active = Some((active, record)),
            Err(problem) => {
                record.end_ns = monotonic_ns();
                record.problem = problem;
                self.log.push(record);
            }
        }
    }

    /// Starts `fault`.
    fn start(&self, fault: PlannedFault, pair: &mut PairHandle) -> Result<Active, String> {
        let until = Instant::now() + Duration::from_secs_f64(fault.duration_s);
        let t = &self.targets;
        Ok(match fault.kind {
            FaultKind::Kill => match pair.kill_controller() {
                Ok(true) => Active::Kill { restart_at: until },
                Ok(false) => return Err("the controller was not running".to_string()),
                Err(e) => return Err(format!("{e:#}")),
            },
            FaultKind::BadPlans | FaultKind::BadStates => {
                let (target, period) = match fault.kind {
                    FaultKind::BadPlans => (Target::Plant, t.periods[0]),
                    _ => (Target::Controller, t.periods[1]),
                };
                let (run_id, linger) = (t.run_id.clone(), t.linger);
                let thread =
                    std::thread::spawn(move || burst(&run_id, target, period, until, linger));
                Active::Burst { thread }
            }
            FaultKind::Hog => {
                let (core, priority) = (t.controller_core, t.hog_priority);
                Active::Hog {
                    thread: std::thread::spawn(move || hog(core, priority, until)),
                }
            }
            FaultKind::Stop => {
                if !pair.signal_controller(libc::SIGSTOP) {
                    return Err("the controller was not running".to_string());
                }
                Active::Stop { until }
            }
        })
    }

    /// Ends `active` when its time is up (the record completed), or gives it back.
    fn try_end(
        &self,
        active: Active,
        mut record: FaultRecord,
        pair: &mut PairHandle,
    ) -> Result<FaultRecord, Box<(Active, FaultRecord)>> {
        let planned_end = record.start_ns + (record.duration_s * 1e9) as u64;
        match active {
            Active::Kill { restart_at } if Instant::now() >= restart_at => {
                record.end_ns = monotonic_ns();
                if let Err(e) = pair.restart_controller() {
                    record.problem = format!("restart failed: {e:#}");
                }
            }
            Active::Stop { until } if Instant::now() >= until => {
                record.end_ns = monotonic_ns();
                if !pair.signal_controller(libc::SIGCONT) {
                    record.problem = "the stopped controller was gone".to_string();
                }
            }
            Active::Burst { thread } if thread.is_finished() => {
                record.end_ns = planned_end.min(monotonic_ns());
                match thread.join() {
                    Ok(Ok(sent)) => {
                        record.injected_nonfinite = sent.nonfinite;
                        record.injected_range = sent.range;
                        record.injected_replay = sent.replay;
                        record.injected_forged = sent.forged;
                    }
                    Ok(Err(e)) => record.problem = format!("injector: {e}"),
                    Err(_) => record.problem = "the injector thread panicked".to_string(),
                }
            }
            Active::Hog { thread } if thread.is_finished() => {
                record.end_ns = planned_end.min(monotonic_ns());
                match thread.join() {
                    Ok(Ok(())) => {}
                    Ok(Err(e)) => record.problem = format!("hog: {e}"),
                    Err(_) => record.problem = "the hog thread panicked".to_string(),
                }
            }
            still => return Err(Box::new((still, record))),
        }
        Ok(record)
    }

    /// At the end of the soak: ends a fault still in force at once (a stopped controller is
    /// continued, a killed one is left down: the plant has finished), waiting for its thread.
    pub fn finish(&mut self, pair: Option<&mut PairHandle>) {
        let Some((active, mut record)) = self.active.take() else {
            return;
        };
        record.end_ns = monotonic_ns();
        record.problem = "still in force when the soak ended".to_string();
        match active {
            Active::Stop { .. } => {
                if let Some(pair) = pair {
                    pair.signal_controller(libc::SIGCONT);
                }
            }
            Active::Burst { thread } => {
                let _ = thread.join();
            }
            Active::Hog { thread } => {
                let _ = thread.join();
            }
            Active::Kill { .. } => {}
        }
        self.log.push(record);
    }
}

/// The CPU hog: this thread on `core` at SCHED_FIFO `priority`, busy until `until`.
fn hog(core: Option<usize>, priority: i32, until: Instant) -> Result<(), String> {
    if let Some(core) = core {
        pin_to_core(core)?;
    }
    set_fifo(priority)?;
    while Instant::now() < until {
        std::hint::spin_loop();
    }
    Ok(())
}

/// Checks that this process may run a SCHED_FIFO thread (the hog needs it), on a short-lived
/// thread of its own.
pub fn check_hog_allowed(priority: i32) -> Result<()> {
    let probe = std::thread::spawn(move || set_fifo(priority));
    match probe.join() {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => anyhow::bail!(
            "--chaos-faults includes `hog`, which needs a SCHED_FIFO thread at priority \
             {priority}, but {e} (run as root or with CAP_SYS_NICE, or leave `hog` out)"
        ),
        Err(_) => anyhow::bail!("the SCHED_FIFO probe thread panicked"),
    }
}
