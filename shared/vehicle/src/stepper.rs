//! One double lane change stepped at the plant step: the scenario's initial state, RK4 at the
//! plant step (1 ms by default) under a zero-order hold of the plan in force, an update step
//! every T_update (where a controller answers the current state with a new plan), the success
//! check after every step and the time-limit verdict.
//!
//! The in-process harness (`kmpc_controller::closed_loop`) and the plant loop of the process pair
//! (`kmpc_plant::pair`) both fly a maneuver with this one stepper, so the order of operations is
//! written once. Per plant step k (t = k plant_dt):
//!
//! 1. at an update step ([`ManeuverStepper::is_update_step`]) the caller hands the state (and the
//!    control in force) to a controller and adopts the plan it returns
//!    ([`ManeuverStepper::adopt`]) whenever that plan takes effect;
//! 2. [`ManeuverStepper::apply`] sets u(t) = plan.control_at(t) (zero-order hold) and checks the
//!    state at t; a decided verdict ends the maneuver;
//! 3. [`ManeuverStepper::advance`] integrates one step; past the last step the time limit decides.
//!
//! Update steps are counted in plant steps, not in prediction steps: T_update need not be a
//! multiple of the plan's step dt (issue #16: T_update = 0.02 or 0.05 s with dt = 0.1 s; the plan
//! is indexed by plant time, so its first move holds for T_update and then the next solve's plan
//! replaces it). Allocation-free.

use crate::mismatch::{Actuators, MeasurementNoise, PlantMismatch};
use crate::plan::Plan;
use crate::plant::{Measurement, PlantModel, RollPeaks, RollReading};
use crate::scenario::{DoubleLaneChange, SuccessChecker, Verdict};
use crate::vehicle::{Control, State, Vehicle};

/// When new plans are due: every `period` plant steps from step 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UpdateSchedule {
    period: usize,
}

impl UpdateSchedule {
    /// A new plan every `t_update`, rounded to whole plant steps of `plant_dt` (at least one).
    /// T_update is independent of the plan's prediction step.
    pub fn new(t_update: f64, plant_dt: f64) -> Self {
        Self {
            period: (t_update / plant_dt).round().max(1.0) as usize,
        }
    }

    /// Plant steps per control period.
    pub fn period(&self) -> usize {
        self.period
    }

    /// True when plant step `step` starts a control period.
    pub fn is_update_step(&self, step: usize) -> bool {
        step.is_multiple_of(self.period)
    }

    /// Update steps among plant steps `0..=last_step`, plus one of margin (a bound for
    /// preallocation).
    pub fn max_updates(&self, last_step: usize) -> usize {
        last_step / self.period + 2
    }
}

/// A maneuver in progress: its vehicle, scenario point, success check, step, state, the plan in
/// force and the control it gave. `Clone`, no heap.
#[derive(Debug, Clone)]
pub struct ManeuverStepper {
    plant: PlantModel,
    point: [f64; 2],
    checker: SuccessChecker,
    time_limit: f64,
    plant_dt: f64,
    schedule: UpdateSchedule,
    max_steps: usize,
    step: usize,
    xi: State,
    u: Control,
    plan: Plan,
    actuators: Actuators,
    noise: MeasurementNoise,
    /// The roll plant's `[phi, p]` (zero on the planar plant).
    roll: [f64; 2],
    /// The roll plant's reading at the current step and its peaks so far.
    reading: RollReading,
    peaks: RollPeaks,
}

impl ManeuverStepper {
    /// The maneuver `scenario` on `plant` (a [`Vehicle`] is the planar plant), integrated at
    /// `plant_dt`, with a new plan every `t_update` ([`UpdateSchedule::new`]); it starts at the
    /// scenario's initial state, upright, under the initial plan
    /// ([`ManeuverStepper::initial_plan`]).
    pub fn new(
        plant: impl Into<PlantModel>,
        scenario: &DoubleLaneChange,
        plant_dt: f64,
        t_update: f64,
    ) -> Self {
        Self {
            plant: plant.into(),
            point: [scenario.l_obs1, scenario.u0],
            checker: scenario.checker(),
            time_limit: scenario.config.time_limit,
            plant_dt,
            schedule: UpdateSchedule::new(t_update, plant_dt),
            max_steps: (scenario.config.time_limit / plant_dt).ceil() as usize + 1,
            step: 0,
            xi: scenario.initial_state(),
            u: Control::zeros(),
            plan: Self::initial_plan(t_update),
            actuators: Actuators::new(&PlantMismatch::nominal(), plant_dt)
                .expect("the nominal actuators have no delay"),
            noise: MeasurementNoise::new(&PlantMismatch::nominal(), 0),
            roll: [0.0; 2],
            reading: RollReading::default(),
            peaks: RollPeaks::default(),
        }
    }

    /// The same maneuver on a perturbed plant (issue #19): the vehicle's parameters changed by
    /// `mismatch` ([`PlantMismatch::plant_params`]), the plan's controls through its
    /// [`Actuators`], and the state a controller is given ([`ManeuverStepper::measured_state`])
    /// with its measurement noise, seeded by `noise_seed`. Fails on a mismatch the plant cannot
    /// take (the reason says which).
    pub fn with_mismatch(
        mut self,
        mismatch: &PlantMismatch,
        noise_seed: u64,
    ) -> Result<Self, String> {
        self.plant = self.plant.perturbed(mismatch)?;
        self.actuators = Actuators::new(mismatch, self.plant_dt)?;
        self.noise = MeasurementNoise::new(mismatch, noise_seed);
        Ok(self)
    }

    /// The plan in force before the first answer: zero controls from t = 0, one control period
    /// long (a controller starts every maneuver from it too).
    pub fn initial_plan(t_update: f64) -> Plan {
        Plan::constant(0.0, t_update, Control::zeros())
    }

    /// The scenario point `[L_OBS1 [m], U0 [m/s]]`.
    pub fn scenario_point(&self) -> [f64; 2] {
        self.point
    }

    /// Plant steps so far.
    pub fn step(&self) -> usize {
        self.step
    }

    /// Plant time [s]: step x plant step.
    pub fn t(&self) -> f64 {
        self.step as f64 * self.plant_dt
    }

    /// Plant step [s].
    pub fn plant_dt(&self) -> f64 {
        self.plant_dt
    }

    /// When new plans are due.
    pub fn schedule(&self) -> UpdateSchedule {
        self.schedule
    }

    /// Plant steps per control period.
    pub fn steps_per_update(&self) -> usize {
        self.schedule.period()
    }

    /// Last step index the maneuver can reach before the time-limit verdict.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Control periods the maneuver can have at most (an upper bound for preallocation).
    pub fn max_updates(&self) -> usize {
        self.schedule.max_updates(self.max_steps)
    }

    /// True at the start of a control period: the state is answered with a new plan.
    pub fn is_update_step(&self) -> bool {
        self.schedule.is_update_step(self.step)
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.xi
    }

    /// The current state as a controller measures it: with a fresh draw of the measurement
    /// noise (exact without a mismatch). Call it once per solve (the in-process harness does;
    /// under a budget, no solve starts while one runs, so the draws follow the solve times).
    /// On the roll plant the measurement carries the roll angle and rate (without noise).
    pub fn measured_state(&mut self) -> Measurement {
        Measurement {
            state: self.noise.measure(&self.xi),
            roll: self.roll_states(),
        }
    }

    /// The control in force as commanded (set by the last [`ManeuverStepper::apply`]; zero at
    /// the start).
    pub fn control(&self) -> &Control {
        &self.u
    }

    /// The control the tires got over the current step: the commanded one through the
    /// actuators (equal to [`ManeuverStepper::control`] without a mismatch).
    pub fn applied_control(&self) -> &Control {
        self.actuators.applied()
    }

    /// The plan in force.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Makes `plan` the plan in force from the current step on.
    pub fn adopt(&mut self, plan: Plan) {
        self.plan = plan;
    }

    /// The planar vehicle (parameters, tire model) of the plant.
    pub fn vehicle(&self) -> &Vehicle {
        self.plant.vehicle()
    }

    /// The plant the maneuver is flown on.
    pub fn plant(&self) -> &PlantModel {
        &self.plant
    }

    /// The roll plant's roll angle, rate and load transfer ratios at the current step (as of the
    /// last [`ManeuverStepper::apply`]); `None` on the planar plant.
    pub fn roll_reading(&self) -> Option<RollReading> {
        matches!(self.plant, PlantModel::Roll(_)).then_some(self.reading)
    }

    /// The roll plant's `[phi, p]` at the current step; `None` on the planar plant.
    pub fn roll_states(&self) -> Option<[f64; 2]> {
        matches!(self.plant, PlantModel::Roll(_)).then_some(self.roll)
    }

    /// The largest |LTR| per axle and |phi| so far; `None` on the planar plant.
    pub fn roll_peaks(&self) -> Option<RollPeaks> {
        matches!(self.plant, PlantModel::Roll(_)).then_some(self.peaks)
    }

    /// Sets the control of the current step from the plan in force (zero-order hold,
    /// `plan.control_at(t)`) and checks the current state; returns the verdict once decided.
    pub fn apply(&mut self) -> Option<Verdict> {
        self.apply_control(self.plan.control_at(self.t()))
    }

    /// Sets the control `u` for the current step (the plant watchdog's fallback) and checks the
    /// current state, as [`ManeuverStepper::apply`] does.
    pub fn apply_control(&mut self, u: Control) -> Option<Verdict> {
        self.u = u;
        self.actuators.apply(&u);
        let reading = self
            .plant
            .roll_reading(&self.xi, self.roll, self.actuators.applied());
        if let Some((reading, _)) = reading {
            self.reading = reading;
            self.peaks.take(&reading);
        }
        let ltr = reading.map(|(r, _)| r.ltr);
        self.checker.observe_with_ltr(self.t(), &self.xi, ltr)
    }

    /// Integrates one plant step with the control in force. Returns the time-limit verdict when
    /// the last step was integrated without a decision (the maneuver is then over).
    pub fn advance(&mut self) -> Option<Verdict> {
        let u = self.actuators.applied();
        (self.xi, self.roll) = self.plant.rk4_step(&self.xi, self.roll, u, self.plant_dt);
        self.step += 1;
        if self.step > self.max_steps {
            let t = self.step as f64 * self.plant_dt;
            return Some(
                self.checker
                    .observe(t.max(self.time_limit), &self.xi)
                    .expect("the time limit decides"),
            );
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn update_steps_need_not_be_a_multiple_of_the_prediction_step() {
        // Issue #16: T_update shorter than the plan's dt = 0.1 s.
        for (t_update, period) in [(0.1, 100), (0.05, 50), (0.02, 20), (1e-4, 1)] {
            let s = UpdateSchedule::new(t_update, 1e-3);
            assert_eq!(s.period(), period, "T_update {t_update}");
            assert!(s.is_update_step(0) && s.is_update_step(period));
            assert_eq!(s.is_update_step(1), period == 1);
        }
    }

    #[test]
    fn a_plan_shorter_than_its_step_holds_its_first_move_until_the_next_update() {
        use crate::params::Params;
        use crate::tire::TireKind;
        let scenario = DoubleLaneChange::new(30.0, 22.0);
        let vehicle = Vehicle::new(Params::hmmwv(), TireKind::Ntf);
        let mut m = ManeuverStepper::new(vehicle, &scenario, 1e-3, 0.02);
        let mut plan = Plan::constant(0.0, 0.1, Control::new(0.5, 0.01));
        plan.len = 2;
        plan.controls[1] = [-1.0, -0.01];
        m.adopt(plan);
        let mut updates = 0;
        while m.step() < 100 {
            updates += usize::from(m.is_update_step());
            assert!(m.apply().is_none());
            assert_eq!(m.control()[0], 0.5, "the first move holds over its 0.1 s");
            assert!(m.advance().is_none());
        }
        assert_eq!(
            updates, 5,
            "five updates of 20 ms within one prediction step"
        );
    }
}
