//! MPC configuration: the optimal control problem shared by every formulation (Sec. IV,
//! docs/mpc.md) and the QP solver settings, with documented defaults, read from TOML and
//! validated once at start-up.

use kmpc_vehicle::config_file::{self, ConfigFileError};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod schedule;
pub use schedule::{ScheduleConfig, ScheduleVariable};

/// The shipped default configuration, compiled in (identical to `config/kmpc.toml`).
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../config/kmpc.toml");

/// Why a configuration was refused (the shared configuration-file error).
pub type ConfigError = ConfigFileError;

/// Weights of the cost (23); the cost is integrated as `dt` times the sum over steps 1..N.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Steering weight w_delta.
    pub delta: f64,
    /// Acceleration weight w_ax.
    pub ax: f64,
    /// Lane-keeping weight w_y.
    pub y: f64,
    /// Heading weight w_psi.
    pub psi: f64,
    /// Quadratic tube-slack weight w_sy.
    pub slack: f64,
    /// Linear tube-slack weight: an exact penalty, so that the slack is zero whenever the tube is
    /// feasible (a purely quadratic penalty always relaxes an active tube constraint a little).
    pub slack_linear: f64,
    /// Quadratic heading-slack weight (the heading bound (26) softened with an exact penalty, so
    /// that the QP is always feasible).
    pub heading_slack: f64,
    /// Linear heading-slack weight.
    pub heading_slack_linear: f64,
    /// Quadratic LTR-slack weight (the load-transfer bound softened with an exact penalty, as
    /// the heading bound is, at 100 times the tube's price; issue #21). Optional, default
    /// [`DEFAULT_LTR_SLACK`].
    #[serde(
        default = "default_ltr_slack",
        skip_serializing_if = "is_default_ltr_slack"
    )]
    pub ltr_slack: f64,
    /// Linear LTR-slack weight (exact penalty). Optional, default [`DEFAULT_LTR_SLACK_LINEAR`].
    #[serde(
        default = "default_ltr_slack_linear",
        skip_serializing_if = "is_default_ltr_slack_linear"
    )]
    pub ltr_slack_linear: f64,
}

/// Default bound on each axle's |LTR| of the roll-aware formulations (issue #21).
pub const DEFAULT_LTR_MAX: f64 = 0.8;
/// Default quadratic LTR-slack weight: 100 times the tube's, so that where the manoeuvre cannot
/// be flown with the wheels down the plan leaves the tube rather than lifting a wheel (1e4, the
/// tube's own, before 2026-12-24: recorded settings from before omit it at that value).
pub const DEFAULT_LTR_SLACK: f64 = 1.0e6;
/// Default linear LTR-slack weight: 100 times the tube's exact penalty (1e3 before 2026-12-24).
pub const DEFAULT_LTR_SLACK_LINEAR: f64 = 1.0e5;

fn default_ltr_max() -> f64 {
    DEFAULT_LTR_MAX
}
fn default_ltr_slack() -> f64 {
    DEFAULT_LTR_SLACK
}
fn default_ltr_slack_linear() -> f64 {
    DEFAULT_LTR_SLACK_LINEAR
}
// Left out of the serialised form (TOML, JSON) at their defaults, so configuration files and
// recorded settings written before the bound existed read and write the same. (A sweep's id
// digests the configuration's Debug form, which has the keys: sweep ids changed with them.)
fn is_default_ltr_max(v: &f64) -> bool {
    *v == DEFAULT_LTR_MAX
}
fn is_default_ltr_slack(v: &f64) -> bool {
    *v == DEFAULT_LTR_SLACK
}
fn is_default_ltr_slack_linear(v: &f64) -> bool {
    *v == DEFAULT_LTR_SLACK_LINEAR
}

/// The optimal control problem of Sec. IV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OcpConfig {
    /// Prediction horizon T_p [s].
    pub horizon: f64,
    /// Prediction step dt [s]; the number of steps is horizon / dt.
    pub dt: f64,
    /// Execution horizon T_update [s]: how long each plan is followed before the next solve.
    pub t_update: f64,
    /// Heading bound |psi| <= psi_max, eq. (26) [rad].
    pub psi_max: f64,
    /// Lowest predicted speed allowed [m/s].
    pub u_min: f64,
    /// Inward margin of the drivable tube (27) on each gate band [m].
    pub tube_margin: f64,
    /// Widening of each gate's time window by this much travel on both sides [m].
    pub window_padding: f64,
    /// Prediction steps per free control move: 1 (the default, the paper's OCP) leaves every
    /// step's control free; b > 1 holds each control for b steps (move blocking), which changes
    /// the OCP and shrinks the QP (see README, Performance).
    pub move_block: usize,
    /// With `move_block` > 1: this many leading steps keep one free move each before the
    /// blocks of `move_block` steps start (partial move blocking; 0 blocks the whole horizon).
    pub free_moves: usize,
    /// Load-transfer bound `|LTR_axle| <= ltr_max` on every step of the roll-aware
    /// formulations (`--plant roll`; issue #21), softened with an exact penalty; 0 switches it
    /// off. The planar formulations predict no LTR and ignore it. Optional, default
    /// [`DEFAULT_LTR_MAX`].
    #[serde(
        default = "default_ltr_max",
        skip_serializing_if = "is_default_ltr_max"
    )]
    pub ltr_max: f64,
    /// Cost weights.
    pub weights: Weights,
}

impl OcpConfig {
    /// The load-transfer bound in force, `None` when switched off (`ltr_max = 0`).
    pub fn ltr_bound(&self) -> Option<f64> {
        (self.ltr_max > 0.0).then_some(self.ltr_max)
    }

    /// The same OCP without the load-transfer bound: what a formulation that predicts no LTR
    /// solves.
    pub fn without_ltr(self) -> Self {
        Self {
            ltr_max: 0.0,
            ..self
        }
    }
}

/// A QP solver: of the linear MPCs (KMPC, LTF-MPC, LL-MPC, `solver.backend`) or of NL-MPC's SQP
/// subproblems (`sqp.qp_solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QpBackend {
    /// The dense dual active-set solver (`kmpc-active-set`) on the condensed QP (outputs and
    /// speeds, or NL-MPC's shooting states, eliminated), warm-started from the previous working
    /// set (shifted by the execution horizon across solves).
    ActiveSet,
    /// Clarabel's interior-point method on the semi-condensed QP, or on NL-MPC's
    /// multiple-shooting subproblem (no warm start).
    Clarabel,
}

impl QpBackend {
    /// The name used in the configuration and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            QpBackend::ActiveSet => "active-set",
            QpBackend::Clarabel => "clarabel",
        }
    }
}

impl std::fmt::Display for QpBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for QpBackend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "active-set" => Ok(QpBackend::ActiveSet),
            "clarabel" => Ok(QpBackend::Clarabel),
            other => Err(format!(
                "unknown QP backend `{other}` (expected `active-set` or `clarabel`)"
            )),
        }
    }
}

/// Settings of the dual active-set backend (`solver.backend = "active-set"`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActiveSetConfig {
    /// Cap on the active-set iterations (additions plus removals) of one solve.
    pub max_iter: u32,
    /// Primal feasibility tolerance of the scaled QP (absolute, per constraint).
    pub primal_tol: f64,
    /// Proximal-point regularisation eps (0: off; the condensed QP is strictly convex).
    pub proximal_eps: f64,
    /// Start each solve from the previous working set, shifted by the execution horizon
    /// (false: every solve starts cold).
    pub warm_start: bool,
}

impl ActiveSetConfig {
    /// Checks every value; `origin` names the source in error messages.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, value: f64, reason: &str| {
            ConfigFileError::invalid(origin, key, value, reason)
        };
        if self.max_iter == 0 {
            return Err(bad("active_set.max_iter", 0.0, "must be at least 1"));
        }
        if !(self.primal_tol.is_finite() && self.primal_tol > 0.0) {
            return Err(bad(
                "active_set.primal_tol",
                self.primal_tol,
                "must be a positive number",
            ));
        }
        if !(self.proximal_eps.is_finite() && self.proximal_eps >= 0.0) {
            return Err(bad(
                "active_set.proximal_eps",
                self.proximal_eps,
                "must be a finite number >= 0",
            ));
        }
        Ok(())
    }
}

/// The QP solver choice and Clarabel's settings that matter for speed and accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// The QP solver of the linear MPCs (NL-MPC's subproblems: `sqp.qp_solver`).
    pub backend: QpBackend,
    /// Interior-point iteration cap.
    pub max_iter: u32,
    /// Time limit per solve [s]; 0 means none.
    pub time_limit: f64,
    /// Absolute and relative duality-gap tolerance.
    pub tol_gap: f64,
    /// Feasibility tolerance.
    pub tol_feas: f64,
    /// Clarabel's iterative refinement of each KKT solve. It doubles the time per solve on this
    /// QP; without it the solutions still meet the tolerances (see the QP reference test).
    pub iterative_refinement: bool,
    /// Clarabel's Ruiz equilibration of the problem data (done once at start-up and re-applied to
    /// every data update).
    pub equilibrate: bool,
}

/// The Hessian of NL-MPC's QP subproblems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HessianKind {
    /// The exact Hessian of the Lagrangian (dynamics curvature weighted by the multipliers),
    /// each stage block projected onto the positive semidefinite matrices.
    Exact,
    /// Gauss-Newton: the cost Hessian alone (constant).
    GaussNewton,
}

/// The line search of NL-MPC's SQP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Globalisation {
    /// Armijo backtracking on the exact l1 merit function.
    Merit,
    /// Filter line search (cost versus l1 defect), without a restoration phase.
    Filter,
}

/// Settings of NL-MPC's sequential quadratic programming (the QP subproblems use [`SolverConfig`]
/// with their own tolerance `qp_tol`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SqpConfig {
    /// RK4 substeps per prediction step of the shooting map.
    pub rk4_substeps: u32,
    /// Hessian of the QP subproblems.
    pub hessian: HessianKind,
    /// Line search.
    pub globalisation: Globalisation,
    /// Solver of the QP subproblems: Clarabel on the multiple-shooting QP, or the dense dual
    /// active-set solver on the condensed QP (shooting states eliminated,
    /// [`crate::nlmpc::condensed`]).
    pub qp_solver: QpBackend,
    /// SQP iteration cap (QP subproblems per solve).
    pub max_iterations: u32,
    /// Convergence: the KKT residual (largest of stationarity, shooting defect, bound violation
    /// and complementarity, infinity norms) at most this.
    pub kkt_tol: f64,
    /// Clarabel's gap and feasibility tolerance for the QP subproblems: the KKT residual cannot
    /// fall below the QPs' accuracy, so this must be well below `kkt_tol`.
    pub qp_tol: f64,
    /// A solve stopped before convergence (budget, iteration cap) still returns its last iterate
    /// as a plan when its largest shooting defect is at most this (and it keeps every bound);
    /// with the load-transfer bound also the tolerance on its LTR excess over its start's.
    pub usable_defect: f64,
}

/// The whole controller configuration file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    /// The optimal control problem.
    pub ocp: OcpConfig,
    /// QP solver settings.
    pub solver: SolverConfig,
    /// The dual active-set backend's settings.
    pub active_set: ActiveSetConfig,
    /// NL-MPC (SQP) settings.
    pub sqp: SqpConfig,
    /// The scheduled KMPC's settings; optional in a file (the defaults when absent, so that
    /// files written before it still load).
    #[serde(default)]
    pub schedule: ScheduleConfig,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self::from_toml_str(DEFAULT_CONFIG_TOML, "<built-in>")
            .expect("the shipped configuration is valid")
    }
}

impl MpcConfig {
    /// Parses and validates a configuration; `origin` names the source in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: MpcConfig = config_file::parse(text, origin)?;
        config.validate(origin)?;
        Ok(config)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let (config, origin): (MpcConfig, String) = config_file::load(path)?;
        config.validate(&origin)?;
        Ok(config)
    }

    /// Number of prediction steps N = T_p / dt.
    pub fn steps(&self) -> usize {
        (self.ocp.horizon / self.ocp.dt).round() as usize
    }

    /// Whole prediction steps in one execution horizon, T_update / dt (0 when T_update is
    /// shorter than dt): how far a warm start shifts the previous solution.
    pub fn steps_per_update(&self) -> usize {
        (self.ocp.t_update / self.ocp.dt + 1e-6).floor() as usize
    }

    /// The same configuration without the load-transfer bound (see [`OcpConfig::without_ltr`]).
    pub fn without_ltr(&self) -> Self {
        Self {
            ocp: self.ocp.without_ltr(),
            ..*self
        }
    }

    /// Checks every value.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let o = &self.ocp;
        let w = &o.weights;
        let s = &self.solver;
        let bad = |key: &str, value: f64, reason: &str| {
            ConfigFileError::invalid(origin, key, value, reason)
        };
        let q = &self.sqp;
        let values: [(&'static str, f64); 24] = [
            ("ocp.horizon", o.horizon),
            ("ocp.dt", o.dt),
            ("ocp.t_update", o.t_update),
            ("ocp.psi_max", o.psi_max),
            ("ocp.u_min", o.u_min),
            ("ocp.tube_margin", o.tube_margin),
            ("ocp.window_padding", o.window_padding),
            ("ocp.weights.delta", w.delta),
            ("ocp.weights.ax", w.ax),
            ("ocp.weights.y", w.y),
            ("ocp.weights.psi", w.psi),
            ("ocp.weights.slack", w.slack),
            ("ocp.weights.slack_linear", w.slack_linear),
            ("ocp.weights.heading_slack", w.heading_slack),
            ("ocp.weights.heading_slack_linear", w.heading_slack_linear),
            ("ocp.ltr_max", o.ltr_max),
            ("ocp.weights.ltr_slack", w.ltr_slack),
            ("ocp.weights.ltr_slack_linear", w.ltr_slack_linear),
            ("solver.time_limit", s.time_limit),
            ("solver.tol_gap", s.tol_gap),
            ("solver.tol_feas", s.tol_feas),
            ("sqp.kkt_tol", q.kkt_tol),
            ("sqp.qp_tol", q.qp_tol),
            ("sqp.usable_defect", q.usable_defect),
        ];
        for (key, value) in values {
            if !value.is_finite() {
                return Err(bad(key, value, "must be a finite number"));
            }
            if value < 0.0 {
                return Err(bad(key, value, "must not be negative"));
            }
        }
        for (key, value) in [
            ("ocp.horizon", o.horizon),
            ("ocp.dt", o.dt),
            ("ocp.t_update", o.t_update),
        ] {
            if value <= 0.0 {
                return Err(bad(key, value, "must be positive"));
            }
        }
        for (key, value) in [
            ("ocp.weights.delta", w.delta),
            ("ocp.weights.ax", w.ax),
            ("ocp.weights.slack", w.slack),
            ("ocp.weights.heading_slack", w.heading_slack),
        ] {
            if value <= 0.0 {
                return Err(bad(
                    key,
                    value,
                    "must be positive (the QP must be strictly convex in it)",
                ));
            }
        }
        let n = o.horizon / o.dt;
        if (n - n.round()).abs() > 1e-6 || n.round() < 1.0 {
            return Err(bad(
                "ocp.horizon",
                o.horizon,
                "must be a whole multiple of ocp.dt",
            ));
        }
        if n.round() as usize > kmpc_vehicle::plan::MAX_PLAN_LEN {
            return Err(bad(
                "ocp.horizon",
                o.horizon,
                "has more steps than a plan can hold (64)",
            ));
        }
        // T_update below dt: the plan's first move holds for T_update, then a new solve.
        let k = o.t_update / o.dt;
        let below_dt = o.t_update < o.dt * (1.0 - 1e-9);
        if !below_dt && ((k - k.round()).abs() > 1e-6 || k.round() > n.round()) {
            return Err(bad(
                "ocp.t_update",
                o.t_update,
                "must be shorter than ocp.dt or a whole multiple of it within the horizon",
            ));
        }
        if o.psi_max <= 0.0 || o.psi_max >= std::f64::consts::FRAC_PI_2 {
            return Err(bad("ocp.psi_max", o.psi_max, "must be in (0, pi/2)"));
        }
        if o.ltr_max > 1.0 {
            return Err(bad(
                "ocp.ltr_max",
                o.ltr_max,
                "must be at most 1 (a wheel lifts at |LTR| = 1; 0 switches the bound off)",
            ));
        }
        if o.ltr_bound().is_some() && w.ltr_slack <= 0.0 {
            return Err(bad(
                "ocp.weights.ltr_slack",
                w.ltr_slack,
                "must be positive while ocp.ltr_max bounds the load transfer",
            ));
        }
        if o.move_block == 0 || o.move_block > n.round() as usize {
            return Err(bad(
                "ocp.move_block",
                o.move_block as f64,
                "must be at least 1 and at most the number of steps",
            ));
        }
        if o.free_moves > n.round() as usize {
            return Err(bad(
                "ocp.free_moves",
                o.free_moves as f64,
                "must be at most the number of steps",
            ));
        }
        if s.max_iter == 0 {
            return Err(bad("solver.max_iter", 0.0, "must be at least 1"));
        }
        if s.tol_gap <= 0.0 || s.tol_feas <= 0.0 {
            return Err(bad(
                "solver.tol_gap",
                s.tol_gap.min(s.tol_feas),
                "tolerances must be positive",
            ));
        }
        self.active_set.validate(origin)?;
        self.schedule.validate(origin)?;
        if q.rk4_substeps == 0 {
            return Err(bad("sqp.rk4_substeps", 0.0, "must be at least 1"));
        }
        if q.max_iterations == 0 {
            return Err(bad("sqp.max_iterations", 0.0, "must be at least 1"));
        }
        if q.kkt_tol <= 0.0 {
            return Err(bad("sqp.kkt_tol", q.kkt_tol, "must be positive"));
        }
        if q.qp_tol <= 0.0 || q.qp_tol > q.kkt_tol {
            return Err(bad(
                "sqp.qp_tol",
                q.qp_tol,
                "must be positive and at most sqp.kkt_tol",
            ));
        }
        Ok(())
    }
}
