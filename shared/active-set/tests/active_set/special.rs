//! Degenerate, infeasible and ill-conditioned problems.
#![allow(clippy::needless_range_loop)]

use crate::common::{
    assert_kkt, clarabel, kkt, load, objective, random_feasible_qp, random_spd, solve_cold, Qp, INF,
};
use kmpc_active_set::{Active, Settings, Side, Solver, Start, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Appends rows `(a, bl, bu)` to `qp`.
fn push_row(qp: &mut Qp, a: &[f64], bl: f64, bu: f64) {
    qp.a.extend_from_slice(a);
    qp.bl.push(bl);
    qp.bu.push(bu);
    qp.m += 1;
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A QP with no bounds or rows whose optimum is `x0` once the rows added by the caller hold:
/// `f = -H x0 - sum_k c_k a_k` is set by [`set_f_for_vertex`].
fn empty_qp(rng: &mut ChaCha8Rng, n: usize) -> Qp {
    Qp {
        n,
        m: 0,
        h: random_spd(rng, n),
        f: vec![0.0; n],
        lb: vec![-INF; n],
        ub: vec![INF; n],
        a: vec![],
        bl: vec![],
        bu: vec![],
    }
}

/// `f = -H x0 - A' c` so that `x0` with row multipliers `c` satisfies stationarity.
fn set_f_for_vertex(qp: &mut Qp, x0: &[f64], c: &[f64]) {
    let n = qp.n;
    for i in 0..n {
        let hx: f64 = (0..n).map(|j| qp.h[i * n + j] * x0[j]).sum();
        let atc: f64 = (0..qp.m).map(|r| qp.a[r * n + i] * c[r]).sum();
        qp.f[i] = -hx - atc;
    }
}

fn assert_same_optimum(qp: &Qp, s: &Solver, x0: &[f64], what: &str) {
    assert_kkt(qp, s, what);
    let gap = objective(qp, s.x()) - objective(qp, x0);
    assert!(
        gap.abs() <= 1e-9 * (1.0 + objective(qp, x0).abs()),
        "{what}: objective gap {gap}"
    );
}

#[test]
fn duplicated_rows_give_the_same_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for case in 0..40 {
        let qp = random_feasible_qp(&mut rng, 20, 30, 10.0);
        let base = solve_cold(&qp, Settings::default());
        let mut dup = qp.clone();
        for r in 0..qp.m {
            for _ in 0..2 {
                push_row(
                    &mut dup,
                    &qp.a[r * qp.n..(r + 1) * qp.n],
                    qp.bl[r],
                    qp.bu[r],
                );
            }
        }
        let s = solve_cold(&dup, Settings::default());
        assert_kkt(&dup, &s, &format!("case {case}"));
        let (o1, o2) = (base.objective(), s.objective());
        assert!(
            (o1 - o2).abs() <= 1e-9 * (1.0 + o1.abs()),
            "case {case}: {o1} vs {o2}"
        );
    }
}

#[test]
fn linearly_dependent_active_rows_and_zero_multipliers() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..50 {
        let n = rng.random_range(3..30);
        let mut qp = empty_qp(&mut rng, n);
        let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a1: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a2: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a3: Vec<f64> = a1.iter().zip(&a2).map(|(x, y)| 2.0 * x - 0.5 * y).collect();
        let a4: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        for a in [&a1, &a2, &a3, &a4] {
            push_row(&mut qp, a, -INF, dot(a, &x0)); // all four touch x0
        }
        // a3 is dependent on a1, a2; a4 is active with a zero multiplier.
        let c = [1.0, 1.0, 1.0, 0.0];
        set_f_for_vertex(&mut qp, &x0, &c);
        let s = solve_cold(&qp, Settings::default());
        assert_same_optimum(&qp, &s, &x0, &format!("case {case}"));
        assert!(
            s.working_set().len() <= 3,
            "case {case}: {:?}",
            s.working_set()
        );
    }
}

#[test]
fn many_redundant_constraints() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for case in 0..20 {
        let n = 15;
        let mut qp = random_feasible_qp(&mut rng, n, 5, 20.0);
        for _ in 0..200 {
            // positive combinations of the upper sides of the 5 rows (redundant or touching)
            let w: Vec<f64> = (0..5).map(|_| rng.random_range(0.0..1.0)).collect();
            let mut a = vec![0.0; n];
            let mut bu = 0.0;
            for (r, wr) in w.iter().enumerate() {
                if qp.bu[r].is_finite() {
                    for j in 0..n {
                        a[j] += wr * qp.a[r * n + j];
                    }
                    bu += wr * qp.bu[r];
                }
            }
            push_row(&mut qp, &a, -INF, bu + [0.0, 0.1][rng.random_range(0..2)]);
        }
        let s = solve_cold(&qp, Settings::default());
        assert_kkt(&qp, &s, &format!("case {case}"));
        let (_, obj) = clarabel(&qp);
        assert!(
            (s.objective() - obj).abs() <= 1e-6 * (1.0 + obj.abs()),
            "case {case}"
        );
    }
}

#[test]
fn vertex_with_more_active_constraints_than_variables() {
    // n = 2: five constraints through (0.5, 0.5), the objective pulls toward (10, 10).
    let qp = Qp {
        n: 2,
        m: 3,
        h: vec![1.0, 0.0, 0.0, 1.0],
        f: vec![-10.0, -10.0],
        lb: vec![-INF, -INF],
        ub: vec![0.5, 0.5],
        a: vec![1.0, 1.0, 1.0, -1.0, 2.0, 1.0],
        bl: vec![-INF, -INF, -INF],
        bu: vec![1.0, 0.0, 1.5],
    };
    let s = solve_cold(&qp, Settings::default());
    assert!((s.x()[0] - 0.5).abs() < 1e-12 && (s.x()[1] - 0.5).abs() < 1e-12);
    assert_kkt(&qp, &s, "2-D vertex");
    // random: 3n rows through x0, n of them with positive multipliers
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for case in 0..30 {
        let n = rng.random_range(2..25);
        let mut qp = empty_qp(&mut rng, n);
        let x0: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        for _ in 0..3 * n {
            let a: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            push_row(&mut qp, &a, -INF, dot(&a, &x0));
        }
        let c: Vec<f64> = (0..3 * n)
            .map(|r| {
                if r % 3 == 0 {
                    rng.random_range(0.1..2.0)
                } else {
                    0.0
                }
            })
            .collect();
        set_f_for_vertex(&mut qp, &x0, &c);
        let s = solve_cold(&qp, Settings::default());
        assert_same_optimum(&qp, &s, &x0, &format!("case {case}"));
    }
}

fn assert_infeasible(qp: &Qp, what: &str) {
    let mut s = load(qp, Settings::default());
    assert_eq!(
        s.solve(Start::Cold).unwrap(),
        Status::PrimalInfeasible,
        "{what}"
    );
    assert_eq!(s.status(), Status::PrimalInfeasible);
}

#[test]
fn contradictory_constraints_are_primal_infeasible() {
    let n = 3;
    let id = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let base = Qp {
        n,
        m: 0,
        h: id,
        f: vec![1.0, -2.0, 0.5],
        lb: vec![-INF; n],
        ub: vec![INF; n],
        a: vec![],
        bl: vec![],
        bu: vec![],
    };
    let mut two_rows = base.clone();
    push_row(&mut two_rows, &[1.0, 1.0, 0.0], -INF, -1.0);
    push_row(&mut two_rows, &[1.0, 1.0, 0.0], 1.0, INF);
    assert_infeasible(&two_rows, "a'x <= -1 and a'x >= 1");
    let mut boxed = base.clone();
    boxed.lb = vec![0.0; n];
    boxed.ub = vec![1.0; n];
    push_row(&mut boxed, &[1.0, 1.0, 1.0], 3.5, INF);
    assert_infeasible(&boxed, "box and sum x >= 3.5");
    let mut eqs = base.clone();
    push_row(&mut eqs, &[1.0, 1.0, 0.0], 1.0, 1.0);
    push_row(&mut eqs, &[2.0, 2.0, 0.0], 3.0, 3.0);
    assert_infeasible(&eqs, "inconsistent equalities");
    let mut bound_eq = base;
    bound_eq.lb[0] = 2.0;
    bound_eq.ub[0] = 2.0;
    push_row(&mut bound_eq, &[1.0, 0.0, 0.0], -INF, 1.0);
    assert_infeasible(&bound_eq, "x0 = 2 and x0 <= 1");
}

#[test]
fn random_infeasible_combinations() {
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    for case in 0..60 {
        let n = rng.random_range(2..40);
        let m = rng.random_range(0..60);
        let mut qp = random_feasible_qp(&mut rng, n, m, 5.0);
        // a1'x <= u1, a2'x <= u2, (a1 + a2)'x >= u1 + u2 + gap: empty
        let a1: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a2: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (u1, u2) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let sum: Vec<f64> = a1.iter().zip(&a2).map(|(x, y)| x + y).collect();
        push_row(&mut qp, &a1, -INF, u1);
        push_row(&mut qp, &a2, -INF, u2);
        push_row(&mut qp, &sum, u1 + u2 + [1.0, 1e-3][case % 2], INF);
        assert_infeasible(&qp, &format!("case {case}"));
        // a warm start of every row at a random side cannot hide the infeasibility
        let ws: Vec<Active> = (0..qp.m)
            .map(|r| Active::row(r, [Side::Lower, Side::Upper][rng.random_range(0..2)]))
            .collect();
        let mut s = load(&qp, Settings::default());
        assert_eq!(
            s.solve(Start::Given(&ws)).unwrap(),
            Status::PrimalInfeasible,
            "warm case {case}"
        );
    }
}

/// `H = Q diag(d) Q'` with `Q` a product of random Householder reflections and
/// `d_i = 10^(lo + (hi - lo) i / (n - 1))`; `rotate = false` gives the diagonal itself.
fn spread_hessian(rng: &mut ChaCha8Rng, n: usize, lo: f64, hi: f64, rotate: bool) -> Vec<f64> {
    let d: Vec<f64> = (0..n)
        .map(|i| 10f64.powf(lo + (hi - lo) * i as f64 / (n - 1) as f64))
        .collect();
    let mut q = vec![0.0; n * n];
    for i in 0..n {
        q[i * n + i] = 1.0;
    }
    if rotate {
        for _ in 0..3 {
            let v: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let vv = dot(&v, &v);
            for r in 0..n {
                let qv: f64 = (0..n).map(|j| q[r * n + j] * v[j]).sum();
                for j in 0..n {
                    q[r * n + j] -= 2.0 * qv * v[j] / vv;
                }
            }
        }
    }
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            h[i * n + j] = (0..n).map(|k| q[i * n + k] * d[k] * q[j * n + k]).sum();
        }
    }
    for i in 0..n {
        for j in 0..i {
            let s = 0.5 * (h[i * n + j] + h[j * n + i]);
            h[i * n + j] = s;
            h[j * n + i] = s;
        }
    }
    h
}

#[test]
fn ill_conditioned_hessians_with_and_without_proximal_iterations() {
    // soak: KMPC_AS_ILL_CASES, KMPC_AS_SEED
    let var =
        |name: &str, default: u64| std::env::var(name).map_or(default, |v| v.parse().unwrap());
    let mut rng = ChaCha8Rng::seed_from_u64(15 + var("KMPC_AS_SEED", 0));
    let prox = Settings {
        proximal_eps: 1e-4,
        ..Settings::default()
    };
    for case in 0..var("KMPC_AS_ILL_CASES", 24) as usize {
        let (n, m) = [(62, 150), (30, 60), (10, 20)][case % 3];
        let (lo, hi) = [(-3.0, 5.0), (-5.0, 5.0), (-2.7, 4.8)][case / 3 % 3];
        let mut qp = random_feasible_qp(&mut rng, n, m, 10.0);
        qp.h = spread_hessian(&mut rng, n, lo, hi, case % 2 == 0);
        let (_, reference) = clarabel(&qp);
        for (settings, what) in [(Settings::default(), "plain"), (prox, "proximal")] {
            let mut s = load(&qp, settings);
            let status = s.solve(Start::Cold).unwrap();
            assert_eq!(status, Status::Solved, "case {case} {what}");
            let k = kkt(&qp, s.x(), s.y_bounds(), s.y_rows());
            assert!(
                k.primal <= 1e-8 && k.dual_sign <= 1e-8 && k.stationarity <= 1e-7,
                "case {case} {what}: {k:?}"
            );
            let obj = s.objective();
            assert!(
                (obj - reference).abs() <= 1e-6 * (1.0 + obj.abs()),
                "case {case} {what}: {obj} vs clarabel {reference}"
            );
        }
    }
}

#[test]
fn semidefinite_hessian_needs_and_works_with_proximal_iterations() {
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let n = 12;
    let mut qp = random_feasible_qp(&mut rng, n, 20, 3.0);
    // rank-4 H; every variable boxed so the problem is bounded
    let b: Vec<f64> = (0..4 * n).map(|_| rng.random_range(-1.0..1.0)).collect();
    for i in 0..n {
        for j in 0..n {
            qp.h[i * n + j] = (0..4).map(|k| b[k * n + i] * b[k * n + j]).sum();
        }
        qp.lb[i] = qp.lb[i].max(-5.0);
        qp.ub[i] = qp.ub[i].min(5.0);
    }
    let mut plain = Solver::new(n, qp.m, Settings::default()).unwrap();
    assert!(
        plain.set_hessian(&qp.h).is_err(),
        "a singular H is refused without proximal eps"
    );
    let prox = Settings {
        proximal_eps: 1e-2,
        max_proximal_iter: 5000,
        max_iter: 100_000,
        ..Settings::default()
    };
    let s = solve_cold(&qp, prox);
    let (_, reference) = clarabel(&qp);
    let obj = s.objective();
    assert!(
        (obj - reference).abs() <= 1e-6 * (1.0 + obj.abs()),
        "{obj} vs clarabel {reference}"
    );
    let k = kkt(&qp, s.x(), s.y_bounds(), s.y_rows());
    assert!(k.primal <= 1e-8 && k.stationarity <= 1e-8, "{k:?}");
}

#[test]
fn badly_scaled_rows_give_the_same_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for case in 0..30 {
        let (n, m) = (rng.random_range(2..40), rng.random_range(1..100));
        let qp = random_feasible_qp(&mut rng, n, m, 10.0);
        let mut scaled = qp.clone();
        for r in 0..m {
            let c = 10f64.powf(rng.random_range(-3.0..3.0));
            for v in &mut scaled.a[r * n..(r + 1) * n] {
                *v *= c;
            }
            scaled.bl[r] *= c;
            scaled.bu[r] *= c;
        }
        let (a, b) = (
            solve_cold(&qp, Settings::default()),
            solve_cold(&scaled, Settings::default()),
        );
        let (oa, ob) = (a.objective(), b.objective());
        assert!(
            (oa - ob).abs() <= 1e-8 * (1.0 + oa.abs()),
            "case {case}: {oa} vs {ob}"
        );
        let k = kkt(&scaled, b.x(), b.y_bounds(), b.y_rows());
        assert!(
            k.stationarity <= 1e-8 && k.dual_sign <= 1e-8 && k.primal <= 1e-8,
            "case {case}: {k:?}"
        );
    }
}

#[test]
fn overflow_is_reported_as_a_numerical_error_not_a_solution() {
    // H = 1e-300 I is positive definite, but x_unc = -f / 1e-300 overflows to infinity.
    let qp = Qp {
        n: 2,
        m: 0,
        h: vec![1e-300, 0.0, 0.0, 1e-300],
        f: vec![1e10, -1e10],
        lb: vec![-INF; 2],
        ub: vec![INF; 2],
        a: vec![],
        bl: vec![],
        bu: vec![],
    };
    let mut s = load(&qp, Settings::default());
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::NumericalError);
}
