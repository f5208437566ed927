//! One double lane change stepped by the plant: RK4 at the plant step on the vehicle, the plan
//! applied by zero-order hold, the success check after every step. The same order of operations
//! as the in-process harness (`kmpc_controller::closed_loop::run_closed_loop`), so a plant that
//! receives the same plans at the same steps produces the same trajectory bit for bit.

use kmpc_vehicle::integrate::rk4_step;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::scenario::{DoubleLaneChange, SuccessChecker, Verdict};
use kmpc_vehicle::vehicle::{Control, State, Vehicle};

/// The plant's state during a maneuver. Copy-free stepping, no allocation.
#[derive(Debug, Clone)]
pub struct Maneuver {
    vehicle: Vehicle,
    point: [f64; 2],
    checker: SuccessChecker,
    time_limit: f64,
    plant_dt: f64,
    steps_per_update: usize,
    max_steps: usize,
    step: usize,
    xi: State,
    u: Control,
}

impl Maneuver {
    /// The maneuver `scenario` on `vehicle`, integrated at `plant_dt`, with a new plan every
    /// `t_update` (rounded to whole plant steps, at least one).
    pub fn new(
        vehicle: Vehicle,
        scenario: &DoubleLaneChange,
        plant_dt: f64,
        t_update: f64,
    ) -> Self {
        Self {
            vehicle,
            point: [scenario.l_obs1, scenario.u0],
            checker: scenario.checker(),
            time_limit: scenario.config.time_limit,
            plant_dt,
            steps_per_update: (t_update / plant_dt).round().max(1.0) as usize,
            max_steps: (scenario.config.time_limit / plant_dt).ceil() as usize + 1,
            step: 0,
            xi: scenario.initial_state(),
            u: Control::zeros(),
        }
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

    /// Plant steps per control period.
    pub fn steps_per_update(&self) -> usize {
        self.steps_per_update
    }

    /// Last step index the maneuver can reach before the time-limit verdict.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Control periods the maneuver can have at most (an upper bound for preallocation).
    pub fn max_updates(&self) -> usize {
        self.max_steps / self.steps_per_update + 2
    }

    /// True at the start of a control period: the state is published and a new plan is due.
    pub fn is_update_step(&self) -> bool {
        self.step.is_multiple_of(self.steps_per_update)
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.xi
    }

    /// The control in force (set by the last [`Maneuver::apply`]; zero at the start).
    pub fn control(&self) -> &Control {
        &self.u
    }

    /// Sets the control for the current step from `plan` (zero-order hold, `plan.control_at(t)`)
    /// and checks the current state; returns the verdict once it is decided.
    pub fn apply(&mut self, plan: &Plan) -> Option<Verdict> {
        self.apply_control(plan.control_at(self.t()))
    }

    /// Sets the control `u` for the current step (the watchdog's fallback) and checks the current
    /// state, as [`Maneuver::apply`] does.
    pub fn apply_control(&mut self, u: Control) -> Option<Verdict> {
        self.u = u;
        self.checker.observe(self.t(), &self.xi)
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// Integrates one plant step with the control in force. Returns the time-limit verdict when
    /// the last step was integrated without a decision (the maneuver is then over).
    pub fn advance(&mut self) -> Option<Verdict> {
        self.xi = rk4_step(&self.vehicle, &self.xi, &self.u, self.plant_dt);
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
