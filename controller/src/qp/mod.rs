//! The QPs of the shared optimal control problem (Sec. IV), all built from one description:
//! [`rows`] (the row blocks, their order, counts, cones, terms and bounds), [`cost`] (the cost
//! diagonal (23)) and [`csc`] (the one sparse-matrix builder with update slots).
//!
//! - [`SemiCondensedQp`] ([`semi`]): the linear MPCs' QP on Clarabel, updated in place;
//! - [`condensed`]: the same QP with outputs and speeds eliminated, dense, for a dense solver:
//!   the dual active-set solver ([`active_set`]) or Clarabel as a reference ([`dense_clarabel`]);
//! - [`linear`]: the linear MPCs' QP on the configured backend (`solver.backend`);
//! - the NL-MPC subproblem ([`crate::nlmpc::subproblem`]) uses the same rows and cost.

pub mod active_set;
pub mod condensed;
pub mod cost;
pub mod csc;
pub mod dense_clarabel;
pub mod linear;
pub mod rows;
pub mod semi;
pub mod toeplitz;

pub use semi::SemiCondensedQp;

use crate::config::MpcConfig;
use clarabel::solver::SolverStatus;
use nalgebra::{Matrix2, SMatrix};

/// Output index of y in `o_k`.
pub const OUT_Y: usize = 0;
/// Output index of psi in `o_k`.
pub const OUT_PSI: usize = 1;
/// Axles whose load transfer ratio the roll-aware formulations predict: front (0) and rear (1).
pub const LTR_AXLES: usize = 2;
/// LTR outputs per prediction step: each axle's LTR at the start of the step (under its new
/// control: the quasi-static transfer reacts to steering at once) and at its end (the state has
/// moved on under the same control), output `2 sample + axle`.
pub const LTR_OUTPUTS: usize = 2 * LTR_AXLES;
/// The LTR outputs' Markov parameter (LTR outputs x controls).
pub type LtrMarkov = SMatrix<f64, LTR_OUTPUTS, 2>;

/// Whether a QP has the load-transfer bound's rows (issue #21). A QP is built for a prediction
/// model, and only one that predicts the LTRs gets them: the choice is explicit at every
/// constructor, so a QP built from the default configuration (`ocp.ltr_max` 0.8) for a planar
/// model stays the planar OCP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LtrRows {
    /// The planar OCP: no LTR variables, rows or slack, whatever `ocp.ltr_max` says.
    Without,
    /// The configuration's bound, when `ocp.ltr_max` > 0 (none at 0), on outputs relative to
    /// axle loads `1 + kappa_i a_x` with `load_sensitivity` = `[kappa_f, kappa_r]`:
    /// `|l_k,c| <= ltr_max (1 + kappa_axle a_x,k-1)` (a Koopman read-out's transfer,
    /// [`kmpc_koopman::LtrReadout`]); zero for a model that predicts the LTRs themselves.
    FromConfig {
        /// `[kappa_f, kappa_r]` [s^2/m].
        load_sensitivity: [f64; 2],
    },
}

impl LtrRows {
    /// The bound for a model that predicts the LTRs (on outputs relative to the axle loads of
    /// `load_sensitivity`), else [`LtrRows::Without`].
    pub fn for_model(predicts_ltr: bool, load_sensitivity: [f64; 2]) -> Self {
        if predicts_ltr {
            LtrRows::FromConfig { load_sensitivity }
        } else {
            LtrRows::Without
        }
    }

    /// The bound on the LTRs themselves (no axle-load term): what the linearised roll models
    /// predict.
    pub const RATIO: Self = LtrRows::FromConfig {
        load_sensitivity: [0.0; 2],
    };

    /// `config` with the bound kept or removed accordingly.
    pub fn apply(self, config: &MpcConfig) -> MpcConfig {
        match self {
            LtrRows::Without => config.without_ltr(),
            LtrRows::FromConfig { .. } => *config,
        }
    }

    /// `[kappa_f, kappa_r]` of the bound's axle loads (zero without the bound).
    pub fn load_sensitivity(self) -> [f64; 2] {
        match self {
            LtrRows::Without => [0.0; 2],
            LtrRows::FromConfig { load_sensitivity } => load_sensitivity,
        }
    }
}

/// Everything that changes between solves: filled by the prediction model and the OCP.
#[derive(Debug, Clone)]
pub struct QpData {
    /// Markov parameters `E_m` (2 x 2: outputs x controls), `m = 0..N-1`.
    pub markov: Vec<Matrix2<f64>>,
    /// Free response `h_k` (outputs with zero control), `k = 1..N` stored at `k - 1`.
    pub free: Vec<[f64; 2]>,
    /// The load transfer ratios' prediction over step `k = 1..N` (issue #21):
    /// `l_k = [LTR_f, LTR_r at (k - 1) dt; LTR_f, LTR_r at k dt]`, both under the step's control
    /// `u_{k-1}` ([`LTR_OUTPUTS`]), in the same Toeplitz form as the outputs:
    /// `l_k = h_L,k + sum_{j<k} L_{k-1-j} u_j`, so `L_0` holds the direct feedthrough of
    /// `u_{k-1}`. Written by the roll-aware models; zero (and unused) for the others. A Koopman
    /// roll model writes its transfers `tau = LTR (1 + kappa a_x)` instead
    /// ([`LtrRows::FromConfig`]'s `load_sensitivity`).
    pub ltr_markov: Vec<LtrMarkov>,
    /// Free LTR response `h_L,k`, `k = 1..N` stored at `k - 1`.
    pub ltr_free: Vec<[f64; LTR_OUTPUTS]>,
    /// Control bounds `[a_x,min, delta_min]` and `[a_x,max, delta_max]` for the whole horizon.
    pub u_lo: [f64; 2],
    /// Upper control bounds.
    pub u_hi: [f64; 2],
    /// Tube band `[y_lo, y_hi]` at each step `k = 1..N` (an inactive step has a wide band).
    pub tube: Vec<[f64; 2]>,
    /// Current speed U_c [m/s].
    pub speed: f64,
}

impl QpData {
    /// Zeroed data for `n` steps.
    pub fn new(n: usize) -> Self {
        Self {
            markov: vec![Matrix2::zeros(); n],
            free: vec![[0.0; 2]; n],
            ltr_markov: vec![LtrMarkov::zeros(); n],
            ltr_free: vec![[0.0; LTR_OUTPUTS]; n],
            u_lo: [0.0; 2],
            u_hi: [0.0; 2],
            tube: vec![[-TUBE_OFF, TUBE_OFF]; n],
            speed: 0.0,
        }
    }
}

/// Half-width of the band that marks a step outside every gate window [m]: a band side at or
/// beyond it has no tube row in the QP (see [`DROPPED_ROW_BOUND`]).
pub const TUBE_OFF: f64 = 1.0e3;

/// Bound of a dropped row (its variable's coefficient set to zero): a tube row outside every
/// gate window becomes `-s <= 1`, an implied speed bound `0 <= 1`.
pub const DROPPED_ROW_BOUND: f64 = 1.0;

/// Result of one QP solve (the linear MPCs' QP and the NL-MPC subproblem alike).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// Clarabel's status.
    pub status: SolverStatus,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Objective value (without the constant terms).
    pub objective: f64,
    /// Largest of Clarabel's primal and dual residuals at the solution.
    pub residual: f64,
}

impl QpOutcome {
    /// The outcome of `solver`'s last solve.
    pub fn of(solver: &clarabel::solver::DefaultSolver<f64>) -> Self {
        let sol = &solver.solution;
        Self {
            status: sol.status,
            iterations: sol.iterations,
            objective: sol.obj_val,
            residual: sol.r_prim.max(sol.r_dual),
        }
    }

    /// True when the solution can be used (solved, possibly to reduced accuracy).
    pub fn usable(&self) -> bool {
        matches!(
            self.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        )
    }
}
