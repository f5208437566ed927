//! The fixed-size samples the plant and the controller exchange over iceoryx2 shared memory.
//!
//! One definition for both binaries: `#[repr(C)]`, `Copy`, no pointers, and an explicit
//! `type_name` that carries the layout version (the default name includes the module path, so two
//! binaries could disagree). Change a field, bump [`LAYOUT_VERSION`] and the names.

use iceoryx2::prelude::ZeroCopySend;
use kmpc_vehicle::plan::{Plan, MAX_PLAN_LEN};
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::vehicle::{Control, State, NU, NX};

/// Version of the sample layout; also part of each type name.
pub const LAYOUT_VERSION: u32 = 4;

/// The plant's measurement: published every control period.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("kmpc.StateSample.v4")]
pub struct StateSample {
    /// [`LAYOUT_VERSION`] of the writer.
    pub layout_version: u32,
    /// Flags: [`StateSample::FINAL`] or 0.
    pub flags: u32,
    /// Sequence number, +1 per sample (continuing across maneuvers).
    pub sequence: u64,
    /// Index of the maneuver in the plant's sequence (0 for a single run; the soak flies many
    /// back to back on one link). Plant time restarts at 0 with each maneuver.
    pub maneuver: u64,
    /// The maneuver's scenario `[L_OBS1 [m], U0 [m/s]]`: the controller sets its bounds from it
    /// when the maneuver index changes.
    pub scenario: [f64; 2],
    /// Plant time of the state [s], from the start of the maneuver.
    pub plant_time: f64,
    /// The state `[x, y, r, V, psi, U]`.
    pub state: [f64; NX],
    /// The control in force when the state was measured `[a_x, delta_f]`.
    pub applied_control: [f64; NU],
    /// The roll plant's roll angle and rate `[phi [rad], p [rad/s]]` when the flag
    /// [`StateSample::ROLL`] is set; zero on the planar plant.
    pub roll: [f64; 2],
    /// Plant wall-clock stamp at publication (monotonic clock) [ns].
    pub published_ns: u64,
}

impl StateSample {
    /// Flag of the last sample of a run: the maneuver is decided, no plan is expected; the
    /// controller stops.
    pub const FINAL: u32 = 1;

    /// Flag of a sample of the roll plant: [`StateSample::roll`] holds its roll states.
    pub const ROLL: u32 = 2;

    /// True for the last sample of a run.
    pub fn is_final(&self) -> bool {
        self.flags & Self::FINAL != 0
    }

    /// A sample of `state` at `plant_time` with the control in force then, in maneuver 0 with
    /// no scenario attached (see [`StateSample::in_maneuver`]).
    pub fn new(
        sequence: u64,
        plant_time: f64,
        state: &State,
        applied: &Control,
        published_ns: u64,
    ) -> Self {
        Self {
            layout_version: LAYOUT_VERSION,
            flags: 0,
            sequence,
            maneuver: 0,
            scenario: [0.0; 2],
            plant_time,
            state: std::array::from_fn(|i| state[i]),
            applied_control: [applied[0], applied[1]],
            roll: [0.0; 2],
            published_ns,
        }
    }

    /// The same sample tagged with maneuver `index` of scenario `[L_OBS1, U0]`.
    pub fn in_maneuver(self, index: u64, scenario: [f64; 2]) -> Self {
        Self {
            maneuver: index,
            scenario,
            ..self
        }
    }

    /// The same sample carrying the roll plant's `[phi, p]` (flag [`StateSample::ROLL`]);
    /// `None` leaves it a planar sample.
    pub fn with_roll(self, roll: Option<[f64; 2]>) -> Self {
        match roll {
            Some(roll) => Self {
                flags: self.flags | Self::ROLL,
                roll,
                ..self
            },
            None => self,
        }
    }

    /// What the controller is given: the state and, on the roll plant, its roll states.
    pub fn measurement(&self) -> Measurement {
        Measurement {
            state: self.state(),
            roll: (self.flags & Self::ROLL != 0).then_some(self.roll),
        }
    }

    /// The state as a vector.
    pub fn state(&self) -> State {
        State::from(self.state)
    }

    /// The applied control as a vector.
    pub fn applied_control(&self) -> Control {
        Control::from(self.applied_control)
    }
}

/// How a solve ended; crosses the link as [`PlanSample::status`] (`status as u32`, read back
/// with [`SolveStatus::try_from`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum SolveStatus {
    /// Solved to the configured tolerances.
    Optimal = 0,
    /// Solved to reduced accuracy; the plan is used.
    Inaccurate = 1,
    /// No usable solution (infeasible, iteration limit, numerical failure); the previous plan
    /// stays in force, shifted.
    Failed = 2,
    /// Stopped by the time budget without a usable solution; the previous plan stays in force,
    /// shifted.
    OverBudget = 3,
}

impl SolveStatus {
    /// Every status, in the order of their codes.
    pub const ALL: [SolveStatus; 4] = [
        SolveStatus::Optimal,
        SolveStatus::Inaccurate,
        SolveStatus::Failed,
        SolveStatus::OverBudget,
    ];

    /// True when the solve produced a new plan.
    pub fn has_plan(self) -> bool {
        matches!(self, SolveStatus::Optimal | SolveStatus::Inaccurate)
    }
}

/// A status code that names no [`SolveStatus`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("solve status {0}: not one of 0 (optimal), 1 (inaccurate), 2 (failed), 3 (over budget)")]
pub struct UnknownSolveStatus(pub u32);

impl TryFrom<u32> for SolveStatus {
    type Error = UnknownSolveStatus;

    fn try_from(code: u32) -> Result<Self, Self::Error> {
        SolveStatus::ALL
            .get(code as usize)
            .copied()
            .ok_or(UnknownSolveStatus(code))
    }
}

/// The controller's answer: a plan computed from one state sample.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("kmpc.PlanSample.v4")]
pub struct PlanSample {
    /// [`LAYOUT_VERSION`] of the writer.
    pub layout_version: u32,
    /// Solve status ([`SolveStatus`] `as u32`: 0 optimal, 1 inaccurate, 2 failed, 3 over
    /// budget; on 2 and 3 the plan is the previous one, unchanged).
    pub status: u32,
    /// Sequence number, +1 per plan.
    pub sequence: u64,
    /// Sequence number of the state sample the plan answers.
    pub answers: u64,
    /// Maneuver index of that state sample: the plant ignores a plan of another maneuver.
    pub maneuver: u64,
    /// Plant time the first control starts at [s].
    pub t_start: f64,
    /// Duration of each control [s].
    pub dt: f64,
    /// Number of valid controls.
    pub len: u32,
    /// Flags: [`PlanSample::DEADLINE_MISSED`] or 0.
    pub flags: u32,
    /// The controls `[a_x, delta_f]`; entries past `len` are zero.
    pub controls: [[f64; NU]; MAX_PLAN_LEN],
    /// Wall-clock solve time [s].
    pub solve_time: f64,
    /// `published_ns` of the state sample it answers (monotonic clock) [ns].
    pub state_published_ns: u64,
    /// When the controller received that state sample (monotonic clock) [ns].
    pub state_received_ns: u64,
    /// Controller wall-clock stamp at publication (monotonic clock) [ns].
    pub published_ns: u64,
}

impl PlanSample {
    /// Flag of a plan published after its deadline (see the controller's deadline monitor).
    pub const DEADLINE_MISSED: u32 = 1;

    /// True when the plan was published after its deadline.
    pub fn deadline_missed(&self) -> bool {
        self.flags & Self::DEADLINE_MISSED != 0
    }

    /// The sample carrying `plan`, computed from state sample `answers` (of maneuver 0; set
    /// [`PlanSample::maneuver`] for others); the flags and stamps start at zero.
    pub fn new(sequence: u64, answers: u64, plan: &Plan, status: u32, solve_time: f64) -> Self {
        let len = plan.len.min(MAX_PLAN_LEN);
        let mut controls = [[0.0; NU]; MAX_PLAN_LEN];
        controls[..len].copy_from_slice(&plan.controls[..len]);
        Self {
            layout_version: LAYOUT_VERSION,
            status,
            sequence,
            answers,
            maneuver: 0,
            t_start: plan.t_start,
            dt: plan.dt,
            len: len as u32,
            flags: 0,
            controls,
            solve_time,
            state_published_ns: 0,
            state_received_ns: 0,
            published_ns: 0,
        }
    }

    /// The plan it carries (the length clamped to the capacity).
    pub fn plan(&self) -> Plan {
        Plan {
            t_start: self.t_start,
            dt: self.dt,
            len: (self.len as usize).min(MAX_PLAN_LEN),
            controls: self.controls,
        }
    }
}
