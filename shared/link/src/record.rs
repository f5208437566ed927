//! The records the pair streams into its run directory, one type per file, written by the
//! writer threads with `csv` and read back by the same types ([`crate::run_dir::read_csv`]):
//! [`CycleRecord`] (`controller-cycles.csv`), [`PlanEvent`] (`plant-plans.csv`),
//! [`ManeuverRecord`] (`maneuvers.csv`), [`RejectionRecord`] (`*-rejections.csv`) and
//! [`WatchdogRecord`] (`plant-watchdog.csv`). The loops only push the `Copy` records into a ring.
//!
//! Booleans are written `0`/`1` ([`bool01`]) as the files always had them.

use crate::ipc::FoundBy;
use serde::{Deserialize, Serialize};

/// A record type with its CSV file's header (the serde field names, in order: a test checks
/// them against what `csv` writes).
pub trait CsvRecord {
    /// The header line, without the newline.
    const HEADER: &'static str;
}

/// One controller cycle, as logged.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CycleRecord {
    /// Maneuver index of the state.
    pub maneuver: u64,
    /// State sequence number answered.
    pub cycle: u64,
    /// When the plan was published (monotonic clock) [ns].
    pub published_ns: u64,
    /// Plant time of the state [s].
    pub t: f64,
    /// State published -> received [ns].
    pub ipc_ns: u64,
    /// Which part of the wait found the state.
    pub found_by: FoundBy,
    /// Solve wall time (with any injected delay) [ns].
    pub solve_ns: u64,
    /// State published -> plan published [ns].
    pub response_ns: u64,
    /// Solve status (`SolveStatus as u8`).
    pub status: u8,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Past the deadline.
    #[serde(with = "bool01")]
    pub missed: bool,
    /// Older states skipped to answer this one.
    pub skipped: u64,
    /// The scheduled KMPC's scheduling variable |alpha_f| [rad] (empty for the other
    /// formulations and in files written before it).
    #[serde(default)]
    pub sched_alpha_f: Option<f64>,
    /// The CR [%] of the interpolated model the scheduled KMPC used (eq. (29); empty likewise).
    #[serde(default)]
    pub sched_cr: Option<f64>,
}

impl CsvRecord for CycleRecord {
    const HEADER: &'static str = "maneuver,cycle,published_ns,t,ipc_ns,found_by,solve_ns,\
                                  response_ns,status,iterations,missed,skipped,sched_alpha_f,\
                                  sched_cr";
}

/// The per-cycle file of controller instance `instance`: `controller-cycles.csv` for the first
/// start, `controller-cycles-restart-N.csv` for the N-th restart, so the rows of the instance a
/// restart replaces survive.
pub fn cycles_file_name(instance: u32) -> String {
    match instance {
        0 => "controller-cycles.csv".to_string(),
        n => format!("controller-cycles-restart-{n}.csv"),
    }
}

/// One plan the plant received (`plant-plans.csv`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PlanEvent {
    /// Maneuver index.
    pub maneuver: u64,
    /// When the plant took it (monotonic clock) [ns].
    pub received_ns: u64,
    /// Plant time when it was applied [s].
    pub t_applied: f64,
    /// The plan sample's sequence number.
    pub sequence: u64,
    /// The state sequence it answers.
    pub answers: u64,
    /// Solve status.
    pub status: u32,
    /// The controller flagged a deadline miss.
    #[serde(with = "bool01")]
    pub deadline_missed: bool,
    /// State published -> plan received back at the plant [ns].
    pub end_to_end_ns: u64,
    /// Plan published -> received at the plant [ns].
    pub plan_ipc_ns: u64,
}

impl CsvRecord for PlanEvent {
    const HEADER: &'static str = "maneuver,received_ns,t_applied,sequence,answers,status,\
                                  deadline_missed,end_to_end_ns,plan_ipc_ns";
}

/// One maneuver's result (`maneuvers.csv`; wall times on the monotonic clock).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManeuverRecord {
    /// Index in the sequence (0 for the first).
    pub maneuver: u64,
    /// Scenario L_OBS1 [m].
    pub l_obs1: f64,
    /// Scenario U0 [m/s].
    pub u0: f64,
    /// The maneuver passed.
    #[serde(with = "bool01")]
    pub passed: bool,
    /// Plant time at the end [s].
    pub t_end: f64,
    /// Started [ns].
    pub start_ns: u64,
    /// Ended [ns].
    pub end_ns: u64,
    /// Its real-time steps that woke more than a step late.
    pub step_overruns: u64,
    /// The verdict in words (`interrupted` for a maneuver cut short).
    pub verdict: String,
}

impl CsvRecord for ManeuverRecord {
    const HEADER: &'static str =
        "maneuver,l_obs1,u0,passed,t_end,start_ns,end_ns,step_overruns,verdict";
}

/// One received sample the receiver's validation rejected (`plant-rejections.csv`,
/// `controller-rejections.csv`; [`rejections_file_name`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RejectionRecord {
    /// When it was rejected (monotonic clock) [ns].
    pub at_ns: u64,
    /// The receiver's current maneuver index.
    pub maneuver: u64,
    /// The sample's sequence number.
    pub sequence: u64,
    /// Why: the kind's tag (`nonfinite`, `range`, `sequence`, `gap`, `foreign`, ...; kept as
    /// [`crate::sample_check::Rejection::index`]).
    #[serde(with = "rejection_tag")]
    pub kind: usize,
    /// It came from a second publisher while the peer's was alive (an injector).
    #[serde(with = "bool01")]
    pub foreign: bool,
}

impl RejectionRecord {
    /// The record of a sample numbered `sequence` from `origin`, rejected for `why` at `at_ns`
    /// in maneuver `maneuver`.
    pub fn new(
        at_ns: u64,
        maneuver: u64,
        sequence: u64,
        why: &crate::sample_check::Rejection,
        origin: crate::sample_check::Origin,
    ) -> Self {
        Self {
            at_ns,
            maneuver,
            sequence,
            kind: why.index(),
            foreign: origin == crate::sample_check::Origin::Foreign,
        }
    }
}

impl CsvRecord for RejectionRecord {
    const HEADER: &'static str = "at_ns,maneuver,sequence,kind,foreign";
}

/// The rejections file of `side` (`plant` or `controller`) for controller instance `instance`
/// (the plant has only instance 0): `<side>-rejections.csv`, `-restart-N` for the N-th restart.
pub fn rejections_file_name(side: &str, instance: u32) -> String {
    match instance {
        0 => format!("{side}-rejections.csv"),
        n => format!("{side}-rejections-restart-{n}.csv"),
    }
}

/// One change of the plant watchdog's mode (`plant-watchdog.csv`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct WatchdogRecord {
    /// When (monotonic clock) [ns].
    pub at_ns: u64,
    /// Maneuver index.
    pub maneuver: u64,
    /// Plant time [s].
    pub t: f64,
    /// The new mode's code (0 normal, 1 the rest of the last plan, 2 fallback).
    pub mode: u8,
}

impl CsvRecord for WatchdogRecord {
    const HEADER: &'static str = "at_ns,maneuver,t,mode";
}

/// Serde for a rejection kind written as its tag.
pub mod rejection_tag {
    use crate::sample_check::TAGS;
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes the tag of kind `index`.
    pub fn serialize<S: Serializer>(index: &usize, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(TAGS.get(*index).copied().unwrap_or("unknown"))
    }

    /// Reads a tag back into its index.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
        let tag = String::deserialize(d)?;
        TAGS.iter().position(|t| *t == tag).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "`{tag}`: not a rejection kind ({})",
                TAGS.join(", ")
            ))
        })
    }
}

/// Serde for a `bool` written as `0` / `1`.
pub mod bool01 {
    use serde::{Deserialize, Deserializer, Serializer};

    /// Writes `0` or `1`.
    pub fn serialize<S: Serializer>(v: &bool, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_u8(u8::from(*v))
    }

    /// Reads `0` or `1`.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
        match u8::deserialize(d)? {
            0 => Ok(false),
            1 => Ok(true),
            n => Err(serde::de::Error::custom(format!("{n}: expected 0 or 1"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn written<T: Serialize>(rows: &[T]) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in rows {
            w.serialize(r).unwrap();
        }
        String::from_utf8(w.into_inner().unwrap()).unwrap()
    }

    fn round_trip<T: Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(
        rows: &[T],
        header: &str,
    ) {
        let text = written(rows);
        assert_eq!(
            text.lines().next(),
            Some(header),
            "the header matches the fields"
        );
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("records.csv");
        std::fs::write(&path, &text).unwrap();
        let back: Vec<T> = crate::run_dir::read_csv(&path).unwrap();
        assert_eq!(back, rows);
    }

    #[test]
    fn records_round_trip_through_their_csv_files() {
        let cycle = CycleRecord {
            maneuver: 2,
            cycle: 17,
            published_ns: 123_456_789,
            t: 0.1 + 0.2,
            ipc_ns: 35_000,
            found_by: FoundBy::Spin,
            solve_ns: 2_000_000,
            response_ns: 2_100_000,
            status: 1,
            iterations: 12,
            missed: true,
            skipped: 1,
            sched_alpha_f: Some(0.125),
            sched_cr: Some(62.5),
        };
        round_trip(
            &[
                cycle,
                CycleRecord {
                    missed: false,
                    sched_alpha_f: None,
                    sched_cr: None,
                    ..cycle
                },
            ],
            CycleRecord::HEADER,
        );
        let plan = PlanEvent {
            maneuver: 0,
            received_ns: 9,
            t_applied: 1.0 / 3.0,
            sequence: 4,
            answers: 3,
            status: 0,
            deadline_missed: false,
            end_to_end_ns: 5,
            plan_ipc_ns: 6,
        };
        round_trip(&[plan], PlanEvent::HEADER);
        let maneuver = ManeuverRecord {
            maneuver: 1,
            l_obs1: 30.0,
            u0: 22.5,
            passed: false,
            t_end: 7.25,
            start_ns: 1,
            end_ns: 2,
            step_overruns: 3,
            verdict: "fail: hit cone \"2\", at x = 40.0".to_string(),
        };
        round_trip(&[maneuver], ManeuverRecord::HEADER);
        let rejection = RejectionRecord {
            at_ns: 11,
            maneuver: 2,
            sequence: 40,
            kind: 8,
            foreign: true,
        };
        let text = written(&[rejection]);
        assert!(text.contains(",foreign,1"), "{text}");
        round_trip(&[rejection], RejectionRecord::HEADER);
        let mode = WatchdogRecord {
            at_ns: 12,
            maneuver: 1,
            t: 2.5,
            mode: 2,
        };
        round_trip(&[mode], WatchdogRecord::HEADER);
    }

    #[test]
    fn a_cycles_file_without_the_schedule_columns_still_loads() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("controller-cycles.csv");
        let old = "maneuver,cycle,published_ns,t,ipc_ns,found_by,solve_ns,response_ns,status,\
                   iterations,missed,skipped\n0,3,10,0.3,20,spin,30,40,0,5,0,0\n";
        std::fs::write(&path, old).unwrap();
        let rows: Vec<CycleRecord> = crate::run_dir::read_csv(&path).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(
            (rows[0].cycle, rows[0].sched_alpha_f, rows[0].sched_cr),
            (3, None, None)
        );
    }

    #[test]
    fn a_cut_last_line_is_dropped_and_a_renamed_column_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("maneuvers.csv");
        let good = format!("{}\n0,30,22,1,7,1,2,0,pass\n", ManeuverRecord::HEADER);
        std::fs::write(&path, format!("{good}1,30,2")).unwrap();
        let rows: Vec<ManeuverRecord> = crate::run_dir::read_csv(&path).unwrap();
        assert_eq!(rows.len(), 1);
        let renamed = good.replace("step_overruns", "overruns");
        std::fs::write(&path, renamed).unwrap();
        let err = crate::run_dir::read_csv::<ManeuverRecord>(&path)
            .unwrap_err()
            .to_string();
        assert!(err.contains("maneuvers.csv"), "{err}");
        assert!(err.contains("step_overruns"), "{err}");
    }
}
