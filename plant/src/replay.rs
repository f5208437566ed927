//! Open-loop replay: a piecewise-constant control schedule applied to the plant by zero-order
//! hold, integrated with fixed-step RK4 and sampled at a fixed period.

use kmpc_vehicle::plant::{PlantModel, RollReading};
use kmpc_vehicle::vehicle::{Control, State, TireState, U};

/// Lowest speed at which the single-track model is still meaningful: the slip angles (6)-(7)
/// divide by U [m/s].
pub const MIN_SPEED: f64 = 0.5;

/// Controls `controls[i]` applied from `times[i]` until `times[i + 1]` (the last one until the end).
#[derive(Debug, Clone, PartialEq)]
pub struct ControlSchedule {
    times: Vec<f64>,
    controls: Vec<Control>,
}

/// Why a schedule, an option or a replay was refused; `index` is the schedule row (0-based).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// The schedule is empty.
    #[error("the control schedule has no rows")]
    Empty,
    /// The first row does not start at t = 0.
    #[error("row {index}: the first control must start at t = 0, not t = {t}")]
    FirstNotZero {
        /// Schedule row.
        index: usize,
        /// Its time.
        t: f64,
    },
    /// A time is not strictly after the previous one.
    #[error("row {index}: time {t} s is not after the previous time {previous} s")]
    TimeNotIncreasing {
        /// Schedule row.
        index: usize,
        /// Its time.
        t: f64,
        /// The previous row's time.
        previous: f64,
    },
    /// A value is NaN or infinite.
    #[error("row {index}: {what} is not a finite number ({value})")]
    NotFinite {
        /// Schedule row.
        index: usize,
        /// Which column.
        what: &'static str,
        /// The value.
        value: f64,
    },
    /// A control is outside the actuator limits at the moment it is applied.
    #[error("row {index}: at t = {t} s {reason}")]
    OutOfLimits {
        /// Schedule row.
        index: usize,
        /// When it was applied.
        t: f64,
        /// Which limit, with the numbers.
        reason: String,
    },
    /// The car slowed below [`MIN_SPEED`], where the model is singular.
    #[error("at t = {t:.3} s the speed U = {u:.3} m/s fell below {MIN_SPEED} m/s, where the single-track model is not valid")]
    TooSlow {
        /// Time.
        t: f64,
        /// Speed.
        u: f64,
    },
    /// An option is out of range.
    #[error("{0}")]
    BadOption(String),
}

impl ControlSchedule {
    /// Validates and builds a schedule from `(t, a_x, delta_f)` rows.
    pub fn new(rows: &[(f64, f64, f64)]) -> Result<Self, ReplayError> {
        if rows.is_empty() {
            return Err(ReplayError::Empty);
        }
        for (index, &(t, a_x, delta_f)) in rows.iter().enumerate() {
            for (what, value) in [("t", t), ("a_x", a_x), ("delta_f", delta_f)] {
                if !value.is_finite() {
                    return Err(ReplayError::NotFinite { index, what, value });
                }
            }
            if index == 0 && t != 0.0 {
                return Err(ReplayError::FirstNotZero { index, t });
            }
            if index > 0 && t <= rows[index - 1].0 {
                return Err(ReplayError::TimeNotIncreasing {
                    index,
                    t,
                    previous: rows[index - 1].0,
                });
            }
        }
        Ok(Self {
            times: rows.iter().map(|r| r.0).collect(),
            controls: rows.iter().map(|r| Control::new(r.1, r.2)).collect(),
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Always false: a schedule has at least one row.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }
}

/// Step, sampling period and end time of a replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayOptions {
    /// Integration step [s].
    pub dt: f64,
    /// Output period, an integer multiple of `dt` [s].
    pub sample_dt: f64,
    /// End time [s].
    pub t_end: f64,
}

/// One output sample: time, state and the tire quantities under the control applied then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time [s].
    pub t: f64,
    /// Vehicle state.
    pub state: State,
    /// Control in force at `t`.
    pub control: Control,
    /// Slip angles, axle loads and axle forces at `(state, control)`.
    pub tire: TireState,
    /// On the roll plant: roll angle, rate and the load transfer ratios.
    pub roll: Option<RollReading>,
    /// On the roll plant: the wheel loads `[front left, front right, rear left, rear right]` [N].
    pub wheels: Option<[f64; 4]>,
}

/// Replays `schedule` on `plant` (a [`kmpc_vehicle::vehicle::Vehicle`] is the planar plant;
/// the roll plant starts upright) from `xi0` and returns the samples at `0, sample_dt,
/// 2 sample_dt, ..., t_end`. A control switch that falls inside an integration step splits that
/// step, so the result does not depend on how the switch times align with `dt`.
pub fn replay(
    plant: impl Into<PlantModel>,
    schedule: &ControlSchedule,
    xi0: State,
    opts: ReplayOptions,
) -> Result<Vec<Sample>, ReplayError> {
    let plant = plant.into();
    let vehicle = plant.vehicle();
    let ReplayOptions {
        dt,
        sample_dt,
        t_end,
    } = opts;
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(ReplayError::BadOption(format!(
            "integration step {dt} s must be positive"
        )));
    }
    let ratio = sample_dt / dt;
    if !(ratio >= 1.0 - 1e-9 && (ratio - ratio.round()).abs() < 1e-6) {
        return Err(ReplayError::BadOption(format!(
            "sample period {sample_dt} s must be a positive whole multiple of the step {dt} s"
        )));
    }
    if !(t_end > 0.0 && t_end.is_finite()) {
        return Err(ReplayError::BadOption(format!(
            "end time {t_end} s must be positive"
        )));
    }
    let steps_per_sample = ratio.round() as usize;
    let n_steps = (t_end / dt).round() as usize;
    let mut xi = xi0;
    let mut roll = [0.0; 2];
    let mut next = 0; // next schedule row to switch to
    let mut zeta = Control::zeros();
    let mut out = Vec::with_capacity(n_steps / steps_per_sample + 1);
    let apply_due = |t: f64, xi: &State, next: &mut usize, zeta: &mut Control| {
        while *next < schedule.len() && schedule.times[*next] <= t + 1e-12 {
            let c = schedule.controls[*next];
            vehicle
                .params
                .actuator
                .check(xi[U], c[0], c[1])
                .map_err(|reason| ReplayError::OutOfLimits {
                    index: *next,
                    t: schedule.times[*next],
                    reason,
                })?;
            *zeta = c;
            *next += 1;
        }
        Ok::<(), ReplayError>(())
    };
    for k in 0..=n_steps {
        let t = k as f64 * dt;
        apply_due(t, &xi, &mut next, &mut zeta)?;
        if xi[U] < MIN_SPEED {
            return Err(ReplayError::TooSlow { t, u: xi[U] });
        }
        if k % steps_per_sample == 0 {
            let (tire, reading) = plant.tire_state(&xi, roll, &zeta);
            out.push(Sample {
                t,
                state: xi,
                control: zeta,
                tire,
                roll: reading.map(|r| r.0),
                wheels: reading.map(|r| r.1.wheels()),
            });
        }
        if k == n_steps {
            break;
        }
        // Integrate [t, t + dt], splitting at any control switch inside the step.
        let t_next = (k + 1) as f64 * dt;
        let mut t_cur = t;
        while next < schedule.len() && schedule.times[next] < t_next - 1e-12 {
            let t_switch = schedule.times[next];
            (xi, roll) = plant.rk4_step(&xi, roll, &zeta, t_switch - t_cur);
            t_cur = t_switch;
            apply_due(t_cur, &xi, &mut next, &mut zeta)?;
        }
        (xi, roll) = plant.rk4_step(&xi, roll, &zeta, t_next - t_cur);
    }
    Ok(out)
}
