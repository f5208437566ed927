//! The shooting map of NL-MPC: the full nonlinear model (3) integrated over one prediction step by
//! RK4 with a fixed number of substeps, on the reduced state `z = [y, r, V, psi, U]`, with its
//! exact Jacobian by forward-mode automatic differentiation through the whole step.
//!
//! The global x position is dropped from the shooting state: no right-hand side of (3) depends
//! on it and the OCP does not use it (the tube windows are timed from the current x and U), so
//! leaving it out is an exact elimination, not an approximation.
//!
//! The vector field is the planar vehicle's or the quasi-static rollover-aware one's (issue #21,
//! [`PlantModel`]): the latter has no roll states, so the shooting state is the same, and its
//! load transfer ratios are algebraic in `(z, u)` ([`ShootingMap::ltr_with_jacobians`]).

use kmpc_vehicle::integrate::rk4_step_generic;
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::roll::{with_roll, NXR};
use kmpc_vehicle::vehicle::{
    seed_duals, split_jacobian, Control, State, Vehicle, NU, NX, PSI, R, U, V, X, Y,
};
use kmpc_vehicle::Real;
use nalgebra::{SMatrix, SVector};
use num_dual::Dual2SVec64;

/// Size of the shooting state `z = [y, r, V, psi, U]`.
pub const NZ: usize = 5;
/// Position of y in `z`.
pub const Z_Y: usize = 0;
/// Position of psi in `z`.
pub const Z_PSI: usize = 3;
/// Position of U in `z`.
pub const Z_U: usize = 4;
/// The full-state index of each entry of `z`.
pub const Z_OF_STATE: [usize; NZ] = [Y, R, V, PSI, U];

/// A shooting state `[y, r, V, psi, U]`.
pub type ShootState = SVector<f64, NZ>;
/// Jacobian of the shooting map with respect to the state.
pub type ShootStateJacobian = SMatrix<f64, NZ, NZ>;
/// Jacobian of the shooting map with respect to the control.
pub type ShootControlJacobian = SMatrix<f64, NZ, NU>;

/// Number of inputs of the shooting map, `(z, u)`.
pub const NZU: usize = NZ + NU;
/// Both axles' LTRs at one `(z, u)` with their Jacobians over `z` and `u`
/// ([`ShootingMap::ltr_with_jacobians`]).
pub type LtrLinearisation = (SVector<f64, 2>, SMatrix<f64, 2, NZ>, SMatrix<f64, 2, NU>);

/// Hessian over the inputs `(z, u)` of the shooting map (z first).
pub type StageHessian = SMatrix<f64, NZU, NZU>;

/// The shooting state of a full vehicle state.
pub fn reduce(xi: &State) -> ShootState {
    ShootState::from_fn(|i, _| xi[Z_OF_STATE[i]])
}

/// The full vehicle state of a shooting state, with global position `x`.
pub fn expand(z: &ShootState, x: f64) -> State {
    let mut xi = State::zeros();
    xi[X] = x;
    for (i, &s) in Z_OF_STATE.iter().enumerate() {
        xi[s] = z[i];
    }
    xi
}

/// The discrete dynamics `z_{k+1} = F(z_k, u_k)`: RK4 over one prediction step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShootingMap {
    plant: PlantModel,
    /// Prediction step [s].
    dt: f64,
    /// RK4 substeps per prediction step.
    substeps: u32,
}

impl ShootingMap {
    /// The map of `vehicle` over `dt` with `substeps` RK4 substeps.
    pub fn new(vehicle: Vehicle, dt: f64, substeps: u32) -> Self {
        Self::on_plant(PlantModel::Planar(vehicle), dt, substeps)
            .expect("the planar vehicle has no roll states")
    }

    /// The map of `plant` (the planar vehicle or the quasi-static roll model); `Err` for a roll
    /// model with roll states, whose shooting state would need `phi` and `p`.
    pub fn on_plant(plant: PlantModel, dt: f64, substeps: u32) -> Result<Self, String> {
        if let PlantModel::Roll(r) = &plant {
            if r.has_roll_states() {
                return Err(
                    "NL-MPC shoots on [y, r, V, psi, U]: the dynamic roll model's roll \
                            states are not in it (the quasi-static one has none)"
                        .to_string(),
                );
            }
        }
        Ok(Self {
            plant,
            dt,
            substeps: substeps.max(1),
        })
    }

    /// The planar vehicle of the map (parameters, actuator limits).
    pub fn vehicle(&self) -> &Vehicle {
        self.plant.vehicle()
    }

    /// True when the map predicts the load transfer ratios (the quasi-static roll model).
    pub fn predicts_ltr(&self) -> bool {
        matches!(self.plant, PlantModel::Roll(_))
    }

    /// Prediction step [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// RK4 over one prediction step in any [`Real`]; `z` and `u` as arrays.
    fn step_generic<T: Real>(&self, z: [T; NZ], u: [T; NU]) -> [T; NZ] {
        let h = self.dt / f64::from(self.substeps);
        let mut xi: [T; NX] = [T::from(0.0); NX];
        for (i, &s) in Z_OF_STATE.iter().enumerate() {
            xi[s] = z[i];
        }
        let f = |xi: &[T; NX]| derivative(&self.plant, xi, &u);
        for _ in 0..self.substeps {
            xi = rk4_step_generic(f, &xi, h);
        }
        std::array::from_fn(|i| xi[Z_OF_STATE[i]])
    }

    /// `F(z, u)`.
    pub fn step(&self, z: &ShootState, u: &Control) -> ShootState {
        ShootState::from(self.step_generic(z.data.0[0], u.data.0[0]))
    }

    /// `F(z, u)` with its exact Jacobians `dF/dz` and `dF/du`: one pass of the RK4 step in dual
    /// numbers seeded on all seven inputs (the chain rule through every stage and substep is done
    /// by the arithmetic itself). No heap allocation.
    pub fn step_with_jacobians(
        &self,
        z: &ShootState,
        u: &Control,
    ) -> (ShootState, ShootStateJacobian, ShootControlJacobian) {
        let zd = seed_duals::<{ NZ + NU }, NZ>(&z.data.0[0], 0);
        let ud = seed_duals::<{ NZ + NU }, NU>(&u.data.0[0], NZ);
        split_jacobian(&self.step_generic(zd, ud))
    }

    /// The Hessian over `(z, u)` of `lambda' F(z, u)` (second-order dual numbers through the
    /// whole RK4 step): the dynamics' part of the Lagrangian Hessian of a stage. The row and
    /// column of y are zero (no right-hand side of (3) depends on y, and `F` is linear in it), so
    /// only the other six inputs are differentiated.
    pub fn weighted_hessian(
        &self,
        z: &ShootState,
        u: &Control,
        lambda: &ShootState,
    ) -> StageHessian {
        const NH: usize = NZU - 1;
        type D2 = Dual2SVec64<NH>;
        // Input a >= 1 of (z, u) is seeded as direction a - 1; y (a = 0) is a constant.
        let zd: [D2; NZ] = std::array::from_fn(|i| {
            let d = D2::from_re(z[i]);
            if i == Z_Y {
                d
            } else {
                d.derivative(i - 1)
            }
        });
        let ud: [D2; NU] = std::array::from_fn(|i| D2::from_re(u[i]).derivative(NZ - 1 + i));
        let out = self.step_generic(zd, ud);
        let mut sum = D2::from_re(0.0);
        for (o, &l) in out.iter().zip(lambda.iter()) {
            sum += *o * l;
        }
        let h = sum
            .v2
            .unwrap_generic(nalgebra::Const::<NH>, nalgebra::Const::<NH>);
        let mut full = StageHessian::zeros();
        full.fixed_view_mut::<NH, NH>(1, 1).copy_from(&h);
        full
    }
}

/// The vector field of `plant` on the planar state `xi` under `u`: the planar vehicle's, or the
/// quasi-static roll model's (no roll states: they stay zero and are dropped).
fn derivative<T: Real>(plant: &PlantModel, xi: &[T; NX], u: &[T; NU]) -> [T; NX] {
    match plant {
        PlantModel::Planar(v) => v.derivative_generic(xi, u),
        PlantModel::Roll(r) => {
            let full: [T; NXR] = std::array::from_fn(|i| if i < NX { xi[i] } else { T::from(0.0) });
            let d = r.derivative_generic(&full, u);
            std::array::from_fn(|i| d[i])
        }
    }
}

impl ShootingMap {
    /// The load transfer ratios `[front, rear]` at `(z, u)` with their Jacobians over `z` and
    /// `u` (the quasi-static roll model; `None` on the planar vehicle).
    pub fn ltr_with_jacobians(&self, z: &ShootState, u: &Control) -> Option<LtrLinearisation> {
        let PlantModel::Roll(r) = &self.plant else {
            return None;
        };
        let xi = with_roll(&expand(z, 0.0), [0.0; 2]);
        let (l, c, d) = r.ltr_jacobians(&xi, &u.data.0[0]);
        let c_z = SMatrix::<f64, 2, NZ>::from_fn(|a, i| c[(a, Z_OF_STATE[i])]);
        Some((l, c_z, d))
    }
}
