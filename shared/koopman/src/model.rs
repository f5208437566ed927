//! The continuous-time bilinear Koopman model of eq. (15), its linearisation (17) and its exact
//! discretisation.
//!
//! z' = A z + B u + sum_j z_j N_j u, with z = [x, y, Phi_xi] (see [`super::basis`]) and
//! u = [a_x, delta_f].
//!
//! Regressor duplication: the bilinear regressors of eq. (16) are [Phi, Phi a_x, Phi delta_f,
//! a_x, delta_f], but Phi contains the constant 1, so "Phi a_x" already contains a_x. The fit
//! drops the duplicate (the constant's products) and keeps the explicit a_x, delta_f columns:
//! B carries the control-affine part and `n[PHI0]` (the constant's N) is identically zero, as are
//! `n[0]` and `n[1]` (x and y are outputs, not regressors), and the columns 0 and 1 of A.
//!
//! A model of the roll plant (issue #21) also reads the load transfer off the lifted state and
//! the steer, on the regressors without the acceleration ([`LtrReadout`]):
//! `tau = C_L z + (D_L + sum_j z_j E_j) u`, linear in z for a fixed control, with zero
//! acceleration columns in `D_L` and every `E_j`.

use super::basis::{MonomialBasis, TrainingBox, NZ, NZ_ROLL};
use kmpc_vehicle::tire::TireKind;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Number of controls (a_x, delta_f).
pub const NU: usize = 2;

/// How the training snapshots were generated (Table II).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Open loop through a few random control knots, cubic interpolation.
    Ol1,
    /// Open loop with a new random control every step.
    Ol2,
    /// Latin hypercube samples of the state and control box.
    Lhs,
    /// Snapshots supplied from outside (e.g. a test system or an exported CSV).
    External,
    /// The linear blend (29) of two trained models.
    Interpolated,
}

impl Method {
    /// Lower-case name used on the command line and in file names.
    pub fn name(self) -> &'static str {
        match self {
            Method::Ol1 => "ol1",
            Method::Ol2 => "ol2",
            Method::Lhs => "lhs",
            Method::External => "external",
            Method::Interpolated => "interpolated",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Training metadata stored with every model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingMeta {
    /// Data generation method.
    pub method: Method,
    /// Control range CR of eq. (18) in percent.
    pub cr: f64,
    /// Number of snapshots in the fit.
    pub samples: usize,
    /// Seed of the ChaCha8 generator that produced the snapshots.
    pub seed: u64,
    /// Tire model of the vehicle that generated the snapshots.
    pub tire: TireKind,
    /// Ridge term added to the unit-diagonal (scaled) normal equations.
    pub ridge: f64,
    /// Relative RMS fit residual of the six physical state rates (x, y, r, V, psi, U):
    /// ||f_k - model_k|| / ||f_k|| over the training snapshots.
    pub fit_residual: [f64; 6],
    /// 2-norm condition number of the column-scaled regressor matrix (sqrt of that of the scaled
    /// normal-equation matrix).
    pub condition: f64,
    /// The box of (r, V, psi, U) the data covers and the basis is scaled over.
    pub training_box: TrainingBox,
    /// Free-form provenance (e.g. the command that produced it).
    pub note: String,
    /// The roll plant the data came from (`"dynamic"` or `"quasi-static"`, after
    /// [`kmpc_vehicle::roll::params::RollParams::transfer_name`]); `None` for the planar plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_plant: Option<String>,
    /// Relative RMS fit residual of the roll rates (phi', p'; 0 without roll coordinates) and of
    /// the front and rear LTR read-outs (their transfers, [`LtrReadout`]; of the fitted
    /// read-out, before its calibration), as `fit_residual`; `None` for the planar plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_fit_residual: Option<[f64; 4]>,
}

/// The largest axle-load sensitivity a read-out may have [s^2/m]: an axle keeps a load up to
/// 5 m/s^2 of acceleration either way ([`LtrReadout::check_load_sensitivity`]).
pub const MAX_LOAD_SENSITIVITY: f64 = 0.2;

/// The largest multi-step calibration gain a model file may carry ([`LtrReadout::calibration`]):
/// a read-out that underpredicts its plant's transfer more than tenfold is no model of it.
pub const MAX_CALIBRATION: f64 = 10.0;

/// The load transfer read off a roll model's lifted state and control, fitted on the
/// regressors of eq. (16) without the acceleration ([`crate::edmd::readout_columns`]: `D_L`
/// and every `E_j` have zero acceleration columns): each axle's transfer
/// `tau_i = C_L z + (D_L + sum_j z_j E_j) u`, the ratio scaled to the axle's load at the
/// commanded acceleration, `tau_i = LTR_i (1 + kappa_i a_x)` (`kappa` the
/// [`Self::load_sensitivity`]).
///
/// The ratio `LTR_i = (Fz_iR - Fz_iL) / Fz_i` divides by the axle load, which braking moves
/// from the rear to the front in proportion to `a_x`: a product of the two controls (steering
/// makes the transfer, braking shrinks the rear axle's load) that no read-out linear in `u`
/// at a fixed `z` can represent. The transfer leaves that division out, so the bound
/// `|LTR_i| <= L` becomes `|tau_i| <= L (1 + kappa_i a_x)`, linear in the control (issue #21).
#[derive(Debug, Clone, PartialEq)]
pub struct LtrReadout {
    /// `C_L` (2 x nz).
    pub c: DMatrix<f64>,
    /// `D_L` (2 x 2).
    pub d: DMatrix<f64>,
    /// `E_j` (nz entries of 2 x 2; zero for x, y and the constant, as the N_j).
    pub e: Vec<DMatrix<f64>>,
    /// `[kappa_f, kappa_r]` [s^2/m]: the axle loads relative to static are `1 + kappa_i a_x`
    /// ([`kmpc_vehicle::params::VehicleParams::axle_load_sensitivity`]); zero in a model
    /// whose read-out fits the LTRs themselves (files written before the transfer existed).
    pub load_sensitivity: [f64; 2],
    /// The multi-step calibration factors `[g_f, g_r]` (each >= 1) the rows of `C_L`, `D_L`
    /// and `E_j` were multiplied by after the fit, so that the transfer predicted over the
    /// horizon does not underpredict the plant's (`kmpc_koopman::calibrate`,
    /// docs/rollover.md); `[1, 1]` for a read-out left as fitted (a model that overpredicts,
    /// or a file written before calibration existed). In an eq. (29) blend it is the blend of
    /// the members' factors, a nominal value: the rows are the blend of the calibrated rows.
    pub calibration: [f64; 2],
}

impl LtrReadout {
    /// The feedthrough at `z0`, `D_L + sum_j z0_j E_j`, into `out` (2 x 2); no allocation.
    pub fn d_lin_into(&self, z0: &[f64], out: &mut DMatrix<f64>) {
        linearise_into(&self.d, &self.e, z0, out);
    }

    /// The LTRs `[front, rear]` at lifted state `z` under `u`: the transfers over the axle
    /// loads `1 + kappa_i a_x` (validation; no allocation).
    pub fn ltr(&self, z: &[f64], u: &[f64; NU]) -> [f64; 2] {
        let tau = self.transfer(z, u);
        std::array::from_fn(|i| tau[i] / (1.0 + self.load_sensitivity[i] * u[0]))
    }

    /// `Err(reason)` unless both sensitivities are finite and below [`MAX_LOAD_SENSITIVITY`]
    /// in magnitude, so that every axle keeps a load (`1 + kappa a_x > 0`) at any acceleration
    /// within 5 m/s^2 (the HMMWV's are about 0.06 s^2/m).
    pub fn check_load_sensitivity(&self) -> Result<(), String> {
        if self
            .load_sensitivity
            .iter()
            .all(|k| k.is_finite() && k.abs() < MAX_LOAD_SENSITIVITY)
        {
            Ok(())
        } else {
            Err(format!(
                "the LTR read-out's axle-load sensitivity {:?} must be finite and below {MAX_LOAD_SENSITIVITY} s^2/m",
                self.load_sensitivity
            ))
        }
    }

    /// The transfers `[tau_f, tau_r]` at lifted state `z` under `u` (no allocation).
    pub fn transfer(&self, z: &[f64], u: &[f64; NU]) -> [f64; 2] {
        std::array::from_fn(|i| {
            let mut acc = self.d[(i, 0)] * u[0] + self.d[(i, 1)] * u[1];
            for (j, zj) in z.iter().enumerate() {
                acc += zj * (self.c[(i, j)] + self.e[j][(i, 0)] * u[0] + self.e[j][(i, 1)] * u[1]);
            }
            acc
        })
    }

    /// Multiplies axle `i`'s rows of `C_L`, `D_L` and every `E_j` by `gain[i]` and records the
    /// product in [`Self::calibration`]: the read-out's transfer scaled per axle.
    pub fn scale_rows(&mut self, gain: [f64; 2]) {
        for (i, g) in gain.iter().enumerate() {
            self.c.row_mut(i).scale_mut(*g);
            self.d.row_mut(i).scale_mut(*g);
            for e in self.e.iter_mut() {
                e.row_mut(i).scale_mut(*g);
            }
            self.calibration[i] *= g;
        }
    }

    /// The fitted read-out: the rows divided by [`Self::calibration`], which becomes exactly
    /// `[1, 1]`.
    pub fn uncalibrated(&self) -> LtrReadout {
        let mut fitted = self.clone();
        fitted.scale_rows(self.calibration.map(|g| 1.0 / g));
        fitted.calibration = [1.0; 2];
        fitted
    }

    /// `Err(reason)` unless both calibration factors are finite and in
    /// `[1, MAX_CALIBRATION]`: a calibration only ever tightens the bound.
    pub fn check_calibration(&self) -> Result<(), String> {
        if self
            .calibration
            .iter()
            .all(|g| g.is_finite() && (1.0..=MAX_CALIBRATION).contains(g))
        {
            Ok(())
        } else {
            Err(format!(
                "the LTR read-out's calibration {:?} must be finite and within [1, {MAX_CALIBRATION}]",
                self.calibration
            ))
        }
    }

    fn blend(&self, upper: &LtrReadout, w: f64) -> LtrReadout {
        LtrReadout {
            c: mix(&self.c, &upper.c, w),
            d: mix(&self.d, &upper.d, w),
            e: mix_all(&self.e, &upper.e, w),
            load_sensitivity: self.load_sensitivity,
            calibration: std::array::from_fn(|i| {
                self.calibration[i] + w * (upper.calibration[i] - self.calibration[i])
            }),
        }
    }
}

/// `base + sum_j z0_j terms_j` into `out`: the bilinear terms frozen at `z0` (eq. (17)'s
/// `B_lin`, the read-out's `D_lin`); no allocation.
fn linearise_into(base: &DMatrix<f64>, terms: &[DMatrix<f64>], z0: &[f64], out: &mut DMatrix<f64>) {
    out.copy_from(base);
    for (zj, tj) in z0.iter().zip(terms) {
        if *zj != 0.0 {
            for (o, v) in out.iter_mut().zip(tj.iter()) {
                *o += zj * v;
            }
        }
    }
}

/// `l + w (u - l)`, eq. (29)'s blend of one matrix.
fn mix(l: &DMatrix<f64>, u: &DMatrix<f64>, w: f64) -> DMatrix<f64> {
    l + (u - l) * w
}

/// [`mix`] of each pair.
fn mix_all(l: &[DMatrix<f64>], u: &[DMatrix<f64>], w: f64) -> Vec<DMatrix<f64>> {
    l.iter().zip(u).map(|(l, u)| mix(l, u, w)).collect()
}

/// A bilinear Koopman model, eq. (15).
#[derive(Debug, Clone, PartialEq)]
pub struct KoopmanModel {
    /// The lifting z = [x, y, Phi_xi].
    pub basis: MonomialBasis,
    /// Continuous-time state matrix A (NZ x NZ).
    pub a: DMatrix<f64>,
    /// Control matrix B (NZ x 2).
    pub b: DMatrix<f64>,
    /// Bilinear terms N_j (NZ entries of NZ x 2).
    pub n: Vec<DMatrix<f64>>,
    /// The LTR read-out of a roll model (issue #21); `None` for a planar one.
    pub ltr: Option<LtrReadout>,
    /// How the model was trained.
    pub meta: TrainingMeta,
}

impl KoopmanModel {
    /// Length of the lifted state.
    pub fn nz(&self) -> usize {
        self.a.nrows()
    }

    /// Linearised control matrix of eq. (17), B + sum_j z0_j N_j, written into `out` (NZ x 2);
    /// no allocation.
    pub fn b_lin_into(&self, z0: &[f64], out: &mut DMatrix<f64>) {
        linearise_into(&self.b, &self.n, z0, out);
    }

    /// Right-hand side of eq. (15), A z + B u + sum_j z_j N_j u, written into `out`; no
    /// allocation.
    pub fn derivative_into(&self, z: &[f64], u: &[f64; NU], out: &mut [f64]) {
        let nz = self.nz();
        for (i, o) in out.iter_mut().enumerate().take(nz) {
            let mut acc = self.b[(i, 0)] * u[0] + self.b[(i, 1)] * u[1];
            for (j, zj) in z.iter().enumerate().take(nz) {
                acc += self.a[(i, j)] * zj;
            }
            *o = acc;
        }
        for (zj, nj) in z.iter().zip(&self.n) {
            if *zj == 0.0 {
                continue;
            }
            let (w0, w1) = (zj * u[0], zj * u[1]);
            for (i, o) in out.iter_mut().enumerate().take(nz) {
                *o += nj[(i, 0)] * w0 + nj[(i, 1)] * w1;
            }
        }
    }

    /// Right-hand side of eq. (15) as a new vector (for validation; allocates).
    pub fn derivative(&self, z: &[f64], u: &[f64; NU]) -> DVector<f64> {
        let mut out = DVector::zeros(self.nz());
        self.derivative_into(z, u, out.as_mut_slice());
        out
    }

    /// Exact zero-order-hold discretisation over `dt`: `(A_d, Gamma)` with A_d = exp(A dt) and
    /// Gamma = int_0^dt exp(A s) ds, from the exponential of the augmented matrix
    /// [[A, I], [0, 0]] dt = [[A_d, Gamma], [0, I]]. Then z_{k+1} = A_d z_k + Gamma B_lin u_k
    /// discretises eq. (17) exactly for piecewise-constant u.
    pub fn discretize(&self, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        discretize(&self.a, dt)
    }

    /// The model with its LTR read-out as fitted ([`LtrReadout::uncalibrated`]); the same
    /// model without a read-out.
    pub fn with_fitted_readout(&self) -> KoopmanModel {
        let mut fitted = self.clone();
        fitted.ltr = fitted.ltr.map(|l| l.uncalibrated());
        fitted
    }

    /// The linear interpolation of eq. (29) between `self` (K_L) and `upper` (K_U) with weight
    /// `w` = (alpha_f - alpha_f,L,min) / (alpha_f,U,min - alpha_f,L,min): K_L + w (K_U - K_L).
    /// `None` when the two models do not share the basis, only one has an LTR read-out or
    /// their read-outs' axle-load sensitivities differ.
    pub fn blend(&self, upper: &KoopmanModel, w: f64) -> Option<KoopmanModel> {
        let kappa = |m: &KoopmanModel| m.ltr.as_ref().map(|l| l.load_sensitivity);
        if self.basis != upper.basis || kappa(self) != kappa(upper) {
            return None;
        }
        let ltr = match (&self.ltr, &upper.ltr) {
            (Some(l), Some(u)) => Some(l.blend(u, w)),
            _ => None,
        };
        let mut meta = self.meta.clone();
        meta.method = Method::Interpolated;
        meta.note = format!(
            "eq. (29) blend, w = {w:?}, of {} CR {} and {} CR {}",
            self.meta.method, self.meta.cr, upper.meta.method, upper.meta.cr
        );
        Some(KoopmanModel {
            basis: self.basis.clone(),
            a: mix(&self.a, &upper.a, w),
            b: mix(&self.b, &upper.b, w),
            n: mix_all(&self.n, &upper.n, w),
            ltr,
            meta,
        })
    }

    /// `Err(reason)` unless the matrices have the dimensions of the basis and are finite.
    pub fn check_shape(&self) -> Result<(), String> {
        let nz = self.basis.nz();
        let expected = if self.basis.has_roll() { NZ_ROLL } else { NZ };
        if nz != expected {
            return Err(format!(
                "the lifted state has {nz} entries, expected {expected}"
            ));
        }
        let check = |name: &str, m: &DMatrix<f64>, r: usize, c: usize| {
            if m.shape() != (r, c) {
                return Err(format!(
                    "{name} is {}x{}, expected {r}x{c}",
                    m.nrows(),
                    m.ncols()
                ));
            }
            match m.iter().position(|v| !v.is_finite()) {
                Some(i) => Err(format!("{name} has a non-finite entry at index {i}")),
                None => Ok(()),
            }
        };
        check("A", &self.a, nz, nz)?;
        check("B", &self.b, nz, NU)?;
        if self.n.len() != nz {
            return Err(format!("N has {} entries, expected {nz}", self.n.len()));
        }
        for (j, nj) in self.n.iter().enumerate() {
            check(&format!("N[{j}]"), nj, nz, NU)?;
        }
        if let Some(l) = &self.ltr {
            l.check_load_sensitivity()?;
            l.check_calibration()?;
            check("C_L", &l.c, 2, nz)?;
            check("D_L", &l.d, 2, NU)?;
            if l.e.len() != nz {
                return Err(format!("E has {} entries, expected {nz}", l.e.len()));
            }
            for (j, ej) in l.e.iter().enumerate() {
                check(&format!("E[{j}]"), ej, 2, NU)?;
            }
        }
        Ok(())
    }
}

/// (exp(A dt), int_0^dt exp(A s) ds) of a square matrix via the augmented-matrix exponential.
pub fn discretize(a: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let mut m = DMatrix::zeros(2 * n, 2 * n);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    m.view_mut((0, n), (n, n))
        .copy_from(&(DMatrix::identity(n, n) * dt));
    let e = m.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, n)).into_owned(),
    )
}
