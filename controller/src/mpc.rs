//! The MPC: one shared OCP and QP, a pluggable prediction model, and the [`Controller`] trait that
//! the closed-loop harness and the controller process drive.

use crate::config::MpcConfig;
use crate::ocp::OcpBounds;
use crate::predict::{PredictionModel, SchedulePoint};
use crate::qp::linear::LinearQp;
use crate::qp::{LtrRows, QpData, QpOutcome};
use kmpc_vehicle::params::ActuatorParams;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::vehicle::Control;
use std::time::{Duration, Instant};

/// How a solve ended (defined with the plan sample it travels in).
pub use kmpc_link::sample::SolveStatus;

/// What one solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Plant time of the state the plan answers [s].
    pub t: f64,
    /// How it ended.
    pub status: SolveStatus,
    /// The QP solver's own status.
    pub solver_status: clarabel::solver::SolverStatus,
    /// Solver iterations: interior-point iterations for the linear MPCs, SQP iterations (QP
    /// subproblems) for NL-MPC.
    pub iterations: u32,
    /// Interior-point iterations over all QPs of the solve (equal to `iterations` for the linear
    /// MPCs).
    pub qp_iterations: u32,
    /// KKT residual of the returned solution: Clarabel's largest scaled primal/dual residual for
    /// the linear MPCs (their QP is the whole problem), the NLP's KKT residual for NL-MPC.
    pub kkt_residual: f64,
    /// Wall-clock time of the whole solve (model, QP fill, Clarabel) [s].
    pub solve_time: f64,
    /// Objective value.
    pub objective: f64,
    /// Tube slack of the solution [m].
    pub slack: f64,
    /// Heading slack of the solution [rad].
    pub heading_slack: f64,
    /// The scheduled model's scheduling variable and chosen point (`lhs-sched`; `None` for
    /// the other formulations).
    pub schedule: Option<SchedulePoint>,
}

impl SolveReport {
    /// True when the QP solver stopped at its iteration cap (for NL-MPC: its last subproblem).
    pub fn hit_iteration_cap(&self) -> bool {
        self.solver_status == clarabel::solver::SolverStatus::MaxIterations
    }
}

/// A controller: computes a plan from a measured state. Implemented by every MPC formulation.
pub trait Controller {
    /// Short name for reports.
    fn name(&self) -> &str;

    /// Limits the wall-clock time of every following solve to `budget` (`None`: unbounded, solved
    /// to the configured tolerances). A solve that reaches the budget stops; it returns a plan
    /// only if what it has by then is usable (status [`SolveStatus::Inaccurate`]), and
    /// [`SolveStatus::OverBudget`] otherwise. Called at set-up, not in the control loop.
    fn set_budget(&mut self, budget: Option<Duration>);

    /// Starts a new maneuver on `scenario`: the scenario-dependent parts (the gates of the tube
    /// (27)) are set for it and any warm start from the previous maneuver is forgotten, so the
    /// controller behaves as one built for `scenario`. Allocation-free: a process flies many
    /// maneuvers back to back (the soak) with one controller.
    fn start_maneuver(&mut self, scenario: &DoubleLaneChange);

    /// Computes a plan from the state `measured` at plant time `t`, with `u_applied` the control
    /// in force then. On success `plan` is overwritten (starting at `t`); on failure it is left
    /// as it was, so the previous plan goes on, shifted.
    fn solve(
        &mut self,
        t: f64,
        measured: &Measurement,
        u_applied: &Control,
        plan: &mut Plan,
    ) -> SolveReport;
}

/// A linear MPC: the shared OCP with a linear prediction model `M`, solved on the configured QP
/// backend ([`LinearQp`]).
pub struct LinearMpc<M> {
    model: M,
    bounds: OcpBounds,
    qp: LinearQp,
    data: QpData,
    /// Prediction step [s] and steps N of the plans.
    dt: f64,
    steps: usize,
}

impl<M: PredictionModel> LinearMpc<M> {
    /// Builds the QP and the solver once (everything is preallocated here).
    pub fn new(
        model: M,
        config: &MpcConfig,
        scenario: &DoubleLaneChange,
        actuator: ActuatorParams,
    ) -> Self {
        // The load-transfer bound needs a model that predicts the LTRs.
        let ltr = LtrRows::for_model(model.predicts_ltr(), model.ltr_load_sensitivity());
        Self {
            bounds: OcpBounds::new(config.ocp, scenario, actuator),
            qp: LinearQp::new(config, ltr),
            model,
            data: QpData::new(config.steps()),
            dt: config.ocp.dt,
            steps: config.steps(),
        }
    }

    /// The QP of the last solve (for tests and diagnostics).
    pub fn qp(&self) -> &LinearQp {
        &self.qp
    }

    /// The predicted outputs `o_k = [y_k, psi_k]` (k = 1..N) of the last solve.
    pub fn output(&self, k: usize) -> [f64; 2] {
        self.qp.output(&self.data, k)
    }

    /// The QP data of the last solve.
    pub fn data(&self) -> &QpData {
        &self.data
    }

    /// The prediction model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The state-dependent part of a solve, before the QP solver runs: prediction (model), bounds
    /// and tube (OCP), and the in-place update of the QP. Allocation-free.
    pub fn prepare(&mut self, measured: &Measurement, u_applied: &Control) {
        self.model.predict(measured, u_applied, &mut self.data);
        self.bounds.fill(&measured.state, &mut self.data);
        self.qp.update(&self.data);
    }
}

impl<M: PredictionModel> Controller for LinearMpc<M> {
    fn name(&self) -> &str {
        self.model.name()
    }

    fn set_budget(&mut self, budget: Option<Duration>) {
        self.qp.set_budget(budget);
    }

    fn start_maneuver(&mut self, scenario: &DoubleLaneChange) {
        // Only the bounds depend on the scenario; a warm start from the last maneuver is dropped.
        self.bounds.set_scenario(scenario);
        self.qp.reset_warm_start();
        self.model.start_maneuver();
    }

    fn solve(
        &mut self,
        t: f64,
        measured: &Measurement,
        u_applied: &Control,
        plan: &mut Plan,
    ) -> SolveReport {
        let start = Instant::now();
        self.prepare(measured, u_applied);
        let outcome: QpOutcome = self.qp.solve(start);
        let status = match outcome.status {
            clarabel::solver::SolverStatus::Solved => SolveStatus::Optimal,
            clarabel::solver::SolverStatus::AlmostSolved => SolveStatus::Inaccurate,
            clarabel::solver::SolverStatus::MaxTime => SolveStatus::OverBudget,
            _ => SolveStatus::Failed,
        };
        if status.has_plan() {
            plan.t_start = t;
            plan.dt = self.dt;
            plan.len = self.steps;
            for k in 0..plan.len {
                plan.controls[k] = self.qp.control(k);
            }
            plan.clamp_controls(self.data.u_lo, self.data.u_hi);
            self.model.observe_plan(plan);
        }
        let [slack, heading_slack] = self.qp.slacks();
        SolveReport {
            t,
            status,
            solver_status: outcome.status,
            iterations: outcome.iterations,
            qp_iterations: outcome.iterations,
            kkt_residual: outcome.residual,
            solve_time: start.elapsed().as_secs_f64(),
            objective: outcome.objective,
            slack,
            heading_slack,
            schedule: self.model.schedule_point(),
        }
    }
}
