//! What the SQP needs from a condensed solve ([`super::condensed`]): the full-space step, the
//! multipliers of every row of the multiple-shooting QP in Clarabel's convention, the QP's
//! objective; and the warm start of the next solve's working set.

use super::condensed::{ltr_definition, state_of, CondensedQp, NextStart};
use super::shooting::{
    LtrLinearisation, ShootControlJacobian, ShootState, ShootStateJacobian, StageHessian,
};
use super::subproblem::ShootingQp;
use crate::qp::rows::{Block, Var};
use crate::qp::LTR_OUTPUTS;
use kmpc_active_set::{Active, ConstraintId};
use kmpc_vehicle::vehicle::NU;
use nalgebra::SVector;

impl<const NZ: usize, const NZU: usize> CondensedQp<NZ, NZU> {
    /// Recovers `w` and `y` from the scaled solution `x~`, `y~`:
    /// - `x = D x~`, bound multipliers `y_b = y~_b / D` (stationarity `Hx + f + A'y_r + y_b = 0`
    ///   in the unscaled variables), row multipliers unchanged;
    /// - states `z_{k+1} = A_k z_k + B_k u_k + c_k` (`z_0 := 0`, module doc of `condensed`);
    /// - inequality multipliers 1:1: an upper control bound `y = max(y_b, 0)`, the lower
    ///   `max(-y_b, 0)` (its row is `-u <= -u_lo`), slack signs `-y_b`, state rows `y_r`;
    /// - shooting multipliers from stationarity in `z_k` of `Pw + q + A'y = 0` (column `z_k` of
    ///   A is `+I` in row block `k - 1`, `-A_k` in block `k`):
    ///   `y_{k-1} = A_k' y_k - grad_k`, `y_N := 0`, with `grad_k` the gradient in `z_k` of the
    ///   cost model and the inequality rows, `(Pw + q)_{z_k} + sum coef y_row`;
    /// - with the load-transfer bound, the LTRs from their definitions, and the definitions'
    ///   multipliers from stationarity in `l` (no cost on `l`; coefficient 1 in its definition,
    ///   `+-1` in its bounds): `y_def = y_lower - y_upper`; a definition's column in its state
    ///   sample `z_j` is `-C`, so `grad_j` gains `-C' y_def`.
    #[allow(clippy::needless_range_loop)] // x_i = D_i x~_i, index by index
    pub(super) fn recover(
        &mut self,
        full: &ShootingQp<NZ, NZU>,
        (a, b): (&[ShootStateJacobian<NZ>], &[ShootControlJacobian<NZ>]),
        h: &[StageHessian<NZU>],
        ltr: &[[LtrLinearisation<NZ>; 2]],
    ) {
        let (n, l) = (self.layout.n, self.layout);
        let x = self.solver.x();
        for i in 0..NU * n {
            self.w[i] = self.scale[i] * x[i];
        }
        for (i, v) in l.slacks().enumerate() {
            self.w[v] = self.scale[NU * n + i] * x[NU * n + i];
        }
        let rhs = full.rhs();
        let mut z = ShootState::<NZ>::zeros();
        for k in 0..n {
            let u = nalgebra::Vector2::new(self.w[l.u(k, 0)], self.w[l.u(k, 1)]);
            let c = ShootState::<NZ>::from_fn(|i, _| rhs[NZ * k + i]);
            z = if k == 0 { c } else { a[k] * z + c } + b[k] * u;
            self.w[l.z(k + 1, 0)..l.z(k + 1, 0) + NZ].copy_from_slice(z.as_slice());
        }
        self.inequality_multipliers();
        if l.ltr {
            self.ltr_values_and_multipliers(full, ltr);
        }
        self.shooting_multipliers(full, a, h, ltr);
    }

    /// The LTR outputs `l = d + C z_j + D u_{k-1}` of the recovered step and their
    /// definitions' multipliers `y_def = y_lower - y_upper` (see [`Self::recover`]).
    fn ltr_values_and_multipliers(
        &mut self,
        full: &ShootingQp<NZ, NZU>,
        ltr: &[[LtrLinearisation<NZ>; 2]],
    ) {
        let l = self.layout;
        let definitions = self.full_rows.rows(Block::LtrDefinition).start;
        let upper = self.full_rows.rows(Block::LtrUpper).start;
        let lower = self.full_rows.rows(Block::LtrLower).start;
        for k in 1..=l.n {
            for c in 0..LTR_OUTPUTS {
                let (j, cz, du, d) = ltr_definition(full, ltr, k, c);
                let mut value = d + du[0] * self.w[l.u(k - 1, 0)] + du[1] * self.w[l.u(k - 1, 1)];
                if let Some(j) = j {
                    value += (0..NZ).map(|i| cz[i] * self.w[l.z(j, i)]).sum::<f64>();
                }
                self.w[l.l(k, c)] = value;
                let row = LTR_OUTPUTS * (k - 1) + c;
                self.y[definitions + row] = self.y[lower + row] - self.y[upper + row];
            }
        }
    }

    /// The inequality rows' multipliers from the condensed bounds and rows (see [`Self::recover`]).
    #[allow(clippy::needless_range_loop)] // y_b,i / D_i, index by index
    fn inequality_multipliers(&mut self) {
        let n = self.layout.n;
        let (yb, yr) = (self.solver.y_bounds(), self.solver.y_rows());
        self.y.fill(0.0);
        let upper = self.full_rows.rows(Block::ControlUpper).start;
        let lower = self.full_rows.rows(Block::ControlLower).start;
        for i in 0..NU * n {
            let y = yb[i] / self.scale[i];
            self.y[upper + i] = y.max(0.0);
            self.y[lower + i] = (-y).max(0.0);
        }
        let signs = self.full_rows.rows(Block::SlackSigns).start;
        for i in 0..self.layout.slacks().len() {
            self.y[signs + i] = -yb[NU * n + i] / self.scale[NU * n + i];
        }
        for (block, range) in self.rows.blocks() {
            let first = self.full_rows.rows(block).start;
            for (i, r) in range.enumerate() {
                self.y[first + i] = yr[r];
            }
        }
    }

    /// The shooting multipliers by the backward recursion (see [`Self::recover`]).
    fn shooting_multipliers(
        &mut self,
        full: &ShootingQp<NZ, NZU>,
        a: &[ShootStateJacobian<NZ>],
        h: &[StageHessian<NZU>],
        ltr: &[[LtrLinearisation<NZ>; 2]],
    ) {
        let (n, l) = (self.layout.n, self.layout);
        let (p_diag, q_qp) = (full.cost_diagonal(), full.linear());
        for k in 1..=n {
            let z = ShootState::<NZ>::from_fn(|i, _| self.w[l.z(k, i)]);
            self.grad[k] = if k < n {
                // (P w)_{z_k} = Q_k z_k + S_k' u_k
                let zu = h[k].fixed_view::<NZ, NZU>(0, 0);
                let input = SVector::<f64, NZU>::from_fn(|i, _| self.w[l.stage_var(k, i)]);
                zu * input
            } else {
                ShootState::<NZ>::from_fn(|i, _| p_diag[l.z(n, i)] * z[i])
            } + ShootState::<NZ>::from_fn(|i, _| q_qp[l.z(k, i)]);
        }
        for (block, range) in self.rows.blocks() {
            let first = self.full_rows.rows(block).start;
            for i in 0..range.len() {
                let row = self.full_rows.row(block, i);
                if let Var::Ltr(..) = row.first.var {
                    continue;
                }
                let (k, zi) = state_of(row.first.var);
                self.grad[k][zi] += row.first.coef * self.y[first + i];
            }
        }
        if l.ltr {
            let definitions = self.full_rows.rows(Block::LtrDefinition).start;
            for k in 1..=n {
                for c in 0..LTR_OUTPUTS {
                    let (j, cz, _, _) = ltr_definition(full, ltr, k, c);
                    let y_def = self.y[definitions + LTR_OUTPUTS * (k - 1) + c];
                    if let Some(j) = j {
                        for (g, c) in self.grad[j].iter_mut().zip(cz) {
                            *g -= c * y_def;
                        }
                    }
                }
            }
        }
        // y_{k-1} = A_k' y_k - grad_k, from y_{N-1} = -grad_N.
        let mut next = ShootState::<NZ>::zeros();
        for k in (1..=n).rev() {
            let y = if k < n {
                a[k].transpose() * next
            } else {
                ShootState::<NZ>::zeros()
            } - self.grad[k];
            self.y[NZ * (k - 1)..NZ * k].copy_from_slice(y.as_slice());
            next = y;
        }
    }

    /// The full QP's objective `1/2 w'Pw + q'w` at the recovered `w` (what Clarabel reports):
    /// the stage blocks over `(z_k, u_k)` (`u_0` alone for stage 0), the cost diagonal on `z_N`
    /// and the slacks.
    pub(super) fn objective(&self, full: &ShootingQp<NZ, NZU>, h: &[StageHessian<NZU>]) -> f64 {
        let (n, l) = (self.layout.n, self.layout);
        let (p_diag, q_qp) = (full.cost_diagonal(), full.linear());
        let mut value: f64 = self.w.iter().zip(q_qp).map(|(w, q)| w * q).sum();
        for (k, block) in h.iter().enumerate() {
            let first = if k == 0 { NZ } else { 0 };
            for r in first..NZ + NU {
                for c in first..NZ + NU {
                    value +=
                        0.5 * block[(r, c)] * self.w[l.stage_var(k, r)] * self.w[l.stage_var(k, c)];
                }
            }
        }
        for v in (0..NZ).map(|i| l.z(n, i)).chain(l.slacks()) {
            value += 0.5 * p_diag[v] * self.w[v] * self.w[v];
        }
        value
    }

    /// Plans the next solve's starting working set: with `shift = Some(s)` (a warm NL-MPC
    /// solve, the plan shifted by `s` steps), the last working set shifted by `s` steps (an
    /// entry on control `u_k` or on a state row of step `k` moves to `k - s`, dropped when
    /// `k < s`; the slack bounds stay); `None` starts cold. Later QPs of the same SQP solve start
    /// from the previous QP's working set. No allocation.
    pub fn start(&mut self, shift: Option<usize>) {
        let Some(s) = shift else {
            self.next = NextStart::Cold;
            return;
        };
        let n = self.layout.n;
        self.shifted.clear();
        for &entry in self.solver.working_set() {
            let id = match entry.id {
                ConstraintId::Bound(i) if i >= NU * n => Some(ConstraintId::Bound(i)),
                ConstraintId::Bound(i) => (i >= NU * s).then(|| ConstraintId::Bound(i - NU * s)),
                ConstraintId::Row(r) => self
                    .rows
                    .blocks()
                    .find(|(_, range)| range.contains(&r))
                    .and_then(|(block, range)| {
                        let by = block.rows_per_step() * s;
                        (r - range.start >= by).then(|| ConstraintId::Row(r - by))
                    }),
            };
            if let Some(id) = id {
                self.shifted.push(Active {
                    id,
                    side: entry.side,
                });
            }
        }
        self.next = NextStart::Shifted;
    }
}
