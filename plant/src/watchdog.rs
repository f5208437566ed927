//! The plant's watchdog and its safe fallback: what the plant does when no valid plan comes.
//!
//! Modes, a pure function of plant time ([`mode_at`]):
//! - [`Mode::Normal`]: the last valid plan was adopted at most `timeout` ago (default
//!   2 x T_update); the plan is followed.
//! - [`Mode::StalePlan`]: the watchdog tripped; the plant follows the rest of the last plan (the
//!   MPC's own open-loop prediction, computed for this car) while it lasts, at most
//!   `open_loop_max` after the trip (default 1 s).
//! - [`Mode::Fallback`]: then [`FallbackLaw`] takes over: maximum braking within the actuator
//!   limits and a steering law that holds the lane.
//!
//! A valid plan ends either mode at once (normal control resumes). A rejected plan counts as a
//! missing one. Each stretch out of [`Mode::Normal`] is one [`WatchdogInterval`] (start, start of
//! the fallback, end, reason), kept in a preallocated list.
//!
//! The fallback law ([`FallbackLaw::control`]), with xi = [x, y, r, V, psi, U]:
//! - Braking: a_x = a_x,min(U) (eq. (25), the strongest braking of the fitted actuator), faded
//!   linearly to 0 between `u_floor + 1` and `u_floor` m/s (the model's slip angles are singular
//!   at standstill; the MPC's own speed floor is 1 m/s), so the car ends rolling at `u_floor`.
//! - Steering: the target lane is the centre (y = 0 or 3.6 m) nearest to where the car will be in
//!   `choose_preview` s (y + t (U sin psi + V cos psi)), chosen once when the fallback starts.
//!   Heading reference psi_ref = -atan((y - y_lane) / max(U T_preview, 5 m)); yaw-rate reference
//!   r_ref = k_psi (psi_ref - psi), limited to a_lat,max / U; steering from the kinematic
//!   single track, delta_f = (la + lb) r_ref / U + k_r (r_ref - r).
//! - Limits: |delta_f| <= delta_max, a_x in [a_x,min(U), a_x,max(U)], and rate limits
//!   |d delta_f/dt| <= `steer_rate_max`, |d a_x/dt| <= `jerk_max` from the control in force.

use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::vehicle::{Control, State};
use serde::{Deserialize, Serialize};

/// Watchdog settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WatchdogConfig {
    /// Longest time without a valid plan before the watchdog trips [s] (default 2 x T_update).
    pub timeout: f64,
    /// Longest time the plant follows the rest of the last plan after the trip before the
    /// fallback [s] (default 1 s; the plan's end comes first if it is sooner).
    pub open_loop_max: f64,
}

impl WatchdogConfig {
    /// The defaults for control period `t_update`: timeout 2 x T_update, open loop at most 1 s.
    pub fn for_t_update(t_update: f64) -> Self {
        Self {
            timeout: 2.0 * t_update,
            open_loop_max: 1.0,
        }
    }
}

/// What the plant does now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Following a fresh plan.
    Normal,
    /// Watchdog tripped: following the rest of the last plan.
    StalePlan,
    /// Watchdog tripped and the plan ran out: the fallback law.
    Fallback,
}

impl Mode {
    /// Code in the trajectory's `watchdog` column: 0 normal, 1 stale plan, 2 fallback.
    pub fn code(self) -> u8 {
        self as u8
    }
}

/// Why the watchdog tripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TripReason {
    /// No plan arrived.
    NoPlan,
    /// Plans arrived, but validation rejected them.
    Rejected,
}

impl TripReason {
    /// The report name (`no_plan`, `rejected`).
    pub fn name(self) -> &'static str {
        match self {
            TripReason::NoPlan => "no_plan",
            TripReason::Rejected => "rejected",
        }
    }
}

/// End time of `plan` (after it, `control_at` would hold its last control) [s].
pub fn plan_end(plan: &Plan) -> f64 {
    plan.t_start + plan.len as f64 * plan.dt
}

/// The mode at plant time `t` when the last valid plan was adopted at `last_valid` and ends at
/// `plan_end`.
pub fn mode_at(config: &WatchdogConfig, t: f64, last_valid: f64, plan_end: f64) -> Mode {
    let trip = last_valid + config.timeout;
    if t <= trip {
        Mode::Normal
    } else if t < plan_end.min(trip + config.open_loop_max) {
        Mode::StalePlan
    } else {
        Mode::Fallback
    }
}

/// One stretch out of [`Mode::Normal`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WatchdogInterval {
    /// Plant time the watchdog tripped [s].
    pub start: f64,
    /// Plant time the fallback law took over, if it did [s].
    pub fallback_start: Option<f64>,
    /// Plant time a valid plan ended it (`None`: still active at the end of the run) [s].
    pub end: Option<f64>,
    /// Why it tripped.
    pub reason: TripReason,
}

/// Intervals a [`Watchdog`] lists by default (more are counted).
pub const MAX_INTERVALS: usize = 256;

/// The watchdog's state: when the last valid plan came, the interval in progress, the list of
/// up to `N` intervals.
#[derive(Debug, Clone)]
pub struct Watchdog<const N: usize = MAX_INTERVALS> {
    config: WatchdogConfig,
    last_valid: f64,
    rejected_since_valid: bool,
    lane: Option<f64>,
    current: Option<WatchdogInterval>,
    /// Finished intervals, in order (fixed capacity `N`).
    pub intervals: heapless::Vec<WatchdogInterval, N>,
    /// Intervals beyond the list (counted, not listed).
    pub unlisted: u64,
}

impl<const N: usize> Watchdog<N> {
    /// A watchdog whose plan clock starts at plant time 0, listing up to `N` intervals.
    pub fn new(config: WatchdogConfig) -> Self {
        Self {
            config,
            last_valid: 0.0,
            rejected_since_valid: false,
            lane: None,
            current: None,
            intervals: heapless::Vec::new(),
            unlisted: 0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &WatchdogConfig {
        &self.config
    }

    /// A valid plan was adopted at plant time `t`: normal control resumes.
    pub fn plan_accepted(&mut self, t: f64) {
        self.last_valid = t;
        self.rejected_since_valid = false;
        if let Some(mut i) = self.current.take() {
            i.end = Some(t);
            self.push(i);
        }
        self.lane = None;
    }

    /// A new maneuver starts (plant time restarts at 0 with the initial plan, as at start-up):
    /// an interval in progress is listed as it is, without an end (the maneuver ended it).
    pub fn new_maneuver(&mut self) {
        if let Some(i) = self.current.take() {
            self.push(i);
        }
        self.last_valid = 0.0;
        self.rejected_since_valid = false;
        self.lane = None;
    }

    /// A plan was rejected (it counts as missing).
    pub fn plan_rejected(&mut self) {
        self.rejected_since_valid = true;
    }

    /// The mode at plant time `t` with `plan` the plan in force; opens or extends the interval.
    /// Allocation-free (the list is preallocated).
    pub fn mode(&mut self, t: f64, plan: &Plan) -> Mode {
        let mode = mode_at(&self.config, t, self.last_valid, plan_end(plan));
        if mode != Mode::Normal {
            let reason = if self.rejected_since_valid {
                TripReason::Rejected
            } else {
                TripReason::NoPlan
            };
            let i = self.current.get_or_insert(WatchdogInterval {
                start: t,
                fallback_start: None,
                end: None,
                reason,
            });
            if mode == Mode::Fallback && i.fallback_start.is_none() {
                i.fallback_start = Some(t);
            }
        }
        mode
    }

    /// The fallback's target lane centre, chosen by `law` from `xi` the first time it is asked
    /// within an interval.
    pub fn lane(&mut self, law: &FallbackLaw, xi: &State) -> f64 {
        *self.lane.get_or_insert_with(|| law.choose_lane(xi))
    }

    /// The interval in progress, if any.
    pub fn current(&self) -> Option<&WatchdogInterval> {
        self.current.as_ref()
    }

    /// Every interval (the one in progress last, without an end), the count of unlisted ones.
    pub fn all_intervals(&self) -> (Vec<WatchdogInterval>, u64) {
        let mut v = self.intervals.to_vec();
        v.extend(self.current);
        (v, self.unlisted)
    }

    fn push(&mut self, i: WatchdogInterval) {
        if self.intervals.push(i).is_err() {
            self.unlisted += 1;
        }
    }
}

/// The safe fallback law (module doc), with its gains and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallbackLaw {
    /// Lane centres [m] (docs/vehicle-model.md: two 3.6 m lanes centred at y = 0 and y = 3.6).
    pub lane_centres: [f64; 2],
    /// Preview time for choosing the target lane [s].
    pub choose_preview: f64,
    /// Preview time of the heading reference [s].
    pub t_preview: f64,
    /// Heading gain k_psi [1/s].
    pub k_psi: f64,
    /// Yaw-rate feedback gain k_r [s].
    pub k_r: f64,
    /// Largest lateral acceleration the steering asks for [m/s^2].
    pub a_lat_max: f64,
    /// Steering rate limit [rad/s].
    pub steer_rate_max: f64,
    /// Longitudinal jerk limit [m/s^3].
    pub jerk_max: f64,
    /// Speed the braking fades out at [m/s].
    pub u_floor: f64,
    /// Wheelbase la + lb [m].
    pub wheelbase: f64,
}

impl FallbackLaw {
    /// The default gains for the vehicle `params`.
    pub fn new(params: &Params) -> Self {
        Self {
            lane_centres: [0.0, 3.6],
            choose_preview: 0.3,
            t_preview: 1.2,
            k_psi: 2.0,
            k_r: 0.6,
            a_lat_max: 6.0,
            steer_rate_max: 2.0,
            jerk_max: 20.0,
            u_floor: 1.0,
            wheelbase: params.vehicle.la + params.vehicle.lb,
        }
    }

    /// The lane centre nearest to where the car will be in `choose_preview` s.
    pub fn choose_lane(&self, xi: &State) -> f64 {
        let (y, v, psi, u) = (xi[1], xi[3], xi[4], xi[5]);
        let y_ahead = y + self.choose_preview * (u * psi.sin() + v * psi.cos());
        let [a, b] = self.lane_centres;
        if (y_ahead - a).abs() <= (y_ahead - b).abs() {
            a
        } else {
            b
        }
    }

    /// The control for state `xi` holding lane `lane`, from `previous` (the control in force)
    /// over one plant step `dt`, within the actuator limits of `params` and the rate limits.
    pub fn control(
        &self,
        params: &Params,
        xi: &State,
        lane: f64,
        previous: &Control,
        dt: f64,
    ) -> Control {
        let (y, r, psi, u) = (xi[1], xi[2], xi[4], xi[5].max(0.1));
        let act = &params.actuator;
        // Braking, faded out above the speed floor.
        let fade = ((u - self.u_floor) / 1.0).clamp(0.0, 1.0);
        let ax_cmd = act.ax_min(u) * fade;
        // Steering: heading towards the lane centre, yaw rate to the heading.
        let preview = (u * self.t_preview).max(5.0);
        let psi_ref = -((y - lane) / preview).atan();
        let r_lim = self.a_lat_max / u;
        let r_ref = (self.k_psi * (psi_ref - psi)).clamp(-r_lim, r_lim);
        let delta_cmd = self.wheelbase * r_ref / u + self.k_r * (r_ref - r);
        // Rate limits from the control in force, then the position limits.
        let step =
            |prev: f64, cmd: f64, rate: f64| prev + (cmd - prev).clamp(-rate * dt, rate * dt);
        let a_x = step(previous[0], ax_cmd, self.jerk_max).clamp(act.ax_min(u), act.ax_max(u));
        let delta =
            step(previous[1], delta_cmd, self.steer_rate_max).clamp(-act.delta_max, act.delta_max);
        Control::new(a_x, delta)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kmpc_vehicle::integrate::rk4_step;
    use kmpc_vehicle::tire::TireKind;
    use kmpc_vehicle::vehicle::Vehicle;

    fn config() -> WatchdogConfig {
        WatchdogConfig::for_t_update(0.1)
    }

    #[test]
    fn modes_follow_the_timeout_the_plan_end_and_the_open_loop_limit() {
        let c = config();
        // Last plan at 1.0 s, ending at 4.0 s: trip after 1.2 s, fallback 1 s later.
        assert_eq!(mode_at(&c, 1.2, 1.0, 4.0), Mode::Normal);
        assert_eq!(mode_at(&c, 1.2001, 1.0, 4.0), Mode::StalePlan);
        assert_eq!(mode_at(&c, 2.1999, 1.0, 4.0), Mode::StalePlan);
        assert_eq!(mode_at(&c, 2.2, 1.0, 4.0), Mode::Fallback);
        // A plan that ends before the open-loop limit: fallback at its end.
        assert_eq!(mode_at(&c, 1.5, 1.0, 1.6), Mode::StalePlan);
        assert_eq!(mode_at(&c, 1.6, 1.0, 1.6), Mode::Fallback);
        // A plan already over when the watchdog trips: straight to the fallback.
        assert_eq!(mode_at(&c, 1.25, 1.0, 1.1), Mode::Fallback);
    }

    #[test]
    fn an_interval_opens_at_the_trip_and_closes_with_the_next_valid_plan() {
        let mut w = Watchdog::<4>::new(config());
        let plan = Plan::constant(0.0, 0.1, Control::zeros());
        w.plan_accepted(1.0);
        assert_eq!(w.mode(1.1, &plan), Mode::Normal);
        w.plan_rejected();
        assert_eq!(w.mode(1.3, &plan), Mode::Fallback); // this plan ended at 0.1 s
        assert_eq!(w.current().unwrap().start, 1.3);
        assert_eq!(w.current().unwrap().reason, TripReason::Rejected);
        w.plan_accepted(2.0);
        assert_eq!(w.mode(2.05, &plan), Mode::Normal);
        assert!(w.current().is_none());
        assert_eq!(
            w.intervals[..],
            [WatchdogInterval {
                start: 1.3,
                fallback_start: Some(1.3),
                end: Some(2.0),
                reason: TripReason::Rejected
            }]
        );
        // A second trip with nothing received is `no_plan`; full list: counted, not listed.
        assert_eq!(w.mode(3.0, &plan), Mode::Fallback);
        assert_eq!(w.current().unwrap().reason, TripReason::NoPlan);
        let mut full = Watchdog::<0>::new(config());
        full.mode(1.0, &plan);
        full.plan_accepted(2.0);
        assert_eq!((full.intervals.len(), full.unlisted), (0, 1));
    }

    /// Flies the fallback law from `xi` for `seconds` at 1 ms; returns the states and controls.
    fn fly(xi: State, u0: Control, seconds: f64) -> Vec<(State, Control)> {
        let params = Params::hmmwv();
        let vehicle = Vehicle::new(params, TireKind::Ntf);
        let law = FallbackLaw::new(&params);
        let lane = law.choose_lane(&xi);
        let (mut xi, mut u) = (xi, u0);
        let mut out = Vec::new();
        for _ in 0..(seconds / 1e-3) as usize {
            u = law.control(&params, &xi, lane, &u, 1e-3);
            out.push((xi, u));
            xi = rk4_step(&vehicle, &xi, &u, 1e-3);
        }
        out
    }

    #[test]
    fn the_fallback_holds_the_lane_and_brakes_to_the_floor_from_mid_maneuver_states() {
        let params = Params::hmmwv();
        let act = &params.actuator;
        // [x, y, r, V, psi, U] and the control in force: straight, mid lane change (both
        // directions), near a boundary, at the paper grid's speed extremes.
        let starts = [
            ([0.0, 0.0, 0.0, 0.0, 0.0, 30.0], [0.5, 0.0]),
            ([40.0, 1.2, 0.25, -0.3, 0.12, 22.0], [-1.0, 0.08]),
            ([60.0, 3.2, -0.1, 0.2, 0.03, 20.0], [-2.0, -0.05]),
            ([30.0, 0.4, 0.3, -0.4, 0.15, 15.0], [0.0, 0.2]),
            ([90.0, 3.6, 0.0, 0.0, 0.0, 30.0], [0.0, 0.0]),
        ];
        for (xi0, u0) in starts {
            let run = fly(State::from(xi0), Control::new(u0[0], u0[1]), 12.0);
            let lane = FallbackLaw::new(&params).choose_lane(&State::from(xi0));
            let mut prev = Control::new(u0[0], u0[1]);
            for (k, (xi, u)) in run.iter().enumerate() {
                let t = k as f64 * 1e-3;
                assert!(
                    (-0.7..=4.3).contains(&xi[1]) && xi[4].abs() <= 0.5,
                    "from {xi0:?}: left the lane or heading bound at t = {t:.3} s: {xi:?}"
                );
                assert!(u[1].abs() <= act.delta_max + 1e-12);
                assert!(u[0] >= act.ax_min(xi[5]) - 1e-12 && u[0] <= act.ax_max(xi[5]) + 1e-12);
                assert!(
                    (u[1] - prev[1]).abs() <= 2.0e-3 + 1e-12,
                    "steering rate at {t}"
                );
                assert!((u[0] - prev[0]).abs() <= 20.0e-3 + 1e-12, "jerk at {t}");
                prev = *u;
            }
            let (last, _) = run.last().unwrap();
            assert!(
                (last[5] - 1.0).abs() < 0.05,
                "from {xi0:?}: ends at U = {} m/s",
                last[5]
            );
            assert!(
                (last[1] - lane).abs() < 0.3 && last[4].abs() < 0.05,
                "from {xi0:?}: settles in lane {lane}: {last:?}"
            );
        }
    }

    #[test]
    fn the_fallback_brakes_at_the_strongest_limit_at_speed() {
        let params = Params::hmmwv();
        let law = FallbackLaw::new(&params);
        let xi = State::from([0.0, 0.0, 0.0, 0.0, 0.0, 22.0]);
        // Already braking at the limit: stays there (the rate limit does not bind).
        let at_limit = Control::new(params.actuator.ax_min(22.0), 0.0);
        let u = law.control(&params, &xi, 0.0, &at_limit, 1e-3);
        assert_eq!(u[0], params.actuator.ax_min(22.0));
        assert_eq!(u[1], 0.0);
    }
}
