//! Proximal-point outer iterations and the outputs of a solve.
//!
//! With `eps > 0` the factor is of `H + eps I` and each outer iteration solves
//! `x+ = argmin 1/2 x'(H + eps I)x + (f - eps x_c)'x` over the constraints, warm-started from
//! the previous working set and multipliers, then moves the centre `x_c = x+`. At a fixed point
//! `Hx + f + A'y = -eps (x+ - x_c)`, so stopping when `eps |x+ - x_c|_inf <= proximal_tol` bounds
//! the stationarity residual of the original problem.

use std::time::Instant;

use crate::cholesky;
use crate::solver::Solver;
use crate::types::{ConstraintId, Status};

impl Solver {
    /// Runs the outer proximal iterations (first centre `x_c = 0`).
    pub(crate) fn proximal(&mut self, deadline: Option<Instant>) -> Status {
        let eps = self.settings.proximal_eps;
        loop {
            let status = self.run(deadline);
            if status != Status::Solved {
                return status;
            }
            self.proximal_iterations += 1;
            let step = self
                .x
                .iter()
                .zip(&self.x_center)
                .fold(0.0f64, |acc, (x, c)| acc.max((x - c).abs()));
            self.x_center.copy_from_slice(&self.x);
            if eps * step <= self.settings.proximal_tol {
                return Status::Solved;
            }
            if self.proximal_iterations >= self.settings.max_proximal_iter {
                return Status::MaxIterations;
            }
            // f_eff = f - eps x_c; x_unc and d_k = a_k'x_unc - b_k follow.
            for ((fe, f), c) in self.f_eff.iter_mut().zip(&self.f).zip(&self.x_center) {
                *fe = f - eps * c;
            }
            self.compute_x_unc();
            for k in 0..self.w_id.len() {
                let e = self.w_id[k];
                self.w_d[k] = self.row_dot(e.id, &self.x_unc) - self.side_value(e);
            }
        }
    }

    /// Scatters the working-set multipliers into `y_bounds`, `y_rows` and evaluates the objective
    /// `1/2 x'Hx + f'x = 1/2 |R x|^2 - eps/2 |x|^2 + f'x`.
    pub(crate) fn finish(&mut self, status: Status) {
        self.status = status;
        self.y_bounds.fill(0.0);
        self.y_rows.fill(0.0);
        for (k, e) in self.w_id.iter().enumerate() {
            match e.id {
                ConstraintId::Bound(i) => self.y_bounds[i] = self.lam[k],
                ConstraintId::Row(i) => self.y_rows[i] = self.lam[k],
            }
        }
        let n = self.n;
        let eps = self.settings.proximal_eps;
        let xx: f64 = self.x.iter().map(|v| v * v).sum();
        let fx: f64 = self.f.iter().zip(&self.x).map(|(a, b)| a * b).sum();
        self.objective = 0.5 * cholesky::quad_form(&self.r, n, &self.x) - 0.5 * eps * xx + fx;
    }
}
