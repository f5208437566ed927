//! The scheduled KMPC's configuration (`[schedule]`, eq. (29)): the scheduling variable, the
//! family of LHS models and the law per T_update.

use super::ConfigError;
use kmpc_vehicle::config_file::ConfigFileError;
use serde::{Deserialize, Serialize};

/// What the scheduled KMPC (`lhs-sched`) interpolates its Koopman model by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ScheduleVariable {
    /// |alpha_f| of the measured state with the steering in force, eq. (6).
    Current,
    /// The largest |alpha_f| along the previous plan's predicted trajectory (the current
    /// |alpha_f| at a maneuver's first solve).
    HorizonMax,
}

impl ScheduleVariable {
    /// The name used in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            ScheduleVariable::Current => "current",
            ScheduleVariable::HorizonMax => "horizon-max",
        }
    }
}

/// The scheduled KMPC (`lhs-sched`, docs/scheduled-kmpc.md): the Koopman model interpolated
/// by front slip, eq. (29), over the family of shipped LHS models with CR in
/// `[cr_lo, cr_hi]`. The scheduling variable `a` sets the CR
/// `c = cr_lo + w (cr_hi - cr_lo)`, `w = clamp((a - alpha_lo) / (alpha_hi - alpha_lo), 0, 1)`,
/// and the model is the family interpolated linearly in CR between its neighbouring members
/// (with only the two ends this is eq. (29) exactly). Its prediction maps are precomputed
/// exactly at `subdivisions` points per family interval and blended online.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// The scheduling variable (`lhs-sched-now` and `lhs-sched-max` fix it).
    pub variable: ScheduleVariable,
    /// Lowest CR of the family [%] (a shipped LHS CR: 40, 50, .., 100).
    pub cr_lo: f64,
    /// Highest CR of the family [%] (a shipped LHS CR, above `cr_lo`).
    pub cr_hi: f64,
    /// |alpha_f| at which the `cr_lo` model is used, alpha_f,L,min of eq. (29) [rad].
    pub alpha_lo: f64,
    /// |alpha_f| at which the `cr_hi` model is used, alpha_f,U,min of eq. (29) [rad].
    pub alpha_hi: f64,
    /// Exact prediction maps per family interval (1..=16): the maps are computed offline at
    /// the family's CRs and this many equal steps between neighbours.
    pub subdivisions: usize,
    /// Blend the two neighbouring exact maps linearly (true) or take the nearest (false).
    pub blend: bool,
    /// At a T_update with a law of its own ([`crate::predict::schedule::T_UPDATE_LAWS`]: 0.1
    /// and 0.2 s), use that law's family, anchors and variable instead of the keys above
    /// (the paper's "optimal CR for the given T_update"). Optional in a file (default true).
    #[serde(default = "by_t_update_default")]
    pub by_t_update: bool,
}

/// The default of `schedule.by_t_update`: true.
fn by_t_update_default() -> bool {
    true
}

impl Default for ScheduleConfig {
    /// The shipped values (`[schedule]` of `config/kmpc.toml`).
    fn default() -> Self {
        Self {
            variable: ScheduleVariable::HorizonMax,
            cr_lo: 40.0,
            cr_hi: 100.0,
            alpha_lo: 0.19,
            alpha_hi: 0.37,
            subdivisions: 8,
            blend: true,
            by_t_update: true,
        }
    }
}

impl ScheduleConfig {
    /// Checks every value; `origin` names the source in error messages.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, value: f64, reason: &str| {
            ConfigFileError::invalid(origin, key, value, reason)
        };
        let shipped = kmpc_koopman::LHS_CRS;
        for (key, value) in [
            ("schedule.cr_lo", self.cr_lo),
            ("schedule.cr_hi", self.cr_hi),
        ] {
            if !shipped.contains(&value) {
                return Err(bad(key, value, "must be a shipped LHS CR: 40, 50, .., 100"));
            }
        }
        if self.cr_hi <= self.cr_lo {
            return Err(bad(
                "schedule.cr_hi",
                self.cr_hi,
                "must be above schedule.cr_lo",
            ));
        }
        if !(self.alpha_lo.is_finite() && self.alpha_lo >= 0.0) {
            return Err(bad(
                "schedule.alpha_lo",
                self.alpha_lo,
                "must be a finite number >= 0",
            ));
        }
        if !(self.alpha_hi.is_finite() && self.alpha_hi > self.alpha_lo) {
            return Err(bad(
                "schedule.alpha_hi",
                self.alpha_hi,
                "must be finite and above schedule.alpha_lo",
            ));
        }
        if !(1..=16).contains(&self.subdivisions) {
            return Err(bad(
                "schedule.subdivisions",
                self.subdivisions as f64,
                "must be in 1..=16",
            ));
        }
        Ok(())
    }
}
