//! LL-MPC: Jacobian linearisation of the vehicle dynamics at the current state, discretised
//! exactly over the prediction step, re-done at every solve: the 3-DOF model (3) on the planar
//! plant, the rollover-aware model with its roll states and load transfer ratios on the roll
//! plant (issue #21, `kmpc_vehicle::roll`), whose LTRs the load-transfer bound reads.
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
use kmpc_vehicle::plant::{Measurement, PlantModel};
use kmpc_vehicle::roll::{with_roll, NXR};
use kmpc_vehicle::vehicle::{Control, NU, NX, PSI, Y};
use nalgebra::{Const, DimMin, Matrix2, SMatrix, SVector};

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
    plant: PlantModel,
    dt: f64,
    point: LinearisationPoint,
}

impl LocalLinearModel {
    /// LL-MPC on `plant` (a [`kmpc_vehicle::vehicle::Vehicle`] is the planar model; its tire
    /// model is the one linearised) with prediction step `dt`, linearised at the current state
    /// and zero control.
    pub fn new(plant: impl Into<PlantModel>, dt: f64) -> Self {
        Self::with_point(plant, dt, LinearisationPoint::ZeroControl)
    }

    /// As [`Self::new`], linearised at the control given by `point`.
    pub fn with_point(plant: impl Into<PlantModel>, dt: f64, point: LinearisationPoint) -> Self {
        Self {
            plant: plant.into(),
            dt,
            point,
        }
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

    fn predicts_ltr(&self) -> bool {
        matches!(self.plant, PlantModel::Roll(_))
    }

    /// With `d = xi - xi_c` and `u_a` the linearisation control (zero or `u_applied`):
    /// `d' = A d + B u + c`, `c = f(xi_c, u_a) - B u_a`. The exponential of the augmented matrix
    /// gives `d_{k+1} = Phi d_k + Gamma_B u_k + gamma_c` exactly for piecewise-constant `u`;
    /// outputs `o_k = C (xi_c + d_k)` with C selecting y and psi. On the roll plant the state
    /// has the measured `[phi, p]` too and the LTRs are linearised as well:
    /// `l(xi, u) = l_c + C_L d + D_L (u - u_a)` over each step from its start.
    fn predict(&mut self, measured: &Measurement, u_applied: &Control, data: &mut QpData) {
        let u_a = match self.point {
            LinearisationPoint::ZeroControl => Control::zeros(),
            LinearisationPoint::AppliedControl => *u_applied,
        };
        let zeta = [u_a[0], u_a[1]];
        match &self.plant {
            PlantModel::Planar(vehicle) => {
                let (f0, a, b) = vehicle.jacobians(&measured.state, &u_a);
                let lin = Linearisation {
                    f0,
                    a,
                    b,
                    ltr: None,
                };
                lin.fill::<{ NX + NU + 1 }>(&measured.state, &u_a, self.dt, data);
            }
            PlantModel::Roll(roll) => {
                let xi = with_roll(&measured.state, measured.roll_or_upright());
                let j = roll.jacobians(&xi, &zeta);
                let (l_c, c_l, d_l) = roll.ltr_jacobians(&xi, &zeta);
                let ltr = Some(LtrLinearisation { l_c, c_l, d_l });
                let lin = Linearisation {
                    f0: j.f,
                    a: j.a,
                    b: j.b,
                    ltr,
                };
                lin.fill::<{ NXR + NU + 1 }>(&xi, &u_a, self.dt, data);
            }
        }
    }
}

/// The dynamics of `NS` states linearised at `(xi_c, u_a)`: `f(xi_c, u_a)`, `A = df/dxi`,
/// `B = df/du` and, on the roll plant, the LTRs with their Jacobians `(l_c, C_L, D_L)`.
struct Linearisation<const NS: usize> {
    f0: SVector<f64, NS>,
    a: SMatrix<f64, NS, NS>,
    b: SMatrix<f64, NS, NU>,
    ltr: Option<LtrLinearisation<NS>>,
}

/// The LTRs linearised at `(xi_c, u_a)`: `l(xi, u) = l_c + C_L (xi - xi_c) + D_L (u - u_a)`.
struct LtrLinearisation<const NS: usize> {
    l_c: SVector<f64, 2>,
    c_l: SMatrix<f64, 2, NS>,
    d_l: SMatrix<f64, 2, NU>,
}

impl<const NS: usize> LtrLinearisation<NS> {
    /// Writes step `k + 1`'s LTR outputs (k from 0): at the step's start (state deviation
    /// `d_k`) and end (`d_{k+1}`), both under `u_k`. With `phi_m_gamma = Phi^k Gamma_B`:
    /// `L_0 = [D_L; C_L Gamma_B + D_L]`, `L_m = [C_L Phi^(m-1) Gamma_B; C_L Phi^m Gamma_B]`, and
    /// `h_L = l_c - D_L u_a + C_L d(u = 0)` at either end.
    fn fill_step(
        &self,
        k: usize,
        phi_m_gamma: &SMatrix<f64, NS, NU>,
        (d, d_next): (&SVector<f64, NS>, &SVector<f64, NS>),
        u_a: &Control,
        data: &mut QpData,
    ) {
        let through = self.c_l * phi_m_gamma;
        let end = if k == 0 { through + self.d_l } else { through };
        data.ltr_markov[k]
            .fixed_view_mut::<2, NU>(2, 0)
            .copy_from(&end);
        if k == 0 {
            data.ltr_markov[0]
                .fixed_view_mut::<2, NU>(0, 0)
                .copy_from(&self.d_l);
        }
        if let Some(next) = data.ltr_markov.get_mut(k + 1) {
            next.fixed_view_mut::<2, NU>(0, 0).copy_from(&through);
        }
        let base = self.l_c - self.d_l * u_a;
        let (start, end) = (base + self.c_l * d, base + self.c_l * d_next);
        data.ltr_free[k] = [start[0], start[1], end[0], end[1]];
    }
}

impl<const NS: usize> Linearisation<NS> {
    /// Writes the Markov parameters and free responses of `data` (outputs and, with
    /// [`Self::ltr`], the LTRs) from the exact discretisation over `dt` at `xi_c`; `NA` is the
    /// augmented size `NS + NU + 1`. No allocation.
    fn fill<const NA: usize>(
        &self,
        xi_c: &SVector<f64, NS>,
        u_a: &Control,
        dt: f64,
        data: &mut QpData,
    ) where
        Const<NA>: DimMin<Const<NA>, Output = Const<NA>>,
    {
        debug_assert_eq!(NA, NS + NU + 1);
        let c = self.f0 - self.b * u_a;
        let mut m = SMatrix::<f64, NA, NA>::zeros();
        m.fixed_view_mut::<NS, NS>(0, 0).copy_from(&self.a);
        m.fixed_view_mut::<NS, NU>(0, NS).copy_from(&self.b);
        m.fixed_view_mut::<NS, 1>(0, NS + NU).copy_from(&c);
        let e = (m * dt).exp();
        let phi: SMatrix<f64, NS, NS> = e.fixed_view::<NS, NS>(0, 0).into_owned();
        let gamma_b: SMatrix<f64, NS, NU> = e.fixed_view::<NS, NU>(0, NS).into_owned();
        let gamma_c: SVector<f64, NS> = e.fixed_view::<NS, 1>(0, NS + NU).into_owned();
        // Markov parameters E_m = C Phi^m Gamma_B; free response h_k = C (xi_c + d_k(u = 0)).
        let mut phi_m_gamma = gamma_b;
        let mut d = SVector::<f64, NS>::zeros();
        for k in 0..data.markov.len() {
            let d_next = phi * d + gamma_c;
            if let Some(ltr) = &self.ltr {
                ltr.fill_step(k, &phi_m_gamma, (&d, &d_next), u_a, data);
            }
            data.markov[k] = Matrix2::new(
                phi_m_gamma[(Y, 0)],
                phi_m_gamma[(Y, 1)],
                phi_m_gamma[(PSI, 0)],
                phi_m_gamma[(PSI, 1)],
            );
            phi_m_gamma = phi * phi_m_gamma;
            d = d_next;
            data.free[k][OUT_Y] = xi_c[Y] + d[Y];
            data.free[k][OUT_PSI] = xi_c[PSI] + d[PSI];
        }
    }
}
