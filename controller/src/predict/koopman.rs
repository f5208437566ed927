//! KMPC: the linearised bilinear Koopman model (17), discretised exactly, as the prediction model.
//!
//! Offline (in [`KoopmanPredictor::new`]): `A_d = exp(A dt)`, `Gamma = int_0^dt exp(A s) ds`, the
//! free-response maps `M_k = C A_d^k` (k = 1..N) and the forced-response maps
//! `L_m = C A_d^m Gamma` (m = 0..N-1), with `C` reading y and psi off the lifted state.
//! Online (in [`PredictionModel::predict`]): lift `z0`, form `B_lin = B + sum_j z0_j N_j`, then the
//! Markov parameters `E_m = L_m B_lin` (so `B_d = Gamma B_lin` is never formed separately) and the
//! free response `h_k = M_k z0`: two small matrix products into preallocated buffers.

use super::PredictionModel;
use crate::qp::{QpData, OUT_PSI, OUT_Y};
use kmpc_shared::koopman::{KoopmanModel, PHI0};
use kmpc_shared::vehicle::{Control, State, NU, Y};
use nalgebra::{DMatrix, DVector, Matrix2};

/// Index of psi among the lifted coordinates (r, V, psi, U) of the basis.
const LIFTED_PSI: usize = 2;

/// Linearised bilinear Koopman prediction (LBK, eq. (17)) with offline-initialised maps.
#[derive(Debug, Clone)]
pub struct KoopmanPredictor {
    name: String,
    dt: f64,
    model: KoopmanModel,
    /// Rows `2(k-1) + c` hold output `c` of `M_k = C A_d^k`.
    free_maps: DMatrix<f64>,
    /// Rows `2m + c` hold output `c` of `L_m = C A_d^m Gamma`.
    markov_maps: DMatrix<f64>,
    /// Constant part of the outputs (psi is stored scaled and shifted in the basis).
    offset: [f64; 2],
    z0: DVector<f64>,
    b_lin: DMatrix<f64>,
    free: DVector<f64>,
    markov: DMatrix<f64>,
}

impl KoopmanPredictor {
    /// Precomputes everything that does not depend on the state, for `steps` prediction steps of
    /// length `dt`. `name` is the formulation's name in reports (e.g. `LHS-MPC`).
    pub fn new(name: &str, model: KoopmanModel, dt: f64, steps: usize) -> Self {
        let nz = model.nz();
        let (a_d, gamma) = model.discretize(dt);
        let psi_row = PHI0 + model.basis.linear_term(LIFTED_PSI);
        let psi_scale = model.basis.scaling.half_width(LIFTED_PSI);
        let offset = [0.0, model.basis.scaling.center(LIFTED_PSI)];
        // C A_d^m as two rows, advanced by one power of A_d per step.
        let mut c_pow = DMatrix::zeros(2, nz);
        c_pow[(OUT_Y, Y)] = 1.0;
        c_pow[(OUT_PSI, psi_row)] = psi_scale;
        let mut free_maps = DMatrix::zeros(2 * steps, nz);
        let mut markov_maps = DMatrix::zeros(2 * steps, nz);
        for m in 0..steps {
            markov_maps.rows_mut(2 * m, 2).copy_from(&(&c_pow * &gamma));
            c_pow = &c_pow * &a_d;
            free_maps.rows_mut(2 * m, 2).copy_from(&c_pow);
        }
        Self {
            name: name.to_string(),
            dt,
            model,
            free_maps,
            markov_maps,
            offset,
            z0: DVector::zeros(nz),
            b_lin: DMatrix::zeros(nz, NU),
            free: DVector::zeros(2 * steps),
            markov: DMatrix::zeros(2 * steps, NU),
        }
    }

    /// True when the offline maps were computed for prediction step `dt` and `steps` steps.
    pub fn fits(&self, dt: f64, steps: usize) -> bool {
        self.dt == dt && self.free.len() == 2 * steps
    }

    /// The Koopman model.
    pub fn model(&self) -> &KoopmanModel {
        &self.model
    }
}

impl PredictionModel for KoopmanPredictor {
    fn name(&self) -> &str {
        &self.name
    }

    fn predict(&mut self, xi: &State, _u_applied: &Control, data: &mut QpData) {
        self.model.basis.lift_into(xi, self.z0.as_mut_slice());
        self.model.b_lin_into(self.z0.as_slice(), &mut self.b_lin);
        self.markov_maps.mul_to(&self.b_lin, &mut self.markov);
        self.free_maps.mul_to(&self.z0, &mut self.free);
        for (k, (e, h)) in data.markov.iter_mut().zip(data.free.iter_mut()).enumerate() {
            *e = Matrix2::new(
                self.markov[(2 * k, 0)],
                self.markov[(2 * k, 1)],
                self.markov[(2 * k + 1, 0)],
                self.markov[(2 * k + 1, 1)],
            );
            h[OUT_Y] = self.free[2 * k] + self.offset[OUT_Y];
            h[OUT_PSI] = self.free[2 * k + 1] + self.offset[OUT_PSI];
        }
    }
}
