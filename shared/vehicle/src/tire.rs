//! Lateral tire force models: the nonlinear Pacejka model of eq. (8) ("ntf") and the linear
//! model of ref. [11] ("ltf").
//!
//! Both are generic over [`Real`], so the same code gives values (`f64`) and exact forward-mode
//! derivatives (dual numbers) for the Jacobians of [`crate::vehicle`].

use crate::params::{LinearTireParams, PacejkaParams, Params};
use crate::Real;
use serde::{Deserialize, Serialize};

/// Which lateral tire force model the vehicle uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum TireKind {
    /// Nonlinear Pacejka tire forces with load dependence, eq. (8).
    #[default]
    Ntf,
    /// Linear tire forces Fy = C_alpha alpha (ref. [11]).
    Ltf,
}

impl TireKind {
    /// The name used on the command line and in files: `ntf` or `ltf`.
    pub fn name(self) -> &'static str {
        match self {
            TireKind::Ntf => "ntf",
            TireKind::Ltf => "ltf",
        }
    }
}

impl std::fmt::Display for TireKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TireKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "ntf" => Ok(TireKind::Ntf),
            "ltf" => Ok(TireKind::Ltf),
            other => Err(format!(
                "unknown tire model `{other}` (expected `ntf` or `ltf`)"
            )),
        }
    }
}

/// Which axle a force belongs to (the linear model has one stiffness per axle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axle {
    /// Front axle (steered).
    Front,
    /// Rear axle.
    Rear,
}

/// Pacejka lateral force of eq. (8) for slip angle `alpha` [rad] at axle load `fz` [N], with
/// the friction scale `lmuy` on D and S_V (B = K / (C D), so the cornering stiffness K stays).
///
/// With the PAC2002 HMMWV coefficients the cornering stiffness is negative, so a positive slip
/// angle gives a negative force.
pub fn pacejka_fy<T: Real>(p: &PacejkaParams, alpha: T, fz: T) -> T {
    let dfz = (fz - p.fz0) / p.fz0;
    let c = p.pcy1;
    let d = (dfz * p.pdy2 + p.pdy1) * fz * p.lmuy;
    let k = ((fz / (p.pky2 * p.fz0)).atan() * 2.0).sin() * (p.fz0 * p.pky1);
    let b = k / (d * c);
    let s_h = dfz * p.phy2 + p.phy1;
    let s_v = fz * (dfz * p.pvy2 + p.pvy1) * p.lmuy;
    let x = alpha + s_h;
    let sign_x = if x.re() >= 0.0 { 1.0 } else { -1.0 };
    let e = (dfz * p.pey2 + p.pey1) * (1.0 - p.pey3 * sign_x);
    let bx = b * x;
    d * ((bx - e * (bx - bx.atan())).atan() * c).sin() + s_v
}

/// Linear lateral force Fy = C_alpha alpha of ref. [11].
pub fn linear_fy<T: Real>(p: &LinearTireParams, axle: Axle, alpha: T) -> T {
    match axle {
        Axle::Front => alpha * p.caf,
        Axle::Rear => alpha * p.car,
    }
}

/// Lateral force of one axle under the chosen tire model.
pub fn lateral_force<T: Real>(params: &Params, kind: TireKind, axle: Axle, alpha: T, fz: T) -> T {
    match kind {
        TireKind::Ntf => pacejka_fy(&params.pacejka, alpha, fz),
        TireKind::Ltf => linear_fy(&params.linear_tire, axle, alpha),
    }
}
