//! The one cost diagonal of the OCP, eq. (23): every QP writes it from here.
//!
//! `1/2 w'Dw + q'w = dt sum_k (w_ax a_k^2 + w_delta delta_k^2 + w_y y_k^2 + w_psi psi_k^2)
//! + T_p (w_sy s^2 + w_spsi s_psi^2) + w_sy,1 s + w_spsi,1 s_psi` (the slacks are constant over
//! the horizon); with move blocking a move counts once per step it holds (`held`). With the
//! load-transfer bound (issue #21) its slack `s_L` adds `T_p w_sL s_L^2 + w_sL,1 s_L`.

use crate::config::OcpConfig;

/// The diagonal weights and linear slack weights of the cost (23).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostDiagonal {
    /// `2 dt [w_ax, w_delta]`: a control's diagonal per step held.
    pub control: [f64; 2],
    /// `2 dt [w_y, w_psi]`: an output's diagonal (indexed by [`super::OUT_Y`], [`super::OUT_PSI`]).
    pub output: [f64; 2],
    /// `2 T_p [w_sy, w_spsi, w_sL]`: the tube, heading and LTR slacks' diagonal (in the order
    /// of the slack variables; the LTR slack exists with the bound only).
    pub slack: [f64; 3],
    /// `[w_sy,1, w_spsi,1, w_sL,1]`: the slacks' linear (exact-penalty) weights.
    pub slack_linear: [f64; 3],
}

impl CostDiagonal {
    /// The cost of `ocp`.
    pub fn new(ocp: &OcpConfig) -> Self {
        let w = &ocp.weights;
        Self {
            control: [2.0 * ocp.dt * w.ax, 2.0 * ocp.dt * w.delta],
            output: [2.0 * ocp.dt * w.y, 2.0 * ocp.dt * w.psi],
            slack: [
                2.0 * ocp.horizon * w.slack,
                2.0 * ocp.horizon * w.heading_slack,
                2.0 * ocp.horizon * w.ltr_slack,
            ],
            slack_linear: [w.slack_linear, w.heading_slack_linear, w.ltr_slack_linear],
        }
    }

    /// Diagonal of control component `c` of a move held for `held` steps: `2 dt w_c held`.
    pub fn control_held(&self, c: usize, held: usize) -> f64 {
        self.control[c] * held as f64
    }
}
