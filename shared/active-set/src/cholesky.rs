//! Dense Cholesky factor `H = R'R` (`R` upper triangular, row-major, stride `n`) and the
//! triangular solves with `R` and `R'`. Only the upper triangle of the buffer is read or written.

use crate::dot::dot;

/// Factorises in place: on entry `r` holds `H` (row-major, only `j >= i` read), on exit its upper
/// triangle holds `R` with `H + shift I = R'R`. The strictly lower triangle is zeroed.
///
/// `R_jj = sqrt(H_jj + shift - sum_{k<j} R_kj^2)`,
/// `R_jc = (H_jc - sum_{k<j} R_kj R_kc) / R_jj` for `c > j`.
///
/// Returns `Err((j, pivot))` at the first pivot that is not positive and finite.
pub(crate) fn factorize(r: &mut [f64], n: usize, shift: f64) -> Result<(), (usize, f64)> {
    for j in 0..n {
        for c in 0..j {
            r[j * n + c] = 0.0;
        }
        // Rows k < j are final: subtract their contributions from row j (right-looking form:
        // row j of H minus sum_k R_kj * row k of R).
        let mut pivot = r[j * n + j] + shift;
        for k in 0..j {
            let rkj = r[k * n + j];
            pivot -= rkj * rkj;
        }
        if !(pivot > 0.0 && pivot.is_finite()) {
            return Err((j, pivot));
        }
        let rjj = pivot.sqrt();
        r[j * n + j] = rjj;
        for c in j + 1..n {
            let mut s = r[j * n + c];
            for k in 0..j {
                s -= r[k * n + j] * r[k * n + c];
            }
            r[j * n + c] = s / rjj;
        }
    }
    Ok(())
}

/// Solves `R' w = b` in place (`b` becomes `w`), skipping the leading `start` entries, which
/// must be zero in `b` (a bound row `e_i` has `start = i`).
///
/// Column form: `w_i = b_i / R_ii`, then `b_j -= R_ij w_i` for `j > i` (rows of `R`, contiguous).
pub(crate) fn solve_rt(r: &[f64], n: usize, b: &mut [f64], start: usize) {
    for i in start..n {
        let row = &r[i * n..(i + 1) * n];
        let wi = b[i] / row[i];
        b[i] = wi;
        for j in i + 1..n {
            b[j] -= row[j] * wi;
        }
    }
}

/// Solves `R x = w` in place (`w` becomes `x`) by back substitution:
/// `x_i = (w_i - sum_{j>i} R_ij x_j) / R_ii`.
pub(crate) fn solve_r(r: &[f64], n: usize, w: &mut [f64]) {
    for i in (0..n).rev() {
        let row = &r[i * n..(i + 1) * n];
        let s = w[i] - dot(&row[i + 1..], &w[i + 1..]);
        w[i] = s / row[i];
    }
}

/// `|R x|^2 = x'R'R x` (the quadratic term of the objective) with `R` upper triangular.
pub(crate) fn quad_form(r: &[f64], n: usize, x: &[f64]) -> f64 {
    let mut sum = 0.0;
    for i in 0..n {
        let row = &r[i * n..(i + 1) * n];
        let rx = dot(&row[i..], &x[i..]);
        sum += rx * rx;
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_and_solves_invert_a_small_matrix() {
        let h = [4.0, 2.0, 0.4, 2.0, 5.0, 1.0, 0.4, 1.0, 3.0];
        let mut r = h;
        factorize(&mut r, 3, 0.0).unwrap();
        let b = [1.0, -2.0, 0.5];
        let mut x = b;
        solve_rt(&r, 3, &mut x, 0);
        solve_r(&r, 3, &mut x);
        for i in 0..3 {
            let hx: f64 = (0..3).map(|j| h[i * 3 + j] * x[j]).sum();
            assert!((hx - b[i]).abs() < 1e-12);
        }
        let xhx: f64 = (0..9).map(|k| x[k / 3] * h[k] * x[k % 3]).sum();
        assert!((quad_form(&r, 3, &x) - xhx).abs() < 1e-12);
    }

    #[test]
    fn indefinite_matrix_is_refused_with_its_column() {
        let mut r = [1.0, 2.0, 2.0, 1.0];
        assert_eq!(factorize(&mut r, 2, 0.0).unwrap_err().0, 1);
    }
}
