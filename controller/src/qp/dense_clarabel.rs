//! A reference [`DenseBackend`] on Clarabel: a fresh solver per solve (it allocates; for tests
//! and comparisons, not the control loop), tolerances 1e-11 (the a_x directions are nearly flat,
//! so looser gaps leave the moves off by ~1e-6). `P` is the dense upper triangle of H in CSC; every
//! finite bound becomes a nonnegative-cone row.

use super::condensed::{DenseBackend, DenseQp};
use super::QpOutcome;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SupportedConeT};

/// Clarabel on the dense QP, with the signed multipliers of the last solve.
#[derive(Debug, Clone, Default)]
pub struct ClarabelDense {
    /// Row multipliers `lambda` (m): positive at an active upper side, negative at a lower one.
    pub row_multipliers: Vec<f64>,
    /// Variable-bound multipliers `mu` (n), signed the same way; KKT: `Hx + f + A'lambda + mu = 0`.
    pub bound_multipliers: Vec<f64>,
}

impl DenseBackend for ClarabelDense {
    fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> QpOutcome {
        let n = qp.n;
        let (mut colptr, mut rowval, mut pval) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            for i in 0..=j {
                rowval.push(i);
                pval.push(qp.h[i + n * j]);
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, pval);
        // Rows (index, sign, is_row): sign * (a'x) <= sign * bound.
        let mut rows: Vec<(usize, f64, bool)> = Vec::new();
        let mut b = Vec::new();
        for r in 0..qp.m {
            for (bound, sign) in [(qp.bu[r], 1.0), (qp.bl[r], -1.0)] {
                if bound.is_finite() {
                    rows.push((r, sign, true));
                    b.push(sign * bound);
                }
            }
        }
        for i in 0..n {
            for (bound, sign) in [(qp.ub[i], 1.0), (qp.lb[i], -1.0)] {
                if bound.is_finite() {
                    rows.push((i, sign, false));
                    b.push(sign * bound);
                }
            }
        }
        let dense: Vec<Vec<f64>> = rows
            .iter()
            .map(|&(r, sign, is_row)| {
                (0..n)
                    .map(|j| match is_row {
                        true => sign * qp.a[n * r + j],
                        false if j == r => sign,
                        false => 0.0,
                    })
                    .collect()
            })
            .collect();
        let a = CscMatrix::from(&dense);
        let a = if rows.is_empty() {
            CscMatrix::zeros((0, n))
        } else {
            a
        };
        let cones = [SupportedConeT::NonnegativeConeT(rows.len())];
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .tol_gap_abs(1e-11)
            .tol_gap_rel(1e-11)
            .tol_feas(1e-11)
            .build()
            .expect("default settings");
        let mut solver =
            DefaultSolver::new(&p, &qp.f, &a, &b, &cones, settings).expect("the dense QP is valid");
        solver.solve();
        x.copy_from_slice(&solver.solution.x);
        self.row_multipliers = vec![0.0; qp.m];
        self.bound_multipliers = vec![0.0; n];
        for (&(r, sign, is_row), &z) in rows.iter().zip(&solver.solution.z) {
            let target = if is_row {
                &mut self.row_multipliers[r]
            } else {
                &mut self.bound_multipliers[r]
            };
            *target += sign * z;
        }
        QpOutcome::of(&solver)
    }
}
