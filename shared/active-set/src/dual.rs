//! The dual active-set iteration (after Goldfarb & Idnani 1983 and DAQP, Arnstrom, Bemporad &
//! Axehill, IEEE TAC 2022).
//!
//! With `H = R'R`, `m_k = R^{-T} a_k` and `x_unc = -H^{-1} f`, the equality-constrained problem
//! over a working set `W` (rows `a_k'x = b_k`) has the multipliers `G lambda* = d`, where
//! `G = M_W'M_W` (LDL', updated recursively) and `d_k = a_k'x_unc - b_k`, and the primal point
//! `x = R^{-1} (w_unc - sum_k m_k lambda_k)`, `w_unc = -R^{-T} f = R x_unc` (so that
//! `Hx + f + A_W'lambda = 0`). The sum is formed in the factor's coordinates, before the one
//! back substitution, which keeps the cancellation between `x_unc` and the constraint term
//! from being amplified by `R^{-1}` when `H` is ill-conditioned.
//! Each iteration either moves the dual iterate toward `lambda*` and drops the constraint whose
//! multiplier reaches zero first, or, when `lambda*` is dual feasible, adds the most violated
//! constraint (measured on `x`). In exact arithmetic the dual objective never decreases.

use std::time::Instant;

use crate::cholesky;
use crate::dot::dot;
use crate::error::SolveError;
use crate::ldl::Append;
use crate::solver::Solver;
use crate::types::{Active, ConstraintId, Side, Start, Status};

/// Steps of iterative refinement at convergence and before an infeasibility certificate.
const REFINEMENT_STEPS: usize = 2;

/// Sign `s_k` with `s_k lambda_k >= 0` required, or `None` for an equality (free multiplier).
fn sign(side: Side) -> Option<f64> {
    match side {
        Side::Upper => Some(1.0),
        Side::Lower => Some(-1.0),
        Side::Equal => None,
    }
}

impl Solver {
    /// Solves from `start` within the settings' `time_budget` (if any). Returns the status (also
    /// kept in [`Solver::status`]); only [`Status::Solved`] claims optimality. Allocates nothing.
    pub fn solve(&mut self, start: Start<'_>) -> Result<Status, SolveError> {
        self.solve_with_deadline(start, None)
    }

    /// As [`Solver::solve`], stopping with [`Status::TimeLimit`] once the monotonic clock reaches
    /// `deadline` (read every `clock_check_interval` iterations); with `None` the settings'
    /// `time_budget` applies, counted from the call.
    pub fn solve_with_deadline(
        &mut self,
        start: Start<'_>,
        deadline: Option<Instant>,
    ) -> Result<Status, SolveError> {
        if !self.has_factor {
            return Err(SolveError::NoHessian);
        }
        if let Start::Given(list) = start {
            self.check_warm_start(list)?;
        }
        let deadline = deadline.or_else(|| {
            let budget = self.settings.time_budget?;
            Instant::now().checked_add(budget)
        });
        self.iterations = 0;
        self.proximal_iterations = 0;
        self.next_generation();
        self.last_swap = (usize::MAX, usize::MAX, 0);
        self.changes = 0;
        self.x_center.fill(0.0);
        self.f_eff.copy_from_slice(&self.f);
        self.compute_x_unc();
        self.init_working_set(start);
        let status = if self.settings.proximal_eps > 0.0 {
            self.proximal(deadline)
        } else {
            self.run(deadline)
        };
        self.finish(status);
        Ok(status)
    }

    /// Refuses warm-start entries naming a bound or row that does not exist.
    fn check_warm_start(&self, list: &[Active]) -> Result<(), SolveError> {
        for (position, e) in list.iter().enumerate() {
            let (what, index, count) = match e.id {
                ConstraintId::Bound(i) => ("bound", i, self.n),
                ConstraintId::Row(i) => ("row", i, self.m),
            };
            if index >= count {
                return Err(SolveError::WarmStartIndex {
                    position,
                    what,
                    index,
                    count,
                });
            }
        }
        Ok(())
    }

    /// Builds the starting working set with zero multipliers: every equality first, then the
    /// warm-start entries that are finite-sided, new and linearly independent.
    fn init_working_set(&mut self, start: Start<'_>) {
        if start == Start::Previous && self.rows_current {
            self.reuse_working_set();
            return;
        }
        self.rows_current = true; // the rows built below are the current data's
        if let Start::Previous = start {
            self.start.clear();
            self.start.extend_from_slice(&self.w_id); // capacity n: no allocation
        }
        for k in 0..self.w_id.len() {
            let flat = self.flat(self.w_id[k].id);
            self.in_w[flat] = false;
        }
        self.w_id.clear();
        self.ldl.clear();
        self.push_missing_equalities();
        match start {
            Start::Cold => {}
            Start::Previous => {
                let list = std::mem::take(&mut self.start);
                for &e in &list {
                    self.try_push_warm(e);
                }
                self.start = list;
            }
            Start::Given(list) => {
                for &e in list {
                    self.try_push_warm(e);
                }
            }
        }
    }

    /// `Start::Previous` with `H` and `A` unchanged: keeps the rows `m_k` and the LDL' factor,
    /// drops (downdates) entries whose side became infinite, re-reads the side of entries that
    /// became or stopped being equalities, refreshes `d_k = a_k'x_unc - b_k`, zeroes the
    /// multipliers and adds the equalities not yet in.
    fn reuse_working_set(&mut self) {
        let mut k = 0;
        while k < self.w_id.len() {
            let e = self.w_id[k];
            let (l, u) = self.sides(e.id);
            let side = match e.side {
                _ if l == u => Some(Side::Equal),
                Side::Lower if l.is_finite() => Some(Side::Lower),
                Side::Upper if u.is_finite() => Some(Side::Upper),
                _ => None, // an infinite side, or a former equality whose sides now differ
            };
            match side {
                Some(side) => {
                    self.w_id[k].side = side;
                    let e = self.w_id[k];
                    self.w_d[k] = self.row_dot(e.id, &self.x_unc) - self.side_value(e);
                    self.lam[k] = 0.0;
                    k += 1;
                }
                None => self.remove_entry(k),
            }
        }
        self.next_generation();
        self.push_missing_equalities();
    }

    /// Appends every equality (`lb_i == ub_i`, `bl_i == bu_i`) not yet in the working set that is
    /// linearly independent of it.
    fn push_missing_equalities(&mut self) {
        for i in 0..self.n {
            if self.lb[i] == self.ub[i] && !self.in_w[i] {
                self.try_push(Active::bound(i, Side::Equal));
            }
        }
        for i in 0..self.m {
            if self.bl[i] == self.bu[i] && !self.in_w[self.n + i] {
                self.try_push(Active::row(i, Side::Equal));
            }
        }
    }

    /// Adds one warm-start entry if its side is finite and it is not yet in the working set.
    fn try_push_warm(&mut self, e: Active) {
        let (l, u) = self.sides(e.id);
        if l == u || self.in_w[self.flat(e.id)] {
            return; // equalities are already in (or dependent); duplicates are dropped
        }
        let finite = match e.side {
            Side::Lower => l.is_finite(),
            Side::Upper => u.is_finite(),
            Side::Equal => false,
        };
        if finite {
            self.try_push(e);
        }
    }

    /// Appends `e` with multiplier 0 when it is linearly independent of the working set.
    fn try_push(&mut self, e: Active) -> bool {
        let gii = self.compute_m_new(e.id);
        let p = self.w_id.len();
        self.compute_g(p);
        match self
            .ldl
            .try_append(&self.g[..p], gii, self.settings.pivot_tol)
        {
            Append::Added => {
                self.push_entry(e, 0.0);
                true
            }
            Append::Dependent => false,
        }
    }

    /// `w_unc = -R^{-T} f_eff` and `x_unc = R^{-1} w_unc = -(H + eps I)^{-1} f_eff`.
    pub(crate) fn compute_x_unc(&mut self) {
        for (wu, f) in self.w_unc.iter_mut().zip(&self.f_eff) {
            *wu = -f;
        }
        cholesky::solve_rt(&self.r, self.n, &mut self.w_unc, 0);
        self.x_unc.copy_from_slice(&self.w_unc);
        cholesky::solve_r(&self.r, self.n, &mut self.x_unc);
    }

    /// `m_new = R^{-T} a` for the constraint (for a bound, `R^{-T} e_i`: the forward solve starts
    /// at `i`); returns `|m_new|^2 = a'H^{-1}a`.
    pub(crate) fn compute_m_new(&mut self, id: ConstraintId) -> f64 {
        let n = self.n;
        let start = match id {
            ConstraintId::Bound(i) => {
                self.m_new.fill(0.0);
                self.m_new[i] = 1.0;
                i
            }
            ConstraintId::Row(i) => {
                self.m_new.copy_from_slice(&self.a[i * n..(i + 1) * n]);
                0
            }
        };
        cholesky::solve_rt(&self.r, n, &mut self.m_new, start);
        dot(&self.m_new, &self.m_new)
    }

    /// `g_k = m_k'm_new` for the first `p` working-set rows.
    pub(crate) fn compute_g(&mut self, p: usize) {
        let n = self.n;
        for k in 0..p {
            let mk = &self.w_m[k * n..(k + 1) * n];
            self.g[k] = dot(mk, &self.m_new);
        }
    }

    /// Appends `e` (row `m_new`, already in the LDL' factor) with multiplier `lam0`.
    pub(crate) fn push_entry(&mut self, e: Active, lam0: f64) {
        let n = self.n;
        let p = self.w_id.len();
        debug_assert_eq!(self.ldl.len(), p + 1);
        self.w_m[p * n..(p + 1) * n].copy_from_slice(&self.m_new);
        self.w_d[p] = self.row_dot(e.id, &self.x_unc) - self.side_value(e);
        self.lam[p] = lam0;
        let flat = self.flat(e.id);
        self.in_w[flat] = true;
        self.changes += 1;
        self.w_id.push(e);
    }

    /// Drops working-set entry `k` (downdating the LDL' factor).
    pub(crate) fn remove_entry(&mut self, k: usize) {
        let n = self.n;
        let p = self.w_id.len();
        let flat = self.flat(self.w_id[k].id);
        self.in_w[flat] = false;
        self.w_id.remove(k);
        self.w_m.copy_within((k + 1) * n..p * n, k * n);
        self.w_d.copy_within(k + 1..p, k);
        self.lam.copy_within(k + 1..p, k);
        self.ldl.remove(k);
        self.changes += 1;
        self.next_generation();
    }

    /// Releases every set-aside constraint (`skip`), in O(1) except on wrap-around.
    fn next_generation(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.skip.fill(0);
            self.generation = 1;
        }
    }

    /// `true` when constraint `flat` is in the working set or set aside.
    pub(crate) fn excluded(&self, flat: usize) -> bool {
        self.in_w[flat] || self.skip[flat] == self.generation
    }

    /// Iterative refinement of the subproblem (`REFINEMENT_STEPS` steps): with the residual measured on the
    /// primal iterate, `r = A_W x - b_W`, solve `G dlambda = r` and update
    /// `lambda += dlambda`, `x -= R^{-1} M_W dlambda`. The correction is small, so it is formed
    /// without the rounding that large multipliers put into `x = R^{-1}(w_unc - M_W lambda)`
    /// (about `eps_mach |lambda| |m| |R^{-1}|`).
    pub(crate) fn refine(&mut self) {
        for _ in 0..REFINEMENT_STEPS {
            self.refine_step();
        }
    }

    /// One refinement step (see [`Solver::refine`]).
    fn refine_step(&mut self) {
        let n = self.n;
        let p = self.w_id.len();
        for k in 0..p {
            let e = self.w_id[k];
            self.lam_star[k] = self.row_dot(e.id, &self.x) - self.side_value(e);
        }
        self.ldl.solve(&mut self.lam_star[..p]);
        self.dx.fill(0.0);
        for k in 0..p {
            let dk = self.lam_star[k];
            self.lam[k] += dk;
            for (v, mk) in self.dx.iter_mut().zip(&self.w_m[k * n..(k + 1) * n]) {
                *v -= dk * mk;
            }
        }
        cholesky::solve_r(&self.r, n, &mut self.dx);
        for (x, d) in self.x.iter_mut().zip(&self.dx) {
            *x += d;
        }
    }

    /// `true` when the iteration cap is reached or (every `clock_check_interval` iterations)
    /// the deadline has passed; `Err` carries which.
    fn out_of_budget(&self, deadline: Option<Instant>) -> Result<(), Status> {
        if self.iterations >= self.settings.max_iter {
            return Err(Status::MaxIterations);
        }
        if let Some(d) = deadline {
            if self.iterations % self.settings.clock_check_interval == 0 && Instant::now() >= d {
                return Err(Status::TimeLimit);
            }
        }
        Ok(())
    }

    /// The active-set loop on the current subproblem (`x_unc`, `w_d` up to date).
    pub(crate) fn run(&mut self, deadline: Option<Instant>) -> Status {
        loop {
            if let Err(status) = self.out_of_budget(deadline) {
                return status;
            }
            self.iterations += 1;
            let p = self.w_id.len();
            // lambda* = G^{-1} d
            self.lam_star[..p].copy_from_slice(&self.w_d[..p]);
            self.ldl.solve(&mut self.lam_star[..p]);
            if let Some(k) = self.dual_step() {
                self.remove_entry(k);
                continue;
            }
            self.lam[..p].copy_from_slice(&self.lam_star[..p]);
            self.compute_x();
            if !self.x.iter().all(|v| v.is_finite()) {
                return Status::NumericalError;
            }
            let violated = match self.most_violated() {
                Some(v) => Some(v),
                None => {
                    // Converged: refine x once and check again on the refined iterate.
                    self.refine();
                    if !self.x.iter().all(|v| v.is_finite()) {
                        return Status::NumericalError;
                    }
                    self.most_violated()
                }
            };
            let Some((e, sigma)) = violated else {
                return self.converged_status();
            };
            if let Err(status) = self.add_constraint(e, sigma) {
                return status;
            }
        }
    }

    /// When `lambda*` is dual infeasible (`s_k lambda*_k < -dual_tol` for an inequality), steps
    /// `lambda += alpha (lambda* - lambda)` with the largest `alpha` keeping every
    /// `s_k lambda_k >= 0`, `alpha = min_k mu_k / (mu_k - mu*_k)` (`mu = s lambda`; ties: most negative `mu*`),
    /// and returns the blocking entry to remove.
    fn dual_step(&mut self) -> Option<usize> {
        let p = self.w_id.len();
        let mut best: Option<(usize, f64, f64)> = None;
        for k in 0..p {
            let Some(s) = sign(self.w_id[k].side) else {
                continue;
            };
            let mu_star = s * self.lam_star[k];
            if mu_star >= -self.settings.dual_tol {
                continue;
            }
            let mu = (s * self.lam[k]).max(0.0);
            let alpha = mu / (mu - mu_star);
            let better = match best {
                None => true,
                Some((_, a, ms)) => alpha < a || (alpha == a && mu_star < ms),
            };
            if better {
                best = Some((k, alpha, mu_star));
            }
        }
        let (k, alpha, _) = best?;
        for j in 0..p {
            self.lam[j] += alpha * (self.lam_star[j] - self.lam[j]);
        }
        self.lam[k] = 0.0;
        Some(k)
    }

    /// `x = R^{-1} (w_unc - sum_k m_k lambda_k)`.
    pub(crate) fn compute_x(&mut self) {
        let n = self.n;
        self.x.copy_from_slice(&self.w_unc);
        for k in 0..self.w_id.len() {
            let lk = self.lam[k];
            for (xi, mi) in self.x.iter_mut().zip(&self.w_m[k * n..(k + 1) * n]) {
                *xi -= lk * mi;
            }
        }
        cholesky::solve_r(&self.r, n, &mut self.x);
    }
}
