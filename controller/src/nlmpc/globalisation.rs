//! The line searches of the SQP: on the exact l1 merit function ([`Merit`]) or by a filter
//! ([`Filter`]), chosen by `sqp.globalisation`.
//!
//! Merit: `phi(w) = f(w) + mu ||c(w)||_1` with `c` the shooting defects; `mu` is raised to 1.1
//! times the largest shooting multiplier of the QP when needed, which makes every QP direction
//! (convex QP, PSD Hessian) a descent direction of `phi`; Armijo backtracking picks the step.
//!
//! Filter: the filter line search of the SQP (Fletcher-Leyffer, in the form of Waechter and Biegler's
//! IPOPT, without a restoration phase): a trial point is accepted when it improves the
//! infeasibility `theta` (l1 norm of the shooting defects) or the cost `f` enough relative to
//! the current iterate and to every point in the filter; near feasibility, on a descent
//! direction, it must instead decrease the cost by the Armijo rule (the switching condition).
//!
//! Measured on this OCP (see the module doc of [`super::sqp`]): with the Gauss-Newton Hessian
//! the merit backtracks to tiny steps for many iterations (the direction moves the uncosted tail
//! states a lot and the defect this leaves is priced above the cost decrease), while the filter
//! takes full steps that diverge; with the exact Hessian the merit converges in a few iterations
//! and the filter may wander to large defects it then cannot leave (no restoration phase).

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
    pub fn accept(&self, current: &LineSearchPoint, step: f64, theta: f64, f: f64) -> Option<bool> {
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
        } else if let Some(worst) = self.entries.iter_mut().max_by(|a, b| a.0.total_cmp(&b.0)) {
            *worst = entry;
        }
    }
}

/// The l1 merit line search state of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Merit {
    mu: f64,
}

impl Default for Merit {
    fn default() -> Self {
        Self::new()
    }
}

impl Merit {
    /// Penalty zero: it is set from the first QP's multipliers.
    pub fn new() -> Self {
        Self { mu: 0.0 }
    }

    /// Resets the penalty for a new solve.
    pub fn reset(&mut self) {
        self.mu = 0.0;
    }

    /// The penalty parameter.
    pub fn penalty(&self) -> f64 {
        self.mu
    }

    /// Raises the penalty to 1.1 times `multiplier_max` (the largest absolute shooting
    /// multiplier of the QP) when it is below.
    pub fn update_penalty(&mut self, multiplier_max: f64) {
        self.mu = self.mu.max(1.1 * multiplier_max);
    }

    /// Armijo test of a trial point `(theta, f)` reached with step length `step` from `current`.
    pub fn accept(&self, current: &LineSearchPoint, step: f64, theta: f64, f: f64) -> bool {
        let phi0 = current.f + self.mu * current.theta;
        let slope = current.slope - self.mu * current.theta;
        f + self.mu * theta <= phi0 + ARMIJO * step * slope.min(0.0)
    }
}
