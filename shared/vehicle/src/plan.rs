//! A control plan: the MPC's future controls at the prediction step, applied by zero-order hold.

use crate::vehicle::Control;

/// Largest number of controls a plan can hold (Tp / dt = 30 by default).
pub const MAX_PLAN_LEN: usize = 64;

/// Piecewise-constant future controls: `controls[k]` is applied on
/// `[t_start + k dt, t_start + (k + 1) dt)`; after the last one the last control is held.
/// Fixed capacity, `Copy`, no heap: it can live in a shared-memory sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Plant time the first control starts at [s].
    pub t_start: f64,
    /// Duration of each control [s].
    pub dt: f64,
    /// Number of valid entries in `controls`.
    pub len: usize,
    /// The controls `[a_x, delta_f]`.
    pub controls: [[f64; 2]; MAX_PLAN_LEN],
}

impl Plan {
    /// A plan holding `control` from `t_start` on.
    pub fn constant(t_start: f64, dt: f64, control: Control) -> Self {
        let mut controls = [[0.0; 2]; MAX_PLAN_LEN];
        controls[0] = [control[0], control[1]];
        Self {
            t_start,
            dt,
            len: 1,
            controls,
        }
    }

    /// The control in force at plant time `t` (the first one before `t_start`, the last one after
    /// the plan ends).
    pub fn control_at(&self, t: f64) -> Control {
        let k = ((t - self.t_start) / self.dt + 1e-9).floor();
        let k = if k < 0.0 {
            0
        } else {
            (k as usize).min(self.len.saturating_sub(1))
        };
        Control::new(self.controls[k][0], self.controls[k][1])
    }

    /// Clamps every control to `[lo, hi]` (per channel, `[a_x, delta_f]`). An interior-point
    /// solution meets its bounds (24)-(25) only to the solver's tolerance: in a one-hour soak one
    /// plan had delta_f 3.8e-12 rad beyond delta_max, and the plant rightly rejected it. A
    /// controller clamps to the bounds it solved with before it returns the plan.
    pub fn clamp_controls(&mut self, lo: [f64; 2], hi: [f64; 2]) {
        for control in &mut self.controls[..self.len] {
            for c in 0..2 {
                control[c] = control[c].clamp(lo[c], hi[c]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamping_moves_only_the_controls_outside_the_bounds() {
        let mut plan = Plan::constant(0.0, 0.1, Control::zeros());
        plan.len = 3;
        plan.controls[..3].copy_from_slice(&[[-9.0, 0.1], [1.0, -0.5000000000037804], [2.5, 0.6]]);
        plan.controls[3] = [99.0, 99.0];
        plan.clamp_controls([-8.0, -0.5], [2.0, 0.5]);
        assert_eq!(
            &plan.controls[..4],
            &[[-8.0, 0.1], [1.0, -0.5], [2.0, 0.5], [99.0, 99.0]],
            "entries past len are not controls and stay"
        );
    }
}
