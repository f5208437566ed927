//! Test helpers shared by the integration tests: random problem construction, an independent
//! KKT checker (it uses only the problem data and the solver's public outputs) and a reference
//! solve with Clarabel.
#![allow(dead_code, clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use kmpc_active_set::{Settings, Solver, Start, Status};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Infinity shorthand.
pub const INF: f64 = f64::INFINITY;

/// A dense QP `min 1/2 x'Hx + f'x, lb <= x <= ub, bl <= A x <= bu` (row-major).
#[derive(Debug, Clone)]
pub struct Qp {
    pub n: usize,
    pub m: usize,
    pub h: Vec<f64>,
    pub f: Vec<f64>,
    pub lb: Vec<f64>,
    pub ub: Vec<f64>,
    pub a: Vec<f64>,
    pub bl: Vec<f64>,
    pub bu: Vec<f64>,
}

/// `H = B'B / n + diag(delta)`, `delta` in `[0.05, 1]`: symmetric positive definite.
pub fn random_spd(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let b: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            let s: f64 = (0..n).map(|k| b[k * n + i] * b[k * n + j]).sum();
            h[i * n + j] = s / n as f64;
        }
        h[i * n + i] += rng.random_range(0.05..1.0);
    }
    h
}

/// Sides around a value `v` that is feasible: free, lower-only, upper-only, two-sided (with
/// probability ~1/4 touching `v`) or an equality (when `allow_eq`).
pub fn random_sides(rng: &mut ChaCha8Rng, v: f64, allow_eq: bool) -> (f64, f64) {
    let gap = |rng: &mut ChaCha8Rng| {
        if rng.random_bool(0.25) {
            0.0
        } else {
            rng.random_range(0.0..1.0)
        }
    };
    match rng.random_range(0..10) {
        0 | 1 => (-INF, INF),
        2 | 3 => (v - gap(rng), INF),
        4 | 5 => (-INF, v + gap(rng)),
        6 if allow_eq => (v, v),
        _ => (v - gap(rng), v + gap(rng)),
    }
}

/// A random strictly convex QP that is feasible by construction (all sides are placed around
/// `A x0` and `x0`), with a linear term of size `f_scale` pushing the optimum onto the boundary.
pub fn random_feasible_qp(rng: &mut ChaCha8Rng, n: usize, m: usize, f_scale: f64) -> Qp {
    let h = random_spd(rng, n);
    let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let f: Vec<f64> = (0..n)
        .map(|_| f_scale * rng.random_range(-1.0..1.0))
        .collect();
    let a: Vec<f64> = (0..m * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut eq_budget = n / 3;
    let (mut lb, mut ub) = (vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        let (l, u) = random_sides(rng, x0[i], eq_budget > 0);
        eq_budget = eq_budget.saturating_sub((l == u) as usize);
        (lb[i], ub[i]) = (l, u);
    }
    let (mut bl, mut bu) = (vec![0.0; m], vec![0.0; m]);
    for i in 0..m {
        let ax: f64 = (0..n).map(|j| a[i * n + j] * x0[j]).sum();
        let (l, u) = random_sides(rng, ax, eq_budget > 0);
        eq_budget = eq_budget.saturating_sub((l == u) as usize);
        (bl[i], bu[i]) = (l, u);
    }
    Qp {
        n,
        m,
        h,
        f,
        lb,
        ub,
        a,
        bl,
        bu,
    }
}

/// A condensed-MPC-shaped QP: dense `H` with diagonal spanning `0.002 .. 6e4` (log-uniform)
/// plus a rank-8 coupling, all bounds `|x_i| <= 1.5`, rows `|a_i'x| <= c_i` (`c_i` in `[2, 6]`,
/// every third one-sided), and `f = -H x_unc` with `x_unc ~ U(-spread, spread)`; `spread = 0.8`
/// leaves about 10 constraints active at `n = 62`, `m = 150`. Returns the QP and its `f`.
pub fn mpc_shaped_qp(rng: &mut ChaCha8Rng, n: usize, m: usize, spread: f64) -> (Qp, Vec<f64>) {
    let mut qp = random_feasible_qp(rng, n, m, 0.0);
    let b: Vec<f64> = (0..8 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    for i in 0..n {
        for j in 0..n {
            let s: f64 = (0..8).map(|k| b[k * n + i] * b[k * n + j]).sum();
            qp.h[i * n + j] = 0.01 * s;
        }
        qp.h[i * n + i] += 10f64.powf(rng.random_range(0.002f64.log10()..6e4f64.log10()));
        qp.lb[i] = -1.5;
        qp.ub[i] = 1.5;
    }
    for i in 0..m {
        let c = rng.random_range(2.0..6.0);
        qp.bl[i] = if i % 3 == 0 { -INF } else { -c };
        qp.bu[i] = c;
    }
    let x_unc: Vec<f64> = (0..n).map(|_| rng.random_range(-spread..spread)).collect();
    qp.f = (0..n)
        .map(|i| -(0..n).map(|j| qp.h[i * n + j] * x_unc[j]).sum::<f64>())
        .collect();
    let f = qp.f.clone();
    (qp, f)
}

/// A solver loaded with `qp`.
pub fn load(qp: &Qp, settings: Settings) -> Solver {
    let mut s = Solver::new(qp.n, qp.m, settings).unwrap();
    s.set_hessian(&qp.h).unwrap();
    s.set_linear(&qp.f).unwrap();
    s.set_bounds(&qp.lb, &qp.ub).unwrap();
    s.set_rows(&qp.a, &qp.bl, &qp.bu).unwrap();
    s
}

/// Cold solve of `qp`, asserting `Solved`.
pub fn solve_cold(qp: &Qp, settings: Settings) -> Solver {
    let mut s = load(qp, settings);
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
    s
}

/// Worst residuals of the KKT conditions (each already scaled, see [`kkt`]).
#[derive(Debug, Clone, Copy)]
pub struct Kkt {
    /// `|Hx + f + A'y + y_b|_inf / (1 + |f|_inf + |Hx|_inf + |A'y|_inf)`.
    pub stationarity: f64,
    /// Largest side violation divided by `1 + |side|`.
    pub primal: f64,
    /// Largest multiplier on an infinite side, or of the wrong sign for its side.
    pub dual_sign: f64,
    /// Largest `|y| * distance to the side it belongs to`, divided by `1 + |y|`.
    pub complementarity: f64,
}

/// Residuals of one constraint `l <= v <= u` with multiplier `y`, folded into `k`.
fn constraint(k: &mut Kkt, v: f64, l: f64, u: f64, y: f64) {
    k.primal = k
        .primal
        .max((l - v) / (1.0 + l.abs()))
        .max((v - u) / (1.0 + u.abs()));
    if y > 0.0 {
        let d = if u.is_finite() { (u - v).abs() } else { INF };
        k.dual_sign = k.dual_sign.max(if u.is_finite() { 0.0 } else { y });
        k.complementarity = k.complementarity.max(if d.is_finite() {
            y * d / (1.0 + y)
        } else {
            0.0
        });
    } else if y < 0.0 {
        let d = if l.is_finite() { (v - l).abs() } else { INF };
        k.dual_sign = k.dual_sign.max(if l.is_finite() { 0.0 } else { -y });
        k.complementarity = k.complementarity.max(if d.is_finite() {
            -y * d / (1.0 + -y)
        } else {
            0.0
        });
    }
}

/// Independent KKT check of `(x, y_b, y_r)` for `qp` (sign convention:
/// `Hx + f + A'y_r + y_b = 0`, `y >= 0` at an upper side, `y <= 0` at a lower side).
pub fn kkt(qp: &Qp, x: &[f64], yb: &[f64], yr: &[f64]) -> Kkt {
    let (n, m) = (qp.n, qp.m);
    let mut k = Kkt {
        stationarity: 0.0,
        primal: 0.0,
        dual_sign: 0.0,
        complementarity: 0.0,
    };
    let (mut res_max, mut scale) = (0.0f64, 1.0f64);
    for i in 0..n {
        let hx: f64 = (0..n).map(|j| qp.h[i * n + j] * x[j]).sum();
        let aty: f64 = (0..m).map(|r| qp.a[r * n + i] * yr[r]).sum();
        res_max = res_max.max((hx + qp.f[i] + aty + yb[i]).abs());
        scale = scale.max(hx.abs()).max(qp.f[i].abs()).max(aty.abs());
        constraint(&mut k, x[i], qp.lb[i], qp.ub[i], yb[i]);
    }
    for r in 0..m {
        let ax: f64 = (0..n).map(|j| qp.a[r * n + j] * x[j]).sum();
        constraint(&mut k, ax, qp.bl[r], qp.bu[r], yr[r]);
    }
    k.stationarity = res_max / scale;
    k
}

/// Asserts the KKT residuals of the solver's outputs: stationarity `1e-8`, primal `1e-8`,
/// dual sign `1e-8`, complementarity `1e-6` (all scaled as in [`Kkt`]).
pub fn assert_kkt(qp: &Qp, s: &Solver, what: &str) {
    let k = kkt(qp, s.x(), s.y_bounds(), s.y_rows());
    assert!(
        k.stationarity <= 1e-8
            && k.primal <= 1e-8
            && k.dual_sign <= 1e-8
            && k.complementarity <= 1e-6,
        "{what}: {k:?}"
    );
}

/// Objective `1/2 x'Hx + f'x` evaluated from the data.
pub fn objective(qp: &Qp, x: &[f64]) -> f64 {
    let n = qp.n;
    let mut v = 0.0;
    for i in 0..n {
        let hx: f64 = (0..n).map(|j| qp.h[i * n + j] * x[j]).sum();
        v += 0.5 * x[i] * hx + qp.f[i] * x[i];
    }
    v
}

/// Solves `qp` with Clarabel (rows `s = b - A x`, zero cone for equalities, non-negative cone
/// for each finite inequality side); returns its status and objective.
pub fn clarabel(qp: &Qp) -> (SolverStatus, f64) {
    let n = qp.n;
    type Rows = Vec<(Vec<f64>, f64)>;
    let (mut eq, mut ineq): (Rows, Rows) = (vec![], vec![]);
    let row = |c: &[f64], sgn: f64| c.iter().map(|v| sgn * v).collect::<Vec<f64>>();
    let mut add = |c: Vec<f64>, l: f64, u: f64| {
        if l == u {
            eq.push((c, u));
        } else {
            if u.is_finite() {
                ineq.push((row(&c, 1.0), u));
            }
            if l.is_finite() {
                ineq.push((row(&c, -1.0), -l));
            }
        }
    };
    for i in 0..n {
        let mut e = vec![0.0; n];
        e[i] = 1.0;
        add(e, qp.lb[i], qp.ub[i]);
    }
    for r in 0..qp.m {
        add(qp.a[r * n..(r + 1) * n].to_vec(), qp.bl[r], qp.bu[r]);
    }
    let (ne, ni) = (eq.len(), ineq.len());
    let rows: Vec<&(Vec<f64>, f64)> = eq.iter().chain(ineq.iter()).collect();
    let dense_a: Vec<Vec<f64>> = rows.iter().map(|(c, _)| c.clone()).collect();
    let b: Vec<f64> = rows.iter().map(|(_, v)| *v).collect();
    let a = csc(&dense_a, rows.len(), n, false);
    let hrows: Vec<Vec<f64>> = (0..n).map(|i| qp.h[i * n..(i + 1) * n].to_vec()).collect();
    let p = csc(&hrows, n, n, true);
    let mut cones = vec![];
    if ne > 0 {
        cones.push(ZeroConeT(ne));
    }
    if ni > 0 {
        cones.push(NonnegativeConeT(ni));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .unwrap();
    let mut solver = DefaultSolver::new(&p, &qp.f, &a, &b, &cones, settings).unwrap();
    solver.solve();
    (solver.solution.status, solver.solution.obj_val)
}

/// Dense rows to CSC (only `row <= col` when `upper`).
fn csc(rows: &[Vec<f64>], nrows: usize, ncols: usize, upper: bool) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for c in 0..ncols {
        for (r, row) in rows.iter().enumerate() {
            if row[c] != 0.0 && (!upper || r <= c) {
                rowval.push(r);
                nzval.push(row[c]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(nrows, ncols, colptr, rowval, nzval)
}
