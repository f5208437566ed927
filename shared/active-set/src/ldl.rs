//! LDL' factor of the working-set Gram matrix `G = M_W' M_W` (entries `G_kj = m_k'm_j`,
//! `m_k = R^{-T} a_k`), updated recursively: a constraint entering appends a row, one leaving is
//! removed by a stable rank-one update of the trailing block. Never refactorised.

use crate::dot::dot;

/// Unit lower-triangular `L` (row-major, stride `cap`, strictly lower part used) and diagonal `D`.
#[derive(Debug, Clone)]
pub(crate) struct Ldl {
    cap: usize,
    len: usize,
    l: Vec<f64>,
    d: Vec<f64>,
    /// Candidate row of an append: `y = L^{-1} g`, then `l = D^{-1} y`.
    row: Vec<f64>,
    /// Scratch of the removal's rank-one update.
    w: Vec<f64>,
}

/// Result of [`Ldl::try_append`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Append {
    /// The row was appended with this pivot.
    Added,
    /// The pivot `D_new` was below `pivot_tol * g_ii`: the new constraint is (numerically) a
    /// combination of the working set; nothing changed, [`Ldl::dependent_coefficients`] gives it.
    Dependent,
}

impl Ldl {
    /// Sized for at most `cap` rows.
    pub(crate) fn new(cap: usize) -> Self {
        Self {
            cap,
            len: 0,
            l: vec![0.0; cap * cap],
            d: vec![0.0; cap],
            row: vec![0.0; cap],
            w: vec![0.0; cap],
        }
    }

    /// Number of rows.
    pub(crate) fn len(&self) -> usize {
        self.len
    }

    /// Empties the factor.
    pub(crate) fn clear(&mut self) {
        self.len = 0;
    }

    /// Tries to append the row `[g' g_ii]` of `G` (`g_k = m_k'm_new` over the current rows):
    /// `L y = g`, `l = D^{-1} y`, `D_new = g_ii - y'D^{-1}y`. Appends when
    /// `D_new > pivot_tol * g_ii` and the factor has room.
    pub(crate) fn try_append(&mut self, g: &[f64], g_ii: f64, pivot_tol: f64) -> Append {
        let p = self.len;
        let cap = self.cap;
        let mut d_new = g_ii;
        for j in 0..p {
            let lj = &self.l[j * cap..j * cap + j];
            let y = g[j] - dot(lj, &self.row[..j]); // forward substitution on the unit lower L
            self.row[j] = y;
        }
        for j in 0..p {
            let y = self.row[j];
            d_new -= y * y / self.d[j];
        }
        if p == cap || d_new.is_nan() || d_new <= pivot_tol * g_ii {
            // keep y for dependent_coefficients
            return Append::Dependent;
        }
        for j in 0..p {
            self.l[p * cap + j] = self.row[j] / self.d[j];
        }
        self.d[p] = d_new;
        self.len = p + 1;
        Append::Added
    }

    /// After a [`Append::Dependent`] result: the coefficients `z = G^{-1} g` of
    /// `m_new ~ M_W z`, written into `z[..len]` (`z = L^{-T} D^{-1} y`).
    pub(crate) fn dependent_coefficients(&self, z: &mut [f64]) {
        let p = self.len;
        for j in 0..p {
            z[j] = self.row[j] / self.d[j];
        }
        self.backward(z);
    }

    /// Solves `G x = b` in place over `b[..len]`: `L y = b`, `y /= D`, `L' x = y`.
    pub(crate) fn solve(&self, b: &mut [f64]) {
        let p = self.len;
        let cap = self.cap;
        for j in 0..p {
            let lj = &self.l[j * cap..j * cap + j];
            b[j] -= dot(lj, &b[..j]);
        }
        for j in 0..p {
            b[j] /= self.d[j];
        }
        self.backward(b);
    }

    /// Solves `L' x = y` in place over `b[..len]`.
    fn backward(&self, b: &mut [f64]) {
        let cap = self.cap;
        for r in (0..self.len).rev() {
            let xr = b[r];
            let lr = &self.l[r * cap..r * cap + r];
            for (bc, lrc) in b[..r].iter_mut().zip(lr) {
                *bc -= lrc * xr;
            }
        }
    }

    /// Removes row and column `k` of `G`. With `L = [L11 0 0; l21' 1 0; L31 l32 L33]` the trailing
    /// block becomes `L33 D3 L33' + d_k l32 l32'`, refactorised by the rank-one update of Gill,
    /// Golub, Murray and Saunders (1974, method C1), which keeps `D` positive.
    pub(crate) fn remove(&mut self, k: usize) {
        let p = self.len;
        let cap = self.cap;
        debug_assert!(k < p);
        // Shift rows k+1.. up one place, dropping column k; collect l32 into w.
        for r in k + 1..p {
            self.w[r - k - 1] = self.l[r * cap + k];
            for c in 0..k {
                self.l[(r - 1) * cap + c] = self.l[r * cap + c];
            }
            for c in k + 1..r {
                self.l[(r - 1) * cap + c - 1] = self.l[r * cap + c];
            }
        }
        let mut alpha = self.d[k];
        for r in k + 1..p {
            self.d[r - 1] = self.d[r];
        }
        self.len = p - 1;
        // Rank-one update of rows/cols k..p-1 (new numbering) with alpha w w'.
        let t = p - 1 - k;
        for j in 0..t {
            let jj = k + j;
            let pj = self.w[j];
            let d_old = self.d[jj];
            let d_new = d_old + alpha * pj * pj;
            let beta = pj * alpha / d_new;
            alpha *= d_old / d_new;
            self.d[jj] = d_new;
            for i in j + 1..t {
                let li = &mut self.l[(k + i) * cap + jj];
                self.w[i] -= pj * *li;
                *li += beta * self.w[i];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gram matrix of the rows of `v` (each of length `n`).
    fn gram(v: &[Vec<f64>]) -> Vec<Vec<f64>> {
        v.iter()
            .map(|a| {
                v.iter()
                    .map(|b| a.iter().zip(b).map(|(x, y)| x * y).sum())
                    .collect()
            })
            .collect()
    }

    fn build(v: &[Vec<f64>]) -> Ldl {
        let g = gram(v);
        let mut f = Ldl::new(v.len() + 1);
        for (i, gi) in g.iter().enumerate() {
            assert_eq!(f.try_append(&gi[..i], gi[i], 1e-12), Append::Added);
        }
        f
    }

    fn check_solve(f: &Ldl, v: &[Vec<f64>]) {
        let g = gram(v);
        let b: Vec<f64> = (0..v.len()).map(|i| 1.0 + i as f64).collect();
        let mut x = b.clone();
        f.solve(&mut x);
        for i in 0..v.len() {
            let gx: f64 = (0..v.len()).map(|j| g[i][j] * x[j]).sum();
            assert!((gx - b[i]).abs() < 1e-9, "row {i}: {gx} vs {}", b[i]);
        }
    }

    fn vectors() -> Vec<Vec<f64>> {
        (0..5)
            .map(|i| {
                (0..6)
                    .map(|j| ((i * 7 + j * 3) % 5) as f64 - 1.5 + (i == j) as i32 as f64)
                    .collect()
            })
            .collect()
    }

    #[test]
    fn append_then_solve_matches_gram() {
        let v = vectors();
        check_solve(&build(&v), &v);
    }

    #[test]
    fn remove_each_position_matches_the_gram_of_the_rest() {
        for k in 0..5 {
            let mut v = vectors();
            let mut f = build(&v);
            f.remove(k);
            v.remove(k);
            assert_eq!(f.len(), 4);
            check_solve(&f, &v);
        }
    }

    #[test]
    fn dependent_row_is_refused_with_its_coefficients() {
        let v = vectors();
        let mut f = build(&v[..3]);
        let new: Vec<f64> = (0..6).map(|j| 2.0 * v[0][j] - v[2][j]).collect();
        let g: Vec<f64> = v[..3]
            .iter()
            .map(|a| a.iter().zip(&new).map(|(x, y)| x * y).sum())
            .collect();
        let gii: f64 = new.iter().map(|x| x * x).sum();
        assert_eq!(f.try_append(&g, gii, 1e-10), Append::Dependent);
        let mut z = [0.0; 3];
        f.dependent_coefficients(&mut z);
        for (zi, want) in z.iter().zip([2.0, 0.0, -1.0]) {
            assert!((zi - want).abs() < 1e-9);
        }
    }
}
