//! Warm starts (good, shifted, bad) and the iteration cap and time budget.

use std::time::{Duration, Instant};

use crate::common::{assert_kkt, load, random_feasible_qp, Qp};
use kmpc_active_set::{Active, Settings, Side, SolveError, Solver, Start, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `qp` with `f` and the finite sides moved by up to `size`.
fn perturb(rng: &mut ChaCha8Rng, qp: &Qp, size: f64) -> Qp {
    let mut p = qp.clone();
    for v in p.f.iter_mut() {
        *v += size * 10.0 * rng.random_range(-1.0..1.0);
    }
    for i in 0..p.m {
        // widen only, so the problem stays feasible
        p.bl[i] -= size * rng.random_range(0.0..1.0);
        p.bu[i] += size * rng.random_range(0.0..1.0);
    }
    p
}

fn load_into(s: &mut Solver, qp: &Qp) {
    s.set_linear(&qp.f).unwrap();
    s.set_bounds(&qp.lb, &qp.ub).unwrap();
    s.set_rows(&qp.a, &qp.bl, &qp.bu).unwrap();
}

#[test]
fn warm_start_on_perturbed_sequences_is_faster_and_agrees() {
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    let (mut cold_iters, mut warm_iters) = (0u32, 0u32);
    for seq in 0..6 {
        let base = random_feasible_qp(&mut rng, 62, 150, 10.0);
        let mut warm = load(&base, Settings::default());
        assert_eq!(warm.solve(Start::Cold).unwrap(), Status::Solved);
        let mut cold = load(&base, Settings::default());
        for step in 0..20 {
            let qp = perturb(&mut rng, &base, 1e-3 * (1 + step % 4) as f64);
            load_into(&mut warm, &qp);
            load_into(&mut cold, &qp);
            assert_eq!(warm.solve(Start::Previous).unwrap(), Status::Solved);
            assert_eq!(cold.solve(Start::Cold).unwrap(), Status::Solved);
            assert_kkt(&qp, &warm, &format!("seq {seq} step {step}"));
            let (ow, oc) = (warm.objective(), cold.objective());
            assert!(
                (ow - oc).abs() <= 1e-9 * (1.0 + oc.abs()),
                "seq {seq} step {step}"
            );
            warm_iters += warm.iterations();
            cold_iters += cold.iterations();
        }
    }
    assert!(
        2 * warm_iters < cold_iters,
        "warm {warm_iters} vs cold {cold_iters} iterations"
    );
}

#[test]
fn given_and_shifted_working_sets_are_used() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let qp = random_feasible_qp(&mut rng, 30, 60, 10.0);
    let mut s = load(&qp, Settings::default());
    s.solve(Start::Cold).unwrap();
    let cold_iters = s.iterations();
    let ws: Vec<Active> = s.working_set().to_vec();
    let mut t = load(&qp, Settings::default());
    assert_eq!(t.solve(Start::Given(&ws)).unwrap(), Status::Solved);
    assert!(
        t.iterations() < cold_iters,
        "{} vs {cold_iters}",
        t.iterations()
    );
    assert!((t.objective() - s.objective()).abs() <= 1e-9 * (1.0 + s.objective().abs()));
    let mut ours: Vec<Active> = t.working_set().to_vec();
    ours.sort_by_key(|e| format!("{e:?}"));
    let mut theirs = ws.clone();
    theirs.sort_by_key(|e| format!("{e:?}"));
    assert_eq!(ours, theirs, "the optimal working set is kept");
}

/// Garbage working sets: random entries (duplicates, infinite sides, wrong sides, dependent
/// rows, far more than n entries) must still give the cold solution.
#[test]
fn bad_warm_starts_still_give_the_solution() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    for case in 0..60 {
        let n = rng.random_range(2..40);
        let m = rng.random_range(0..80);
        let qp = random_feasible_qp(&mut rng, n, m, 10.0);
        let reference = crate::common::solve_cold(&qp, Settings::default()).objective();
        let count = rng.random_range(0..3 * (n + m));
        let garbage: Vec<Active> = (0..count)
            .map(|_| {
                let side = [Side::Lower, Side::Upper, Side::Equal][rng.random_range(0..3)];
                if m == 0 || rng.random_bool(0.4) {
                    Active::bound(rng.random_range(0..n), side)
                } else {
                    Active::row(rng.random_range(0..m), side)
                }
            })
            .collect();
        let mut s = load(&qp, Settings::default());
        assert_eq!(
            s.solve(Start::Given(&garbage)).unwrap(),
            Status::Solved,
            "case {case}"
        );
        assert_kkt(&qp, &s, &format!("case {case}"));
        assert!(
            (s.objective() - reference).abs() <= 1e-9 * (1.0 + reference.abs()),
            "case {case}"
        );
        assert!(s.working_set().len() <= n);
    }
}

#[test]
fn warm_start_with_an_index_out_of_range_is_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let qp = random_feasible_qp(&mut rng, 5, 3, 1.0);
    let mut s = load(&qp, Settings::default());
    let bad = [Active::bound(1, Side::Upper), Active::row(3, Side::Lower)];
    let err = s.solve(Start::Given(&bad)).unwrap_err();
    assert_eq!(
        err,
        SolveError::WarmStartIndex {
            position: 1,
            what: "row",
            index: 3,
            count: 3
        }
    );
    assert_eq!(
        err.to_string(),
        "warm start entry 1 names row 3, but there are only 3"
    );
    assert_eq!(s.status(), Status::Unsolved);
}

#[test]
fn iteration_cap_is_reported_and_never_claims_optimality() {
    let mut rng = ChaCha8Rng::seed_from_u64(24);
    let qp = random_feasible_qp(&mut rng, 40, 100, 30.0);
    let full = crate::common::solve_cold(&qp, Settings::default()).iterations();
    assert!(full > 4);
    for cap in [1, 2, full / 2, full - 1] {
        let mut s = load(
            &qp,
            Settings {
                max_iter: cap,
                ..Settings::default()
            },
        );
        assert_eq!(
            s.solve(Start::Cold).unwrap(),
            Status::MaxIterations,
            "cap {cap}"
        );
        assert!(s.iterations() <= cap);
    }
    let mut s = load(
        &qp,
        Settings {
            max_iter: full,
            ..Settings::default()
        },
    );
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
}

#[test]
fn time_budget_and_deadline_are_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(25);
    let qp = random_feasible_qp(&mut rng, 60, 150, 30.0);
    let zero = Settings {
        time_budget: Some(Duration::ZERO),
        ..Settings::default()
    };
    let mut s = load(&qp, zero);
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::TimeLimit);
    let mut s = load(
        &qp,
        Settings {
            clock_check_interval: 1,
            ..Settings::default()
        },
    );
    let past = Instant::now();
    assert_eq!(
        s.solve_with_deadline(Start::Cold, Some(past)).unwrap(),
        Status::TimeLimit
    );
    assert_eq!(s.status(), Status::TimeLimit);
    let generous = Instant::now() + Duration::from_secs(60);
    assert_eq!(
        s.solve_with_deadline(Start::Cold, Some(generous)).unwrap(),
        Status::Solved
    );
    let roomy = Settings {
        time_budget: Some(Duration::from_secs(60)),
        ..Settings::default()
    };
    s.set_settings(roomy).unwrap();
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
}

#[test]
fn proximal_iteration_cap_is_reported() {
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let qp = random_feasible_qp(&mut rng, 20, 30, 10.0);
    let settings = Settings {
        proximal_eps: 10.0,
        max_proximal_iter: 2,
        ..Settings::default()
    };
    let mut s = load(&qp, settings);
    assert_eq!(s.solve(Start::Cold).unwrap(), Status::MaxIterations);
    assert_eq!(s.proximal_iterations(), 2);
}

/// `Start::Previous` with unchanged `H` and `A` keeps the working set's rows; sides that become
/// infinite, equalities that appear or disappear, and a changed `A` must all still give the cold
/// solution.
#[test]
fn previous_working_set_survives_side_changes_and_new_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    for case in 0..40 {
        let (n, m) = (rng.random_range(3..30), rng.random_range(1..60));
        let mut qp = random_feasible_qp(&mut rng, n, m, 10.0);
        let mut warm = load(&qp, Settings::default());
        warm.solve(Start::Cold).unwrap();
        for step in 0..8 {
            let ws: Vec<Active> = warm.working_set().to_vec();
            // change the sides of some working-set entries
            for e in ws.iter().take(3) {
                let (lo, up) = match e.id {
                    kmpc_active_set::ConstraintId::Bound(i) => (&mut qp.lb[i], &mut qp.ub[i]),
                    kmpc_active_set::ConstraintId::Row(i) => (&mut qp.bl[i], &mut qp.bu[i]),
                };
                match (step + case) % 4 {
                    0 => (*lo, *up) = (f64::NEG_INFINITY, f64::INFINITY), // side becomes infinite
                    1 if lo.is_finite() && up.is_finite() => *up = *lo + 0.5 * (*up - *lo).min(1.0), // tightens
                    2 if lo.is_finite() => *up = *lo, // becomes an equality
                    3 if *lo == *up => *up = *lo + 0.3, // an equality opens
                    _ => {}
                }
                if !lo.is_finite() && !up.is_finite() && step % 2 == 0 {
                    *lo = -1e3; // keep the problem bounded in a few coordinates
                }
            }
            if step == 5 {
                for v in qp.a.iter_mut() {
                    *v *= 1.0 + 0.01 * rng.random_range(-1.0..1.0); // A changes: rebuild path
                }
            }
            warm.set_bounds(&qp.lb, &qp.ub).unwrap();
            warm.set_rows(&qp.a, &qp.bl, &qp.bu).unwrap();
            let mut cold = load(&qp, Settings::default());
            let sc = cold.solve(Start::Cold).unwrap();
            let sw = warm.solve(Start::Previous).unwrap();
            assert_eq!(sc, sw, "case {case} step {step}");
            if sc == Status::Solved {
                assert_kkt(&qp, &warm, &format!("case {case} step {step}"));
                let (ow, oc) = (warm.objective(), cold.objective());
                assert!(
                    (ow - oc).abs() <= 1e-9 * (1.0 + oc.abs()),
                    "case {case} step {step}"
                );
            }
        }
    }
}
