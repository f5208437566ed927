//! NL-MPC: the shared optimal control problem (Sec. IV) on the full nonlinear model (3) with the
//! Pacejka tires, by multiple shooting (RK4 over each prediction step, [`shooting`]) and
//! sequential quadratic programming ([`sqp`]) whose QP subproblems ([`subproblem`]) go to
//! Clarabel, like every other formulation's QP, or (`sqp.qp_solver = "active-set"`) are
//! condensed and go to the dense dual active-set solver ([`condensed`]).
//!
//! The OCP is the linear MPCs' one, piece for piece: the same weights and cost (23), the control
//! bounds (24)-(25) at the current speed and the tube (27) from [`OcpBounds`], the heading bound
//! (26) and the tube softened by the same exact-penalty slacks, the same `U >= u_min`. Only the
//! prediction differs: here the outputs come from the nonlinear model itself.
//!
//! Warm start: the previous solution shifted by `T_update` (controls and shooting states; the
//! tail holds the last control and continues the states with the model), then made to keep the
//! linear bounds (controls clipped to the new bounds (24)-(25), speeds to `u_min`, slacks set to
//! the tube and heading violations), so that every iterate keeps them. The first solve, and the
//! one after a solve without a plan, start from the rollout of zero controls from the current
//! state. The multiplier estimates of the shooting constraints are shifted the same way (they
//! only enter the first QP's Hessian; a cold start begins with the Gauss-Newton Hessian).

pub mod condensed;
mod condensed_recover;
pub mod globalisation;
mod hessian;
pub mod shooting;
pub mod sqp;
pub mod subproblem;
mod subproblem_matrices;

use crate::config::MpcConfig;
use crate::mpc::{Controller, SolveReport, SolveStatus};
use crate::ocp::OcpBounds;
use crate::qp::QpData;
use kmpc_vehicle::params::Params;
use kmpc_vehicle::plan::Plan;
use kmpc_vehicle::plant::{Measurement, PlantModel};
use kmpc_vehicle::scenario::DoubleLaneChange;
use kmpc_vehicle::tire::TireKind;
use kmpc_vehicle::vehicle::{Control, Vehicle};
use shooting::{
    shoot_state, shooting_states, ShootState, ShootingMap, NZU_PLANAR, NZU_ROLL, NZ_PLANAR,
    NZ_ROLL, Z_PSI, Z_U, Z_Y,
};
use sqp::{Sqp, SqpExit, SqpSummary};
use std::time::{Duration, Instant};

/// NL-MPC on the nonlinear single-track vehicle (or a roll model) with `NZ` shooting states
/// (`NZU = NZ + NU`); everything is preallocated in [`Self::new`].
pub struct NonlinearMpc<const NZ: usize = NZ_PLANAR, const NZU: usize = NZU_PLANAR> {
    sqp: Sqp<NZ, NZU>,
    bounds: OcpBounds,
    data: QpData,
    dt: f64,
    u_min: f64,
    psi_max: f64,
    /// Prediction steps per execution horizon: the warm-start shift.
    shift: usize,
    /// True when the iterate holds the previous solve's solution.
    warm: bool,
    budget: Option<Duration>,
    last: Option<SqpSummary>,
}

/// NL-MPC on the dynamic roll model: the shooting state with the roll angle and rate.
pub type RollNonlinearMpc = NonlinearMpc<NZ_ROLL, NZU_ROLL>;

/// NL-MPC predicting with `plant`, boxed: the planar shooting state on the planar vehicle and the
/// quasi-static roll model, the roll states too on the dynamic one ([`RollNonlinearMpc`]). With a
/// roll model the load-transfer bound `ocp.ltr_max` keeps its LTRs (issue #21).
pub fn for_plant(
    config: &MpcConfig,
    scenario: &DoubleLaneChange,
    plant: PlantModel,
) -> Result<Box<dyn Controller>, String> {
    Ok(if shooting_states(&plant) == NZ_ROLL {
        Box::new(RollNonlinearMpc::on_plant(config, scenario, plant)?)
    } else {
        Box::new(NonlinearMpc::<NZ_PLANAR, NZU_PLANAR>::on_plant(
            config, scenario, plant,
        )?)
    })
}

impl NonlinearMpc {
    /// NL-MPC for `scenario` on the vehicle with `params` and the Pacejka tires.
    pub fn new(config: &MpcConfig, scenario: &DoubleLaneChange, params: &Params) -> Self {
        Self::with_vehicle(config, scenario, Vehicle::new(*params, TireKind::Ntf))
    }

    /// NL-MPC on `vehicle` (its tire model is the one predicted with).
    pub fn with_vehicle(config: &MpcConfig, scenario: &DoubleLaneChange, vehicle: Vehicle) -> Self {
        let map = ShootingMap::new(vehicle, config.ocp.dt, config.sqp.rk4_substeps);
        Self::with_map(config, scenario, map)
    }
}

impl<const NZ: usize, const NZU: usize> NonlinearMpc<NZ, NZU> {
    /// NL-MPC predicting with `plant`: the planar vehicle or a roll model, whose LTRs the
    /// load-transfer bound `ocp.ltr_max` then keeps (issue #21). `Err` when `plant` needs
    /// another shooting-state size than `NZ` ([`shooting::shooting_states`]; [`for_plant`]
    /// picks it).
    pub fn on_plant(
        config: &MpcConfig,
        scenario: &DoubleLaneChange,
        plant: PlantModel,
    ) -> Result<Self, String> {
        let map = ShootingMap::<NZ, NZU>::on_plant(plant, config.ocp.dt, config.sqp.rk4_substeps)?;
        Ok(Self::with_map(config, scenario, map))
    }

    fn with_map(
        config: &MpcConfig,
        scenario: &DoubleLaneChange,
        map: ShootingMap<NZ, NZU>,
    ) -> Self {
        let vehicle = *map.vehicle();
        let start = shoot_state(&scenario.initial_state(), [0.0; 2]);
        let sqp = Sqp::<NZ, NZU>::new(config, map, &start);
        Self {
            sqp,
            bounds: OcpBounds::new(config.ocp, scenario, vehicle.params.actuator),
            data: QpData::new(config.steps()),
            dt: config.ocp.dt,
            u_min: config.ocp.u_min,
            psi_max: config.ocp.psi_max,
            shift: config.steps_per_update(),
            warm: false,
            budget: None,
            last: None,
        }
    }

    /// The SQP solver (iterate, history).
    pub fn sqp(&self) -> &Sqp<NZ, NZU> {
        &self.sqp
    }

    /// What the last solve did (`None` before the first).
    pub fn last_summary(&self) -> Option<&SqpSummary> {
        self.last.as_ref()
    }

    /// Forgets the previous solution: the next solve starts from the zero-control rollout.
    pub fn reset(&mut self) {
        self.warm = false;
    }

    /// The bounds and tube of the last solve (for tests and diagnostics).
    pub fn data(&self) -> &QpData {
        &self.data
    }

    /// Sets the starting iterate for a solve from `z0`: the shifted previous solution when warm,
    /// the zero-control rollout otherwise; then makes it keep the linear bounds of `self.data`.
    fn start_from(&mut self, z0: &ShootState<NZ>) {
        let l = self.sqp.layout();
        let n = l.n;
        let map = *self.sqp.map();
        let w = self.sqp.iterate_mut();
        if self.warm && self.shift < n {
            let s = self.shift;
            w.copy_within(l.u(s, 0)..l.u(n - 1, 0) + 2, l.u(0, 0));
            for k in n - s..n {
                let last = [w[l.u(n - s - 1, 0)], w[l.u(n - s - 1, 1)]];
                w[l.u(k, 0)..l.u(k, 0) + 2].copy_from_slice(&last);
            }
            w.copy_within(l.z(s + 1, 0)..l.z(n, 0) + NZ, l.z(1, 0));
            for k in n - s..n {
                let z = ShootState::<NZ>::from_fn(|i, _| w[l.z(k, i)]);
                let next = map.step(&z, &Control::new(w[l.u(k, 0)], w[l.u(k, 1)]));
                w[l.z(k + 1, 0)..l.z(k + 1, 0) + NZ].copy_from_slice(next.as_slice());
            }
        } else {
            let mut z = *z0;
            for k in 0..n {
                w[l.u(k, 0)] = 0.0;
                w[l.u(k, 1)] = 0.0;
                z = map.step(&z, &Control::zeros());
                w[l.z(k + 1, 0)..l.z(k + 1, 0) + NZ].copy_from_slice(z.as_slice());
            }
        }
        let d = &self.data;
        let (mut s, mut s_psi): (f64, f64) = (0.0, 0.0);
        for k in 0..n {
            for c in 0..2 {
                w[l.u(k, c)] = w[l.u(k, c)].clamp(d.u_lo[c], d.u_hi[c]);
            }
            let speed = &mut w[l.z(k + 1, Z_U)];
            *speed = speed.max(self.u_min);
            let y = w[l.z(k + 1, Z_Y)];
            s = s.max(y - d.tube[k][1]).max(d.tube[k][0] - y);
            s_psi = s_psi.max(w[l.z(k + 1, Z_PSI)].abs() - self.psi_max);
        }
        w[l.s()] = s;
        w[l.s_psi()] = s_psi;
        self.sqp.fill_ltr(z0);
    }
}

impl<const NZ: usize, const NZU: usize> Controller for NonlinearMpc<NZ, NZU> {
    fn name(&self) -> &str {
        "NL-MPC"
    }

    fn set_budget(&mut self, budget: Option<Duration>) {
        self.budget = budget;
    }

    fn start_maneuver(&mut self, scenario: &DoubleLaneChange) {
        // The gates change and the warm start is forgotten; Clarabel's equilibration, computed
        // once from the first scenario's start rollout, is kept (it only scales the subproblem).
        self.bounds.set_scenario(scenario);
        self.reset();
    }

    fn solve(
        &mut self,
        t: f64,
        measured: &Measurement,
        _u_applied: &Control,
        plan: &mut Plan,
    ) -> SolveReport {
        let xi = &measured.state;
        let start = Instant::now();
        let deadline = self.budget.map(|b| start + b);
        let z0 = shooting::measured::<NZ>(measured);
        self.bounds.fill(xi, &mut self.data);
        self.start_from(&z0);
        self.sqp.start_multipliers(self.warm.then_some(self.shift));
        let summary = self.sqp.solve(&z0, &self.data, deadline);
        let status = match summary.exit {
            SqpExit::Converged => SolveStatus::Optimal,
            _ if summary.usable => SolveStatus::Inaccurate,
            SqpExit::Budget => SolveStatus::OverBudget,
            _ => SolveStatus::Failed,
        };
        let l = self.sqp.layout();
        let w = self.sqp.iterate();
        if status.has_plan() {
            plan.t_start = t;
            plan.dt = self.dt;
            plan.len = l.n;
            for k in 0..l.n {
                plan.controls[k] = [w[l.u(k, 0)], w[l.u(k, 1)]];
            }
            plan.clamp_controls(self.data.u_lo, self.data.u_hi);
        }
        self.warm = status.has_plan();
        self.last = Some(summary);
        SolveReport {
            t,
            status,
            solver_status: summary.last_qp_status,
            iterations: summary.iterations,
            qp_iterations: summary.qp_iterations,
            kkt_residual: summary.kkt_residual,
            solve_time: start.elapsed().as_secs_f64(),
            objective: summary.objective,
            slack: w[l.s()],
            heading_slack: w[l.s_psi()],
            schedule: None,
        }
    }
}
