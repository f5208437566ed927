//! Parameters of the rollover-aware plant (issue #21, docs/rollover.md): how the left/right
//! wheel loads of each axle are found, as the `[roll]` section of a parameter file.
//!
//! Two models, named by `transfer`:
//! - `dynamic` ([`RollBody`]): a sprung mass rolling about an axis through the front and rear
//!   roll centres on springs and dampers, with two states (roll angle and rate); the nominal set
//!   is calibrated to Project Chrono's HMMWV;
//! - `quasi-static` ([`QuasiStaticTransfer`]): VehicleModels.jl's step-steer fit, the transfer
//!   proportional to the lateral tire force, no roll states; the worst case.

use crate::config_file::ConfigFileError;
use crate::params::VehicleParams;
use serde::{Deserialize, Serialize};

/// Gravity [m/s^2].
pub const GRAVITY: f64 = 9.81;

/// How the lateral load transfer is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "transfer", rename_all = "kebab-case")]
pub enum RollParams {
    /// A sprung mass on a roll axis, with roll angle and rate as states.
    Dynamic(RollBody),
    /// VehicleModels.jl's quasi-static transfer: per wheel dFz = KZY (Fyf + Fyr) / m.
    QuasiStatic(QuasiStaticTransfer),
}

/// The sprung body of the dynamic roll model (front, rear in every pair).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollBody {
    /// Sprung mass m_s [kg]; the rest of `vehicle.m` is unsprung, a quarter at each wheel.
    pub sprung_mass: f64,
    /// Height of the sprung centre of gravity above the ground h [m].
    pub cg_height: f64,
    /// Roll moment of inertia of the sprung mass about its centre of gravity I_xx [kg m^2].
    pub ixx: f64,
    /// Track width t [m] (both axles).
    pub track: f64,
    /// Depth of the front and rear roll centres below the sprung centre of gravity [m].
    pub roll_centre_depth: [f64; 2],
    /// Roll stiffness of the front and rear suspension K [N m/rad].
    pub roll_stiffness: [f64; 2],
    /// Roll damping of the front and rear suspension C [N m s/rad].
    pub roll_damping: [f64; 2],
    /// Height of the unsprung masses' centre of gravity (the wheel centre) [m].
    pub unsprung_cg_height: f64,
}

/// VehicleModels.jl's quasi-static lateral transfer (`src/parameters.jl`, `Three_DOF/FZ_*.jl`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuasiStaticTransfer {
    /// KZYF, KZYR: per-wheel load change per unit lateral acceleration of the tire forces,
    /// dFz = KZY (Fyf + Fyr) / m [N s^2/m].
    pub kzy: [f64; 2],
}

impl RollParams {
    /// The name of the model as in the file: `dynamic` or `quasi-static`.
    pub fn transfer_name(&self) -> &'static str {
        match self {
            RollParams::Dynamic(_) => "dynamic",
            RollParams::QuasiStatic(_) => "quasi-static",
        }
    }

    /// The transfer of a vehicle `scale` times as heavy (the plant-mismatch mass knob): the
    /// sprung mass and its roll inertia scale with it (same radius of gyration), and so do the
    /// quasi-static gains (the same transfer per unit lateral acceleration per kilogram).
    pub fn scaled_by_mass(self, scale: f64) -> Self {
        match self {
            RollParams::Dynamic(b) => RollParams::Dynamic(RollBody {
                sprung_mass: b.sprung_mass * scale,
                ixx: b.ixx * scale,
                ..b
            }),
            RollParams::QuasiStatic(q) => RollParams::QuasiStatic(QuasiStaticTransfer {
                kzy: q.kzy.map(|k| k * scale),
            }),
        }
    }

    /// Checks every value for finiteness and physical sense against the planar set `vehicle`
    /// (the sprung mass must be lighter than the vehicle, the roll centres above the ground, the
    /// suspension stiff enough to hold the body up).
    pub fn validate(&self, vehicle: &VehicleParams, origin: &str) -> Result<(), ConfigFileError> {
        match self {
            RollParams::Dynamic(body) => body.validate(vehicle, origin),
            RollParams::QuasiStatic(q) => {
                for (i, k) in q.kzy.iter().enumerate() {
                    if !k.is_finite() || *k < 0.0 {
                        return Err(ConfigFileError::invalid(
                            origin,
                            &format!("roll.kzy[{i}]"),
                            *k,
                            "must be a finite number, not negative",
                        ));
                    }
                }
                Ok(())
            }
        }
    }
}

impl RollBody {
    fn validate(&self, vehicle: &VehicleParams, origin: &str) -> Result<(), ConfigFileError> {
        let bad = |key: &str, value: f64, reason: &str| {
            ConfigFileError::invalid(origin, &format!("roll.{key}"), value, reason)
        };
        let values = [
            ("sprung_mass", self.sprung_mass),
            ("cg_height", self.cg_height),
            ("ixx", self.ixx),
            ("track", self.track),
            ("roll_centre_depth[0]", self.roll_centre_depth[0]),
            ("roll_centre_depth[1]", self.roll_centre_depth[1]),
            ("roll_stiffness[0]", self.roll_stiffness[0]),
            ("roll_stiffness[1]", self.roll_stiffness[1]),
            ("roll_damping[0]", self.roll_damping[0]),
            ("roll_damping[1]", self.roll_damping[1]),
            ("unsprung_cg_height", self.unsprung_cg_height),
        ];
        for (key, x) in values {
            if !x.is_finite() {
                return Err(bad(key, x, "must be a finite number"));
            }
            let damping = key.starts_with("roll_damping");
            if damping && x < 0.0 {
                return Err(bad(key, x, "must not be negative"));
            }
            if !damping && x <= 0.0 {
                return Err(bad(key, x, "must be positive"));
            }
        }
        if self.sprung_mass >= vehicle.m {
            return Err(bad(
                "sprung_mass",
                self.sprung_mass,
                &format!("must be below the vehicle mass vehicle.m = {}", vehicle.m),
            ));
        }
        for (i, d) in self.roll_centre_depth.iter().enumerate() {
            if *d >= self.cg_height {
                return Err(bad(
                    &format!("roll_centre_depth[{i}]"),
                    *d,
                    &format!(
                        "puts the roll centre below the ground (cg_height = {})",
                        self.cg_height
                    ),
                ));
            }
        }
        let geometry = SprungGeometry::new(self, vehicle);
        for (i, share) in geometry.sprung_share.iter().enumerate() {
            if *share <= 0.0 {
                return Err(bad(
                    "sprung_mass",
                    self.sprung_mass,
                    &format!(
                        "leaves axle {} with a sprung share of {share:.1} kg (its unsprung half \
                         outweighs its static share)",
                        i + 1
                    ),
                ));
            }
        }
        let gravity_moment = self.sprung_mass * GRAVITY * geometry.roll_arm;
        let stiffness = self.roll_stiffness[0] + self.roll_stiffness[1];
        if stiffness <= gravity_moment {
            return Err(bad(
                "roll_stiffness",
                stiffness,
                &format!(
                    "the total must exceed m_s g e = {gravity_moment:.1} N m/rad, or the body \
                     falls over under its own weight"
                ),
            ));
        }
        Ok(())
    }
}

/// Quantities of the sprung body derived once from [`RollBody`] and the planar set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SprungGeometry {
    /// Roll arm e: height of the sprung centre of gravity above the roll axis at its station,
    /// (m_s,f d_f + m_s,r d_r) / m_s [m].
    pub roll_arm: f64,
    /// Sprung mass carried by the front and rear axle: the vehicle's static share m lb / L,
    /// m la / L less the axle's unsprung half m_u / 2, so that the whole vehicle's centre of
    /// gravity stays at la, lb (the sprung one then sits slightly behind it) [kg].
    pub sprung_share: [f64; 2],
    /// Roll-centre heights above the ground, h - d [m].
    pub roll_centre_height: [f64; 2],
    /// Unsprung mass, m - m_s [kg].
    pub unsprung_mass: f64,
    /// Roll inertia about the roll axis, I_xx + m_s e^2 [kg m^2].
    pub roll_inertia: f64,
}

impl SprungGeometry {
    /// The derived quantities of `body` on the planar set `vehicle`.
    pub fn new(body: &RollBody, vehicle: &VehicleParams) -> Self {
        let wheelbase = vehicle.la + vehicle.lb;
        let [d_f, d_r] = body.roll_centre_depth;
        let ms = body.sprung_mass;
        let unsprung_mass = vehicle.m - ms;
        let share = [
            vehicle.m * vehicle.lb / wheelbase - 0.5 * unsprung_mass,
            vehicle.m * vehicle.la / wheelbase - 0.5 * unsprung_mass,
        ];
        let roll_arm = (share[0] * d_f + share[1] * d_r) / ms;
        Self {
            roll_arm,
            sprung_share: share,
            roll_centre_height: [body.cg_height - d_f, body.cg_height - d_r],
            unsprung_mass,
            roll_inertia: body.ixx + ms * roll_arm * roll_arm,
        }
    }
}
