//! KMPC: the linearised bilinear Koopman model (17), discretised exactly, as the prediction model.
//!
//! Offline (in [`KoopmanPredictor::new`]): `A_d = exp(A dt)`, `Gamma = int_0^dt exp(A s) ds`, the
//! free-response maps `M_k = C A_d^k` (k = 1..N) and the forced-response maps
//! `L_m = C A_d^m Gamma` (m = 0..N-1), with `C` reading y and psi off the lifted state.
//! Online (in [`PredictionModel::predict`]): lift `z0`; with `B_lin = B + sum_j z0_j N_j` the
//! Markov parameters are `E_m = L_m B_lin = L_m B + sum_j z0_j (L_m N_j)`, linear in `[1, z0]`, and
//! so is the free response `h_k = M_k z0`. Both come from one precomputed map applied to
//! `[1, z0]`: a single matrix-vector product into a preallocated buffer (`B_lin` and
//! `B_d = Gamma B_lin` are never formed; this halves the prediction's arithmetic).

use super::PredictionModel;
use crate::qp::{QpData, OUT_PSI, OUT_Y};
use kmpc_koopman::{KoopmanModel, PHI0};
use kmpc_vehicle::plant::Measurement;
use kmpc_vehicle::vehicle::{Control, NU, Y};
use nalgebra::{DMatrix, DVector, Matrix2};

/// Index of psi among the lifted coordinates (r, V, psi, U) of the basis.
const LIFTED_PSI: usize = 2;

/// Linearised bilinear Koopman prediction (LBK, eq. (17)) with offline-initialised maps.
#[derive(Debug, Clone)]
pub struct KoopmanPredictor {
    name: String,
    dt: f64,
    model: KoopmanModel,
    /// The prediction map applied to `[1, z0]`: row `4m + 2c_out + c_in` gives entry
    /// `(c_out, c_in)` of `E_m`, row `4N + 2(k-1) + c` output `c` of `h_k` (without the offset).
    map: DMatrix<f64>,
    /// Constant part of the outputs (psi is stored scaled and shifted in the basis).
    offset: [f64; 2],
    /// `[1, z0]`.
    one_z0: DVector<f64>,
    /// `map * [1, z0]`.
    stacked: DVector<f64>,
}

impl KoopmanPredictor {
    /// Precomputes everything that does not depend on the state, for `steps` prediction steps of
    /// length `dt`. `name` is the formulation's name in reports (e.g. `LHS-MPC`).
    pub fn new(name: &str, model: KoopmanModel, dt: f64, steps: usize) -> Self {
        let (a_d, gamma) = model.discretize(dt);
        let (c, offset) = y_psi_rows(&model);
        let map = output_map(&model, &a_d, &gamma, c, steps);
        let mut one_z0 = DVector::zeros(1 + model.nz());
        one_z0[0] = 1.0;
        Self {
            name: name.to_string(),
            dt,
            model,
            map,
            offset,
            one_z0,
            stacked: DVector::zeros(6 * steps),
        }
    }

    /// True when the offline maps were computed for prediction step `dt` and `steps` steps.
    pub fn fits(&self, dt: f64, steps: usize) -> bool {
        self.dt == dt && self.stacked.len() == 6 * steps
    }

    /// The Koopman model.
    pub fn model(&self) -> &KoopmanModel {
        &self.model
    }
}

/// The output rows `C` reading `[y, psi]` off the lifted state (psi is stored scaled and shifted
/// in the basis) and the constant parts of the outputs.
pub fn y_psi_rows(model: &KoopmanModel) -> (DMatrix<f64>, [f64; 2]) {
    let psi_row = PHI0 + model.basis.linear_term(LIFTED_PSI);
    let psi_scale = model.basis.scaling.half_width(LIFTED_PSI);
    let offset = [0.0, model.basis.scaling.center(LIFTED_PSI)];
    let mut c = DMatrix::zeros(2, model.nz());
    c[(OUT_Y, Y)] = 1.0;
    c[(OUT_PSI, psi_row)] = psi_scale;
    (c, offset)
}

/// The prediction map of the outputs `C z` (`c` has `n_out` rows) for `steps` steps, applied to
/// `[1, z0]`: rows `2 n_out m + 2 c_out + c_in` give entry `(c_out, c_in)` of the Markov
/// parameter `E_m = C A_d^m Gamma B_lin` (m = 0..N-1), rows `2 n_out N + n_out (k-1) + c`
/// output `c` of the free response `C A_d^k z0` (k = 1..N, without the offset). Column 0
/// multiplies the 1 (`C A_d^m Gamma B`), column 1 + j multiplies `z0_j` (`C A_d^m Gamma N_j`),
/// so that `B_lin = B + sum_j z0_j N_j` of eq. (17) is never formed online.
pub fn output_map(
    model: &KoopmanModel,
    a_d: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    c: DMatrix<f64>,
    steps: usize,
) -> DMatrix<f64> {
    let (nz, n_out) = (model.nz(), c.nrows());
    let free0 = NU * n_out * steps;
    // C A_d^m, advanced by one power of A_d per step.
    let mut c_pow = c;
    let mut map = DMatrix::zeros(3 * n_out * steps, 1 + nz);
    for m in 0..steps {
        let l_m = &c_pow * gamma;
        for (col, input_map) in std::iter::once(&model.b).chain(&model.n).enumerate() {
            let e = &l_m * input_map; // n_out x 2: L_m B or L_m N_j
            for c_out in 0..n_out {
                for c_in in 0..NU {
                    map[(NU * n_out * m + NU * c_out + c_in, col)] = e[(c_out, c_in)];
                }
            }
        }
        c_pow = &c_pow * a_d;
        for c in 0..n_out {
            for j in 0..nz {
                map[(free0 + n_out * m + c, 1 + j)] = c_pow[(c, j)];
            }
        }
    }
    map
}

/// Writes the `[y, psi]` part of a stacked prediction (`map * [1, z0]`, laid out as
/// [`output_map`] with two outputs) into the QP data, adding the constant `offset`.
pub fn fill_outputs(stacked: &[f64], offset: &[f64; 2], data: &mut QpData) {
    let (markov, free) = stacked.split_at(4 * data.markov.len());
    for ((e, h), (em, hk)) in data
        .markov
        .iter_mut()
        .zip(data.free.iter_mut())
        .zip(markov.chunks_exact(4).zip(free.chunks_exact(2)))
    {
        *e = Matrix2::new(em[0], em[1], em[2], em[3]);
        h[OUT_Y] = hk[0] + offset[OUT_Y];
        h[OUT_PSI] = hk[1] + offset[OUT_PSI];
    }
}

impl PredictionModel for KoopmanPredictor {
    fn name(&self) -> &str {
        &self.name
    }

    fn predict(&mut self, measured: &Measurement, _u_applied: &Control, data: &mut QpData) {
        let xi = &measured.state;
        self.model
            .basis
            .lift_into(xi, &mut self.one_z0.as_mut_slice()[1..]);
        self.map.mul_to(&self.one_z0, &mut self.stacked);
        fill_outputs(self.stacked.as_slice(), &self.offset, data);
    }
}
