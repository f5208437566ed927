//! Block-Toeplitz products of the condensed QP ([`super::condensed`]) with O(N^2) 2 x 2-block
//! work, never a general `G'G`.
//!
//! Per step (no blocking) the prediction is `o_k = h_k + sum_{j<k} E_{k-1-j} u_j`, so
//! `G_{k,j} = E_{k-1-j}` (block lower-triangular Toeplitz) and, for steps `i <= j`,
//!
//! `(G'QG)_{ij} = sum_{k>j} E_{k-1-i}' Q E_{k-1-j} = sum_{l=0}^{N-1-j} E_{l+j-i}' Q E_l
//!             = S_{j-i}(N-1-j)`, with the prefix sums `S_d(L) = sum_{l=0}^{L} E_{l+d}' Q E_l`.
//!
//! With move blocking `G = G_step T` (`T` the step-to-move 0/1 map), so
//! `(G'QG)_{mm'} = sum_{i in m} sum_{j in m'} (G_step'QG_step)_{ij}`: every step pair is
//! added once, O(N^2) blocks in all.

use crate::moves::MoveBlocking;
use nalgebra::{Matrix2, SMatrix};

/// Workspace of the products, sized for N steps once.
#[derive(Debug, Clone)]
pub struct ToeplitzWork {
    n: usize,
    /// `(G_step'QG_step)_{ij}` for all steps, block `(i, j)` at `N i + j`.
    step: Vec<Matrix2<f64>>,
}

impl ToeplitzWork {
    /// Workspace for `n` steps.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            step: vec![Matrix2::zeros(); n * n],
        }
    }

    /// Fills the step-level `G'QG` from the Markov parameters `e` (`E_0..E_{N-1}`) and
    /// `Q = diag(q)` by the prefix sums `S_d(L)`. No allocation.
    pub fn step_products(&mut self, e: &[Matrix2<f64>], q: [f64; 2]) {
        let n = self.n;
        let q = Matrix2::new(q[0], 0.0, 0.0, q[1]);
        for d in 0..n {
            // S_d(L) for L = 0..N-1-d; S_d(L) is block (i, i + d) with N-1-(i+d) = L.
            let mut s = Matrix2::zeros();
            for l in 0..n - d {
                s += e[l + d].transpose() * q * e[l];
                let j = n - 1 - l;
                let i = j - d;
                self.step[n * i + j] = s;
                self.step[n * j + i] = s.transpose();
            }
        }
    }

    /// `(G'QG)_{mm'}` over moves: the sum of the step blocks of the steps each move holds.
    pub fn move_block(&self, blocking: &MoveBlocking, m: usize, m2: usize) -> Matrix2<f64> {
        let mut sum = Matrix2::zeros();
        for i in blocking.steps_of(m) {
            for j in blocking.steps_of(m2) {
                sum += self.step[self.n * i + j];
            }
        }
        sum
    }
}

/// `G_{k,m}`: the block of move `m` in output row `k` (k = 1..N; `R` outputs): the Markov
/// parameters of the steps `j < k` that move `m` holds, `sum_j E_{k-1-j}`.
pub fn move_column<const R: usize>(
    e: &[SMatrix<f64, R, 2>],
    blocking: &MoveBlocking,
    k: usize,
    m: usize,
) -> SMatrix<f64, R, 2> {
    let mut sum = SMatrix::zeros();
    for j in blocking.steps_of(m).take_while(|&j| j < k) {
        sum += e[k - 1 - j];
    }
    sum
}
