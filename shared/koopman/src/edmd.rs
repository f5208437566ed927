//! Bilinear EDMD, eqs. (10)-(16): least squares K* = Q P^+ over the snapshot library, solved
//! from column-scaled normal equations by Cholesky (never an explicit inverse).
//!
//! Regressors p (eq. (16) without the duplicate columns, see [`super::model`]):
//! `[Phi (70), Phi[1..] a_x (69), Phi[1..] delta_f (69), a_x, delta_f]`, [`NP`] = 210.
//! Targets q = dz/dt = [x', y', dPhi/dxi * f(xi, zeta)] (exact time derivatives, eq. (9)).
//!
//! On the roll plant (issue #21) the observables after [x, y] are Phi and, for a basis with roll
//! coordinates, (s_phi, s_p): the regressors are built from all of them the same way (216 with
//! roll coordinates), and two more targets, the snapshot's front and rear LTR, give the LTR
//! read-out ([`super::model::LtrReadout`]) from the same normal equations.
//!
//! The normal equations G k = c with G = P^T P, c = P^T Q are accumulated chunk by chunk in a
//! fixed order on one thread, so the same snapshots give the same bits on every run on the same
//! machine (the blocked matrix product picks its kernel by CPU features, and libm's sin/atan may
//! differ between platforms, so bit-identity across different machines is not promised).

use super::basis::{MonomialBasis, NPHI, NROLL, NZ_ROLL, PHI0};
use super::model::{KoopmanModel, LtrReadout, TrainingMeta, NU};
use kmpc_vehicle::vehicle::{Control, State, AX, DELTA};
use nalgebra::{Cholesky, DMatrix};

/// Number of regressors of the planar basis: 70 + 69 + 69 + 2.
pub const NP: usize = regressor_count(NPHI);

/// Number of regressors of `observables` observables after [x, y] (the constant among them):
/// `[w, w[1..] a_x, w[1..] delta_f, a_x, delta_f]`.
pub const fn regressor_count(observables: usize) -> usize {
    observables + 2 * (observables - 1) + NU
}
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
    /// On the roll plant: its roll states, their rates and the LTRs; `None` on the planar plant.
    pub roll: Option<RollSnapshot>,
}

/// The roll plant's part of a snapshot (issue #21).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollSnapshot {
    /// `[phi, p]` (zero on the quasi-static plant).
    pub state: [f64; NROLL],
    /// `[phi', p']`.
    pub rate: [f64; NROLL],
    /// The load transfer ratios `[front, rear]` at the snapshot's state and control.
    pub ltr: [f64; 2],
}

impl Snapshot {
    /// The snapshot's numbers, all of which must be finite.
    fn values(&self) -> impl Iterator<Item = &f64> {
        let roll = self
            .roll
            .iter()
            .flat_map(|r| r.state.iter().chain(&r.rate).chain(&r.ltr));
        self.xi
            .iter()
            .chain(self.u.iter())
            .chain(&self.xi_dot)
            .chain(roll)
    }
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
    /// The snapshots do not fit the basis: roll data and roll coordinates must come together.
    #[error("snapshot {index}: {reason}")]
    RollMismatch {
        /// Index of the snapshot.
        index: usize,
        /// What does not fit.
        reason: &'static str,
    },
    /// The scaled normal equations are not numerically positive definite.
    #[error("the regressors are linearly dependent (condition number {condition:.3e}); add a ridge term or more varied data")]
    Singular {
        /// Condition number of the scaled regressor matrix.
        condition: f64,
    },
}

/// Writes the regressor vector p of eq. (16) (duplicates dropped) for the observables `w`
/// (Phi, then any roll coordinates; `w[0]` is the constant) and control u into `p` (length
/// [`regressor_count`] of `w.len()`).
pub fn regressors_into(w: &[f64], u: &Control, p: &mut [f64]) {
    let (ax, delta, nw) = (u[AX], u[DELTA], w.len());
    let np = regressor_count(nw);
    p[..nw].copy_from_slice(w);
    for t in 1..nw {
        p[nw + t - 1] = w[t] * ax;
        p[2 * nw - 1 + t - 1] = w[t] * delta;
    }
    p[np - 2] = ax;
    p[np - 1] = delta;
}

/// Running sums of the normal equations: G = P^T P, c = P^T Q and the squared norms of the
/// target rows. Snapshots are buffered column-wise in chunks and folded in by matrix products
/// (nalgebra's blocked dgemm); single-threaded, so the sums are reproducible on a given machine.
#[derive(Debug, Clone)]
pub struct Accumulator {
    g: DMatrix<f64>,
    c: DMatrix<f64>,
    qq: Vec<f64>,
    count: usize,
    pt: DMatrix<f64>,
    qt: DMatrix<f64>,
    in_chunk: usize,
    /// Targets: the lifted rates, then the two LTRs when the read-out is fitted.
    nz: usize,
    ltr: bool,
}

impl Accumulator {
    /// Empty sums for `basis`, with the LTR targets when `ltr` (roll data).
    pub fn new(basis: &MonomialBasis, ltr: bool) -> Self {
        let (np, nz) = (regressor_count(basis.observables()), basis.nz());
        let targets = nz + if ltr { 2 } else { 0 };
        Self {
            g: DMatrix::zeros(np, np),
            c: DMatrix::zeros(np, targets),
            qq: vec![0.0; targets],
            count: 0,
            pt: DMatrix::zeros(np, CHUNK),
            qt: DMatrix::zeros(targets, CHUNK),
            in_chunk: 0,
            nz,
            ltr,
        }
    }

    /// Adds one snapshot, lifted with `basis` (its roll part must be there exactly when the
    /// accumulator fits the LTRs; [`fit`] checks).
    pub fn add(&mut self, basis: &MonomialBasis, s: &Snapshot) {
        let mut z = [0.0; NZ_ROLL];
        let roll = s.roll.map_or([0.0; NROLL], |r| r.state);
        basis.lift_with_roll_into(&s.xi, roll, &mut z[..self.nz]);
        let k = self.in_chunk;
        regressors_into(
            &z[PHI0..self.nz],
            &s.u,
            self.pt.column_mut(k).as_mut_slice(),
        );
        let mut q = self.qt.column_mut(k);
        let q = q.as_mut_slice();
        basis.lift_derivative_into(&s.xi, &s.xi_dot, q);
        if let Some(r) = s.roll {
            basis.roll_derivative_into(r.rate, q);
            if self.ltr {
                q[self.nz..].copy_from_slice(&r.ltr);
            }
        }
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
    /// With roll data: that of phi', p' (0 without roll coordinates) and the two LTRs.
    pub roll_fit_residual: Option<[f64; 4]>,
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
    let ltr = snapshots[0].roll.is_some();
    if basis.has_roll() && !ltr {
        return Err(FitError::RollMismatch {
            index: 0,
            reason: "the basis has roll coordinates but the snapshot has no roll data",
        });
    }
    let mut acc = Accumulator::new(basis, ltr);
    for (index, s) in snapshots.iter().enumerate() {
        if !s.values().all(|v| v.is_finite()) {
            return Err(FitError::NonFinite { index });
        }
        check_roll(basis, ltr, index, s)?;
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
    meta.roll_fit_residual = report.roll_fit_residual;
    Ok(assemble(basis, &k, ltr, meta))
}

/// `Err` unless snapshot `index` has roll data exactly when the first one does (`ltr`), and
/// rolls only when the basis has roll coordinates.
fn check_roll(
    basis: &MonomialBasis,
    ltr: bool,
    index: usize,
    s: &Snapshot,
) -> Result<(), FitError> {
    let reason = match s.roll {
        Some(_) if !ltr => "roll data in a library whose first snapshot has none",
        None if ltr => "no roll data in a library whose first snapshot has it",
        Some(r) if !basis.has_roll() && r.state.iter().chain(&r.rate).any(|v| *v != 0.0) => {
            "the body rolls but the basis has no roll coordinates"
        }
        _ => return Ok(()),
    };
    Err(FitError::RollMismatch { index, reason })
}

/// Solves the accumulated normal equations; returns K^T (regressors x targets) and the report.
pub fn solve(
    basis: &MonomialBasis,
    acc: &mut Accumulator,
    ridge: f64,
) -> Result<(DMatrix<f64>, FitReport), FitError> {
    acc.flush();
    let (np, targets) = acc.c.shape();
    // Symmetrise from the upper triangle (the product may round G_ij and G_ji differently).
    let g = DMatrix::from_fn(np, np, |i, j| acc.g[(i.min(j), i.max(j))]);
    let c = &acc.c;
    // Column scaling D = diag(1 / ||P_i||): D G D has a unit diagonal.
    let mut d = vec![0.0; np];
    for (i, di) in d.iter_mut().enumerate() {
        if g[(i, i)] <= 0.0 {
            return Err(FitError::DeadRegressor { index: i });
        }
        *di = 1.0 / g[(i, i)].sqrt();
    }
    let mut gs = DMatrix::from_fn(np, np, |i, j| d[i] * g[(i, j)] * d[j]);
    for i in 0..np {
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
    let rhs = DMatrix::from_fn(np, targets, |i, o| d[i] * c[(i, o)]);
    let ks = chol.solve(&rhs);
    let kt = DMatrix::from_fn(np, targets, |i, o| d[i] * ks[(i, o)]);
    // Relative RMS residual of target row o: sqrt(q.q - 2 k.c + k^T G k) / ||q||.
    let residual = |o: usize| {
        let k = kt.column(o);
        let rss = acc.qq[o] - 2.0 * k.dot(&c.column(o)) + (&g * k).dot(&k);
        if acc.qq[o] > 0.0 {
            (rss.max(0.0) / acc.qq[o]).sqrt()
        } else {
            0.0
        }
    };
    let rows = [
        0,
        1,
        PHI0 + basis.linear_term(0),
        PHI0 + basis.linear_term(1),
        PHI0 + basis.linear_term(2),
        PHI0 + basis.linear_term(3),
    ];
    let fit_residual = rows.map(residual);
    let roll_rate = |c: usize| basis.roll_index(c).map_or(0.0, residual);
    let roll_fit_residual = acc.ltr.then(|| {
        let nz = acc.nz;
        [roll_rate(0), roll_rate(1), residual(nz), residual(nz + 1)]
    });
    Ok((
        kt,
        FitReport {
            condition,
            fit_residual,
            roll_fit_residual,
        },
    ))
}

/// Splits K (given as K^T, regressors x targets) into A, B and N of eq. (15), and the LTR
/// read-out from the two last targets when `ltr`.
fn assemble(
    basis: &MonomialBasis,
    kt: &DMatrix<f64>,
    ltr: bool,
    meta: TrainingMeta,
) -> KoopmanModel {
    let (nz, nw) = (basis.nz(), basis.observables());
    let np = regressor_count(nw);
    // Target `o` as the row of a state matrix (over z), a control matrix and bilinear terms.
    let split = |o: usize, a: &mut [f64], b: &mut [f64; NU], n: &mut [[f64; NU]]| {
        for t in 0..nw {
            a[PHI0 + t] = kt[(t, o)];
        }
        for t in 1..nw {
            n[PHI0 + t] = [kt[(nw + t - 1, o)], kt[(2 * nw - 1 + t - 1, o)]];
        }
        *b = [kt[(np - 2, o)], kt[(np - 1, o)]];
    };
    let rows = |count: usize, first: usize| {
        let mut a = DMatrix::zeros(count, nz);
        let mut b = DMatrix::zeros(count, NU);
        let mut n = vec![DMatrix::zeros(count, NU); nz];
        let (mut row, mut bi, mut ni) = (vec![0.0; nz], [0.0; NU], vec![[0.0; NU]; nz]);
        for i in 0..count {
            split(first + i, &mut row, &mut bi, &mut ni);
            for j in 0..nz {
                a[(i, j)] = row[j];
                n[j][(i, 0)] = ni[j][0];
                n[j][(i, 1)] = ni[j][1];
            }
            b[(i, 0)] = bi[0];
            b[(i, 1)] = bi[1];
        }
        (a, b, n)
    };
    let (a, b, n) = rows(nz, 0);
    let ltr = ltr.then(|| {
        let (c, d, e) = rows(2, nz);
        LtrReadout { c, d, e }
    });
    KoopmanModel {
        basis: basis.clone(),
        a,
        b,
        n,
        ltr,
        meta,
    }
}
