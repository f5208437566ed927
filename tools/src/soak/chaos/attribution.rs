//! Who did it: every deadline miss, lost state, watchdog stretch, rejected sample and failed
//! maneuver of a chaos soak is attributed to the fault in force, or to none. A fault is in force
//! over its window, from its start to its recovery (the first plan the plant adopted after the
//! fault ended: for a kill, the restarted controller's first plan) plus a grace for the
//! consequences (a late plan after SIGCONT, a maneuver the fallback spoiled). Then each fault's
//! own checks: it was carried out, a restart rejoined in time, every injected sample was rejected
//! for its own reason and counted, by the side it targeted.

use super::faults::FaultRecord;
use super::inject::{Injected, FORGED_SEQUENCE, INJECTED_STATE_TIME};
use super::schedule::FaultKind;
use crate::soak::records::{lost_states, Cycle, ManeuverRow, PlanTaken};
use kmpc_link::record::{RejectionRecord, WatchdogRecord};
use kmpc_link::sample_check::TAGS;
use serde::{Deserialize, Serialize};

/// Everything the pair and the launcher recorded, on one clock (monotonic ns).
#[derive(Debug, Clone, Default)]
pub struct ChaosRecords {
    /// The faults carried out.
    pub faults: Vec<FaultRecord>,
    /// Plans the plant adopted.
    pub plans: Vec<PlanTaken>,
    /// The plant watchdog's mode changes.
    pub modes: Vec<WatchdogRecord>,
    /// Plans the plant rejected.
    pub plant_rejections: Vec<RejectionRecord>,
    /// States the controllers rejected (every instance).
    pub controller_rejections: Vec<RejectionRecord>,
    /// Every instance's cycles, in time order.
    pub cycles: Vec<Cycle>,
    /// The maneuvers.
    pub maneuvers: Vec<ManeuverRow>,
    /// Controller deaths by a signal the chaos did not cause, and when [ns].
    pub unexpected_deaths: Vec<u64>,
    /// Each grid point `[L_OBS1, U0]` and whether it passes in the reference closed loop.
    pub reference: Vec<([f64; 2], bool)>,
    /// The host's steal time so far on the plant's and the controller's core [s], sampled at
    /// the times given [ns] (empty when not pinned).
    pub steal: Vec<(u64, [f64; 2])>,
}

/// The limits of the attribution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AttributionLimits {
    /// Control period [s] (answered states must lie on its grid).
    pub t_update: f64,
    /// Time a fault's consequences may take after its recovery [s].
    pub grace_s: f64,
    /// Longest time from a restart to the restarted controller's first adopted plan [ms].
    pub max_rejoin_ms: f64,
    /// A maneuver that failed while the host stole more than this share of a pinned core [%]
    /// failed for the host, not for a fault (the soak's `--max-host-steal-pct`).
    pub max_host_steal_pct: f64,
}

/// One fault and what it caused (a row of `chaos-faults.csv`, an entry of `soak.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRow {
    /// Index in the schedule.
    pub index: usize,
    /// The kind's name.
    pub kind: String,
    /// Start, from the start of the soak [s].
    pub at_s: f64,
    /// How long it was in force [s].
    pub duration_s: f64,
    /// From its end to the first plan the plant adopted after it [ms] (a kill: the rejoin).
    pub recovered_ms: Option<f64>,
    /// Its window's end, from the start of the soak [s].
    pub window_end_s: f64,
    /// Deadline misses in its window.
    pub deadline_misses: u64,
    /// States the controller never received, in its window.
    pub lost_states: u64,
    /// Watchdog trips that began in its window.
    pub watchdog_trips: u64,
    /// Time the plant followed the rest of the last plan, in those stretches [s].
    pub stale_plan_s: f64,
    /// Time under the fallback law, in those stretches [s].
    pub fallback_s: f64,
    /// Plans the plant rejected in its window.
    pub plans_rejected: u64,
    /// States the controller rejected in its window.
    pub states_rejected: u64,
    /// Bad samples injected.
    pub injected: u64,
    /// Of the rejections, those of the injector's samples.
    pub injected_rejected: u64,
    /// Maneuvers that failed while it was in force.
    pub failed_maneuvers: u64,
    /// Its own checks held.
    pub ok: bool,
    /// What broke, `; `-separated (empty when ok).
    pub problems: String,
}

/// What no fault explains.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Unexplained {
    /// Deadline misses outside every window.
    pub deadline_misses: u64,
    /// States lost outside every window.
    pub lost_states: u64,
    /// Watchdog trips that began outside every window.
    pub watchdog_trips: u64,
    /// Plans rejected outside every window (or injected ones outside a bad-plans window).
    pub plans_rejected: u64,
    /// States rejected likewise.
    pub states_rejected: u64,
    /// Failed maneuvers no window overlaps.
    pub failed_maneuvers: u64,
    /// Injected samples acted on: states the controller answered, forged plans the plant
    /// adopted (always a fault of the receiver).
    pub injected_answered: u64,
    /// Controller deaths the chaos did not cause.
    pub controller_deaths: u64,
    /// The first few of them, in words.
    pub examples: Vec<String>,
}

impl Unexplained {
    fn note(&mut self, what: String) {
        if self.examples.len() < 10 {
            self.examples.push(what);
        }
    }
}

/// Failed maneuvers outside every window that something else explains.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OtherFailures {
    /// Their point fails in the reference closed loop too (the formulation's own limit).
    pub nominal: u64,
    /// The host stole more than the limit of a pinned core while they flew.
    pub host_steal: u64,
}

/// The attribution's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attribution {
    /// One row per fault.
    pub faults: Vec<FaultRow>,
    /// What no fault explains.
    pub unexplained: Unexplained,
    /// Failed maneuvers outside the windows that the reference or the host explains.
    pub other_failures: OtherFailures,
    /// Why the chaos part fails (empty: it passes).
    pub reasons: Vec<String>,
}

/// A watchdog stretch out of normal control: start, fallback start, end [ns].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stretch {
    start: u64,
    fallback: Option<u64>,
    end: u64,
}

/// The stretches in `modes` (a stretch still open at the end closes at `end_ns`).
fn stretches(modes: &[WatchdogRecord], end_ns: u64) -> Vec<Stretch> {
    let mut out = Vec::new();
    let mut open: Option<Stretch> = None;
    for m in modes {
        match (m.mode, open.as_mut()) {
            (0, Some(s)) => {
                s.end = m.at_ns;
                out.push(*s);
                open = None;
            }
            (0, None) => {}
            (mode, None) => {
                open = Some(Stretch {
                    start: m.at_ns,
                    fallback: (mode == 2).then_some(m.at_ns),
                    end: m.at_ns,
                })
            }
            (mode, Some(s)) => {
                if mode == 2 && s.fallback.is_none() {
                    s.fallback = Some(m.at_ns);
                }
            }
        }
    }
    if let Some(mut s) = open {
        s.end = end_ns.max(s.start);
        out.push(s);
    }
    out
}

/// A fault's window [start, end] [ns] and its recovery time [ns].
fn window(f: &FaultRecord, plans: &[PlanTaken], grace_ns: u64) -> ([u64; 2], Option<u64>) {
    let recovered = plans.iter().map(|p| p.received_ns).find(|&t| t >= f.end_ns);
    let settled = recovered.unwrap_or(f.end_ns).max(f.end_ns);
    ([f.start_ns, settled + grace_ns], recovered)
}

/// The index of the window holding `t`.
fn holding(windows: &[[u64; 2]], t: u64) -> Option<usize> {
    windows.iter().position(|w| w[0] <= t && t <= w[1])
}

/// Rejections by kind tag index, of the foreign (injected) ones only or of all.
fn by_kind(rejections: &[&RejectionRecord], foreign_only: bool) -> [u64; TAGS.len()] {
    let mut n = [0; TAGS.len()];
    for r in rejections.iter().filter(|r| r.foreign || !foreign_only) {
        n[r.kind.min(TAGS.len() - 1)] += 1;
    }
    n
}

fn tag(name: &str) -> usize {
    TAGS.iter().position(|t| *t == name).expect("a known tag")
}

/// The injected samples' checks: every one rejected, each variant for its own reason.
fn check_injected(sent: &Injected, rejected: &[&RejectionRecord], side: &str) -> Option<String> {
    let n = by_kind(rejected, true);
    let got = Injected {
        nonfinite: n[tag("nonfinite")],
        range: n[tag("range")],
        replay: n[tag("sequence")],
        forged: n[tag("gap")] + n[tag("foreign")],
    };
    let foreign: u64 = n.iter().sum();
    if got == *sent && foreign == sent.total() {
        return None;
    }
    Some(format!(
        "{} bad samples injected, {foreign} rejected by the {side} as foreign (nonfinite {} of \
         {}, range {} of {}, replayed {} of {}, forged {} of {})",
        sent.total(),
        got.nonfinite,
        sent.nonfinite,
        got.range,
        sent.range,
        got.replay,
        sent.replay,
        got.forged,
        sent.forged
    ))
}

impl FaultRow {
    /// The row of fault `f` with window `w`, before anything is attributed to it.
    fn new(f: &FaultRecord, w: [u64; 2], recovered: Option<u64>, start_ns: u64) -> Self {
        // Milliseconds are plenty for a reader; the records keep the nanoseconds.
        // Divided, not multiplied by 1e-3, so the CSV shows 45.9 rather than 45.900000000000006.
        let ms = |ns: u64| (ns as f64 * 1e-6).round() / 1e3;
        let s = |ns: u64| ms(ns.saturating_sub(start_ns));
        Self {
            index: f.index,
            kind: f.kind.clone(),
            at_s: s(f.start_ns),
            duration_s: ms(f.end_ns.saturating_sub(f.start_ns)),
            recovered_ms: recovered
                .map(|r| (r.saturating_sub(f.end_ns) as f64 * 1e-5).round() / 10.0),
            window_end_s: s(w[1]),
            deadline_misses: 0,
            lost_states: 0,
            watchdog_trips: 0,
            stale_plan_s: 0.0,
            fallback_s: 0.0,
            plans_rejected: 0,
            states_rejected: 0,
            injected: f.injected().total(),
            injected_rejected: 0,
            failed_maneuvers: 0,
            ok: true,
            problems: String::new(),
        }
    }

    fn problem(&mut self, what: String) {
        self.ok = false;
        if !self.problems.is_empty() {
            self.problems.push_str("; ");
        }
        self.problems.push_str(&what);
    }
}

/// Attributes everything in `records` (of a soak that started at `start_ns` and ended at
/// `end_ns`) and checks each fault.
pub fn attribute(
    records: &ChaosRecords,
    limits: &AttributionLimits,
    [start_ns, end_ns]: [u64; 2],
) -> Attribution {
    let grace_ns = (limits.grace_s * 1e9) as u64;
    let (windows, recoveries): (Vec<[u64; 2]>, Vec<Option<u64>>) = records
        .faults
        .iter()
        .map(|f| window(f, &records.plans, grace_ns))
        .unzip();
    let mut rows: Vec<FaultRow> = records
        .faults
        .iter()
        .zip(&windows)
        .zip(&recoveries)
        .map(|((f, w), r)| FaultRow::new(f, *w, *r, start_ns))
        .collect();
    let mut un = Unexplained::default();
    let at = |ns: u64| ns.saturating_sub(start_ns) as f64 * 1e-9;
    attribute_cycles(records, limits.t_update, &windows, &mut rows, &mut un, &at);
    attribute_stretches(records, end_ns, &windows, &mut rows, &mut un, &at);
    attribute_rejections(records, &windows, &mut rows, &mut un, &at);
    let other = attribute_failures(records, limits, &windows, &mut rows, &mut un, &at);
    for &t in &records.unexpected_deaths {
        un.controller_deaths += 1;
        un.note(format!(
            "the controller died at {:.3} s, not killed by the chaos",
            at(t)
        ));
    }
    for p in records
        .plans
        .iter()
        .filter(|p| p.sequence >= FORGED_SEQUENCE)
    {
        un.injected_answered += 1;
        un.note(format!(
            "the plant adopted plan {} (a forged one) at {:.3} s",
            p.sequence,
            at(p.received_ns)
        ));
    }
    for r in rows.iter_mut() {
        r.stale_plan_s = (r.stale_plan_s * 1e3).round() / 1e3;
        r.fallback_s = (r.fallback_s * 1e3).round() / 1e3;
    }
    check_faults(records, limits, &windows, &mut rows);
    let reasons = reasons(&rows, &un);
    Attribution {
        faults: rows,
        unexplained: un,
        other_failures: other,
        reasons,
    }
}

/// Watchdog stretches, by their trip.
fn attribute_stretches(
    records: &ChaosRecords,
    end_ns: u64,
    windows: &[[u64; 2]],
    rows: &mut [FaultRow],
    un: &mut Unexplained,
    at: &dyn Fn(u64) -> f64,
) {
    for s in stretches(&records.modes, end_ns) {
        let stale = s.fallback.unwrap_or(s.end).saturating_sub(s.start) as f64 * 1e-9;
        let fallback = s
            .fallback
            .map_or(0.0, |f| s.end.saturating_sub(f) as f64 * 1e-9);
        match holding(windows, s.start) {
            Some(i) => {
                rows[i].watchdog_trips += 1;
                rows[i].stale_plan_s += stale;
                rows[i].fallback_s += fallback;
            }
            None => {
                un.watchdog_trips += 1;
                un.note(format!(
                    "watchdog trip at {:.3} s ({fallback:.3} s of fallback)",
                    at(s.start)
                ));
            }
        }
    }
}

/// Failed maneuvers: the reference if their point fails there too, else a window overlapping
/// them, else the host, else none.
fn attribute_failures(
    records: &ChaosRecords,
    limits: &AttributionLimits,
    windows: &[[u64; 2]],
    rows: &mut [FaultRow],
    un: &mut Unexplained,
    at: &dyn Fn(u64) -> f64,
) -> OtherFailures {
    let mut other = OtherFailures::default();
    for m in records
        .maneuvers
        .iter()
        .filter(|m| !m.passed && m.verdict != "interrupted")
    {
        // A point that fails without any fault fails for the formulation, fault or not.
        if fails_in_reference(&records.reference, m) {
            other.nominal += 1;
        } else if let Some(i) = windows
            .iter()
            .position(|w| w[0] <= m.end_ns && m.start_ns <= w[1])
        {
            rows[i].failed_maneuvers += 1;
        } else if steal_pct(&records.steal, [m.start_ns, m.end_ns]) > limits.max_host_steal_pct {
            other.host_steal += 1;
        } else {
            un.failed_maneuvers += 1;
            un.note(format!(
                "maneuver {} ({}:{}) failed at {:.3} s ({}), and its point passes in the \
                 reference closed loop",
                m.maneuver,
                m.l_obs1,
                m.u0,
                at(m.end_ns),
                m.verdict
            ));
        }
    }
    other
}

/// True when the point of `m` fails in the reference closed loop.
fn fails_in_reference(reference: &[([f64; 2], bool)], m: &ManeuverRow) -> bool {
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    reference
        .iter()
        .any(|(p, passed)| !passed && close(p[0], m.l_obs1) && close(p[1], m.u0))
}

/// The larger share of either core the host stole over `[from, to]` [%], measured between the
/// last sample before `from` and the first after `to` (0 without such samples).
fn steal_pct(steal: &[(u64, [f64; 2])], [from, to]: [u64; 2]) -> f64 {
    let before = steal.iter().rev().find(|s| s.0 <= from);
    let after = steal.iter().find(|s| s.0 >= to);
    match (before, after) {
        (Some(a), Some(b)) if b.0 > a.0 => {
            let span = (b.0 - a.0) as f64 * 1e-9;
            (0..2)
                .map(|i| 100.0 * (b.1[i] - a.1[i]) / span)
                .fold(0.0, f64::max)
        }
        _ => 0.0,
    }
}

/// Deadline misses, lost states and answers to injected states, by cycle.
fn attribute_cycles(
    records: &ChaosRecords,
    t_update: f64,
    windows: &[[u64; 2]],
    rows: &mut [FaultRow],
    un: &mut Unexplained,
    at: &dyn Fn(u64) -> f64,
) {
    for (c, lost) in records.cycles.iter().zip(lost_states(&records.cycles)) {
        let w = holding(windows, c.published_ns);
        if c.missed {
            match w {
                Some(i) => rows[i].deadline_misses += 1,
                None => {
                    un.deadline_misses += 1;
                    let ms = c.response_ns as f64 * 1e-6;
                    un.note(format!(
                        "deadline miss at {:.3} s ({ms:.1} ms)",
                        at(c.published_ns)
                    ));
                }
            }
        }
        if lost > 0 {
            match w {
                Some(i) => rows[i].lost_states += lost,
                None => {
                    un.lost_states += lost;
                    un.note(format!(
                        "{lost} states lost before {:.3} s",
                        at(c.published_ns)
                    ));
                }
            }
        }
        let periods = c.t / t_update;
        if (periods - periods.round()).abs() > 1e-6 || c.t == INJECTED_STATE_TIME {
            un.injected_answered += 1;
            un.note(format!(
                "the controller answered state {} of plant time {} s, which the plant never \
                 published (an injected one), at {:.3} s",
                c.cycle,
                c.t,
                at(c.published_ns)
            ));
        }
    }
}

/// Rejected plans and states: in a window they are the fault's; injected ones only in a burst
/// at their side.
fn attribute_rejections(
    records: &ChaosRecords,
    windows: &[[u64; 2]],
    rows: &mut [FaultRow],
    un: &mut Unexplained,
    at: &dyn Fn(u64) -> f64,
) {
    let sides = [
        (&records.plant_rejections, FaultKind::BadPlans, "plan"),
        (
            &records.controller_rejections,
            FaultKind::BadStates,
            "state",
        ),
    ];
    for (rejections, burst, what) in sides {
        for r in rejections.iter() {
            // An injected sample belongs to a burst at its side (windows may overlap).
            let w = match r.foreign {
                false => holding(windows, r.at_ns),
                true => windows.iter().zip(&records.faults).position(|(w, f)| {
                    f.fault_kind() == Some(burst) && w[0] <= r.at_ns && r.at_ns <= w[1]
                }),
            };
            let Some(i) = w else {
                match burst {
                    FaultKind::BadPlans => un.plans_rejected += 1,
                    _ => un.states_rejected += 1,
                }
                let who = if r.foreign { "foreign " } else { "" };
                un.note(format!(
                    "{who}{what} {} rejected ({}) at {:.3} s",
                    r.sequence,
                    TAGS.get(r.kind).unwrap_or(&"?"),
                    at(r.at_ns)
                ));
                continue;
            };
            match burst {
                FaultKind::BadPlans => rows[i].plans_rejected += 1,
                _ => rows[i].states_rejected += 1,
            }
            rows[i].injected_rejected += u64::from(r.foreign);
        }
    }
}

/// Each fault's own checks.
fn check_faults(
    records: &ChaosRecords,
    limits: &AttributionLimits,
    windows: &[[u64; 2]],
    rows: &mut [FaultRow],
) {
    for ((f, w), row) in records.faults.iter().zip(windows).zip(rows.iter_mut()) {
        if !f.problem.is_empty() {
            row.problem(f.problem.clone());
        }
        let inside = |r: &&RejectionRecord| w[0] <= r.at_ns && r.at_ns <= w[1];
        match f.fault_kind() {
            Some(FaultKind::Kill) => match row.recovered_ms {
                Some(ms) if ms <= limits.max_rejoin_ms => {}
                Some(ms) => row.problem(format!(
                    "the restarted controller's first plan came {ms:.0} ms after the restart \
                     (limit {} ms)",
                    limits.max_rejoin_ms
                )),
                None => row.problem("the restarted controller never sent a plan".to_string()),
            },
            Some(kind @ (FaultKind::BadPlans | FaultKind::BadStates)) => {
                let (rejections, side) = match kind {
                    FaultKind::BadPlans => (&records.plant_rejections, "plant"),
                    _ => (&records.controller_rejections, "controller"),
                };
                let mine: Vec<&RejectionRecord> = rejections.iter().filter(inside).collect();
                if let Some(p) = check_injected(&f.injected(), &mine, side) {
                    row.problem(p);
                }
            }
            Some(FaultKind::Hog | FaultKind::Stop) => {}
            None => row.problem(format!("unknown fault kind `{}`", f.kind)),
        }
    }
}

/// The reasons the chaos part fails.
fn reasons(rows: &[FaultRow], un: &Unexplained) -> Vec<String> {
    let mut out: Vec<String> = rows
        .iter()
        .filter(|r| !r.ok)
        .map(|r| {
            format!(
                "fault {} ({} at {:.1} s): {}",
                r.index, r.kind, r.at_s, r.problems
            )
        })
        .collect();
    let counts = [
        (un.deadline_misses, "deadline misses"),
        (un.lost_states, "lost states"),
        (un.watchdog_trips, "watchdog trips"),
        (un.plans_rejected, "rejected plans"),
        (un.states_rejected, "rejected states"),
        (un.failed_maneuvers, "failed maneuvers"),
        (un.injected_answered, "injected samples acted on"),
        (un.controller_deaths, "controller deaths"),
    ];
    let named: Vec<String> = counts
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
    if !named.is_empty() {
        let first = un
            .examples
            .first()
            .map_or(String::new(), |e| format!(" (first: {e})"));
        out.push(format!("no fault explains {}{first}", named.join(", ")));
    }
    out
}

#[cfg(test)]
#[path = "attribution_tests.rs"]
mod tests;
