//! Solver settings with documented defaults, validated once when the solver is built.

use std::time::Duration;

use crate::error::SettingsError;

/// Settings of the dual active-set solver.
///
/// Every field has a documented default ([`Settings::default`]); [`Settings::validate`] is called
/// by [`crate::Solver::new`] and [`crate::Solver::set_settings`], never inside a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Primal feasibility tolerance: a constraint is violated when `x_i < lb_i - primal_tol`,
    /// `x_i > ub_i + primal_tol`, `a_i'x < bl_i - primal_tol` or `a_i'x > bu_i + primal_tol`
    /// (absolute, in the units of the constraint). Default `1e-9`.
    pub primal_tol: f64,
    /// Dual feasibility tolerance: a working-set multiplier of the wrong sign by less than this is
    /// accepted (and reported as computed). Default `1e-12`.
    pub dual_tol: f64,
    /// Relative pivot tolerance of the LDL' append: a constraint whose new pivot
    /// `D_new = |m_i|^2 - l'D l` is below `pivot_tol * |m_i|^2` is treated as linearly dependent on
    /// the working set (`m_i = R^{-T} a_i`). Default `1e-10`.
    pub pivot_tol: f64,
    /// Zero tolerance of the dependent-addition ratio test: a coefficient `z_k` of `m_i = M_W z`
    /// blocks only when `|z_k| > zero_tol * max|z|`. Default `1e-12`.
    pub zero_tol: f64,
    /// Proximal-point regularisation `eps`: when positive the solver factorises `H + eps I` and
    /// runs outer iterations `x+ = argmin 1/2 x'(H + eps I)x + (f - eps x_k)'x`; `0` turns it off.
    /// Default `0`.
    pub proximal_eps: f64,
    /// Proximal-point stopping tolerance on the stationarity residual `eps |x+ - x_k|_inf`.
    /// Default `1e-10`.
    pub proximal_tol: f64,
    /// Cap on the active-set iterations (additions plus removals) of one solve, proximal inner
    /// iterations included. Default `1000`.
    pub max_iter: u32,
    /// Cap on the proximal-point outer iterations. Default `200`.
    pub max_proximal_iter: u32,
    /// Wall-clock budget of one solve, measured on the monotonic clock (`std::time::Instant`);
    /// `None` means no budget. Default `None`.
    pub time_budget: Option<Duration>,
    /// The clock is read every `clock_check_interval` iterations. Default `4`.
    pub clock_check_interval: u32,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            primal_tol: 1e-9,
            dual_tol: 1e-12,
            pivot_tol: 1e-10,
            zero_tol: 1e-12,
            proximal_eps: 0.0,
            proximal_tol: 1e-10,
            max_iter: 1000,
            max_proximal_iter: 200,
            time_budget: None,
            clock_check_interval: 4,
        }
    }
}

/// `Ok` when `value` is finite and positive.
fn positive(field: &'static str, value: f64) -> Result<(), SettingsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SettingsError::NotPositive { field, value })
    }
}

impl Settings {
    /// Checks every field: tolerances finite and positive, `pivot_tol < 1`, `proximal_eps` finite
    /// and non-negative, caps at least 1.
    pub fn validate(&self) -> Result<(), SettingsError> {
        positive("primal_tol", self.primal_tol)?;
        positive("dual_tol", self.dual_tol)?;
        positive("pivot_tol", self.pivot_tol)?;
        positive("zero_tol", self.zero_tol)?;
        positive("proximal_tol", self.proximal_tol)?;
        if self.pivot_tol >= 1.0 {
            return Err(SettingsError::PivotTolTooLarge(self.pivot_tol));
        }
        if !(self.proximal_eps.is_finite() && self.proximal_eps >= 0.0) {
            return Err(SettingsError::NegativeProximalEps(self.proximal_eps));
        }
        for (field, cap) in [
            ("max_iter", self.max_iter),
            ("max_proximal_iter", self.max_proximal_iter),
            ("clock_check_interval", self.clock_check_interval),
        ] {
            if cap == 0 {
                return Err(SettingsError::ZeroCap { field });
            }
        }
        Ok(())
    }
}
