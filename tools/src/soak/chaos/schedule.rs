//! The chaos schedule: which fault starts when and for how long. Generated from a seed (one
//! fault per `--chaos-every` slot, at a uniformly random time inside it, the kinds taken in
//! shuffled rounds so each appears as often as the others) or read from a CSV file of the same
//! form the soak writes (`chaos-schedule.csv`: `at_s,kind,duration_s`), so a run can be
//! replayed exactly.

use anyhow::{bail, Context, Result};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What a fault does to the pair.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    PartialOrd,
    Ord,
    Serialize,
    Deserialize,
    clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// kill -9 of the controller; the launcher restarts it after the fault's duration.
    Kill,
    /// Bad plans sent to the plant from outside the controller (NaN, out of range, replayed
    /// and forged sequence numbers).
    BadPlans,
    /// Bad states sent to the controller from outside the plant, likewise.
    BadStates,
    /// A SCHED_FIFO thread above the controller's priority busy on the controller's core.
    Hog,
    /// The controller stopped (SIGSTOP) and continued (SIGCONT).
    Stop,
}

impl FaultKind {
    /// Every kind, in the order of the reports.
    pub const ALL: [FaultKind; 5] = [
        FaultKind::Kill,
        FaultKind::BadPlans,
        FaultKind::BadStates,
        FaultKind::Hog,
        FaultKind::Stop,
    ];

    /// The kind's name (`kill`, `bad-plans`, `bad-states`, `hog`, `stop`).
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Kill => "kill",
            FaultKind::BadPlans => "bad-plans",
            FaultKind::BadStates => "bad-states",
            FaultKind::Hog => "hog",
            FaultKind::Stop => "stop",
        }
    }

    /// The kind of `name`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// The range its duration is drawn from [s]: the restart delay after a kill 0.1-1.5 s, a
    /// burst of bad samples 0.1-1 s, a hog 0.5-3 s, a stop 0.2-2 s.
    pub fn duration_range(self) -> [f64; 2] {
        match self {
            FaultKind::Kill => [0.1, 1.5],
            FaultKind::BadPlans | FaultKind::BadStates => [0.1, 1.0],
            FaultKind::Hog => [0.5, 3.0],
            FaultKind::Stop => [0.2, 2.0],
        }
    }
}

/// One fault of the schedule (a row of `chaos-schedule.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannedFault {
    /// Start, from the start of the soak [s].
    pub at_s: f64,
    /// What it does.
    pub kind: FaultKind,
    /// How long it lasts [s] (for a kill: until the restart).
    pub duration_s: f64,
}

/// Header of `chaos-schedule.csv`.
pub const SCHEDULE_HEADER: &str = "at_s,kind,duration_s";

/// Time kept free before each fault and after it, for its consequences to show and end [s].
pub const QUIET_S: f64 = 2.0;

/// Longest duration a schedule file may give a fault [s].
pub const MAX_FAULT_S: f64 = 60.0;

/// How a schedule is generated.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleSpec {
    /// One fault per this many seconds.
    pub every_s: f64,
    /// No fault before this time [s] (the pair settles).
    pub after_s: f64,
    /// Length of the soak [s]: every fault ends [`QUIET_S`] before it.
    pub duration_s: f64,
    /// The kinds drawn from.
    pub kinds: Vec<FaultKind>,
    /// Seed of the draws.
    pub seed: u64,
}

impl ScheduleSpec {
    /// Refuses a slot too short for its longest fault with the quiet time on both sides.
    fn check(&self) -> Result<()> {
        if self.kinds.is_empty() {
            bail!("--chaos-faults: give at least one fault kind");
        }
        let longest = self
            .kinds
            .iter()
            .map(|k| k.duration_range()[1])
            .fold(0.0, f64::max);
        let shortest = longest + 2.0 * QUIET_S;
        if !(self.every_s.is_finite() && self.every_s >= shortest) {
            bail!(
                "--chaos-every {} s: a slot must hold its longest fault ({longest} s) with {QUIET_S} \
                 s of quiet on each side, so at least {shortest} s",
                self.every_s
            );
        }
        Ok(())
    }

    /// The schedule: slot i is [after + i every, after + (i + 1) every), cut at the soak's end;
    /// its fault starts uniformly in [slot start + quiet, slot end - quiet - duration].
    pub fn generate(&self) -> Result<Vec<PlannedFault>> {
        self.check()?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut round: Vec<FaultKind> = Vec::new();
        let mut faults = Vec::new();
        for slot in 0.. {
            let start = self.after_s + slot as f64 * self.every_s;
            let end = start + self.every_s;
            if end > self.duration_s {
                break;
            }
            if round.is_empty() {
                round = self.kinds.clone();
                round.shuffle(&mut rng);
            }
            let kind = round.pop().expect("refilled");
            let [lo, hi] = kind.duration_range();
            let duration_s = round_ms(rng.random_range(lo..=hi));
            let latest = end - QUIET_S - duration_s;
            let at_s = round_ms(rng.random_range(start + QUIET_S..=latest));
            faults.push(PlannedFault {
                at_s,
                kind,
                duration_s,
            });
        }
        Ok(faults)
    }
}

fn round_ms(s: f64) -> f64 {
    (s * 1e3).round() / 1e3
}

/// Reads a schedule file (`at_s,kind,duration_s`, one fault per row, in time order) and checks
/// it against a soak of `soak_s` seconds.
pub fn read_schedule(path: &Path, soak_s: f64) -> Result<Vec<PlannedFault>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the chaos schedule {}", path.display()))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, header)) if header.trim() == SCHEDULE_HEADER => {}
        _ => bail!(
            "{}: the first line must be `{SCHEDULE_HEADER}`",
            path.display()
        ),
    }
    let mut faults: Vec<PlannedFault> = Vec::new();
    for (i, line) in lines {
        let at = format!("{} line {}", path.display(), i + 1);
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let [at_s, kind, duration_s] = fields[..] else {
            bail!("{at}: expected 3 fields `{SCHEDULE_HEADER}`, found `{line}`");
        };
        let number = |name: &str, v: &str| -> Result<f64> {
            v.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v >= 0.0)
                .with_context(|| format!("{at}: {name} `{v}` is not a number of seconds >= 0"))
        };
        let kind = FaultKind::parse(kind).with_context(|| {
            let names: Vec<&str> = FaultKind::ALL.iter().map(|k| k.name()).collect();
            format!(
                "{at}: unknown fault kind `{kind}` (known: {})",
                names.join(", ")
            )
        })?;
        let fault = PlannedFault {
            at_s: number("at_s", at_s)?,
            kind,
            duration_s: number("duration_s", duration_s)?,
        };
        if !(fault.duration_s > 0.0 && fault.duration_s <= MAX_FAULT_S) {
            bail!(
                "{at}: duration_s {} must be in (0, {MAX_FAULT_S}]",
                fault.duration_s
            );
        }
        if let Some(prev) = faults.last() {
            let free = prev.at_s + prev.duration_s + QUIET_S;
            if fault.at_s < free {
                bail!(
                    "{at}: starts at {} s, before the previous fault ended plus {QUIET_S} s of \
                     quiet ({free} s): faults come one at a time",
                    fault.at_s
                );
            }
        }
        if fault.at_s + fault.duration_s + QUIET_S > soak_s {
            bail!(
                "{at}: ends at {} s, less than {QUIET_S} s before the soak's end ({soak_s} s)",
                fault.at_s + fault.duration_s
            );
        }
        faults.push(fault);
    }
    if faults.is_empty() {
        bail!("{}: no fault in the schedule", path.display());
    }
    Ok(faults)
}

/// The schedule as the CSV text [`read_schedule`] reads.
pub fn schedule_csv(faults: &[PlannedFault]) -> String {
    let mut text = format!("{SCHEDULE_HEADER}\n");
    for f in faults {
        text.push_str(&format!("{},{},{}\n", f.at_s, f.kind.name(), f.duration_s));
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(every_s: f64, duration_s: f64, seed: u64) -> ScheduleSpec {
        ScheduleSpec {
            every_s,
            after_s: 10.0,
            duration_s,
            kinds: FaultKind::ALL.to_vec(),
            seed,
        }
    }

    #[test]
    fn a_generated_schedule_keeps_faults_apart_inside_their_slots_and_cycles_the_kinds() {
        for seed in 0..50 {
            let s = spec(120.0, 3600.0, seed);
            let faults = s.generate().unwrap();
            // Slots [10 + 120 i, 130 + 120 i) up to the hour: 29 of them.
            assert_eq!(faults.len(), 29);
            for (i, f) in faults.iter().enumerate() {
                let start = 10.0 + 120.0 * i as f64;
                let [lo, hi] = f.kind.duration_range();
                assert!(f.duration_s >= lo && f.duration_s <= hi, "{f:?}");
                assert!(f.at_s >= start + QUIET_S - 1e-9, "{f:?}");
                assert!(
                    f.at_s + f.duration_s <= start + 120.0 - QUIET_S + 1e-9,
                    "{f:?}"
                );
            }
            // Every round of five slots holds each kind once.
            for round in faults.chunks_exact(5) {
                let mut kinds: Vec<FaultKind> = round.iter().map(|f| f.kind).collect();
                kinds.sort();
                assert_eq!(kinds, FaultKind::ALL.to_vec());
            }
            // The same seed gives the same schedule; the file form reads back to it.
            assert_eq!(s.generate().unwrap(), faults);
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("chaos-schedule.csv");
            std::fs::write(&path, schedule_csv(&faults)).unwrap();
            assert_eq!(read_schedule(&path, 3600.0).unwrap(), faults);
        }
        assert_ne!(
            spec(120.0, 3600.0, 1).generate().unwrap(),
            spec(120.0, 3600.0, 2).generate().unwrap()
        );
    }

    #[test]
    fn a_slot_too_short_for_its_longest_fault_is_refused() {
        let err = spec(6.0, 600.0, 0).generate().unwrap_err().to_string();
        assert!(err.contains("at least 7 s"), "{err}");
        let only_bursts = ScheduleSpec {
            kinds: vec![FaultKind::BadStates],
            ..spec(5.0, 60.0, 0)
        };
        assert_eq!(only_bursts.generate().unwrap().len(), 10);
        let none = ScheduleSpec {
            kinds: vec![],
            ..spec(60.0, 600.0, 0)
        };
        assert!(none.generate().is_err());
    }

    #[test]
    fn a_bad_schedule_file_is_refused_with_its_line_and_reason() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.csv");
        let cases = [
            ("at,kind\n", "first line must be"),
            (
                "at_s,kind,duration_s\n5,nap,1\n",
                "unknown fault kind `nap` (known: kill",
            ),
            (
                "at_s,kind,duration_s\n5,kill\n",
                "line 2: expected 3 fields",
            ),
            ("at_s,kind,duration_s\n-5,kill,1\n", "at_s `-5`"),
            ("at_s,kind,duration_s\n5,kill,0\n", "duration_s 0 must be"),
            (
                "at_s,kind,duration_s\n5,kill,1\n7,stop,1\n",
                "line 3: starts at 7 s",
            ),
            (
                "at_s,kind,duration_s\n5,hog,3\n59,stop,1\n",
                "before the soak's end (60 s)",
            ),
            ("at_s,kind,duration_s\n", "no fault"),
        ];
        for (text, want) in cases {
            std::fs::write(&path, text).unwrap();
            let err = format!("{:#}", read_schedule(&path, 60.0).unwrap_err());
            assert!(err.contains(want), "{text:?}: {err}");
        }
        let missing = read_schedule(&dir.path().join("none.csv"), 60.0).unwrap_err();
        assert!(format!("{missing:#}").contains("cannot read the chaos schedule"));
    }
}
