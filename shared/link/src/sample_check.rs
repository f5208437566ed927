//! Validation of every received sample before it is acted on: layout version, finite and
//! in-range values, sequence numbers, maneuver index and time (plant time restarts at 0 with
//! each new maneuver of a sequence, as in the soak). A rejected sample is counted by reason and never
//! used; the plant treats a rejected plan like a missing one. Allocation-free, for the loops.

use crate::sample::{PlanSample, SolveStatus, StateSample, LAYOUT_VERSION};
use kmpc_vehicle::params::ActuatorParams;
use kmpc_vehicle::plan::MAX_PLAN_LEN;
use std::collections::BTreeMap;
use std::fmt;

/// Why a received sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// Written with another sample layout.
    LayoutVersion {
        /// The writer's version.
        found: u32,
    },
    /// A field is NaN or infinite.
    NotFinite {
        /// Which field.
        field: &'static str,
    },
    /// A field is outside the range this product can produce.
    OutOfRange {
        /// Which field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The sequence number is not after the last accepted one (replayed or out of order).
    SequenceNotIncreasing {
        /// The sample's sequence number.
        sequence: u64,
        /// The last accepted one.
        last: u64,
    },
    /// The sequence number skipped ahead: samples were lost in between. The sample is rejected
    /// and the check resynchronises on it, so the next one in order is accepted again.
    SequenceGap {
        /// The sample's sequence number.
        sequence: u64,
        /// The last accepted one.
        last: u64,
    },
    /// The maneuver index went backwards.
    ManeuverBackwards {
        /// The sample's maneuver index.
        maneuver: u64,
        /// The last accepted one.
        last: u64,
    },
    /// Plant time went backwards within one maneuver.
    TimeBackwards {
        /// The sample's time [s].
        t: f64,
        /// The last accepted time [s].
        last: f64,
    },
    /// A plan answers a state sample that was never published.
    AnswersUnknownState {
        /// The state sequence it claims to answer.
        answers: u64,
        /// The last state sequence published.
        published: u64,
    },
    /// A well-formed sample from a second publisher while the peer's publisher is alive (see
    /// [`Origin::Foreign`]); its values and order were fine.
    ForeignPublisher {
        /// The sample's sequence number.
        sequence: u64,
    },
}

/// Where a received sample came from, relative to the stream the receiver follows (decided by
/// the link, [`crate::ipc::Endpoint::try_receive_accepted`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// The publisher of the stream in force.
    Stream,
    /// The first sample of a new publisher while the previous one is gone (a restarted peer):
    /// a new sequence stream starts with it.
    NewStream,
    /// Another publisher while the stream's own is alive (only possible on services that admit
    /// an injector): checked and counted, never accepted, and the stream's order is untouched.
    Foreign,
}

/// Tags of the rejection kinds, by [`Rejection::index`].
pub const TAGS: [&str; Rejection::KINDS] = [
    "layout",
    "nonfinite",
    "range",
    "sequence",
    "gap",
    "time",
    "answers",
    "maneuver",
    "foreign",
];

impl Rejection {
    /// Number of rejection kinds ([`Rejection::index`] is below it).
    pub const KINDS: usize = 9;

    /// Short tag for reports and counters.
    pub fn tag(&self) -> &'static str {
        TAGS[self.index()]
    }

    /// Position of the kind in [`RejectionCounts`].
    pub fn index(&self) -> usize {
        match self {
            Rejection::LayoutVersion { .. } => 0,
            Rejection::NotFinite { .. } => 1,
            Rejection::OutOfRange { .. } => 2,
            Rejection::SequenceNotIncreasing { .. } => 3,
            Rejection::SequenceGap { .. } => 4,
            Rejection::TimeBackwards { .. } => 5,
            Rejection::AnswersUnknownState { .. } => 6,
            Rejection::ManeuverBackwards { .. } => 7,
            Rejection::ForeignPublisher { .. } => 8,
        }
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Rejection::LayoutVersion { found } => write!(
                f,
                "sample layout version {found}, this build reads {LAYOUT_VERSION}"
            ),
            Rejection::NotFinite { field } => write!(f, "{field} is not finite"),
            Rejection::OutOfRange { field, value } => {
                write!(f, "{field} = {value} is out of range")
            }
            Rejection::SequenceNotIncreasing { sequence, last } => write!(
                f,
                "sequence {sequence} is not after {last} (replayed or out of order)"
            ),
            Rejection::SequenceGap { sequence, last } => write!(
                f,
                "sequence {sequence} after {last}: {} samples lost",
                sequence - last - 1
            ),
            Rejection::ManeuverBackwards { maneuver, last } => {
                write!(f, "maneuver {maneuver} is before the previous {last}")
            }
            Rejection::TimeBackwards { t, last } => {
                write!(f, "time {t} s is before the previous {last} s")
            }
            Rejection::AnswersUnknownState { answers, published } => write!(
                f,
                "answers state {answers}, but the last state published is {published}"
            ),
            Rejection::ForeignPublisher { sequence } => write!(
                f,
                "sample {sequence} comes from a second publisher while the peer's is alive"
            ),
        }
    }
}

/// Rejected samples counted by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectionCounts {
    /// Count per [`Rejection::index`].
    pub by_kind: [u64; Rejection::KINDS],
}

impl RejectionCounts {
    /// All rejections.
    pub fn total(&self) -> u64 {
        self.by_kind.iter().sum()
    }

    /// `(tag, count)` for every kind.
    pub fn tagged(&self) -> [(&'static str, u64); Rejection::KINDS] {
        std::array::from_fn(|i| (TAGS[i], self.by_kind[i]))
    }
}

/// Received-sample validation for a report: rejections by kind and lost samples.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidationReport {
    /// All rejected samples.
    pub rejected: u64,
    /// Rejections by kind (`layout`, `nonfinite`, `range`, `sequence`, `gap`, `time`, `answers`,
    /// `maneuver`, `foreign`).
    pub by_kind: BTreeMap<String, u64>,
    /// Samples lost in sequence gaps.
    pub lost: u64,
    /// Of the rejected, samples from a second publisher while the peer's was alive (an
    /// injector's), whatever their kind (0 in files written before it was counted).
    #[serde(default)]
    pub foreign: u64,
    /// The last rejection, in words.
    pub last: Option<String>,
}

impl ValidationReport {
    /// The report of `order`'s counts.
    pub fn new(order: &StreamOrder) -> Self {
        Self {
            rejected: order.rejected.total(),
            by_kind: order
                .rejected
                .tagged()
                .into_iter()
                .map(|(k, n)| (k.to_string(), n))
                .collect(),
            lost: order.lost,
            foreign: order.foreign,
            last: order.last_rejection.map(|r| r.to_string()),
        }
    }
}

/// Largest magnitudes a state can take in this product's maneuvers (far beyond any real run,
/// so only corrupt data trips them): x, y [m], r [rad/s], V [m/s], psi [rad], U [m/s].
pub const STATE_LIMITS: [(&str, f64); 6] = [
    ("x", 1.0e4),
    ("y", 1.0e3),
    ("r", 10.0),
    ("V", 100.0),
    ("psi", 100.0),
    ("U", 100.0),
];

/// Largest plant time accepted [s].
pub const MAX_PLANT_TIME: f64 = 1.0e6;

fn finite_in(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), Rejection> {
    if !value.is_finite() {
        Err(Rejection::NotFinite { field })
    } else if value < lo || value > hi {
        Err(Rejection::OutOfRange { field, value })
    } else {
        Ok(())
    }
}

/// Order of a stream of samples: sequence numbers exactly +1 (the first sets the start), the
/// maneuver index never going back, time never going back within a maneuver (a new maneuver
/// restarts it); with the rejections counted.
#[derive(Debug, Clone, Copy, Default)]
pub struct StreamOrder {
    last_sequence: Option<u64>,
    /// `(maneuver, time)` of the last accepted sample.
    last_time: Option<(u64, f64)>,
    /// Rejections so far.
    pub rejected: RejectionCounts,
    /// Samples lost in sequence gaps.
    pub lost: u64,
    /// Rejected samples of a foreign publisher ([`Origin::Foreign`]), also in `rejected`.
    pub foreign: u64,
    /// The last rejection.
    pub last_rejection: Option<Rejection>,
}

impl StreamOrder {
    /// Starts a new stream (a restarted publisher numbers from its own start): the next sample
    /// sets the sequence and time again; the counts are kept.
    pub fn restart(&mut self) {
        self.last_sequence = None;
        self.last_time = None;
    }

    /// The verdict on a sample from `origin` whose values were judged `values`: a new stream
    /// restarts the order first; a foreign sample is checked like one of the stream (so a
    /// replayed or gapped number is named as such) and otherwise rejected as
    /// [`Rejection::ForeignPublisher`], counted, and leaves the order untouched.
    fn judge(
        &mut self,
        origin: Origin,
        values: Result<(), Rejection>,
        (sequence, maneuver, t): (u64, u64, f64),
    ) -> Result<(), Rejection> {
        if origin == Origin::NewStream {
            self.restart();
        }
        let verdict = values.and_then(|()| self.check(sequence, maneuver, t));
        if origin != Origin::Foreign {
            return self.settle(verdict, sequence, maneuver, t);
        }
        let r = verdict
            .err()
            .unwrap_or(Rejection::ForeignPublisher { sequence });
        self.rejected.by_kind[r.index()] += 1;
        self.foreign += 1;
        self.last_rejection = Some(r);
        Err(r)
    }

    /// Checks the sequence first (a replayed sample is a sequence fault even if its time also
    /// is), then the maneuver index and the time.
    fn check(&self, sequence: u64, maneuver: u64, t: f64) -> Result<(), Rejection> {
        match self.last_sequence {
            Some(last) if sequence <= last => {
                return Err(Rejection::SequenceNotIncreasing { sequence, last })
            }
            Some(last) if sequence > last + 1 => {
                return Err(Rejection::SequenceGap { sequence, last })
            }
            _ => {}
        }
        match self.last_time {
            Some((last, _)) if maneuver < last => {
                Err(Rejection::ManeuverBackwards { maneuver, last })
            }
            Some((last_maneuver, last)) if maneuver == last_maneuver && t < last => {
                Err(Rejection::TimeBackwards { t, last })
            }
            _ => Ok(()),
        }
    }

    /// Records the verdict on the sample (`sequence`, `maneuver`, `t`): an accepted sample, or a
    /// gap (its lost samples counted, the stream resynchronised on it), becomes the last one; a
    /// sample rejected for its values that came in order uses up its sequence number.
    fn settle(
        &mut self,
        verdict: Result<(), Rejection>,
        sequence: u64,
        maneuver: u64,
        t: f64,
    ) -> Result<(), Rejection> {
        if let Err(r) = verdict {
            self.rejected.by_kind[r.index()] += 1;
            self.last_rejection = Some(r);
        }
        match verdict {
            Ok(()) | Err(Rejection::SequenceGap { .. }) => {
                if let Err(Rejection::SequenceGap { sequence, last }) = verdict {
                    self.lost += sequence - last - 1;
                }
                self.last_sequence = Some(sequence);
                self.last_time = Some((maneuver, t));
            }
            // A sample of the right layout whose values are bad, arriving in order, was received
            // (not lost): its sequence number is used up, so the next one is not a gap. Its time
            // is not trusted.
            Err(
                Rejection::NotFinite { .. }
                | Rejection::OutOfRange { .. }
                | Rejection::AnswersUnknownState { .. },
            ) if self.last_sequence.is_none_or(|last| sequence == last + 1) => {
                self.last_sequence = Some(sequence);
            }
            Err(_) => {}
        }
        verdict
    }
}

/// The controller's check of the plant's state samples.
#[derive(Debug, Clone, Default)]
pub struct StateSampleCheck {
    /// Sequence and time order, and the rejection counts.
    pub order: StreamOrder,
}

impl StateSampleCheck {
    /// A check that has seen nothing yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Accepts `sample` of the stream in force (then it may be acted on) or says why not,
    /// counting the rejection.
    pub fn accept(&mut self, sample: &StateSample) -> Result<(), Rejection> {
        self.accept_from(sample, Origin::Stream)
    }

    /// [`StateSampleCheck::accept`] for a sample from `origin`.
    pub fn accept_from(&mut self, sample: &StateSample, origin: Origin) -> Result<(), Rejection> {
        let key = (sample.sequence, sample.maneuver, sample.plant_time);
        self.order.judge(origin, Self::check_values(sample), key)
    }

    fn check_values(s: &StateSample) -> Result<(), Rejection> {
        if s.layout_version != LAYOUT_VERSION {
            return Err(Rejection::LayoutVersion {
                found: s.layout_version,
            });
        }
        finite_in("plant_time", s.plant_time, 0.0, MAX_PLANT_TIME)?;
        finite_in("L_OBS1", s.scenario[0], 0.0, STATE_LIMITS[0].1)?;
        finite_in("U0", s.scenario[1], 0.0, STATE_LIMITS[5].1)?;
        for (value, (field, limit)) in s.state.iter().zip(STATE_LIMITS) {
            finite_in(field, *value, -limit, limit)?;
        }
        finite_in("U", s.state[5], 0.0, STATE_LIMITS[5].1)?;
        finite_in("applied a_x", s.applied_control[0], -100.0, 100.0)?;
        finite_in("applied delta_f", s.applied_control[1], -1.5, 1.5)?;
        // Roll states: the body cannot lean past a right angle; 50 rad/s is far past any roll rate.
        finite_in("phi", s.roll[0], -1.6, 1.6)?;
        finite_in("p", s.roll[1], -50.0, 50.0)
    }
}

/// The plant's check of the controller's plans: controls within the actuator limits (at any
/// speed of the limits' range), a plan answering a state that was published.
#[derive(Debug, Clone)]
pub struct PlanSampleCheck {
    actuator: ActuatorParams,
    ax_bounds: [f64; 2],
    /// Sequence and start-time order, and the rejection counts.
    pub order: StreamOrder,
}

impl PlanSampleCheck {
    /// A check against the actuator limits of `actuator`.
    pub fn new(actuator: ActuatorParams) -> Self {
        // The widest a_x range over the limits' speed range, sampled finely (cubic limits).
        let [u_lo, u_hi] = actuator.speed_range;
        let mut bounds = [f64::INFINITY, f64::NEG_INFINITY];
        for i in 0..=1000 {
            let u = u_lo + (u_hi - u_lo) * i as f64 / 1000.0;
            bounds[0] = bounds[0].min(actuator.ax_min(u));
            bounds[1] = bounds[1].max(actuator.ax_max(u));
        }
        Self {
            actuator,
            ax_bounds: bounds,
            order: StreamOrder::default(),
        }
    }

    /// Accepts `plan` or says why not, counting the rejection; `published` is the sequence of
    /// the last state sample the plant published.
    pub fn accept(&mut self, plan: &PlanSample, published: u64) -> Result<(), Rejection> {
        self.accept_from(plan, published, Origin::Stream)
    }

    /// [`PlanSampleCheck::accept`] for a plan from `origin`.
    pub fn accept_from(
        &mut self,
        plan: &PlanSample,
        published: u64,
        origin: Origin,
    ) -> Result<(), Rejection> {
        let key = (plan.sequence, plan.maneuver, plan.t_start);
        let values = self.check_values(plan, published);
        self.order.judge(origin, values, key)
    }

    fn check_values(&self, p: &PlanSample, published: u64) -> Result<(), Rejection> {
        if p.layout_version != LAYOUT_VERSION {
            return Err(Rejection::LayoutVersion {
                found: p.layout_version,
            });
        }
        SolveStatus::try_from(p.status).map_err(|_| Rejection::OutOfRange {
            field: "status",
            value: f64::from(p.status),
        })?;
        finite_in("t_start", p.t_start, 0.0, MAX_PLANT_TIME)?;
        finite_in("dt", p.dt, 1e-4, 10.0)?;
        finite_in("len", p.len as f64, 1.0, MAX_PLAN_LEN as f64)?;
        finite_in("solve_time", p.solve_time, 0.0, 1.0e3)?;
        let delta_max = self.actuator.delta_max;
        for control in &p.controls[..p.len as usize] {
            finite_in("a_x", control[0], self.ax_bounds[0], self.ax_bounds[1])?;
            finite_in("delta_f", control[1], -delta_max, delta_max)?;
        }
        if p.answers > published {
            return Err(Rejection::AnswersUnknownState {
                answers: p.answers,
                published,
            });
        }
        Ok(())
    }
}
