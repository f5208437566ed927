//! Vehicle, tire and actuator parameters (docs/vehicle-model.md), loaded from TOML and validated.
//!
//! The HMMWV set ships as `params/hmmwv.toml` and is compiled in ([`Params::hmmwv`]), so no file is
//! needed. Loading refuses unknown keys, missing keys, non-finite numbers and physically impossible
//! values with a [`ParamError`] that names the key.

use crate::config_file::{self, ConfigFileError};
use crate::roll::params::RollParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The shipped HMMWV parameter file, compiled in (its `[roll]` section is the nominal roll
/// model, calibrated to Project Chrono's HMMWV).
pub const HMMWV_TOML: &str = include_str!("../params/hmmwv.toml");

/// The shipped worst-case roll set: the HMMWV with VehicleModels.jl's quasi-static lateral
/// transfer (`params/hmmwv-roll-worst.toml`), compiled in.
pub const HMMWV_ROLL_WORST_TOML: &str = include_str!("../params/hmmwv-roll-worst.toml");

/// Why a parameter set was refused (the shared configuration-file error).
pub type ParamError = ConfigFileError;

/// Rigid-body and load-transfer parameters of the single-track model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    /// Vehicle mass M [kg].
    pub m: f64,
    /// Yaw moment of inertia I_ZZ [kg m^2].
    pub izz: f64,
    /// Centre of gravity to front axle L_f [m].
    pub la: f64,
    /// Centre of gravity to rear axle L_r [m].
    pub lb: f64,
    /// Static front axle load [N].
    pub fzf0: f64,
    /// Static rear axle load [N].
    pub fzr0: f64,
    /// Longitudinal load-transfer gain [N s^2/m].
    pub kzx: f64,
}

impl VehicleParams {
    /// Each axle's load sensitivity to the commanded acceleration, `[kappa_f, kappa_r]` [s^2/m]:
    /// `Fz_i / Fz_i0 = 1 + kappa_i a_x` is the axle load relative to its static load at
    /// acceleration `a_x` with the longitudinal transfer `Fz_f = fz0_f - kzx a_x`,
    /// `Fz_r = fz0_r + kzx a_x` (the plant's transfer without its `- V r` part). Braking
    /// (`a_x < 0`) unloads the rear axle: `kappa_r > 0 > kappa_f`.
    pub fn axle_load_sensitivity(&self) -> [f64; 2] {
        [-self.kzx / self.fzf0, self.kzx / self.fzr0]
    }
}

/// PAC2002 lateral-force coefficients of eq. (8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct PacejkaParams {
    /// Nominal load FZ0 [N].
    pub fz0: f64,
    pub pcy1: f64,
    pub pdy1: f64,
    pub pdy2: f64,
    pub pey1: f64,
    pub pey2: f64,
    pub pey3: f64,
    pub pky1: f64,
    pub pky2: f64,
    pub phy1: f64,
    pub phy2: f64,
    pub pvy1: f64,
    pub pvy2: f64,
    /// Friction scale lambda_muy of PAC2002 on the peak factor D and the vertical shift S_V (1:
    /// the dry road of the fit, 0.5: a wet one). The cornering stiffness does not change with it.
    /// Optional in the TOML file (default 1).
    #[serde(default = "unit_scale")]
    pub lmuy: f64,
}

/// The default of a scale factor: 1.
fn unit_scale() -> f64 {
    1.0
}

/// Cornering stiffnesses of the linear tire force model (ref. [11]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearTireParams {
    /// Front cornering stiffness C_af [N/rad] (negative: positive slip gives negative force).
    pub caf: f64,
    /// Rear cornering stiffness C_ar [N/rad].
    pub car: f64,
}

/// Fitted actuator capabilities, eqs. (24)-(25).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorParams {
    /// Steering limit: |delta_f| <= delta_max [rad].
    pub delta_max: f64,
    /// Cubic a_x,max(U) = c1 U^3 + c2 U^2 + c3 U + c4 [m/s^2].
    pub ax_max_coeffs: [f64; 4],
    /// Cubic a_x,min(U) = c5 U^3 + c6 U^2 + c7 U + c8 [m/s^2].
    pub ax_min_coeffs: [f64; 4],
    /// Speed range [U_lo, U_hi] over which a_x,min < a_x,max must hold [m/s].
    pub speed_range: [f64; 2],
}

impl ActuatorParams {
    /// Upper longitudinal acceleration limit at speed `u`, eq. (25).
    pub fn ax_max(&self, u: f64) -> f64 {
        cubic(&self.ax_max_coeffs, u)
    }

    /// Lower longitudinal acceleration limit (strongest braking) at speed `u`, eq. (25).
    pub fn ax_min(&self, u: f64) -> f64 {
        cubic(&self.ax_min_coeffs, u)
    }

    /// `Ok(())` when the control `[a_x, delta_f]` is inside the limits at speed `u`, otherwise a
    /// sentence that says which limit is exceeded.
    pub fn check(&self, u: f64, a_x: f64, delta_f: f64) -> Result<(), String> {
        if !(a_x.is_finite() && delta_f.is_finite()) {
            return Err(format!(
                "control is not finite (a_x = {a_x}, delta_f = {delta_f})"
            ));
        }
        if delta_f.abs() > self.delta_max {
            return Err(format!(
                "delta_f = {delta_f} rad is outside the steering limit +-{} rad",
                self.delta_max
            ));
        }
        let (lo, hi) = (self.ax_min(u), self.ax_max(u));
        if a_x > hi || a_x < lo {
            return Err(format!(
                "a_x = {a_x} m/s^2 is outside the limits [{lo:.4}, {hi:.4}] m/s^2 at U = {u:.3} m/s"
            ));
        }
        Ok(())
    }
}

fn cubic(c: &[f64; 4], u: f64) -> f64 {
    ((c[0] * u + c[1]) * u + c[2]) * u + c[3]
}

/// The complete parameter set: vehicle, both tire models and the actuator limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    /// Rigid body and load transfer.
    pub vehicle: VehicleParams,
    /// Nonlinear tire force model (NTF).
    pub pacejka: PacejkaParams,
    /// Linear tire force model (LTF).
    pub linear_tire: LinearTireParams,
    /// Actuator limits.
    pub actuator: ActuatorParams,
    /// Left/right load transfer of the rollover-aware plant (`--plant roll`, issue #21); the
    /// 3-DOF plant and the controllers' planar models ignore it. Optional in the file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll: Option<RollParams>,
}

impl Params {
    /// The HMMWV set (docs/vehicle-model.md), from the compiled-in copy of `params/hmmwv.toml`.
    pub fn hmmwv() -> Self {
        Self::from_toml_str(HMMWV_TOML, "<built-in>")
            .expect("the shipped HMMWV parameters are valid")
    }

    /// The worst-case roll set (VehicleModels.jl's quasi-static transfer), compiled in.
    pub fn hmmwv_roll_worst() -> Self {
        Self::from_toml_str(HMMWV_ROLL_WORST_TOML, "<built-in worst case>")
            .expect("the shipped worst-case parameters are valid")
    }

    /// Parses and validates a parameter set; `origin` names the source in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ParamError> {
        let params: Params = config_file::parse(text, origin)?;
        params.validate(origin)?;
        Ok(params)
    }

    /// Reads, parses and validates a parameter file.
    pub fn load(path: &Path) -> Result<Self, ParamError> {
        let (params, origin): (Params, String) = config_file::load(path)?;
        params.validate(&origin)?;
        Ok(params)
    }

    /// The parameter file at `path`, or the built-in HMMWV set when there is none (what every
    /// `--params` option means).
    pub fn load_or_builtin(path: Option<&Path>) -> Result<Self, ParamError> {
        match path {
            Some(path) => Self::load(path),
            None => Ok(Self::hmmwv()),
        }
    }

    /// Where [`Params::load_or_builtin`] takes the set from, for messages: `--params FILE` or
    /// the built-in parameters.
    pub fn origin(path: Option<&Path>) -> String {
        path.map_or("the built-in parameters".to_string(), |p| {
            format!("--params {}", p.display())
        })
    }

    /// Checks every value for finiteness and physical sense.
    pub fn validate(&self, origin: &str) -> Result<(), ParamError> {
        let bad = |key: &str, value: f64, reason: &str| {
            ConfigFileError::invalid(origin, key, value, reason)
        };
        let v = &self.vehicle;
        let p = &self.pacejka;
        let a = &self.actuator;
        let mut all: Vec<(String, f64)> = vec![
            ("vehicle.m".into(), v.m),
            ("vehicle.izz".into(), v.izz),
            ("vehicle.la".into(), v.la),
            ("vehicle.lb".into(), v.lb),
            ("vehicle.fzf0".into(), v.fzf0),
            ("vehicle.fzr0".into(), v.fzr0),
            ("vehicle.kzx".into(), v.kzx),
            ("linear_tire.caf".into(), self.linear_tire.caf),
            ("linear_tire.car".into(), self.linear_tire.car),
            ("actuator.delta_max".into(), a.delta_max),
        ];
        let pac = [
            ("fz0", p.fz0),
            ("pcy1", p.pcy1),
            ("pdy1", p.pdy1),
            ("pdy2", p.pdy2),
            ("pey1", p.pey1),
            ("pey2", p.pey2),
            ("pey3", p.pey3),
            ("pky1", p.pky1),
            ("pky2", p.pky2),
            ("phy1", p.phy1),
            ("phy2", p.phy2),
            ("pvy1", p.pvy1),
            ("pvy2", p.pvy2),
            ("lmuy", p.lmuy),
        ];
        all.extend(pac.iter().map(|(k, x)| (format!("pacejka.{k}"), *x)));
        for (i, c) in a.ax_max_coeffs.iter().enumerate() {
            all.push((format!("actuator.ax_max_coeffs[{i}]"), *c));
        }
        for (i, c) in a.ax_min_coeffs.iter().enumerate() {
            all.push((format!("actuator.ax_min_coeffs[{i}]"), *c));
        }
        for (i, c) in a.speed_range.iter().enumerate() {
            all.push((format!("actuator.speed_range[{i}]"), *c));
        }
        if let Some((key, value)) = all.iter().find(|(_, x)| !x.is_finite()) {
            return Err(bad(key, *value, "must be a finite number"));
        }
        let positive = [
            ("vehicle.m", v.m),
            ("vehicle.izz", v.izz),
            ("vehicle.la", v.la),
            ("vehicle.lb", v.lb),
            ("vehicle.fzf0", v.fzf0),
            ("vehicle.fzr0", v.fzr0),
            ("pacejka.fz0", p.fz0),
            ("pacejka.pcy1", p.pcy1),
            ("pacejka.pdy1", p.pdy1),
            ("pacejka.lmuy", p.lmuy),
            ("actuator.delta_max", a.delta_max),
        ];
        for (key, x) in positive {
            if x <= 0.0 {
                return Err(bad(key, x, "must be positive"));
            }
        }
        if v.kzx < 0.0 {
            return Err(bad("vehicle.kzx", v.kzx, "must not be negative"));
        }
        if p.pky1 >= 0.0 {
            return Err(bad(
                "pacejka.pky1",
                p.pky1,
                "must be negative (slip angle alpha = atan(..) - delta_f needs a negative cornering stiffness)",
            ));
        }
        if p.pky2 <= 0.0 {
            return Err(bad("pacejka.pky2", p.pky2, "must be positive"));
        }
        for (key, c) in [
            ("linear_tire.caf", self.linear_tire.caf),
            ("linear_tire.car", self.linear_tire.car),
        ] {
            if c >= 0.0 {
                return Err(bad(
                    key,
                    c,
                    "must be negative (same sign convention as the Pacejka model)",
                ));
            }
        }
        if a.delta_max >= std::f64::consts::FRAC_PI_2 {
            return Err(bad(
                "actuator.delta_max",
                a.delta_max,
                "must be below pi/2 rad",
            ));
        }
        let [u_lo, u_hi] = a.speed_range;
        if u_lo <= 0.0 || u_hi <= u_lo {
            return Err(bad(
                "actuator.speed_range[0]",
                u_lo,
                "needs 0 < U_lo < U_hi",
            ));
        }
        for k in 0..=100 {
            let u = u_lo + (u_hi - u_lo) * k as f64 / 100.0;
            if a.ax_min(u) >= a.ax_max(u) {
                return Err(bad(
                    "actuator.ax_min_coeffs",
                    a.ax_min(u),
                    &format!("a_x,min >= a_x,max ({}) at U = {u} m/s", a.ax_max(u)),
                ));
            }
        }
        match &self.roll {
            Some(roll) => roll.validate(v, origin),
            None => Ok(()),
        }
    }
}
