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
//!
//! A roll model (issue #21, docs/rollover.md) also predicts the load transfer from its read-out
//! `tau = C_L z + D_lin u` with `D_lin = D_L + sum_j z0_j E_j`, linearised at `z0` as `B_lin`
//! is: at step k's start `C_L z_k + D_lin u_k` and at its end `C_L z_{k+1} + D_lin u_k`. These
//! are the transfers `LTR (1 + kappa a_x)`, relative to the axle loads at the commanded
//! acceleration ([`kmpc_koopman::LtrReadout`]), and the QP bounds them accordingly
//! ([`PredictionModel::ltr_load_sensitivity`]).
//! Their Markov parameters and free responses come from the same map applied to `[1, z0]`
//! ([`ltr_map`]), so the prediction stays one matrix-vector product.

use super::PredictionModel;
use crate::qp::{QpData, OUT_PSI, OUT_Y};
use kmpc_koopman::{KoopmanModel, LtrReadout, PHI0};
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
    /// `(c_out, c_in)` of `E_m`, row `4N + 2(k-1) + c` output `c` of `h_k` (without the offset);
    /// for a roll model followed by the [`ltr_map`] rows.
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
        let mut blocks = vec![output_map(&model, &a_d, &gamma, c, steps)];
        if let Some(readout) = &model.ltr {
            blocks.push(ltr_map(&model, readout, &a_d, &gamma, steps));
        }
        let map = stack_rows(&blocks);
        let mut one_z0 = DVector::zeros(1 + model.nz());
        one_z0[0] = 1.0;
        Self {
            name: name.to_string(),
            dt,
            model,
            stacked: DVector::zeros(map.nrows()),
            map,
            offset,
            one_z0,
        }
    }

    /// True when the offline maps were computed for prediction step `dt` and `steps` steps.
    pub fn fits(&self, dt: f64, steps: usize) -> bool {
        self.dt == dt && self.stacked.len() == stacked_len(steps, self.model.ltr.is_some())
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

/// The maps `blocks` (same columns) stacked row-wise, in order: one map applied to `[1, z0]`
/// gives every block's prediction at once.
pub fn stack_rows(blocks: &[DMatrix<f64>]) -> DMatrix<f64> {
    let rows = blocks.iter().map(DMatrix::nrows).sum();
    let mut map = DMatrix::zeros(rows, blocks[0].ncols());
    let mut first = 0;
    for b in blocks {
        map.rows_mut(first, b.nrows()).copy_from(b);
        first += b.nrows();
    }
    map
}

/// Length of the stacked prediction over `steps` steps: `[y, psi]` (6 per step) and, with an
/// LTR read-out, the [`ltr_map`] rows (6 per step and 6 more).
fn stacked_len(steps: usize, ltr: bool) -> usize {
    6 * steps + if ltr { 6 * steps + 6 } else { 0 }
}

/// The LTR prediction map of a roll model, applied to `[1, z0]` as [`output_map`]'s: first
/// [`output_map`] of `C_L` (rows `4m + 2c + j`: entry `(c, j)` of `C_L A_d^m Gamma B_lin`,
/// m = 0..N-1; rows `4N + 2(k-1) + c`: `C_L A_d^k z0`, k = 1..N), then the feedthrough
/// `D_lin = D_L + sum_j z0_j E_j` (rows `6N + 2c + j`) and the read-out at the start,
/// `C_L z0` (rows `6N + 4 + c`).
pub fn ltr_map(
    model: &KoopmanModel,
    readout: &LtrReadout,
    a_d: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    steps: usize,
) -> DMatrix<f64> {
    let through = output_map(model, a_d, gamma, readout.c.clone(), steps);
    let first = through.nrows();
    let mut map = DMatrix::zeros(first + 6, 1 + model.nz());
    map.rows_mut(0, first).copy_from(&through);
    for (col, e) in std::iter::once(&readout.d).chain(&readout.e).enumerate() {
        for c in 0..2 {
            for j in 0..NU {
                map[(first + NU * c + j, col)] = e[(c, j)];
            }
        }
    }
    for c in 0..2 {
        for j in 0..model.nz() {
            map[(first + 4 + c, 1 + j)] = readout.c[(c, j)];
        }
    }
    map
}

/// Writes the LTR part of a stacked prediction (laid out as [`ltr_map`]) into the QP data's
/// `ltr_markov` and `ltr_free` (rows: front and rear at the step's start, then at its end).
pub fn fill_ltr(stacked: &[f64], data: &mut QpData) {
    let n = data.ltr_markov.len();
    let (through, rest) = stacked.split_at(4 * n);
    let (free, extra) = rest.split_at(2 * n);
    let block = |e: &[f64]| Matrix2::new(e[0], e[1], e[2], e[3]);
    let d_lin = block(&extra[..4]);
    for k in 0..n {
        let e_k = block(&through[4 * k..4 * k + 4]);
        let (start, end) = match k {
            0 => (d_lin, e_k + d_lin),
            _ => (block(&through[4 * (k - 1)..4 * k]), e_k),
        };
        let l = &mut data.ltr_markov[k];
        l.fixed_view_mut::<2, NU>(0, 0).copy_from(&start);
        l.fixed_view_mut::<2, NU>(2, 0).copy_from(&end);
        let at_start = if k == 0 {
            &extra[4..6]
        } else {
            &free[2 * (k - 1)..2 * k]
        };
        let at_end = &free[2 * k..2 * k + 2];
        data.ltr_free[k] = [at_start[0], at_start[1], at_end[0], at_end[1]];
    }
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
        self.model.basis.lift_with_roll_into(
            &measured.state,
            measured.roll_or_upright(),
            &mut self.one_z0.as_mut_slice()[1..],
        );
        self.map.mul_to(&self.one_z0, &mut self.stacked);
        let (outputs, ltr) = self.stacked.as_slice().split_at(6 * data.markov.len());
        fill_outputs(outputs, &self.offset, data);
        if self.model.ltr.is_some() {
            fill_ltr(ltr, data);
        }
    }

    fn predicts_ltr(&self) -> bool {
        self.model.ltr.is_some()
    }

    fn ltr_load_sensitivity(&self) -> [f64; 2] {
        self.model
            .ltr
            .as_ref()
            .map_or([0.0; 2], |l| l.load_sensitivity)
    }
}
