//! The 3-DOF single-track vehicle of Sec. II: eqs. (3)-(7) with longitudinal load transfer,
//! its Jacobians, and the actuator limits (24)-(25).
//!
//! State `xi = [x, y, r, V, psi, U]` (eq. (1), `r` = yaw rate omega_z), control
//! `zeta = [a_x, delta_f]` (eq. (2)). The dynamics are written once, generic over [`Real`], and
//! evaluated with `f64` for values and with forward-mode dual numbers for exact Jacobians.

use crate::params::Params;
use crate::tire::{lateral_force, Axle, TireKind};
use crate::Real;
use nalgebra::{SMatrix, SVector};
use num_dual::DualSVec64;

/// Number of states.
pub const NX: usize = 6;
/// Number of controls.
pub const NU: usize = 2;

/// Index of the global x position in the state vector.
pub const X: usize = 0;
/// Index of the global y position.
pub const Y: usize = 1;
/// Index of the yaw rate r (omega_z).
pub const R: usize = 2;
/// Index of the lateral speed V.
pub const V: usize = 3;
/// Index of the yaw angle psi.
pub const PSI: usize = 4;
/// Index of the longitudinal speed U.
pub const U: usize = 5;
/// Index of the longitudinal acceleration a_x in the control vector.
pub const AX: usize = 0;
/// Index of the front steering angle delta_f in the control vector.
pub const DELTA: usize = 1;

/// Vehicle state `[x, y, r, V, psi, U]`, eq. (1).
pub type State = SVector<f64, NX>;
/// Control `[a_x, delta_f]`, eq. (2).
pub type Control = SVector<f64, NU>;
/// Jacobian of the dynamics with respect to the state.
pub type StateJacobian = SMatrix<f64, NX, NX>;
/// Jacobian of the dynamics with respect to the control.
pub type ControlJacobian = SMatrix<f64, NX, NU>;

/// Slip angles, loads and lateral forces at one state and control (eqs. (6)-(8)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TireState {
    /// Front slip angle alpha_f, eq. (6) [rad].
    pub alpha_f: f64,
    /// Rear slip angle alpha_r, eq. (7) [rad].
    pub alpha_r: f64,
    /// Front lateral force [N].
    pub fyf: f64,
    /// Rear lateral force [N].
    pub fyr: f64,
    /// Front axle load [N].
    pub fzf: f64,
    /// Rear axle load [N].
    pub fzr: f64,
}

/// Generic tire quantities, as [`TireState`] but in any [`Real`].
struct Forces<T> {
    alpha_f: T,
    alpha_r: T,
    fyf: T,
    fyr: T,
    fzf: T,
    fzr: T,
}

/// The single-track vehicle: parameters plus the tire model it is simulated with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Vehicle, tire and actuator parameters.
    pub params: Params,
    /// Lateral tire force model.
    pub tire: TireKind,
}

impl Vehicle {
    /// A vehicle with the given parameters and tire model.
    pub fn new(params: Params, tire: TireKind) -> Self {
        Self { params, tire }
    }

    /// Slip angles `[alpha_f, alpha_r]` (6)-(7) and axle loads `[Fz_f, Fz_r]` with the
    /// longitudinal transfer from yaw rate `r`, lateral speed `lat`, longitudinal speed `u` and
    /// the control, generic (the roll plant splits these loads per wheel).
    pub fn slips_and_axle_loads<T: Real>(
        &self,
        (r, lat, u): (T, T, T),
        zeta: &[T; NU],
    ) -> ([T; 2], [T; 2]) {
        let v = &self.params.vehicle;
        let alpha = [
            ((lat + r * v.la) / u).atan() - zeta[DELTA],
            ((lat - r * v.lb) / u).atan(),
        ];
        let transfer = (zeta[AX] - lat * r) * v.kzx;
        (alpha, [-transfer + v.fzf0, transfer + v.fzr0])
    }

    /// Slip angles (6)-(7), load transfer and lateral forces (8), generic.
    fn forces<T: Real>(&self, xi: &[T; NX], zeta: &[T; NU]) -> Forces<T> {
        let ([alpha_f, alpha_r], [fzf, fzr]) =
            self.slips_and_axle_loads((xi[R], xi[V], xi[U]), zeta);
        let fyf = lateral_force(&self.params, self.tire, Axle::Front, alpha_f, fzf);
        let fyr = lateral_force(&self.params, self.tire, Axle::Rear, alpha_r, fzr);
        Forces {
            alpha_f,
            alpha_r,
            fyf,
            fyr,
            fzf,
            fzr,
        }
    }

    /// Right-hand side `f(xi, zeta)` of eq. (3) (rows as in docs/vehicle-model.md), generic.
    pub fn derivative_generic<T: Real>(&self, xi: &[T; NX], zeta: &[T; NU]) -> [T; NX] {
        let v = &self.params.vehicle;
        let f = self.forces(xi, zeta);
        let (r, lat, psi, u) = (xi[R], xi[V], xi[PSI], xi[U]);
        let (s, c) = psi.sin_cos();
        [
            u * c - lat * s,
            u * s + lat * c,
            (f.fyf * v.la - f.fyr * v.lb) / v.izz,
            (f.fyf + f.fyr) / v.m - u * r,
            r,
            zeta[AX],
        ]
    }

    /// Right-hand side `f(xi, zeta)` of eq. (3).
    pub fn derivative(&self, xi: &State, zeta: &Control) -> State {
        State::from(self.derivative_generic(&xi.data.0[0], &zeta.data.0[0]))
    }

    /// Slip angles, axle loads and lateral forces at `(xi, zeta)`.
    pub fn tire_state(&self, xi: &State, zeta: &Control) -> TireState {
        let f = self.forces(&xi.data.0[0], &zeta.data.0[0]);
        TireState {
            alpha_f: f.alpha_f,
            alpha_r: f.alpha_r,
            fyf: f.fyf,
            fyr: f.fyr,
            fzf: f.fzf,
            fzr: f.fzr,
        }
    }

    /// `f(xi, zeta)` with its exact Jacobians `df/dxi` and `df/dzeta` (forward-mode automatic
    /// differentiation over all eight inputs in one pass; no heap allocation).
    pub fn jacobians(&self, xi: &State, zeta: &Control) -> (State, StateJacobian, ControlJacobian) {
        let xd = seed_duals::<{ NX + NU }, NX>(&xi.data.0[0], 0);
        let ud = seed_duals::<{ NX + NU }, NU>(&zeta.data.0[0], NX);
        split_jacobian(&self.derivative_generic(&xd, &ud))
    }
}

/// Dual numbers for `values`, `values[i]` seeded as derivative direction `offset + i` of `NI`.
pub fn seed_duals<const NI: usize, const N: usize>(
    values: &[f64; N],
    offset: usize,
) -> [DualSVec64<NI>; N] {
    std::array::from_fn(|i| DualSVec64::<NI>::from_re(values[i]).derivative(offset + i))
}

/// The values and Jacobians of outputs `out` of a function evaluated on inputs seeded by
/// [`seed_duals`]: `(f, df/da, df/db)` with `a` the first `NA` directions and `b` the next `NB`
/// (`NI = NA + NB`). The one unpacker of the vehicle's and the shooting map's Jacobians.
pub fn split_jacobian<const NI: usize, const NO: usize, const NA: usize, const NB: usize>(
    out: &[DualSVec64<NI>; NO],
) -> (SVector<f64, NO>, SMatrix<f64, NO, NA>, SMatrix<f64, NO, NB>) {
    debug_assert_eq!(NI, NA + NB);
    let mut f = SVector::<f64, NO>::zeros();
    let mut a = SMatrix::<f64, NO, NA>::zeros();
    let mut b = SMatrix::<f64, NO, NB>::zeros();
    for (row, d) in out.iter().enumerate() {
        f[row] = d.re;
        let grad = d.eps.unwrap_generic(nalgebra::Const::<NI>, nalgebra::U1);
        for col in 0..NA {
            a[(row, col)] = grad[col];
        }
        for col in 0..NB {
            b[(row, col)] = grad[NA + col];
        }
    }
    (f, a, b)
}
