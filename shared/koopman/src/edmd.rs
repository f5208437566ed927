//! Bilinear EDMD, eqs. (10)-(16): least squares K* = Q P^+ over the snapshot library, solved
//! from column-scaled normal equations by Cholesky (never an explicit inverse).
//!
//! Regressors p (eq. (16) without the duplicate columns, see [`super::model`]):
//! `[Phi (70), Phi[1..] a_x (69), Phi[1..] delta_f (69), a_x, delta_f]`, [`NP`] = 210.
//! Targets q = dz/dt = [x', y', dPhi/dxi * f(xi, zeta)] (exact time derivatives, eq. (9)).
//!
//! On the roll plant (issue #21) the observables after [x, y] are Phi and, for a basis with roll
//! coordinates, (s_phi, s_p): the regressors are built from all of them the same way (216 with
//! roll coordinates). A second least squares, with the snapshots' front and rear transfer as
//! targets, gives the LTR read-out ([`super::model::LtrReadout`]); it takes only the snapshots
//! with every wheel on the ground (|LTR| < 1), since the plant caps the LTR at +-1 past a lift,
//! and only the regressors without the acceleration ([`readout_columns`]): the transfer relative
//! to the static axle loads is the lateral one, and the acceleration's share of the LTR is the
//! axle-load term `1 + kappa a_x` the bound carries exactly. Fitted with them, the read-out's
//! acceleration terms, extrapolated past the data's acceleration range, promise that braking
//! lowers the transfer, and the KMPC brakes into a wheel lift (docs/rollover.md).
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
/// The regressors of the LTR read-out among [`regressors_into`]'s for `observables`
/// observables: `[w, w[1..] delta_f, delta_f]`, every one without the acceleration (its
/// coefficients in the read-out are zero).
pub fn readout_columns(observables: usize) -> impl Iterator<Item = usize> + Clone {
    let nw = observables;
    (0..nw)
        .chain(2 * nw - 1..3 * nw - 2)
        .chain(std::iter::once(regressor_count(nw) - 1))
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
    /// The plant's axle-load sensitivity to the commanded acceleration `[kappa_f, kappa_r]`
    /// ([`kmpc_vehicle::params::VehicleParams::axle_load_sensitivity`]): the read-out fits
    /// the transfer `LTR_i (1 + kappa_i a_x)` ([`crate::model::LtrReadout`]).
    pub load_sensitivity: [f64; 2],
}

impl RollSnapshot {
    /// `[phi, p, phi', p', LTR_front, LTR_rear, kappa_f, kappa_r]`.
    pub fn values(&self) -> impl Iterator<Item = &f64> {
        self.state
            .iter()
            .chain(&self.rate)
            .chain(&self.ltr)
            .chain(&self.load_sensitivity)
    }
}

impl Snapshot {
    /// The snapshot's numbers, all of which must be finite.
    fn values(&self) -> impl Iterator<Item = &f64> {
        let roll = self.roll.iter().flat_map(RollSnapshot::values);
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
    /// A regressor of the LTR read-out ([`readout_columns`]) is identically zero over the
    /// snapshots with every wheel on the ground, the only ones the read-out is fitted on.
    #[error("regressor {index} is zero in every snapshot with every wheel on the ground; the LTR read-out's data do not excite it")]
    DeadReadoutRegressor {
        /// Column index in the regressor layout (of [`regressors_into`]).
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
}

impl Accumulator {
    /// Empty sums of `regressors` regressors and `targets` targets.
    pub fn new(regressors: usize, targets: usize) -> Self {
        Self {
            g: DMatrix::zeros(regressors, regressors),
            c: DMatrix::zeros(regressors, targets),
            qq: vec![0.0; targets],
            count: 0,
            pt: DMatrix::zeros(regressors, CHUNK),
            qt: DMatrix::zeros(targets, CHUNK),
            in_chunk: 0,
        }
    }

    /// Adds one sample: `fill` writes its regressors and its targets.
    pub fn push(&mut self, fill: impl FnOnce(&mut [f64], &mut [f64])) {
        let k = self.in_chunk;
        let (mut p, mut q) = (self.pt.column_mut(k), self.qt.column_mut(k));
        fill(p.as_mut_slice(), q.as_mut_slice());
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

    /// Number of samples added.
    pub fn count(&self) -> usize {
        self.count
    }
}

/// True when every wheel of the snapshot is on the ground (|LTR| < 1 on both axles): only those
/// snapshots fit the LTR read-out. Past a lift the plant caps the LTR at +-1, and the bound
/// needs the slope below it, not an average flattened by the cap.
fn on_the_ground(r: &RollSnapshot) -> bool {
    r.ltr.iter().all(|l| l.abs() < 1.0)
}

/// Fits the bilinear model (15) to `snapshots` (eqs. (11)-(14)) with a ridge term `ridge` on
/// the unit-diagonal scaled normal equations, and with roll data also the LTR read-out (on the
/// snapshots with every wheel on the ground). `meta` receives the report fields.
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
    let kappa = snapshots[0].roll.map_or([0.0; 2], |r| r.load_sensitivity);
    let (nz, np) = (basis.nz(), regressor_count(basis.observables()));
    let mut dynamics = Accumulator::new(np, nz);
    let readout_cols = readout_columns(basis.observables());
    let mut readout = Accumulator::new(readout_cols.clone().count(), if ltr { 2 } else { 0 });
    for (index, s) in snapshots.iter().enumerate() {
        if !s.values().all(|v| v.is_finite()) {
            return Err(FitError::NonFinite { index });
        }
        check_roll(basis, ltr, kappa, index, s)?;
        let mut z = [0.0; NZ_ROLL];
        let roll = s.roll.map_or([0.0; NROLL], |r| r.state);
        basis.lift_with_roll_into(&s.xi, roll, &mut z[..nz]);
        let mut regressors = [0.0; regressor_count(NZ_ROLL - PHI0)];
        regressors_into(&z[PHI0..nz], &s.u, &mut regressors[..np]);
        dynamics.push(|p, q| {
            p.copy_from_slice(&regressors[..np]);
            basis.lift_derivative_into(&s.xi, &s.xi_dot, q);
            if let Some(r) = s.roll {
                basis.roll_derivative_into(r.rate, q);
            }
        });
        if let Some(r) = s.roll.filter(on_the_ground) {
            readout.push(|p, q| {
                for (p, col) in p.iter_mut().zip(readout_cols.clone()) {
                    *p = regressors[col];
                }
                q.copy_from_slice(&transfer(&r.ltr, r.load_sensitivity, s.u[0]));
            });
        }
        if index % 4096 == 4095 {
            progress(index + 1);
        }
    }
    progress(snapshots.len());
    let (k, condition, residual) = solve(&mut dynamics, ridge)?;
    // The physical rates' rows: x, y, then the linear terms of r, V, psi, U.
    meta.fit_residual = std::array::from_fn(|i| match i {
        0 | 1 => residual[i],
        _ => residual[PHI0 + basis.linear_term(i - 2)],
    });
    let k_ltr = if ltr {
        if readout.count() == 0 {
            return Err(FitError::RollMismatch {
                index: 0,
                reason: "no snapshot keeps every wheel on the ground: the LTR read-out has no data",
            });
        }
        let (k_steer, _, ltr_residual) = solve(&mut readout, ridge).map_err(|e| match e {
            FitError::DeadRegressor { index } => FitError::DeadReadoutRegressor {
                index: readout_cols.clone().nth(index).unwrap_or(index),
            },
            e => e,
        })?;
        let mut k_ltr = DMatrix::zeros(np, 2);
        for (row, col) in readout_cols.enumerate() {
            k_ltr.row_mut(col).copy_from(&k_steer.row(row));
        }
        let roll_rate = |c: usize| basis.roll_index(c).map_or(0.0, |i| residual[i]);
        meta.roll_fit_residual =
            Some([roll_rate(0), roll_rate(1), ltr_residual[0], ltr_residual[1]]);
        Some(k_ltr)
    } else {
        None
    };
    meta.samples = dynamics.count;
    meta.ridge = ridge;
    meta.condition = condition;
    Ok(assemble(
        basis,
        &k,
        k_ltr.as_ref().map(|k| (k, kappa)),
        meta,
    ))
}

/// The read-out's target: the transfer `LTR_i (1 + kappa_i a_x)`, each axle's load difference
/// relative to its static load scaled to the axle load at the commanded acceleration (see
/// [`crate::model::LtrReadout`]).
fn transfer(ltr: &[f64; 2], kappa: [f64; 2], a_x: f64) -> [f64; 2] {
    std::array::from_fn(|i| ltr[i] * (1.0 + kappa[i] * a_x))
}

/// `Err` unless snapshot `index` has roll data exactly when the first one does (`ltr`), with
/// the first one's axle-load sensitivity (`kappa`), and whenever the basis has roll
/// coordinates, and rolls only when the basis has them.
fn check_roll(
    basis: &MonomialBasis,
    ltr: bool,
    kappa: [f64; 2],
    index: usize,
    s: &Snapshot,
) -> Result<(), FitError> {
    let reason = match s.roll {
        Some(_) if !ltr => "roll data in a library whose first snapshot has none",
        Some(r) if r.load_sensitivity != kappa => {
            "an axle-load sensitivity other than the first snapshot's"
        }
        None if ltr => "no roll data in a library whose first snapshot has it",
        None if basis.has_roll() => {
            "the basis has roll coordinates but the snapshot has no roll data"
        }
        Some(r) if !basis.has_roll() && r.state.iter().chain(&r.rate).any(|v| *v != 0.0) => {
            "the body rolls but the basis has no roll coordinates"
        }
        _ => return Ok(()),
    };
    Err(FitError::RollMismatch { index, reason })
}

/// Solves the accumulated normal equations: K^T (regressors x targets), the condition number
/// of the column-scaled regressor matrix and each target's relative RMS residual
/// `sqrt(q.q - 2 k.c + k^T G k) / ||q||`.
pub fn solve(acc: &mut Accumulator, ridge: f64) -> Result<(DMatrix<f64>, f64, Vec<f64>), FitError> {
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
    let residual = (0..targets)
        .map(|o| {
            let k = kt.column(o);
            let rss = acc.qq[o] - 2.0 * k.dot(&c.column(o)) + (&g * k).dot(&k);
            if acc.qq[o] > 0.0 {
                (rss.max(0.0) / acc.qq[o]).sqrt()
            } else {
                0.0
            }
        })
        .collect();
    Ok((kt, condition, residual))
}

/// Splits K (given as K^T, regressors x targets) into A, B and N of eq. (15), and the LTR
/// read-out from `kt_ltr` (regressors x 2, and the axle-load sensitivity) when given.
fn assemble(
    basis: &MonomialBasis,
    kt: &DMatrix<f64>,
    kt_ltr: Option<(&DMatrix<f64>, [f64; 2])>,
    meta: TrainingMeta,
) -> KoopmanModel {
    let (a, b, n) = split(kt, basis.nz(), basis.observables());
    let ltr = kt_ltr.map(|(kt, load_sensitivity)| {
        let (c, d, e) = split(kt, basis.nz(), basis.observables());
        LtrReadout {
            c,
            d,
            e,
            load_sensitivity,
            calibration: [1.0; 2],
        }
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

/// The coefficients of each target (a column of K^T over the regressors of `nw` observables) as
/// a row of a state matrix over z (`nz` wide), a control matrix and bilinear terms: `(A, B, N)`
/// with one row per target. x, y and the constant's products are not regressors: their entries
/// stay zero.
fn split(
    kt: &DMatrix<f64>,
    nz: usize,
    nw: usize,
) -> (DMatrix<f64>, DMatrix<f64>, Vec<DMatrix<f64>>) {
    let (np, targets) = kt.shape();
    let mut a = DMatrix::zeros(targets, nz);
    let mut b = DMatrix::zeros(targets, NU);
    let mut n = vec![DMatrix::zeros(targets, NU); nz];
    for o in 0..targets {
        for t in 0..nw {
            a[(o, PHI0 + t)] = kt[(t, o)];
        }
        for t in 1..nw {
            n[PHI0 + t][(o, 0)] = kt[(nw + t - 1, o)];
            n[PHI0 + t][(o, 1)] = kt[(2 * nw - 1 + t - 1, o)];
        }
        b[(o, 0)] = kt[(np - 2, o)];
        b[(o, 1)] = kt[(np - 1, o)];
    }
    (a, b, n)
}
