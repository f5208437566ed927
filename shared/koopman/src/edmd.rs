//! Bilinear EDMD, eqs. (10)-(16): least squares K* = Q P^+ over the snapshot library, solved
//! from column-scaled normal equations by Cholesky (never an explicit inverse).
//!
//! Regressors p (eq. (16) without the duplicate columns, see [`super::model`]):
//! `[Phi (70), Phi[1..] a_x (69), Phi[1..] delta_f (69), a_x, delta_f]`, [`NP`] = 210.
//! Targets q = dz/dt = [x', y', dPhi/dxi * f(xi, zeta)] (exact time derivatives, eq. (9)).
//!
//! The normal equations G k = c with G = P^T P, c = P^T Q are accumulated chunk by chunk in a
//! fixed order on one thread, so the same snapshots give the same bits on every run on the same
//! machine (the blocked matrix product picks its kernel by CPU features, and libm's sin/atan may
//! differ between platforms, so bit-identity across different machines is not promised).

use super::basis::{MonomialBasis, NPHI, NZ, PHI0};
use super::model::{KoopmanModel, TrainingMeta, NU};
use kmpc_vehicle::vehicle::{Control, State, AX, DELTA};
use nalgebra::{Cholesky, DMatrix};

/// Number of regressors: 70 + 69 + 69 + 2.
pub const NP: usize = NPHI + 2 * (NPHI - 1) + NU;
/// Snapshots folded into G per matrix product.
const CHUNK: usize = 512;

/// One snapshot pair of eq. (10): state, control and the exact state derivative f(xi, zeta).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// State xi.
    pub xi: State,
    /// Control zeta = [a_x, delta_f].
    pub u: Control,
    /// State derivative f(xi, zeta) of eq. (3).
    pub xi_dot: State,
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// The library is empty.
    #[error("no training snapshots")]
    NoSamples,
    /// A snapshot holds NaN or infinity.
    #[error("snapshot {index} is not finite")]
    NonFinite {
        /// Index of the snapshot.
        index: usize,
    },
    /// A regressor column is identically zero (e.g. CR = 0 makes the control columns vanish).
    #[error("regressor {index} is zero in every snapshot; the data do not excite it")]
    DeadRegressor {
        /// Column index in the regressor layout.
        index: usize,
    },
    /// The scaled normal equations are not numerically positive definite.
    #[error("the regressors are linearly dependent (condition number {condition:.3e}); add a ridge term or more varied data")]
    Singular {
        /// Condition number of the scaled regressor matrix.
        condition: f64,
    },
}

/// Writes the regressor vector p of eq. (16) (duplicates dropped) for lifted Phi and control u.
pub fn regressors_into(phi: &[f64], u: &Control, p: &mut [f64]) {
    let (ax, delta) = (u[AX], u[DELTA]);
    p[..NPHI].copy_from_slice(&phi[..NPHI]);
    for t in 1..NPHI {
        p[NPHI + t - 1] = phi[t] * ax;
        p[2 * NPHI - 1 + t - 1] = phi[t] * delta;
    }
    p[NP - 2] = ax;
    p[NP - 1] = delta;
}

/// Running sums of the normal equations: G = P^T P, c = P^T Q and the squared norms of the
/// target rows. Snapshots are buffered column-wise in chunks and folded in by matrix products
/// (nalgebra's blocked dgemm); single-threaded, so the sums are reproducible on a given machine.
#[derive(Debug, Clone)]
pub struct Accumulator {
    g: DMatrix<f64>,
    c: DMatrix<f64>,
    qq: [f64; NZ],
    count: usize,
    pt: DMatrix<f64>,
    qt: DMatrix<f64>,
    in_chunk: usize,
}

impl Default for Accumulator {
    fn default() -> Self {
        Self {
            g: DMatrix::zeros(NP, NP),
            c: DMatrix::zeros(NP, NZ),
            qq: [0.0; NZ],
            count: 0,
            pt: DMatrix::zeros(NP, CHUNK),
            qt: DMatrix::zeros(NZ, CHUNK),
            in_chunk: 0,
        }
    }
}

impl Accumulator {
    /// Adds one snapshot, lifted with `basis`.
    pub fn add(&mut self, basis: &MonomialBasis, s: &Snapshot) {
        let mut phi = [0.0; NPHI];
        basis.phi_into(&s.xi, &mut phi);
        let k = self.in_chunk;
        regressors_into(&phi, &s.u, self.pt.column_mut(k).as_mut_slice());
        basis.lift_derivative_into(&s.xi, &s.xi_dot, self.qt.column_mut(k).as_mut_slice());
        self.in_chunk += 1;
        self.count += 1;
        if self.in_chunk == CHUNK {
            self.flush();
        }
    }

    /// Folds the pending chunk into the sums: G += P_c P_c^T, c += P_c Q_c^T.
    fn flush(&mut self) {
        let nb = self.in_chunk;
        if nb == 0 {
            return;
        }
        let p = self.pt.columns(0, nb);
        let q = self.qt.columns(0, nb);
        self.g.gemm(1.0, &p, &p.transpose(), 1.0);
        self.c.gemm(1.0, &p, &q.transpose(), 1.0);
        for col in q.column_iter() {
            for (s, v) in self.qq.iter_mut().zip(col.iter()) {
                *s += v * v;
            }
        }
        self.in_chunk = 0;
    }

    /// Number of snapshots added.
    pub fn count(&self) -> usize {
        self.count
    }
}

/// Result of a fit besides the matrices: conditioning and residuals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitReport {
    /// Condition number of the column-scaled regressor matrix.
    pub condition: f64,
    /// Relative RMS residual of the physical state rates (x, y, r, V, psi, U).
    pub fit_residual: [f64; 6],
}

/// Fits the bilinear model (15) to `snapshots` (eqs. (11)-(14)) with a ridge term `ridge` on
/// the unit-diagonal scaled normal equations. `meta` receives the report fields.
pub fn fit(
    basis: &MonomialBasis,
    snapshots: &[Snapshot],
    ridge: f64,
    mut meta: TrainingMeta,
    progress: &mut dyn FnMut(usize),
) -> Result<KoopmanModel, FitError> {
    if snapshots.is_empty() {
        return Err(FitError::NoSamples);
    }
    let mut acc = Accumulator::default();
    for (index, s) in snapshots.iter().enumerate() {
        if !(s.xi.iter().chain(s.u.iter()).chain(s.xi_dot.iter())).all(|v| v.is_finite()) {
            return Err(FitError::NonFinite { index });
        }
        acc.add(basis, s);
        if index % 4096 == 4095 {
            progress(index + 1);
        }
    }
    progress(snapshots.len());
    let (k, report) = solve(basis, &mut acc, ridge)?;
    meta.samples = acc.count;
    meta.ridge = ridge;
    meta.condition = report.condition;
    meta.fit_residual = report.fit_residual;
    Ok(assemble(basis, &k, meta))
}

/// Solves the accumulated normal equations; returns K^T (NP x NZ) and the report.
pub fn solve(
    basis: &MonomialBasis,
    acc: &mut Accumulator,
    ridge: f64,
) -> Result<(DMatrix<f64>, FitReport), FitError> {
    acc.flush();
    // Symmetrise from the upper triangle (the product may round G_ij and G_ji differently).
    let g = DMatrix::from_fn(NP, NP, |i, j| acc.g[(i.min(j), i.max(j))]);
    let c = &acc.c;
    // Column scaling D = diag(1 / ||P_i||): D G D has a unit diagonal.
    let mut d = vec![0.0; NP];
    for (i, di) in d.iter_mut().enumerate() {
        if g[(i, i)] <= 0.0 {
            return Err(FitError::DeadRegressor { index: i });
        }
        *di = 1.0 / g[(i, i)].sqrt();
    }
    let mut gs = DMatrix::from_fn(NP, NP, |i, j| d[i] * g[(i, j)] * d[j]);
    for i in 0..NP {
        gs[(i, i)] += ridge;
    }
    let eig = gs.symmetric_eigenvalues();
    let (lmin, lmax) = eig.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &l| {
        (lo.min(l), hi.max(l))
    });
    let condition = if lmin > 0.0 {
        (lmax / lmin).sqrt()
    } else {
        f64::INFINITY
    };
    let chol = Cholesky::new(gs).ok_or(FitError::Singular { condition })?;
    let rhs = DMatrix::from_fn(NP, NZ, |i, o| d[i] * c[(i, o)]);
    let ks = chol.solve(&rhs);
    let kt = DMatrix::from_fn(NP, NZ, |i, o| d[i] * ks[(i, o)]);
    // Residual sum of squares per target row: q.q - 2 k.c + k^T G k.
    let rows = [
        0,
        1,
        PHI0 + basis.linear_term(0),
        PHI0 + basis.linear_term(1),
        PHI0 + basis.linear_term(2),
        PHI0 + basis.linear_term(3),
    ];
    let mut fit_residual = [0.0; 6];
    for (out, &o) in fit_residual.iter_mut().zip(&rows) {
        let k = kt.column(o);
        let rss = acc.qq[o] - 2.0 * k.dot(&c.column(o)) + (&g * k).dot(&k);
        *out = if acc.qq[o] > 0.0 {
            (rss.max(0.0) / acc.qq[o]).sqrt()
        } else {
            0.0
        };
    }
    Ok((
        kt,
        FitReport {
            condition,
            fit_residual,
        },
    ))
}

/// Splits K (given as K^T, NP x NZ) into A, B and N of eq. (15).
fn assemble(basis: &MonomialBasis, kt: &DMatrix<f64>, meta: TrainingMeta) -> KoopmanModel {
    let mut a = DMatrix::zeros(NZ, NZ);
    let mut b = DMatrix::zeros(NZ, NU);
    let mut n = vec![DMatrix::zeros(NZ, NU); NZ];
    for o in 0..NZ {
        for t in 0..NPHI {
            a[(o, PHI0 + t)] = kt[(t, o)];
        }
        for t in 1..NPHI {
            n[PHI0 + t][(o, 0)] = kt[(NPHI + t - 1, o)];
            n[PHI0 + t][(o, 1)] = kt[(2 * NPHI - 1 + t - 1, o)];
        }
        b[(o, 0)] = kt[(NP - 2, o)];
        b[(o, 1)] = kt[(NP - 1, o)];
    }
    KoopmanModel {
        basis: basis.clone(),
        a,
        b,
        n,
        meta,
    }
}
