//! The double lane change of Table III (docs/vehicle-model.md) and the success check on a plant
//! trajectory.
//!
//! Gate 1: x in [L, L+d] requires y in [0, 0.5]; gate 2: x in [2L+d, 2L+2d] requires
//! y in [2.6, 3.6]. The centre of gravity must stay within the lane boundaries and the heading
//! bound at every plant step until x passes the end of gate 2 plus a tail, within a time limit.

use crate::tire::Axle;
use crate::vehicle::{State, PSI, U, X, Y};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Scenario geometry and success criteria shared by every run; the defaults are the paper's (docs/vehicle-model.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScenarioConfig {
    /// Gate length d [m].
    pub gate_length: f64,
    /// Band [y_lo, y_hi] the car must be in through gate 1 [m].
    pub gate1_y: [f64; 2],
    /// Band [y_lo, y_hi] the car must be in through gate 2 [m].
    pub gate2_y: [f64; 2],
    /// Lane boundaries for the centre of gravity [y_min, y_max] [m] (two 3.6 m lanes, 1.1 m
    /// vehicle half-width).
    pub lane_y: [f64; 2],
    /// Heading bound |psi| <= psi_max, eq. (26) [rad].
    pub psi_max: f64,
    /// Distance past the end of gate 2 the car must still drive safely [m].
    pub tail: f64,
    /// Run time limit [s].
    pub time_limit: f64,
    /// Wheel lift: on a plant with wheel loads (`--plant roll`), a run fails when the load
    /// transfer ratio |LTR| of an axle reaches this (1: a wheel carries nothing), in (0, 1].
    pub wheel_lift_ltr: f64,
}

/// The default wheel-lift threshold: |LTR| = 1, the inner wheel unloaded.
pub const FULL_LIFT_LTR: f64 = 1.0;

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            gate_length: 10.0,
            gate1_y: [0.0, 0.5],
            gate2_y: [2.6, 3.6],
            lane_y: [-0.7, 4.3],
            psi_max: 0.5,
            tail: 40.0,
            time_limit: 12.0,
            wheel_lift_ltr: FULL_LIFT_LTR,
        }
    }
}

/// A rectangular gate: while `x_lo <= x <= x_hi` the car must have `y_lo <= y <= y_hi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    /// Start of the gate along x [m].
    pub x_lo: f64,
    /// End of the gate along x [m].
    pub x_hi: f64,
    /// Lower y bound [m].
    pub y_lo: f64,
    /// Upper y bound [m].
    pub y_hi: f64,
}

/// One scenario instance: obstacle distance L_OBS1 and initial speed U0 (Table III).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoubleLaneChange {
    /// Distance to the first gate L_OBS1 [m].
    pub l_obs1: f64,
    /// Initial longitudinal speed U0 [m/s].
    pub u0: f64,
    /// Geometry and criteria.
    pub config: ScenarioConfig,
}

impl DoubleLaneChange {
    /// The scenario at `(l_obs1, u0)` with the default geometry.
    pub fn new(l_obs1: f64, u0: f64) -> Self {
        Self::with_config(l_obs1, u0, ScenarioConfig::default())
    }

    /// The scenario at `(l_obs1, u0)` with the given geometry.
    pub fn with_config(l_obs1: f64, u0: f64, config: ScenarioConfig) -> Self {
        Self { l_obs1, u0, config }
    }

    /// Both gates of Table III.
    pub fn gates(&self) -> [Gate; 2] {
        let (l, d) = (self.l_obs1, self.config.gate_length);
        let [y1lo, y1hi] = self.config.gate1_y;
        let [y2lo, y2hi] = self.config.gate2_y;
        [
            Gate {
                x_lo: l,
                x_hi: l + d,
                y_lo: y1lo,
                y_hi: y1hi,
            },
            Gate {
                x_lo: 2.0 * l + d,
                x_hi: 2.0 * l + 2.0 * d,
                y_lo: y2lo,
                y_hi: y2hi,
            },
        ]
    }

    /// x at which a run that stayed safe counts as a success: end of gate 2 plus the tail.
    pub fn finish_x(&self) -> f64 {
        self.gates()[1].x_hi + self.config.tail
    }

    /// Start state: x = y = 0, psi = V = r = 0, U = U0.
    pub fn initial_state(&self) -> State {
        let mut xi = State::zeros();
        xi[U] = self.u0;
        xi
    }

    /// A fresh success checker for this scenario.
    pub fn checker(&self) -> SuccessChecker {
        SuccessChecker {
            scenario: *self,
            verdict: None,
        }
    }
}

/// What went wrong in a failed run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FailureKind {
    /// The car was outside gate `gate`'s band (1 or 2) while inside the gate.
    Gate {
        /// 1 or 2.
        gate: u8,
        /// The band it had to be in.
        band: [f64; 2],
    },
    /// The centre of gravity crossed a lane boundary.
    LaneBoundary {
        /// The boundary that was crossed [m].
        boundary: f64,
    },
    /// The heading bound was exceeded.
    Heading {
        /// The bound [rad].
        bound: f64,
    },
    /// An axle's load transfer ratio reached the wheel-lift threshold (roll plant only).
    WheelLift {
        /// The axle whose inner wheel lifted.
        axle: Axle,
        /// Its load transfer ratio (positive: the right wheels carry more) [-].
        ltr: f64,
        /// The threshold |LTR| [-].
        limit: f64,
    },
    /// The state became non-finite (the simulation blew up).
    NotFinite,
    /// The time limit passed before the finish line was reached.
    TimeLimit {
        /// The finish line [m].
        finish_x: f64,
    },
}

/// Where and when a run failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Failure {
    /// What went wrong.
    pub kind: FailureKind,
    /// Plant time of the first offending sample [s].
    pub t: f64,
    /// x there [m].
    pub x: f64,
    /// y there [m].
    pub y: f64,
    /// psi there [rad].
    pub psi: f64,
}

impl Failure {
    /// A short machine-friendly tag: `gate1`, `gate2`, `lane`, `heading`, `wheel-lift`,
    /// `nonfinite`, `time`.
    pub fn tag(&self) -> &'static str {
        match self.kind {
            FailureKind::Gate { gate: 1, .. } => "gate1",
            FailureKind::Gate { .. } => "gate2",
            FailureKind::LaneBoundary { .. } => "lane",
            FailureKind::Heading { .. } => "heading",
            FailureKind::WheelLift { .. } => "wheel-lift",
            FailureKind::NotFinite => "nonfinite",
            FailureKind::TimeLimit { .. } => "time",
        }
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (t, x, y) = (self.t, self.x, self.y);
        match self.kind {
            FailureKind::Gate { gate, band } => write!(
                f,
                "gate {gate} missed: y = {y:.3} m outside [{}, {}] m at x = {x:.2} m, t = {t:.3} s",
                band[0], band[1]
            ),
            FailureKind::LaneBoundary { boundary } => write!(
                f,
                "lane boundary y = {boundary} m crossed: y = {y:.3} m at x = {x:.2} m, t = {t:.3} s"
            ),
            FailureKind::Heading { bound } => write!(
                f,
                "heading bound {bound} rad exceeded: psi = {:.3} rad at x = {x:.2} m, t = {t:.3} s",
                self.psi
            ),
            FailureKind::WheelLift { axle, ltr, limit } => write!(
                f,
                "wheel lift: {} axle LTR = {ltr:.3} reached |LTR| = {limit}, the {} wheel \
                 unloaded, at x = {x:.2} m, y = {y:.3} m, t = {t:.3} s",
                match axle {
                    Axle::Front => "front",
                    Axle::Rear => "rear",
                },
                if ltr > 0.0 { "left" } else { "right" }
            ),
            FailureKind::NotFinite => write!(f, "state became non-finite at t = {t:.3} s"),
            FailureKind::TimeLimit { finish_x } => write!(
                f,
                "time limit {t:.2} s reached at x = {x:.2} m before the finish line x = {finish_x:.2} m"
            ),
        }
    }
}

/// The result of a success check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Both gates passed, lane and heading respected until the finish line at time `t`.
    Pass {
        /// Time the finish line was crossed [s].
        t: f64,
    },
    /// The run failed.
    Fail(Failure),
}

impl Verdict {
    /// True for [`Verdict::Pass`].
    pub fn passed(&self) -> bool {
        matches!(self, Verdict::Pass { .. })
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Verdict::Pass { t } => write!(f, "pass (finish line crossed at t = {t:.3} s)"),
            Verdict::Fail(failure) => write!(f, "fail: {failure}"),
        }
    }
}

/// Incremental success check: feed every plant sample in time order; the verdict is final as
/// soon as it is decided (allocation-free, so it can run inside a control loop).
#[derive(Debug, Clone, Copy)]
pub struct SuccessChecker {
    scenario: DoubleLaneChange,
    verdict: Option<Verdict>,
}

impl SuccessChecker {
    /// Checks one plant sample; returns the verdict once it is decided (and keeps returning it).
    pub fn observe(&mut self, t: f64, xi: &State) -> Option<Verdict> {
        self.observe_with_ltr(t, xi, None)
    }

    /// [`SuccessChecker::observe`] on a plant with wheel loads: `ltr` holds the load transfer
    /// ratios `[front, rear]` at the sample, and an axle at |LTR| >= `wheel_lift_ltr` fails the
    /// run on wheel lift (checked after finiteness, before the lane, heading and gates).
    pub fn observe_with_ltr(
        &mut self,
        t: f64,
        xi: &State,
        ltr: Option<[f64; 2]>,
    ) -> Option<Verdict> {
        if self.verdict.is_some() {
            return self.verdict;
        }
        let cfg = &self.scenario.config;
        let (x, y, psi) = (xi[X], xi[Y], xi[PSI]);
        let fail = |kind| Some(Verdict::Fail(Failure { kind, t, x, y, psi }));
        let lifted = ltr.and_then(|ltr| {
            let axle = (0..2).find(|&i| ltr[i].abs() >= cfg.wheel_lift_ltr)?;
            Some(FailureKind::WheelLift {
                axle: [Axle::Front, Axle::Rear][axle],
                ltr: ltr[axle],
                limit: cfg.wheel_lift_ltr,
            })
        });
        let finite = ltr.is_none_or(|l| l.iter().all(|v| v.is_finite()));
        self.verdict = if !xi.iter().all(|v| v.is_finite()) || !t.is_finite() || !finite {
            fail(FailureKind::NotFinite)
        } else if let Some(kind) = lifted {
            fail(kind)
        } else if y < cfg.lane_y[0] {
            fail(FailureKind::LaneBoundary {
                boundary: cfg.lane_y[0],
            })
        } else if y > cfg.lane_y[1] {
            fail(FailureKind::LaneBoundary {
                boundary: cfg.lane_y[1],
            })
        } else if psi.abs() > cfg.psi_max {
            fail(FailureKind::Heading { bound: cfg.psi_max })
        } else if let Some((i, g)) = self
            .scenario
            .gates()
            .iter()
            .enumerate()
            .find(|(_, g)| x >= g.x_lo && x <= g.x_hi && (y < g.y_lo || y > g.y_hi))
        {
            fail(FailureKind::Gate {
                gate: i as u8 + 1,
                band: [g.y_lo, g.y_hi],
            })
        } else if x >= self.scenario.finish_x() {
            Some(Verdict::Pass { t })
        } else if t >= cfg.time_limit {
            fail(FailureKind::TimeLimit {
                finish_x: self.scenario.finish_x(),
            })
        } else {
            None
        };
        self.verdict
    }

    /// The verdict so far, `None` while the run is still undecided.
    pub fn verdict(&self) -> Option<Verdict> {
        self.verdict
    }

    /// Checks a whole trajectory of `(t, state)` samples; a trajectory that ends undecided fails
    /// on the time limit at its last sample.
    pub fn check<'a>(mut self, samples: impl IntoIterator<Item = (f64, &'a State)>) -> Verdict {
        let mut last = None;
        for (t, xi) in samples {
            if let Some(v) = self.observe(t, xi) {
                return v;
            }
            last = Some((t, *xi));
        }
        let (t, xi) = last.unwrap_or((0.0, self.scenario.initial_state()));
        Verdict::Fail(Failure {
            kind: FailureKind::TimeLimit {
                finish_x: self.scenario.finish_x(),
            },
            t,
            x: xi[X],
            y: xi[Y],
            psi: xi[PSI],
        })
    }
}

/// The scenario grids of docs/vehicle-model.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GridKind {
    /// Table III: L_OBS1 20..45 m, U0 15..30 m/s.
    Paper,
    /// Beyond the paper: L_OBS1 10..45 m, U0 15..40 m/s, where the methods separate.
    Frontier,
}

impl GridKind {
    /// `([L_min, L_max], [U0_min, U0_max])` of the grid.
    pub fn ranges(self) -> ([f64; 2], [f64; 2]) {
        match self {
            GridKind::Paper => ([20.0, 45.0], [15.0, 30.0]),
            GridKind::Frontier => ([10.0, 45.0], [15.0, 40.0]),
        }
    }

    /// `n_l x n_u` evenly spaced scenario points (inclusive ends), L varying fastest.
    pub fn points(self, n_l: usize, n_u: usize) -> Vec<(f64, f64)> {
        let ([l0, l1], [u0, u1]) = self.ranges();
        let lin = |a: f64, b: f64, n: usize, i: usize| {
            if n <= 1 {
                a
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        };
        (0..n_u)
            .flat_map(|j| (0..n_l).map(move |i| (lin(l0, l1, n_l, i), lin(u0, u1, n_u, j))))
            .collect()
    }
}
