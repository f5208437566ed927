//! The sparse matrices of NL-MPC's multiple-shooting QP ([`super::subproblem`]): the cost
//! diagonal (23), the Hessian's block pattern and the constraint matrix, with the slot keys
//! through which each SQP iteration writes its values in place.

use super::shooting::{ShootControlJacobian, ShootStateJacobian};
use super::shooting::{Z_PSI, Z_Y};
use super::subproblem::Layout;
use crate::qp::cost::CostDiagonal;
use crate::qp::csc::{CscBuilder, Slots};
use crate::qp::rows::{Block, OcpRows};
use crate::qp::{LTR_OUTPUTS, OUT_Y};
use clarabel::algebra::CscMatrix;
use kmpc_vehicle::vehicle::NU;

/// Slot key of `A_k[i, j]` in A.
pub(super) fn a_key<const NZ: usize>(k: usize, i: usize, j: usize) -> usize {
    NZ * NZ * k + NZ * i + j
}

/// Slot key of `B_k[i, c]` in A (after the `NZ * NZ * n` keys of the `A_k`).
pub(super) fn b_key<const NZ: usize>(n: usize, k: usize, i: usize, c: usize) -> usize {
    NZ * NZ * n + NZ * NU * k + NU * i + c
}

/// Slot key of the LTR definition row of step `k` (1..N), output `c`: its coefficient on input
/// `a` of the stage it reads (`a < NZ`: `z[a]`, else `u[a - NZ]`), after the dynamics' keys.
pub(super) fn ltr_key<const NZ: usize, const NZU: usize>(
    n: usize,
    k: usize,
    c: usize,
    a: usize,
) -> usize {
    (NZ * NZ + NZ * NU) * n + NZU * (LTR_OUTPUTS * (k - 1) + c) + a
}

/// The stage an LTR output reads: the step's start (`c < 2`, `z_{k-1}`) or end (`z_k`), both
/// under `u_{k-1}`; `None` for `z_0`, the fixed current state.
pub(super) fn ltr_state(k: usize, c: usize) -> Option<usize> {
    let j = if c < 2 { k - 1 } else { k };
    (j > 0).then_some(j)
}

/// Slot key of stage `k`'s Hessian entry `(a, c)` in P.
pub(super) fn p_key<const NZU: usize>(k: usize, a: usize, c: usize) -> usize {
    NZU * NZU * k + NZU * a + c
}

/// The cost diagonal (23) over `w` and the linear term.
pub(super) fn cost_terms<const NZ: usize>(
    layout: &Layout<NZ>,
    cost: &CostDiagonal,
) -> (Vec<f64>, Vec<f64>) {
    let mut p_diag = vec![0.0; layout.vars()];
    for k in 0..layout.n {
        for c in 0..NU {
            p_diag[layout.u(k, c)] = cost.control[c];
        }
        p_diag[layout.z(k + 1, Z_Y)] = cost.output[OUT_Y];
        p_diag[layout.z(k + 1, Z_PSI)] = cost.output[crate::qp::OUT_PSI];
    }
    let mut q = vec![0.0; layout.vars()];
    for (i, v) in layout.slacks().enumerate() {
        p_diag[v] = cost.slack[i];
        q[v] = cost.slack_linear[i];
    }
    (p_diag, q)
}

/// P: the Lagrangian Hessian, block diagonal over the stages' inputs (z_k, u_k) (NZU x NZU for
/// k >= 1, the 2 x 2 u_0 block for k = 0), the diagonal of z_N and of the slacks. Upper
/// triangle, as Clarabel takes it; values start at the cost Hessian.
pub(super) fn hessian_matrix<const NZ: usize, const NZU: usize>(
    layout: &Layout<NZ>,
    p_diag: &[f64],
) -> (CscMatrix<f64>, Slots) {
    let (n, nvar) = (layout.n, layout.vars());
    let mut p = CscBuilder::new(nvar, nvar, NZU * NZU * n);
    let value = |r: usize, c: usize| if r == c { p_diag[r] } else { 0.0 };
    for k in 0..n {
        let first = if k == 0 { NZ } else { 0 };
        for a in first..NZU {
            for c in a..NZU {
                let (va, vc) = (layout.stage_var(k, a), layout.stage_var(k, c));
                let (r, col) = (va.min(vc), va.max(vc));
                p.push_slot(r, col, value(r, col), p_key::<NZU>(k, a, c));
            }
        }
    }
    for v in (0..NZ).map(|i| layout.z(n, i)).chain(layout.slacks()) {
        p.push(v, v, value(v, v));
    }
    p.build()
}

/// A: the shooting rows `z_{k+1} - A_k z_k - B_k u_k` at the Jacobians `a0`, `b0` (slotted),
/// then the shared inequality rows.
pub(super) fn constraint_matrix<const NZ: usize, const NZU: usize>(
    rows: &OcpRows,
    layout: &Layout<NZ>,
    a0: &[ShootStateJacobian<NZ>],
    b0: &[ShootControlJacobian<NZ>],
) -> (CscMatrix<f64>, Slots) {
    let n = layout.n;
    let keys = NZ * NZ * n + NZ * NU * n + NZU * LTR_OUTPUTS * n;
    let mut a = CscBuilder::new(rows.len(), layout.vars(), keys);
    let dynamics = rows.rows(Block::Dynamics).start;
    for k in 0..n {
        for i in 0..NZ {
            let row = dynamics + NZ * k + i;
            a.push(row, layout.z(k + 1, i), 1.0);
            if k > 0 {
                for j in 0..NZ {
                    a.push_slot(row, layout.z(k, j), -a0[k][(i, j)], a_key::<NZ>(k, i, j));
                }
            }
            for c in 0..NU {
                a.push_slot(row, layout.u(k, c), -b0[k][(i, c)], b_key::<NZ>(n, k, i, c));
            }
        }
    }
    if layout.ltr {
        let first = rows.rows(Block::LtrDefinition).start;
        for k in 1..=n {
            for c in 0..LTR_OUTPUTS {
                let row = first + LTR_OUTPUTS * (k - 1) + c;
                a.push(row, layout.l(k, c), 1.0);
                if let Some(j) = ltr_state(k, c) {
                    for i in 0..NZ {
                        a.push_slot(row, layout.z(j, i), 0.0, ltr_key::<NZ, NZU>(n, k, c, i));
                    }
                }
                for i in 0..NU {
                    a.push_slot(
                        row,
                        layout.u(k - 1, i),
                        0.0,
                        ltr_key::<NZ, NZU>(n, k, c, NZ + i),
                    );
                }
            }
        }
    }
    rows.push_inequalities(layout, &mut a, None);
    a.build()
}
