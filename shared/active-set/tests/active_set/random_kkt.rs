//! Random strictly convex QPs: KKT conditions from an independent checker, and agreement with
//! Clarabel on the objective.

use crate::common::{assert_kkt, clarabel, load, objective, random_feasible_qp};
use clarabel::solver::SolverStatus;
use kmpc_active_set::{Settings, Start, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Number of random cases and the seed: `KMPC_AS_CASES`, `KMPC_AS_SEED` (defaults 400 and 1) for
/// longer soak runs.
fn cases_and_seed() -> (usize, u64) {
    let var =
        |name: &str, default: u64| std::env::var(name).map_or(default, |v| v.parse().unwrap());
    (var("KMPC_AS_CASES", 400) as usize, var("KMPC_AS_SEED", 1))
}

#[test]
fn kkt_holds_on_random_feasible_problems() {
    let (cases, seed) = cases_and_seed();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for case in 0..cases {
        let n = rng.random_range(1..=80);
        let m = rng.random_range(0..=200);
        let f_scale = [0.1, 3.0, 30.0, 1000.0][case % 4];
        let qp = random_feasible_qp(&mut rng, n, m, f_scale);
        let mut s = load(&qp, Settings::default());
        let status = s.solve(Start::Cold).unwrap();
        assert_eq!(status, Status::Solved, "case {case} n={n} m={m}");
        assert_kkt(&qp, &s, &format!("case {case} n={n} m={m}"));
        let obj = objective(&qp, s.x());
        assert!(
            (obj - s.objective()).abs() <= 1e-9 * (1.0 + obj.abs()),
            "case {case}"
        );
    }
}

#[test]
fn objective_agrees_with_clarabel() {
    let (cases, seed) = cases_and_seed();
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
    for case in 0..cases.div_ceil(3) {
        let n = rng.random_range(1..=60);
        let m = rng.random_range(0..=120);
        let qp = random_feasible_qp(&mut rng, n, m, 10.0);
        let mut s = load(&qp, Settings::default());
        assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved, "case {case}");
        let (cl_status, cl_obj) = clarabel(&qp);
        assert_eq!(cl_status, SolverStatus::Solved, "clarabel, case {case}");
        let obj = s.objective();
        assert!(
            (obj - cl_obj).abs() <= 1e-6 * (1.0 + obj.abs()),
            "case {case} n={n} m={m}: active set {obj}, clarabel {cl_obj}"
        );
    }
}

#[test]
fn largest_sizes_solve_and_agree_with_clarabel() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for (case, (n, m)) in [(200, 300), (150, 300), (200, 100)].into_iter().enumerate() {
        let qp = random_feasible_qp(&mut rng, n, m, [3.0, 30.0, 10.0][case]);
        let mut s = load(&qp, Settings::default());
        assert_eq!(s.solve(Start::Cold).unwrap(), Status::Solved, "n={n} m={m}");
        assert_kkt(&qp, &s, &format!("n={n} m={m}"));
        let (_, cl_obj) = clarabel(&qp);
        let obj = s.objective();
        assert!(
            (obj - cl_obj).abs() <= 1e-6 * (1.0 + obj.abs()),
            "n={n} m={m}: {obj} vs {cl_obj}"
        );
    }
}
