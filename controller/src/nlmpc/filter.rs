//! The filter line search of the SQP (Fletcher-Leyffer, in the form of Waechter and Biegler's
//! IPOPT, without a restoration phase): a trial point is accepted when it improves the
//! infeasibility `theta` (l1 norm of the shooting defects) or the cost `f` enough relative to
//! the current iterate and to every point in the filter; near feasibility, on a descent
//! direction, it must instead decrease the cost by the Armijo rule (the switching condition).
//!
//! Why not an l1 merit function: the Gauss-Newton direction of this OCP often moves the
//! uncosted states of the horizon's tail (yaw rate, lateral speed) a lot, and the defect it
//! leaves there is priced by the penalty at many times the cost decrease, so the merit backtracks
//! to tiny steps for many iterations (measured: 20-50 iterations per solve at steps of 1/32),
//! where the filter takes the full step and lets the next iterations remove the defect.

/// Margin on the infeasibility in the acceptance tests.
const GAMMA_THETA: f64 = 1e-5;
/// Margin on the cost in the acceptance tests.
const GAMMA_F: f64 = 1e-5;
/// Armijo sufficient-decrease constant of f-type steps.
const ARMIJO: f64 = 1e-4;
/// Switching condition `step (-slope)^S_F > DELTA theta^S_THETA`.
const DELTA: f64 = 1.0;
/// Exponent of the slope in the switching condition.
const S_F: f64 = 2.3;
/// Exponent of the infeasibility in the switching condition.
const S_THETA: f64 = 1.1;
/// Largest infeasibility ever accepted, relative to `max(1, theta_0)`.
const THETA_MAX: f64 = 1e4;
/// Infeasibility below which f-type steps are allowed, relative to `max(1, theta_0)`.
const THETA_MIN: f64 = 1e-4;

/// The filter: forbidden `(theta, f)` corners, and the limits of one solve.
#[derive(Debug, Clone)]
pub struct Filter {
    entries: Vec<(f64, f64)>,
    theta_max: f64,
    theta_min: f64,
}

/// The current iterate's infeasibility, cost and the cost slope `grad f' d` of the direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineSearchPoint {
    /// Infeasibility `theta` (l1 norm of the defects).
    pub theta: f64,
    /// Cost.
    pub f: f64,
    /// Directional derivative of the cost along the direction.
    pub slope: f64,
}

impl Filter {
    /// An empty filter holding up to `capacity` entries (one per iteration at most).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            entries: Vec::with_capacity(capacity),
            theta_max: f64::INFINITY,
            theta_min: 0.0,
        }
    }

    /// Empties the filter for a solve starting at infeasibility `theta0`.
    pub fn reset(&mut self, theta0: f64) {
        self.entries.clear();
        self.theta_max = THETA_MAX * theta0.max(1.0);
        self.theta_min = THETA_MIN * theta0.max(1.0);
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when the filter has no entry.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// True when the switching condition makes a step of length `step` from `current` an
    /// f-type step (Armijo on the cost, filter not augmented).
    fn f_type(&self, current: &LineSearchPoint, step: f64) -> bool {
        current.slope < 0.0
            && current.theta <= self.theta_min
            && step * (-current.slope).powf(S_F) > DELTA * current.theta.powf(S_THETA)
    }

    /// Decides a trial point `(theta, f)` reached with step length `step` from `current`.
    /// Returns `Some(augment)` when it is accepted, `augment` saying whether `current` must be
    /// added to the filter (see [`Self::augment`]); `None` when it is rejected.
    pub fn accept(
        &self,
        current: &LineSearchPoint,
        step: f64,
        theta: f64,
        f: f64,
    ) -> Option<bool> {
        if theta > self.theta_max || self.entries.iter().any(|&(t, g)| theta >= t && f >= g) {
            return None;
        }
        if self.f_type(current, step) {
            (f <= current.f + ARMIJO * step * current.slope).then_some(false)
        } else {
            let better = theta <= (1.0 - GAMMA_THETA) * current.theta
                || f <= current.f - GAMMA_F * current.theta;
            better.then_some(true)
        }
    }

    /// Adds the corner of `current` (with the margins) to the filter. Allocation-free: when the
    /// capacity is reached, the entry with the largest infeasibility is replaced.
    pub fn augment(&mut self, current: &LineSearchPoint) {
        let entry = (
            (1.0 - GAMMA_THETA) * current.theta,
            current.f - GAMMA_F * current.theta,
        );
        // Drop the entries the new one dominates.
        self.entries.retain(|&(t, g)| t < entry.0 || g < entry.1);
        if self.entries.len() < self.entries.capacity() {
            self.entries.push(entry);
        } else if let Some(worst) = self
            .entries
            .iter_mut()
            .max_by(|a, b| a.0.total_cmp(&b.0))
        {
            *worst = entry;
        }
    }
}
