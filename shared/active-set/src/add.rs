//! Choosing and adding a violated constraint, with DAQP's handling of a linearly dependent
//! addition and its infeasibility certificate.

use crate::dot::dot;
use crate::ldl::Append;
use crate::solver::Solver;
use crate::types::{Active, ConstraintId, Side, Status};

impl Solver {
    /// The constraint outside the working set with the largest scaled violation
    /// `viol_i / |a_i|` among those with `viol_i > primal_tol` (evaluated on `x`), with the side
    /// that is violated and the sign `sigma` of its multiplier (`+1` upper, `-1` lower).
    pub(crate) fn most_violated(&self) -> Option<(Active, f64)> {
        let tol = self.settings.primal_tol;
        let mut best: Option<(Active, f64)> = None;
        let mut best_score = 0.0;
        let mut consider = |id: ConstraintId, value: f64, l: f64, u: f64, scale: f64| {
            let (viol, side, sigma) = if value - u > l - value {
                (value - u, Side::Upper, 1.0)
            } else {
                (l - value, Side::Lower, -1.0)
            };
            if viol > tol && viol / scale > best_score {
                best_score = viol / scale;
                let side = if l == u { Side::Equal } else { side };
                best = Some((Active { id, side }, sigma));
            }
        };
        for i in 0..self.n {
            if !self.excluded(i) {
                consider(
                    ConstraintId::Bound(i),
                    self.x[i],
                    self.lb[i],
                    self.ub[i],
                    1.0,
                );
            }
        }
        let n = self.n;
        for i in 0..self.m {
            let (l, u) = (self.bl[i], self.bu[i]);
            if self.excluded(n + i) || (l == f64::NEG_INFINITY && u == f64::INFINITY) {
                continue;
            }
            let ax = dot(&self.a[i * n..(i + 1) * n], &self.x);
            consider(ConstraintId::Row(i), ax, l, u, self.row_norm[i]);
        }
        best
    }

    /// `Solved`, or `Inaccurate` when a set-aside constraint is violated by more than
    /// `primal_tol` at the final `x`.
    pub(crate) fn converged_status(&self) -> Status {
        let tol = self.settings.primal_tol;
        for flat in 0..self.n + self.m {
            if self.skip[flat] == self.generation && !self.in_w[flat] {
                let id = if flat < self.n {
                    ConstraintId::Bound(flat)
                } else {
                    ConstraintId::Row(flat - self.n)
                };
                let (l, u) = self.sides(id);
                let v = self.row_dot(id, &self.x);
                if (l - v).max(v - u) > tol {
                    return Status::Inaccurate;
                }
            }
        }
        Status::Solved
    }

    /// Adds the violated constraint `e` (multiplier sign `sigma`). If it is linearly dependent
    /// on the working set, `m_e = M_W z`, the dual ray `lambda_e = sigma t`,
    /// `lambda_W -= sigma t z` leaves `x` unchanged and raises the dual objective by
    /// `t |violation|`; it is followed until a working-set multiplier reaches zero (that entry is
    /// removed and the addition retried). If nothing blocks, the dual is unbounded: the problem
    /// is primal infeasible.
    pub(crate) fn add_constraint(&mut self, e: Active, sigma: f64) -> Result<(), Status> {
        let gii = self.compute_m_new(e.id);
        let mut lam_e = 0.0;
        loop {
            let p = self.w_id.len();
            self.compute_g(p);
            match self
                .ldl
                .try_append(&self.g[..p], gii, self.settings.pivot_tol)
            {
                Append::Added => {
                    self.push_entry(e, lam_e);
                    return Ok(());
                }
                Append::Dependent => {
                    self.ldl.dependent_coefficients(&mut self.z[..p]);
                    let Some((k, t)) = self.dependent_ratio(sigma) else {
                        return self.certify_infeasible(e);
                    };
                    // Cycle guard: with t > 0 each swap raises the dual objective, so e in for
                    // k right after k in for e (nothing else changed, both with t > 0) returns
                    // to the same working set: a rounding-driven cycle between two vertices
                    // that violate each other's constraint by rounding only; e is set aside.
                    if t > 0.0 {
                        let (added, removed) = (self.flat(e.id), self.flat(self.w_id[k].id));
                        let (a0, r0, c0) = self.last_swap;
                        if (removed, added, self.changes) == (a0, r0, c0) {
                            self.skip[added] = self.generation;
                            return Ok(());
                        }
                        // this swap completes after one removal and one push
                        self.last_swap = (added, removed, self.changes + 2);
                    }
                    for j in 0..p {
                        self.lam[j] -= sigma * t * self.z[j];
                    }
                    self.lam[k] = 0.0;
                    lam_e += sigma * t;
                    self.remove_entry(k);
                    if self.iterations >= self.settings.max_iter {
                        return Err(Status::MaxIterations);
                    }
                    self.iterations += 1;
                }
            }
        }
    }

    /// Nothing blocks the dual ray of the dependent `e`: `a_e = A_W' z` with `a_e'x = z'b_W`.
    /// The problem is infeasible unless the violation is rounding: after one refinement step the
    /// violation must still exceed `primal_tol (1 + |b_e| + sum_k |z_k b_k|)`. Otherwise `e` is
    /// set aside (consistent with the working set) until the next removal.
    fn certify_infeasible(&mut self, e: Active) -> Result<(), Status> {
        self.refine();
        let p = self.w_id.len();
        let mut scale = 1.0 + self.side_value(e).abs();
        for k in 0..p {
            scale += (self.z[k] * self.side_value(self.w_id[k])).abs();
        }
        let (l, u) = self.sides(e.id);
        let v = self.row_dot(e.id, &self.x);
        let violation = (l - v).max(v - u);
        if violation > self.settings.primal_tol * scale {
            return Err(if self.dependence_holds_in_x(e) {
                Status::PrimalInfeasible
            } else {
                Status::NumericalError
            });
        }
        let flat = self.flat(e.id);
        self.skip[flat] = self.generation;
        Ok(())
    }

    /// Checks the certificate in the original coordinates: `a_e = sum_k z_k a_k` must hold to
    /// `1e-6 (|a_e| + sum_k |z_k| |a_k|)` (max norms). A dependence seen only through `R^{-T}`
    /// (an ill-conditioned `H` squeezing two distinct rows together) fails it.
    fn dependence_holds_in_x(&mut self, e: Active) -> bool {
        let n = self.n;
        let p = self.w_id.len();
        let max_abs = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        self.dx.fill(0.0);
        let mut scale = match e.id {
            ConstraintId::Bound(i) => {
                self.dx[i] = 1.0;
                1.0
            }
            ConstraintId::Row(i) => {
                self.dx.copy_from_slice(&self.a[i * n..(i + 1) * n]);
                max_abs(&self.dx)
            }
        };
        for k in 0..p {
            let zk = self.z[k];
            match self.w_id[k].id {
                ConstraintId::Bound(i) => {
                    self.dx[i] -= zk;
                    scale += zk.abs();
                }
                ConstraintId::Row(i) => {
                    let ak = &self.a[i * n..(i + 1) * n];
                    for (d, a) in self.dx.iter_mut().zip(ak) {
                        *d -= zk * a;
                    }
                    scale += zk.abs() * max_abs(ak);
                }
            }
        }
        max_abs(&self.dx) <= 1e-6 * scale
    }

    /// Ratio test of the dependent addition: inequality `k` blocks when
    /// `c_k = sigma s_k z_k > zero_tol max|z|`, at `t_k = s_k lambda_k / c_k`; returns the
    /// smallest `(k, t_k)`.
    fn dependent_ratio(&self, sigma: f64) -> Option<(usize, f64)> {
        let p = self.w_id.len();
        let z = &self.z[..p];
        let zmax = z.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let threshold = self.settings.zero_tol * zmax;
        let mut best: Option<(usize, f64)> = None;
        for (k, &zk) in z.iter().enumerate() {
            let s = match self.w_id[k].side {
                Side::Upper => 1.0,
                Side::Lower => -1.0,
                Side::Equal => continue,
            };
            let c = sigma * s * zk;
            if c > threshold {
                let t = (s * self.lam[k]).max(0.0) / c;
                if best.is_none_or(|(_, tb)| t < tb) {
                    best = Some((k, t));
                }
            }
        }
        best
    }
}
