//! The rollover-aware plant (issue #21, docs/rollover.md): the 3-DOF vehicle of
//! [`crate::vehicle`] with left/right wheel loads per axle, a Pacejka force per wheel at its own
//! load, and (for the dynamic model) the body's roll angle and rate as two more states.
//!
//! State `[x, y, r, V, psi, U, phi, p]` (the planar state, then the roll angle phi, positive
//! when the body leans to the right, the outside of a left turn, and the roll rate p).
//! Per axle i (front, rear) with load Fz_i from the longitudinal transfer and the difference
//! D_i = Fz_iR - Fz_iL:
//! - dynamic: (t/2) D_i = K_i phi + C_i p + h_rc,i (Fy_i - m_u a_y / 2) + h_u (m_u / 2) a_y
//!   (the axle's lateral force, less its unsprung mass's inertia, passes through its roll centre
//!   at height h_rc,i; the unsprung masses, a quarter of m_u per wheel, sit at h_u), with a_y and
//!   phi'' from the coupled lateral and roll equations
//!   `m a_y - m_s e (phi'' cos phi - p^2 sin phi) = Fyf + Fyr` and
//!   `(I_xx + m_s e^2) phi'' = m_s e (a_y cos phi + g sin phi) - K phi - C p`;
//! - quasi-static: D_i = 2 KZY_i (Fyf + Fyr) / m (VehicleModels.jl), no roll states.
//!
//! The tires: the axle's PAC2002 fit of eq. (8) describes two tires at the axle load, so each
//! wheel is half an axle at twice its own load, Fy_i = (F(alpha_i, Fz_i - D_i) + F(alpha_i,
//! Fz_i + D_i)) / 2: with no transfer the axle force is the 3-DOF plant's, and transfer costs
//! grip (F is concave in the load). Since D depends on the tire forces and they on D, the loads
//! are iterated from the 3-DOF forces: [`LOAD_SWEEPS`] fixed-point sweeps for the dynamic model
//! (each changes the forces by a second-order amount), secant steps on the lateral force total for
//! the quasi-static one (whose transfer is first order in the force).
//! The load transfer ratio LTR_i = D_i / Fz_i is +-1 when a wheel lifts; past that D_i is capped at
//! Fz_i (the outer wheel carries the whole axle; the model does not follow the body tipping over
//! its outer wheels, and a run has failed on wheel lift by then).

pub mod params;

use crate::tire::{lateral_force, Axle};
use crate::vehicle::{seed_duals, split_jacobian, Vehicle, AX, NU, NX, PSI, R, U, V};
use crate::Real;
use nalgebra::{SMatrix, SVector};
use params::{RollBody, RollParams, SprungGeometry, GRAVITY};

/// Number of states of the roll plant.
pub const NXR: usize = NX + 2;
/// Index of the roll angle phi [rad] in the roll plant's state.
pub const PHI: usize = NX;
/// Index of the roll rate p [rad/s].
pub const P: usize = NX + 1;

/// Fixed-point sweeps (dynamic model), or most secant steps after a first sweep (quasi-static
/// model), per evaluation (the loads' residual is below 1e-6 N after them; tested).
pub const LOAD_SWEEPS: usize = 6;

/// The smallest load a tire is evaluated at [N] (a lifted wheel carries nothing; the Pacejka
/// fit is not defined at zero load).
pub const MIN_TIRE_LOAD: f64 = 10.0;

/// State of the roll plant `[x, y, r, V, psi, U, phi, p]`.
pub type RollState = SVector<f64, NXR>;

/// The roll plant's right-hand side and its Jacobians at one state and control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollJacobians {
    /// `f(xi, zeta)`.
    pub f: RollState,
    /// `df/dxi` (8 x 8).
    pub a: SMatrix<f64, NXR, NXR>,
    /// `df/dzeta` (8 x 2).
    pub b: SMatrix<f64, NXR, NU>,
}

/// Loads and forces of the roll plant at one state and control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelLoads {
    /// Axle loads Fz_f, Fz_r with the longitudinal transfer [N].
    pub axle: [f64; 2],
    /// Right minus left wheel load D_f, D_r [N] (positive: the right wheels carry more).
    pub difference: [f64; 2],
    /// Lateral forces of the front and rear axle (sum of both wheels) [N].
    pub fy: [f64; 2],
    /// Lateral acceleration of the roll axis a_y = V' + U r [m/s^2].
    pub a_y: f64,
}

impl WheelLoads {
    /// Load transfer ratio per axle, LTR = (Fz_R - Fz_L) / (Fz_R + Fz_L) = D / Fz.
    pub fn ltr(&self) -> [f64; 2] {
        [
            self.difference[0] / self.axle[0],
            self.difference[1] / self.axle[1],
        ]
    }

    /// The load of each wheel `[front left, front right, rear left, rear right]` [N].
    pub fn wheels(&self) -> [f64; 4] {
        let half = |i: usize, sign: f64| 0.5 * (self.axle[i] + sign * self.difference[i]);
        [half(0, -1.0), half(0, 1.0), half(1, -1.0), half(1, 1.0)]
    }
}

/// Generic loads and forces, as [`WheelLoads`] in any [`Real`], with the roll acceleration.
struct Balance<T> {
    axle: [T; 2],
    difference: [T; 2],
    fy: [T; 2],
    a_y: T,
    phi_ddot: T,
}

/// The 3-DOF vehicle with per-wheel loads: its planar parameters and tire model, and how the
/// loads transfer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollVehicle {
    /// The planar vehicle (parameters, tire model).
    pub planar: Vehicle,
    /// The lateral transfer model.
    pub roll: RollParams,
    geometry: Option<SprungGeometry>,
}

impl RollVehicle {
    /// The roll plant of `planar` with the transfer model `roll`.
    pub fn new(planar: Vehicle, roll: RollParams) -> Self {
        let geometry = match &roll {
            RollParams::Dynamic(body) => Some(SprungGeometry::new(body, &planar.params.vehicle)),
            RollParams::QuasiStatic(_) => None,
        };
        Self {
            planar,
            roll,
            geometry,
        }
    }

    /// True when the model has roll states (the dynamic model); the quasi-static model keeps
    /// phi = p = 0.
    pub fn has_roll_states(&self) -> bool {
        self.geometry.is_some()
    }

    /// The body's roll accelerations under a lateral tire force total `fy_total`: `(a_y, phi'')`
    /// from the coupled lateral and roll equations (module doc); `a_y = fy_total / m` and no roll
    /// for the quasi-static model. Generic.
    pub fn body_accelerations<T: Real>(&self, phi: T, p: T, fy_total: T) -> (T, T) {
        let m = self.planar.params.vehicle.m;
        let (RollParams::Dynamic(body), Some(g)) = (&self.roll, &self.geometry) else {
            return (fy_total / m, T::zero());
        };
        let mse = body.sprung_mass * g.roll_arm;
        let (s, c) = phi.sin_cos();
        let coupling = c * mse;
        let b_lat = fy_total - s * p * p * mse;
        let b_roll = s * (mse * GRAVITY)
            - phi * (body.roll_stiffness[0] + body.roll_stiffness[1])
            - p * (body.roll_damping[0] + body.roll_damping[1]);
        let det = -(coupling * coupling) + m * g.roll_inertia;
        let a_y = (b_lat * g.roll_inertia + coupling * b_roll) / det;
        let phi_ddot = (coupling * b_lat + b_roll * m) / det;
        (a_y, phi_ddot)
    }

    /// Right minus left load per axle for the axle lateral forces `fy` (module doc).
    fn differences<T: Real>(&self, phi: T, p: T, fy: [T; 2]) -> [T; 2] {
        let fy_total = fy[0] + fy[1];
        match (&self.roll, &self.geometry) {
            (RollParams::QuasiStatic(q), _) => {
                let tire_acceleration = fy_total / self.planar.params.vehicle.m;
                q.kzy.map(|k| tire_acceleration * (2.0 * k))
            }
            (RollParams::Dynamic(body), Some(g)) => {
                let (a_y, _) = self.body_accelerations(phi, p, fy_total);
                dynamic_differences(body, g, phi, p, fy, a_y)
            }
            (RollParams::Dynamic(_), None) => unreachable!("built with its geometry"),
        }
    }

    /// Slip angles (6)-(7) and axle loads with the longitudinal transfer: the 3-DOF plant's.
    fn slips_and_axle_loads<T: Real>(&self, xi: &[T; NXR], zeta: &[T; NU]) -> ([T; 2], [T; 2]) {
        self.planar
            .slips_and_axle_loads((xi[R], xi[V], xi[U]), zeta)
    }

    /// One sweep: the load differences for the axle forces `fy` (capped at the axle loads: past
    /// lift the outer wheel carries the whole axle), and the forces the tires then give.
    fn sweep<T: Real>(
        &self,
        xi: &[T; NXR],
        fy: [T; 2],
        alpha: &[T; 2],
        axle: &[T; 2],
    ) -> ([T; 2], [T; 2]) {
        let d = self.differences(xi[PHI], xi[P], fy);
        let d = [capped(d[0], axle[0]), capped(d[1], axle[1])];
        (self.axle_forces(alpha, axle, &d), d)
    }

    /// Loads, forces and accelerations at state `xi`, control `zeta` (module doc), generic.
    fn balance<T: Real>(&self, xi: &[T; NXR], zeta: &[T; NU]) -> Balance<T> {
        let (alpha, axle) = self.slips_and_axle_loads(xi, zeta);
        let sweep = |fy: [T; 2]| self.sweep(xi, fy, &alpha, &axle);
        let first = self.axle_forces(&alpha, &axle, &[T::zero(); 2]);
        let (fy, difference) = match self.roll {
            RollParams::QuasiStatic(_) => secant_on_total(first, sweep),
            RollParams::Dynamic(_) => {
                let mut step = sweep(first);
                for _ in 1..LOAD_SWEEPS {
                    step = sweep(step.0);
                }
                step
            }
        };
        // The body's accelerations from the same forces the yaw equation uses.
        let (a_y, phi_ddot) = self.body_accelerations(xi[PHI], xi[P], fy[0] + fy[1]);
        Balance {
            axle,
            difference,
            fy,
            a_y,
            phi_ddot,
        }
    }

    /// Lateral force of each axle with the load difference `difference`: each wheel half an axle
    /// at twice its own load (module doc).
    fn axle_forces<T: Real>(&self, alpha: &[T; 2], axle: &[T; 2], difference: &[T; 2]) -> [T; 2] {
        let p = &self.planar.params;
        let kind = self.planar.tire;
        let wheel = |a: Axle, alpha: T, load: T| {
            let load = if load.re() < MIN_TIRE_LOAD {
                T::from(MIN_TIRE_LOAD)
            } else {
                load
            };
            lateral_force(p, kind, a, alpha, load)
        };
        let per_axle = |i: usize, a: Axle| {
            (wheel(a, alpha[i], axle[i] - difference[i])
                + wheel(a, alpha[i], axle[i] + difference[i]))
                * 0.5
        };
        [per_axle(0, Axle::Front), per_axle(1, Axle::Rear)]
    }

    /// Right-hand side of the roll plant (module doc), generic.
    pub fn derivative_generic<T: Real>(&self, xi: &[T; NXR], zeta: &[T; NU]) -> [T; NXR] {
        let v = &self.planar.params.vehicle;
        let b = self.balance(xi, zeta);
        let (r, lat, psi, u) = (xi[R], xi[V], xi[PSI], xi[U]);
        let (s, c) = psi.sin_cos();
        [
            u * c - lat * s,
            u * s + lat * c,
            (b.fy[0] * v.la - b.fy[1] * v.lb) / v.izz,
            b.a_y - u * r,
            r,
            zeta[AX],
            xi[P],
            b.phi_ddot,
        ]
    }

    /// Right-hand side at `xi`, `zeta`.
    pub fn derivative(&self, xi: &RollState, zeta: &[f64; NU]) -> RollState {
        RollState::from(self.derivative_generic(&xi.data.0[0], zeta))
    }

    /// Loads and forces at `xi`, `zeta` (what the success check and the reports read).
    pub fn wheel_loads(&self, xi: &[f64; NXR], zeta: &[f64; NU]) -> WheelLoads {
        let b = self.balance(xi, zeta);
        WheelLoads {
            axle: b.axle,
            difference: b.difference,
            fy: b.fy,
            a_y: b.a_y,
        }
    }

    /// `f(xi, zeta)` with its exact Jacobians `df/dxi` (8 x 8) and `df/dzeta` (8 x 2), by
    /// forward-mode dual numbers through the load iteration (no heap allocation): what a
    /// controller linearising the roll plant needs.
    pub fn jacobians(&self, xi: &RollState, zeta: &[f64; NU]) -> RollJacobians {
        let xd = seed_duals::<{ NXR + NU }, NXR>(&xi.data.0[0], 0);
        let ud = seed_duals::<{ NXR + NU }, NU>(zeta, NXR);
        let (f, a, b) = split_jacobian(&self.derivative_generic(&xd, &ud));
        RollJacobians { f, a, b }
    }

    /// The load transfer ratios `[front, rear]` at `xi`, `zeta` with their exact Jacobians
    /// (2 x 8 and 2 x 2): the rows an LTR bound is linearised from.
    pub fn ltr_jacobians(
        &self,
        xi: &RollState,
        zeta: &[f64; NU],
    ) -> (SVector<f64, 2>, SMatrix<f64, 2, NXR>, SMatrix<f64, 2, NU>) {
        let xd = seed_duals::<{ NXR + NU }, NXR>(&xi.data.0[0], 0);
        let ud = seed_duals::<{ NXR + NU }, NU>(zeta, NXR);
        let b = self.balance(&xd, &ud);
        let ltr = [b.difference[0] / b.axle[0], b.difference[1] / b.axle[1]];
        split_jacobian(&ltr)
    }

    /// How far the loads are from consistent with the forces at `xi`, `zeta` [N]: the change of
    /// the lateral force total over one more sweep (the load differences recomputed from the
    /// returned forces, and the forces from them; tests).
    pub fn load_residual(&self, xi: &[f64; NXR], zeta: &[f64; NU]) -> f64 {
        let b = self.balance(xi, zeta);
        let (alpha, axle) = self.slips_and_axle_loads(xi, zeta);
        let (fy, _) = self.sweep(xi, b.fy, &alpha, &axle);
        (fy[0] + fy[1] - b.fy[0] - b.fy[1]).abs()
    }
}

/// `d` limited to `[-limit, limit]` (generic: the limit's derivative past it).
fn capped<T: Real>(d: T, limit: T) -> T {
    if d.re() > limit.re() {
        limit
    } else if d.re() < -limit.re() {
        -limit
    } else {
        d
    }
}

/// The quasi-static model's loads depend on the lateral force total only: solve
/// h(F) = F for the total by secant steps from the 3-DOF forces `first` (`sweep` maps axle
/// forces to the forces the tires give at their loads, and those loads).
fn secant_on_total<T: Real, O>(
    first: [T; 2],
    sweep: impl Fn([T; 2]) -> ([T; 2], O),
) -> ([T; 2], O) {
    let mut x0 = first[0] + first[1];
    let (mut fy, mut out) = sweep(first);
    let mut g0 = fy[0] + fy[1] - x0;
    let mut x1 = fy[0] + fy[1];
    for _ in 0..LOAD_SWEEPS {
        // Only the total matters to the quasi-static loads: split it evenly.
        (fy, out) = sweep([x1 * 0.5, x1 * 0.5]);
        let g1 = fy[0] + fy[1] - x1;
        let slope = g1 - g0;
        if g1.re().abs() < 1e-9 || slope.re().abs() < 1e-12 {
            break;
        }
        let x2 = x1 - g1 * (x1 - x0) / slope;
        (x0, g0, x1) = (x1, g1, x2);
    }
    (fy, out)
}

/// The dynamic model's right minus left loads per axle (module doc): each axle's lateral force,
/// less its unsprung mass's inertia, passes through its roll centre.
fn dynamic_differences<T: Real>(
    body: &RollBody,
    g: &SprungGeometry,
    phi: T,
    p: T,
    fy: [T; 2],
    a_y: T,
) -> [T; 2] {
    let unsprung = 0.5 * g.unsprung_mass;
    let axle = |i: usize| {
        let moment = phi * body.roll_stiffness[i]
            + p * body.roll_damping[i]
            + (fy[i] - a_y * unsprung) * g.roll_centre_height[i]
            + a_y * (unsprung * body.unsprung_cg_height);
        moment * (2.0 / body.track)
    };
    [axle(0), axle(1)]
}

/// The planar part of a roll-plant state.
pub fn planar_part(xi: &RollState) -> crate::vehicle::State {
    crate::vehicle::State::from_fn(|i, _| xi[i])
}

/// A roll-plant state from a planar state and `[phi, p]`.
pub fn with_roll(planar: &crate::vehicle::State, roll: [f64; 2]) -> RollState {
    RollState::from_fn(|i, _| if i < NX { planar[i] } else { roll[i - NX] })
}
