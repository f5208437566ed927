//! LL-MPC: Jacobian linearisation of the vehicle dynamics (3) at the current state, discretised
//! exactly over the prediction step, re-done at every solve.
//!
//! The control at which the Jacobian is taken is a choice ([`LinearisationPoint`]). The default
//! is zero control, as the LBK model (17) of KMPC is linearised at the current (lifted) state
//! alone. Linearising at the steering in force instead makes the model's steering gain
//! `dFyf/d delta_f` depend on the last decision: once a large steer puts the front slip past the
//! Pacejka peak (about 0.15-0.2 rad) the gain changes sign, the QP then steers further the same
//! way (locally the right direction), the slip grows, and the loop locks at full steer. Measured
//! on the 11 x 11 paper grid at T_update 0.1 s: 0/121 at the applied control, 103/121 at zero
//! control (see `controller/examples/diag.rs`).

use super::PredictionModel;
use crate::qp::{QpData, OUT_PSI, OUT_Y};
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::vehicle::{Control, Vehicle, NU, NX, PSI, Y};
use nalgebra::{Matrix2, SMatrix, SVector};

/// Size of the augmented matrix `[[A, B, c], [0, 0, 0]]` used for the exact discretisation.
const NAUG: usize = NX + NU + 1;

/// The control at which the dynamics are linearised (the state is always the current one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LinearisationPoint {
    /// `(xi_c, 0)`: the current state with zero control (the default, `ll`).
    ZeroControl,
    /// `(xi_c, u_applied)`: the current state and the control in force when it was measured
    /// (`ll-u`).
    AppliedControl,
}

/// Locally linearised prediction model (LL-MPC).
#[derive(Debug, Clone)]
pub struct LocalLinearModel {
    vehicle: Vehicle,
    dt: f64,
    point: LinearisationPoint,
}

impl LocalLinearModel {
    /// LL-MPC on `vehicle` (its tire model is the one linearised) with prediction step `dt`,
    /// linearised at the current state and zero control.
    pub fn new(vehicle: Vehicle, dt: f64) -> Self {
        Self::with_point(vehicle, dt, LinearisationPoint::ZeroControl)
    }

    /// As [`Self::new`], linearised at the control given by `point`.
    pub fn with_point(vehicle: Vehicle, dt: f64, point: LinearisationPoint) -> Self {
        Self { vehicle, dt, point }
    }

    /// Where the model is linearised.
    pub fn point(&self) -> LinearisationPoint {
        self.point
    }
}

impl PredictionModel for LocalLinearModel {
    fn name(&self) -> &str {
        "LL-MPC"
    }

    /// With `d = xi - xi_c` and `u_a` the linearisation control (zero or `u_applied`):
    /// `d' = A d + B u + c`, `c = f(xi_c, u_a) - B u_a`. The exponential of
    /// the augmented matrix gives `d_{k+1} = Phi d_k + Gamma_B u_k + gamma_c` exactly for
    /// piecewise-constant `u`; outputs `o_k = C (xi_c + d_k)` with C selecting y and psi.
    fn predict(&mut self, measured: &Measurement, u_applied: &Control, data: &mut QpData) {
        let xi = &measured.state;
        let u_a = match self.point {
            LinearisationPoint::ZeroControl => Control::zeros(),
            LinearisationPoint::AppliedControl => *u_applied,
        };
        let (f0, a, b) = self.vehicle.jacobians(xi, &u_a);
        let c = f0 - b * u_a;
        let mut m = SMatrix::<f64, NAUG, NAUG>::zeros();
        m.fixed_view_mut::<NX, NX>(0, 0).copy_from(&a);
        m.fixed_view_mut::<NX, NU>(0, NX).copy_from(&b);
        m.fixed_view_mut::<NX, 1>(0, NX + NU).copy_from(&c);
        let e = (m * self.dt).exp();
        let phi: SMatrix<f64, NX, NX> = e.fixed_view::<NX, NX>(0, 0).into_owned();
        let gamma_b: SMatrix<f64, NX, NU> = e.fixed_view::<NX, NU>(0, NX).into_owned();
        let gamma_c: SVector<f64, NX> = e.fixed_view::<NX, 1>(0, NX + NU).into_owned();
        // Markov parameters E_m = C Phi^m Gamma_B; free response h_k = C (xi_c + d_k(u = 0)).
        let mut phi_m_gamma = gamma_b;
        let mut d = SVector::<f64, NX>::zeros();
        for k in 0..data.markov.len() {
            data.markov[k] = Matrix2::new(
                phi_m_gamma[(Y, 0)],
                phi_m_gamma[(Y, 1)],
                phi_m_gamma[(PSI, 0)],
                phi_m_gamma[(PSI, 1)],
            );
            phi_m_gamma = phi * phi_m_gamma;
            d = phi * d + gamma_c;
            data.free[k][OUT_Y] = xi[Y] + d[Y];
            data.free[k][OUT_PSI] = xi[PSI] + d[PSI];
        }
    }
}
