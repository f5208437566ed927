//! The solver object: problem data and every work vector, sized once in [`Solver::new`];
//! `set_*` methods validate and copy data in; [`Solver::solve`] only reuses the buffers.

use crate::cholesky;
use crate::dot::dot;
use crate::error::{DataError, SettingsError};
use crate::ldl::Ldl;
use crate::settings::Settings;
use crate::types::{Active, ConstraintId, Side, Status};

/// Dense dual active-set solver for
/// `min 1/2 x'Hx + f'x  s.t.  lb <= x <= ub,  bl <= A x <= bu`, `H` symmetric positive definite.
///
/// Storage is row-major: `H[i*n + j]`, `A[i*n + j]` (row `i` of `A` contiguous). Sides may be
/// `+-inf`; `bl_i == bu_i` (or `lb_i == ub_i`) is an equality, always kept in the working set.
///
/// Multiplier convention (signed): at the solution
/// `H x + f + A' y_rows + y_bounds = 0`, with `y >= 0` at an upper side, `y <= 0` at a lower
/// side, `y` free at an equality and `y = 0` for a constraint outside the working set.
#[derive(Debug, Clone)]
pub struct Solver {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) settings: Settings,
    /// Upper-triangular factor `R` of `H + eps I = R'R` (row-major, stride n).
    pub(crate) r: Vec<f64>,
    pub(crate) has_factor: bool,
    /// The working set's rows `m_k` and its LDL' factor match the current `H` and `A`, so a
    /// `Start::Previous` solve keeps them instead of rebuilding (cleared by `set_hessian*`,
    /// `set_rows`).
    pub(crate) rows_current: bool,
    pub(crate) f: Vec<f64>,
    pub(crate) lb: Vec<f64>,
    pub(crate) ub: Vec<f64>,
    pub(crate) a: Vec<f64>,
    pub(crate) bl: Vec<f64>,
    pub(crate) bu: Vec<f64>,
    /// `|a_i|_2` (1 for a zero row), used to scale violations when choosing the row to add.
    pub(crate) row_norm: Vec<f64>,
    /// Working set: entries, rows `m_k = R^{-T} a_k` (stride n), `d_k = a_k'x_unc - b_k`,
    /// multipliers `lambda_k` and the trial multipliers `lambda*_k = (G^{-1} d)_k`.
    pub(crate) w_id: Vec<Active>,
    pub(crate) w_m: Vec<f64>,
    pub(crate) w_d: Vec<f64>,
    pub(crate) lam: Vec<f64>,
    pub(crate) lam_star: Vec<f64>,
    pub(crate) ldl: Ldl,
    /// Membership of every constraint (bounds `0..n`, rows `n..n+m`) in the working set.
    pub(crate) in_w: Vec<bool>,
    /// Constraints set aside for the current working set: `skip[i] == generation` marks a
    /// constraint whose dependent addition was found consistent up to rounding; a removal bumps
    /// `generation`, releasing them all.
    pub(crate) skip: Vec<u32>,
    pub(crate) generation: u32,
    /// Last dependent-addition swap `(added, removed, changes)` (flat indices, and the value of
    /// `changes` once that swap completed): the reverse swap with nothing else changed in
    /// between is a rounding-driven cycle.
    pub(crate) last_swap: (usize, usize, u64),
    /// Count of working-set pushes and removals in this solve.
    pub(crate) changes: u64,
    /// Warm-start copy of the working set (for `Start::Previous`).
    pub(crate) start: Vec<Active>,
    /// Scratch: candidate row `m_new`, cross products `g = M_W' m_new`, coefficients `z`.
    pub(crate) m_new: Vec<f64>,
    pub(crate) g: Vec<f64>,
    pub(crate) z: Vec<f64>,
    /// Linear term of the current (proximal) subproblem, its unconstrained minimiser
    /// `x_unc = -(H + eps I)^{-1} f_eff`, the primal iterate and the proximal centre.
    pub(crate) f_eff: Vec<f64>,
    pub(crate) x_unc: Vec<f64>,
    /// `w_unc = R x_unc = -R^{-T} f_eff`.
    pub(crate) w_unc: Vec<f64>,
    pub(crate) x: Vec<f64>,
    /// Scratch: the refinement's correction of `x`.
    pub(crate) dx: Vec<f64>,
    pub(crate) x_center: Vec<f64>,
    pub(crate) y_bounds: Vec<f64>,
    pub(crate) y_rows: Vec<f64>,
    pub(crate) status: Status,
    pub(crate) iterations: u32,
    pub(crate) proximal_iterations: u32,
    pub(crate) objective: f64,
}

/// Checks `what.len() == expected`.
fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), DataError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(DataError::Dimension {
            what,
            expected,
            found: v.len(),
        })
    }
}

/// Checks that every entry is finite.
fn check_finite(what: &'static str, v: &[f64]) -> Result<(), DataError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(DataError::NotFinite {
            what,
            index,
            value: v[index],
        }),
    }
}

/// Checks a pair of sides: no NaN, `lower <= upper`, `lower < +inf`, `upper > -inf`.
/// Returns the first bad index.
fn check_sides(
    what: (&'static str, &'static str),
    lo: &[f64],
    up: &[f64],
) -> Result<(), DataError> {
    for (index, (&l, &u)) in lo.iter().zip(up).enumerate() {
        if l.is_nan() {
            return Err(DataError::NotFinite {
                what: what.0,
                index,
                value: l,
            });
        }
        if u.is_nan() {
            return Err(DataError::NotFinite {
                what: what.1,
                index,
                value: u,
            });
        }
        if l > u || l == f64::INFINITY || u == f64::NEG_INFINITY {
            return Err(if what.0 == "lb" {
                DataError::InconsistentBounds {
                    index,
                    lower: l,
                    upper: u,
                }
            } else {
                DataError::InconsistentRowBounds {
                    index,
                    lower: l,
                    upper: u,
                }
            });
        }
    }
    Ok(())
}

impl Solver {
    /// Allocates every buffer for `n` variables and `m` general rows. The bounds start at
    /// `+-inf`, `f = 0`, `A = 0` with `bl = -inf`, `bu = +inf`; a Hessian must be set before the
    /// first solve.
    pub fn new(n: usize, m: usize, settings: Settings) -> Result<Self, SettingsError> {
        settings.validate()?;
        let cap = n;
        Ok(Self {
            n,
            m,
            settings,
            r: vec![0.0; n * n],
            has_factor: false,
            rows_current: false,
            f: vec![0.0; n],
            lb: vec![f64::NEG_INFINITY; n],
            ub: vec![f64::INFINITY; n],
            a: vec![0.0; m * n],
            bl: vec![f64::NEG_INFINITY; m],
            bu: vec![f64::INFINITY; m],
            row_norm: vec![1.0; m],
            w_id: Vec::with_capacity(cap),
            w_m: vec![0.0; cap * n],
            w_d: vec![0.0; cap],
            lam: vec![0.0; cap],
            lam_star: vec![0.0; cap],
            ldl: Ldl::new(cap),
            in_w: vec![false; n + m],
            skip: vec![0; n + m],
            generation: 0,
            last_swap: (usize::MAX, usize::MAX, 0),
            changes: 0,
            start: Vec::with_capacity(cap),
            m_new: vec![0.0; n],
            g: vec![0.0; cap],
            z: vec![0.0; cap],
            f_eff: vec![0.0; n],
            x_unc: vec![0.0; n],
            w_unc: vec![0.0; n],
            x: vec![0.0; n],
            dx: vec![0.0; n],
            x_center: vec![0.0; n],
            y_bounds: vec![0.0; n],
            y_rows: vec![0.0; m],
            status: Status::Unsolved,
            iterations: 0,
            proximal_iterations: 0,
            objective: f64::NAN,
        })
    }

    /// Number of variables `n`.
    pub fn num_variables(&self) -> usize {
        self.n
    }

    /// Number of general rows `m`.
    pub fn num_rows(&self) -> usize {
        self.m
    }

    /// The settings in force.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Replaces the settings. `proximal_eps` is a setup-only field (the factor depends on it):
    /// changing it is refused with [`SettingsError::SetupOnly`].
    pub fn set_settings(&mut self, settings: Settings) -> Result<(), SettingsError> {
        settings.validate()?;
        if settings.proximal_eps != self.settings.proximal_eps {
            return Err(SettingsError::SetupOnly {
                field: "proximal_eps",
            });
        }
        self.settings = settings;
        Ok(())
    }

    /// Sets `H` (`n*n`, row-major; only the upper triangle `j >= i` is read, so `H` is taken as
    /// symmetric) and factorises `H + eps I = R'R` in place in the workspace (`eps` =
    /// `proximal_eps`). A dimension or NaN error changes nothing; a failed factorisation leaves
    /// the solver without a Hessian until one is set successfully.
    pub fn set_hessian(&mut self, h: &[f64]) -> Result<(), DataError> {
        check_len("H", h, self.n * self.n)?;
        check_finite("H", h)?;
        self.has_factor = false;
        self.rows_current = false;
        self.status = Status::Unsolved;
        self.r.copy_from_slice(h);
        cholesky::factorize(&mut self.r, self.n, self.settings.proximal_eps)
            .map_err(|(column, pivot)| DataError::NotPositiveDefinite { column, pivot })?;
        self.has_factor = true;
        Ok(())
    }

    /// Sets the factor directly: `r` (`n*n`, row-major) upper triangular with `R'R = H + eps I`
    /// (`eps` = `proximal_eps`); the strictly lower triangle is ignored. The diagonal must be
    /// finite and positive. On error nothing changes.
    pub fn set_hessian_factor(&mut self, r: &[f64]) -> Result<(), DataError> {
        let n = self.n;
        check_len("R", r, n * n)?;
        for i in 0..n {
            check_finite("R", &r[i * n + i..(i + 1) * n]).map_err(|e| match e {
                DataError::NotFinite { what, index, value } => DataError::NotFinite {
                    what,
                    index: index + i * n + i,
                    value,
                },
                other => other,
            })?;
            let rii = r[i * n + i];
            if rii <= 0.0 {
                return Err(DataError::BadFactor {
                    index: i,
                    value: rii,
                });
            }
        }
        self.status = Status::Unsolved;
        self.rows_current = false;
        for i in 0..n {
            self.r[i * n..i * n + i].fill(0.0);
            self.r[i * n + i..(i + 1) * n].copy_from_slice(&r[i * n + i..(i + 1) * n]);
        }
        self.has_factor = true;
        Ok(())
    }

    /// Sets the linear term `f` (length `n`, finite). On error nothing changes.
    pub fn set_linear(&mut self, f: &[f64]) -> Result<(), DataError> {
        check_len("f", f, self.n)?;
        check_finite("f", f)?;
        self.f.copy_from_slice(f);
        self.status = Status::Unsolved;
        Ok(())
    }

    /// Sets the simple bounds (length `n` each; `+-inf` allowed, `lb_i <= ub_i`). On error the
    /// previous bounds are kept.
    pub fn set_bounds(&mut self, lb: &[f64], ub: &[f64]) -> Result<(), DataError> {
        check_len("lb", lb, self.n)?;
        check_len("ub", ub, self.n)?;
        check_sides(("lb", "ub"), lb, ub)?;
        self.lb.copy_from_slice(lb);
        self.ub.copy_from_slice(ub);
        self.status = Status::Unsolved;
        Ok(())
    }

    /// Sets the general rows: `A` (`m*n`, row-major, finite) and its sides `bl`, `bu` (length
    /// `m`; `+-inf` allowed, `bl_i <= bu_i`). On error the previous rows are kept.
    pub fn set_rows(&mut self, a: &[f64], bl: &[f64], bu: &[f64]) -> Result<(), DataError> {
        check_len("A", a, self.m * self.n)?;
        check_finite("A", a)?;
        self.set_row_sides(bl, bu)?;
        self.a.copy_from_slice(a);
        self.rows_current = false;
        let n = self.n;
        for (i, norm) in self.row_norm.iter_mut().enumerate() {
            let s: f64 = self.a[i * n..(i + 1) * n].iter().map(|v| v * v).sum();
            *norm = if s > 0.0 { s.sqrt() } else { 1.0 };
        }
        Ok(())
    }

    /// Sets only the sides `bl`, `bu` of the general rows (`A` unchanged).
    pub fn set_row_sides(&mut self, bl: &[f64], bu: &[f64]) -> Result<(), DataError> {
        check_len("bl", bl, self.m)?;
        check_len("bu", bu, self.m)?;
        check_sides(("bl", "bu"), bl, bu)?;
        self.bl.copy_from_slice(bl);
        self.bu.copy_from_slice(bu);
        self.status = Status::Unsolved;
        Ok(())
    }

    /// Status of the last solve ([`Status::Unsolved`] after a data change).
    pub fn status(&self) -> Status {
        self.status
    }

    /// Primal iterate `x` of the last solve (the solution when the status is `Solved`).
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Multipliers of the simple bounds (sign convention on [`Solver`]).
    pub fn y_bounds(&self) -> &[f64] {
        &self.y_bounds
    }

    /// Multipliers of the general rows (sign convention on [`Solver`]).
    pub fn y_rows(&self) -> &[f64] {
        &self.y_rows
    }

    /// Final working set of the last solve (linearly independent, at most `n` entries).
    pub fn working_set(&self) -> &[Active] {
        &self.w_id
    }

    /// Active-set iterations (additions and removals) of the last solve.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    /// Proximal-point outer iterations of the last solve (0 when `proximal_eps == 0`).
    pub fn proximal_iterations(&self) -> u32 {
        self.proximal_iterations
    }

    /// Objective `1/2 x'Hx + f'x` at [`Solver::x`] (with the true `H`, not `H + eps I`).
    pub fn objective(&self) -> f64 {
        self.objective
    }

    /// Largest violation `max(lb - x, x - ub, bl - A x, A x - bu, 0)` of any constraint at
    /// [`Solver::x`] (absolute, in the constraint's units). O(mn); allocates nothing.
    pub fn max_violation(&self) -> f64 {
        let n = self.n;
        let mut worst = 0.0f64;
        for i in 0..n {
            worst = worst
                .max(self.lb[i] - self.x[i])
                .max(self.x[i] - self.ub[i]);
        }
        for i in 0..self.m {
            let ax = dot(&self.a[i * n..(i + 1) * n], &self.x);
            worst = worst.max(self.bl[i] - ax).max(ax - self.bu[i]);
        }
        worst
    }

    /// Flat index of a constraint in `in_w`: bounds `0..n`, rows `n..n+m`.
    pub(crate) fn flat(&self, id: ConstraintId) -> usize {
        match id {
            ConstraintId::Bound(i) => i,
            ConstraintId::Row(i) => self.n + i,
        }
    }

    /// Lower and upper side of a constraint.
    pub(crate) fn sides(&self, id: ConstraintId) -> (f64, f64) {
        match id {
            ConstraintId::Bound(i) => (self.lb[i], self.ub[i]),
            ConstraintId::Row(i) => (self.bl[i], self.bu[i]),
        }
    }

    /// Value of the active side `b_k` of a working-set entry.
    pub(crate) fn side_value(&self, e: Active) -> f64 {
        let (l, u) = self.sides(e.id);
        match e.side {
            Side::Upper => u,
            Side::Lower | Side::Equal => l,
        }
    }

    /// `a_k'x` for a constraint (`x_i` for a bound).
    pub(crate) fn row_dot(&self, id: ConstraintId, x: &[f64]) -> f64 {
        match id {
            ConstraintId::Bound(i) => x[i],
            ConstraintId::Row(i) => {
                let n = self.n;
                dot(&self.a[i * n..(i + 1) * n], x)
            }
        }
    }
}
