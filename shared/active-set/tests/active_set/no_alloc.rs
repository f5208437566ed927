//! A counting global allocator proves that no solve (cold, warm, given, proximal, infeasible,
//! capped) and no data update allocates. The count is this test thread's, so the suite's other
//! tests, running in parallel, do not disturb it.

use crate::common::{load, random_feasible_qp, INF};
use kmpc_active_set::{Active, Settings, Side, Start, Status};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// This thread's allocations while `f` runs (the suite's counting global allocator).
fn allocations(f: impl FnOnce()) -> usize {
    kmpc_alloc_count::count_allocations(f).1 as usize
}

#[test]
fn solves_and_data_updates_do_not_allocate() {
    let probe = allocations(|| drop(std::hint::black_box(vec![1u8; 16])));
    assert_eq!(probe, 1, "the counter sees an allocation");
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    let qp = random_feasible_qp(&mut rng, 62, 150, 10.0);
    let mut s = load(
        &qp,
        Settings {
            time_budget: Some(std::time::Duration::from_secs(5)),
            ..Settings::default()
        },
    );
    let garbage: Vec<Active> = (0..300)
        .map(|i| Active::row(i % 150, [Side::Lower, Side::Upper][i % 2]))
        .collect();
    let mut f2 = qp.f.clone();
    f2[0] += 1.0;
    let mut infeasible_bl = qp.bl.clone();
    let mut infeasible_bu = qp.bu.clone();
    infeasible_bl[0] = 1e3;
    infeasible_bu[0] = INF;
    infeasible_bl[1] = -INF;
    infeasible_bu[1] = -1e3;
    let a1: Vec<f64> = qp.a[..62]
        .iter()
        .chain(&qp.a[..62])
        .copied()
        .chain(qp.a[124..].iter().copied())
        .collect();
    let mut prox = load(
        &qp,
        Settings {
            proximal_eps: 1e-3,
            ..Settings::default()
        },
    );
    let mut capped = load(
        &qp,
        Settings {
            max_iter: 3,
            ..Settings::default()
        },
    );
    let h = qp.h.clone();

    let count = allocations(|| {
        assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved);
        s.set_linear(&f2).unwrap();
        assert_eq!(s.solve(Start::Previous).unwrap(), Status::Solved);
        assert_eq!(s.solve(Start::Given(&garbage)).unwrap(), Status::Solved);
        s.set_hessian(&h).unwrap();
        s.set_bounds(&qp.lb, &qp.ub).unwrap();
        assert_eq!(s.solve(Start::Previous).unwrap(), Status::Solved);
        assert_eq!(prox.solve(Start::Cold).unwrap(), Status::Solved);
        assert_eq!(capped.solve(Start::Cold).unwrap(), Status::MaxIterations);
        s.set_rows(&a1, &infeasible_bl, &infeasible_bu).unwrap();
        assert_eq!(s.solve(Start::Previous).unwrap(), Status::PrimalInfeasible);
        assert!(s.set_row_sides(&qp.bu, &qp.bl).is_err()); // an error path without allocating
    });
    assert_eq!(count, 0, "allocations during solves and updates");
}
