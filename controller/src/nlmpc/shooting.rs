//! The shooting map of NL-MPC: the full nonlinear model (3) integrated over one prediction step by
//! RK4 with a fixed number of substeps, on the reduced state `z = [y, r, V, psi, U]` (with the
//! roll angle and rate appended on the dynamic roll model, below), with its exact Jacobian by
//! forward-mode automatic differentiation through the whole step.
//!
//! The global x position is dropped from the shooting state: no right-hand side of (3) depends
//! on it and the OCP does not use it (the tube windows are timed from the current x and U), so
//! leaving it out is an exact elimination, not an approximation.
//!
//! The vector field is the planar vehicle's or a rollover-aware one's (issue #21,
//! [`PlantModel`]). The quasi-static roll model has no roll states, so its shooting state is the
//! planar one ([`NZ_PLANAR`]); the dynamic roll model appends the roll angle and rate,
//! `z = [y, r, V, psi, U, phi, p]` ([`NZ_ROLL`]). The size is the const parameter `NZ` of every
//! NL-MPC type (with `NZU = NZ + NU`, the stage's inputs), so the planar NL-MPC keeps its
//! 5-state arithmetic. On both roll models the load transfer ratios are algebraic in `(z, u)`
//! ([`ShootingMap::ltr_with_jacobians`]).

use kmpc_vehicle::integrate::rk4_step_generic;
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::plant::PlantModel;
use kmpc_vehicle::roll::{planar_part, RollState, NXR, P, PHI};
use kmpc_vehicle::vehicle::{
    seed_duals, split_jacobian, Control, State, Vehicle, NU, NX, PSI, R, U, V, X, Y,
};
use kmpc_vehicle::Real;
use nalgebra::{SMatrix, SVector};
use num_dual::Dual2SVec64;

/// Size of the planar shooting state `z = [y, r, V, psi, U]` (the planar vehicle and the
/// quasi-static roll model).
pub const NZ_PLANAR: usize = 5;
/// Size of the dynamic roll model's shooting state `z = [y, r, V, psi, U, phi, p]`.
pub const NZ_ROLL: usize = 7;
/// Inputs `(z, u)` of a planar stage.
pub const NZU_PLANAR: usize = NZ_PLANAR + NU;
/// Inputs `(z, u)` of a dynamic roll model's stage.
pub const NZU_ROLL: usize = NZ_ROLL + NU;
/// Position of y in `z`.
pub const Z_Y: usize = 0;
/// Position of psi in `z`.
pub const Z_PSI: usize = 3;
/// Position of U in `z`.
pub const Z_U: usize = 4;
/// The roll-state index of each entry of `z` (the first five are also the planar state's).
pub const Z_OF_STATE: [usize; NZ_ROLL] = [Y, R, V, PSI, U, PHI, P];

/// A shooting state: `[y, r, V, psi, U]`, or with `[phi, p]` appended (`NZ` = 7).
pub type ShootState<const NZ: usize = NZ_PLANAR> = SVector<f64, NZ>;
/// Jacobian of the shooting map with respect to the state.
pub type ShootStateJacobian<const NZ: usize = NZ_PLANAR> = SMatrix<f64, NZ, NZ>;
/// Jacobian of the shooting map with respect to the control.
pub type ShootControlJacobian<const NZ: usize = NZ_PLANAR> = SMatrix<f64, NZ, NU>;

/// Both axles' LTRs at one `(z, u)` with their Jacobians over `z` and `u`
/// ([`ShootingMap::ltr_with_jacobians`]).
pub type LtrLinearisation<const NZ: usize = NZ_PLANAR> =
    (SVector<f64, 2>, SMatrix<f64, 2, NZ>, SMatrix<f64, 2, NU>);

/// Hessian over the inputs `(z, u)` of the shooting map (z first), `NZU = NZ + NU`.
pub type StageHessian<const NZU: usize = NZU_PLANAR> = SMatrix<f64, NZU, NZU>;

/// The planar shooting state of a full vehicle state.
pub fn reduce(xi: &State) -> ShootState {
    shoot_state(xi, [0.0; 2])
}

/// The shooting state of a planar state and the roll angle and rate `[phi, p]` (read when
/// `NZ` = 7).
pub fn shoot_state<const NZ: usize>(xi: &State, roll: [f64; 2]) -> ShootState<NZ> {
    let full = kmpc_vehicle::roll::with_roll(xi, roll);
    ShootState::<NZ>::from_fn(|i, _| full[Z_OF_STATE[i]])
}

/// The shooting state of a measurement (its roll states when it has them and `NZ` = 7).
pub fn measured<const NZ: usize>(m: &Measurement) -> ShootState<NZ> {
    shoot_state(&m.state, m.roll.unwrap_or([0.0; 2]))
}

/// The planar vehicle state of a shooting state, with global position `x`.
pub fn expand<const NZ: usize>(z: &ShootState<NZ>, x: f64) -> State {
    planar_part(&expand_roll(z, x))
}

/// The roll-model state of a shooting state, with global position `x` (roll angle and rate
/// zero for a planar shooting state).
pub fn expand_roll<const NZ: usize>(z: &ShootState<NZ>, x: f64) -> RollState {
    let mut xi = RollState::zeros();
    xi[X] = x;
    for (i, &s) in Z_OF_STATE[..NZ].iter().enumerate() {
        xi[s] = z[i];
    }
    xi
}

/// The discrete dynamics `z_{k+1} = F(z_k, u_k)`: RK4 over one prediction step, on a shooting
/// state of `NZ` entries (`NZU = NZ + NU`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShootingMap<const NZ: usize = NZ_PLANAR, const NZU: usize = NZU_PLANAR> {
    plant: PlantModel,
    /// Prediction step [s].
    dt: f64,
    /// RK4 substeps per prediction step.
    substeps: u32,
}

impl ShootingMap {
    /// The map of the planar `vehicle` over `dt` with `substeps` RK4 substeps.
    pub fn new(vehicle: Vehicle, dt: f64, substeps: u32) -> Self {
        Self::on_plant(PlantModel::Planar(vehicle), dt, substeps)
            .expect("the planar vehicle has the planar shooting state")
    }
}

/// The shooting-state size `plant` needs: [`NZ_ROLL`] for the dynamic roll model, else
/// [`NZ_PLANAR`].
pub fn shooting_states(plant: &PlantModel) -> usize {
    match plant {
        PlantModel::Roll(r) if r.has_roll_states() => NZ_ROLL,
        _ => NZ_PLANAR,
    }
}

impl<const NZ: usize, const NZU: usize> ShootingMap<NZ, NZU> {
    /// The map of `plant` (the planar vehicle, the quasi-static or the dynamic roll model);
    /// `Err` when `plant` needs another shooting-state size than `NZ` ([`shooting_states`]).
    pub fn on_plant(plant: PlantModel, dt: f64, substeps: u32) -> Result<Self, String> {
        const { assert!(NZU == NZ + NU, "NZU is the stage's inputs, NZ + NU") };
        let wanted = shooting_states(&plant);
        if wanted != NZ {
            return Err(format!(
                "NL-MPC on the {} shoots on {wanted} states, not {NZ}",
                match plant {
                    PlantModel::Planar(_) => "planar vehicle".to_string(),
                    PlantModel::Roll(r) => format!("{} roll model", r.roll.transfer_name()),
                }
            ));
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

    /// True when the map predicts the load transfer ratios (a roll model).
    pub fn predicts_ltr(&self) -> bool {
        matches!(self.plant, PlantModel::Roll(_))
    }

    /// Prediction step [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// RK4 over one prediction step in any [`Real`]; `z` and `u` as arrays. The dynamic roll
    /// model integrates its full state; the others the planar one.
    fn step_generic<T: Real>(&self, z: [T; NZ], u: [T; NU]) -> [T; NZ] {
        match &self.plant {
            PlantModel::Roll(r) if NZ == NZ_ROLL => {
                self.integrate::<T, NXR>(|xi| r.derivative_generic(xi, &u), z)
            }
            plant => self.integrate::<T, NX>(|xi| derivative(plant, xi, &u), z),
        }
    }

    /// `substeps` RK4 steps of the vector field `f` on a state of `N` entries that holds `z`
    /// (the others zero).
    fn integrate<T: Real, const N: usize>(
        &self,
        f: impl Fn(&[T; N]) -> [T; N],
        z: [T; NZ],
    ) -> [T; NZ] {
        let h = self.dt / f64::from(self.substeps);
        let mut xi: [T; N] = [T::from(0.0); N];
        for (i, &s) in Z_OF_STATE[..NZ].iter().enumerate() {
            xi[s] = z[i];
        }
        for _ in 0..self.substeps {
            xi = rk4_step_generic(&f, &xi, h);
        }
        std::array::from_fn(|i| xi[Z_OF_STATE[i]])
    }

    /// `F(z, u)`.
    pub fn step(&self, z: &ShootState<NZ>, u: &Control) -> ShootState<NZ> {
        ShootState::from(self.step_generic(z.data.0[0], u.data.0[0]))
    }

    /// `F(z, u)` with its exact Jacobians `dF/dz` and `dF/du`: one pass of the RK4 step in dual
    /// numbers seeded on all `NZU` inputs (the chain rule through every stage and substep is
    /// done by the arithmetic itself). No heap allocation.
    pub fn step_with_jacobians(
        &self,
        z: &ShootState<NZ>,
        u: &Control,
    ) -> (
        ShootState<NZ>,
        ShootStateJacobian<NZ>,
        ShootControlJacobian<NZ>,
    ) {
        let zd = seed_duals::<NZU, NZ>(&z.data.0[0], 0);
        let ud = seed_duals::<NZU, NU>(&u.data.0[0], NZ);
        split_jacobian(&self.step_generic(zd, ud))
    }

    /// The Hessian over `(z, u)` of `lambda' F(z, u)` (second-order dual numbers through the
    /// whole RK4 step): the dynamics' part of the Lagrangian Hessian of a stage. The row and
    /// column of y are zero (no right-hand side of (3) depends on y, and `F` is linear in it), so
    /// only the other `NZU - 1` inputs are differentiated.
    pub fn weighted_hessian(
        &self,
        z: &ShootState<NZ>,
        u: &Control,
        lambda: &ShootState<NZ>,
    ) -> StageHessian<NZU> {
        match NZ {
            NZ_PLANAR => self.hessian_without_y::<{ NZU_PLANAR - 1 }>(z, u, lambda),
            NZ_ROLL => self.hessian_without_y::<{ NZU_ROLL - 1 }>(z, u, lambda),
            _ => unreachable!("on_plant admits {NZ_PLANAR} or {NZ_ROLL} shooting states"),
        }
    }

    /// [`Self::weighted_hessian`] with `NH = NZU - 1` directions.
    fn hessian_without_y<const NH: usize>(
        &self,
        z: &ShootState<NZ>,
        u: &Control,
        lambda: &ShootState<NZ>,
    ) -> StageHessian<NZU> {
        debug_assert_eq!(NH + 1, NZU);
        // Input a >= 1 of (z, u) is seeded as direction a - 1; y (a = 0) is a constant.
        let zd: [Dual2SVec64<NH>; NZ] = std::array::from_fn(|i| {
            let d = Dual2SVec64::<NH>::from_re(z[i]);
            if i == Z_Y {
                d
            } else {
                d.derivative(i - 1)
            }
        });
        let ud: [Dual2SVec64<NH>; NU] =
            std::array::from_fn(|i| Dual2SVec64::<NH>::from_re(u[i]).derivative(NZ - 1 + i));
        let out = self.step_generic(zd, ud);
        let mut sum = Dual2SVec64::<NH>::from_re(0.0);
        for (o, &l) in out.iter().zip(lambda.iter()) {
            sum += *o * l;
        }
        let h = sum
            .v2
            .unwrap_generic(nalgebra::Const::<NH>, nalgebra::Const::<NH>);
        let mut full = StageHessian::<NZU>::zeros();
        full.view_mut((1, 1), (NH, NH)).copy_from(&h);
        full
    }

    /// The load transfer ratios `[front, rear]` at `(z, u)` with their Jacobians over `z` and
    /// `u` (a roll model; `None` on the planar vehicle).
    pub fn ltr_with_jacobians(
        &self,
        z: &ShootState<NZ>,
        u: &Control,
    ) -> Option<LtrLinearisation<NZ>> {
        let PlantModel::Roll(r) = &self.plant else {
            return None;
        };
        let (l, c, d) = r.ltr_jacobians(&expand_roll(z, 0.0), &u.data.0[0]);
        let c_z = SMatrix::<f64, 2, NZ>::from_fn(|a, i| c[(a, Z_OF_STATE[i])]);
        Some((l, c_z, d))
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
