//! The problem shape kmpc will solve: n = 62, m = 150, H's diagonal spanning 0.002 .. 6e4,
//! a few constraints active; KKT, Clarabel agreement and warm-started sequences, with and
//! without proximal iterations.

use crate::common::{assert_kkt, clarabel, load, mpc_shaped_qp};
use kmpc_active_set::{Settings, Start, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn mpc_shaped_problems_solve_cold_and_warm() {
    let mut rng = ChaCha8Rng::seed_from_u64(40);
    let prox = Settings {
        proximal_eps: 1e-3,
        ..Settings::default()
    };
    for case in 0..12 {
        let spread = [0.8, 1.0, 1.5, 3.0][case % 4];
        let (mut qp, f0) = mpc_shaped_qp(&mut rng, 62, 150, spread);
        for settings in [Settings::default(), prox] {
            let mut s = load(&qp, settings);
            let mut cold = load(&qp, settings);
            s.solve(Start::Cold).unwrap();
            for step in 0..10 {
                for (f, f0) in qp.f.iter_mut().zip(&f0) {
                    *f = f0 * (1.0 + 0.02 * step as f64) + 0.01 * rng.random_range(-1.0..1.0);
                }
                s.set_linear(&qp.f).unwrap();
                cold.set_linear(&qp.f).unwrap();
                assert_eq!(s.solve(Start::Previous).unwrap(), Status::Solved);
                assert_eq!(cold.solve(Start::Cold).unwrap(), Status::Solved);
                let what = format!("case {case} step {step} eps {}", settings.proximal_eps);
                assert_kkt(&qp, &s, &what);
                let (ow, oc) = (s.objective(), cold.objective());
                assert!(
                    (ow - oc).abs() <= 1e-8 * (1.0 + oc.abs()),
                    "{what}: {ow} vs {oc}"
                );
            }
            let (_, reference) = clarabel(&qp);
            let obj = s.objective();
            assert!(
                (obj - reference).abs() <= 1e-6 * (1.0 + obj.abs()),
                "case {case}: {obj} vs {reference}"
            );
        }
    }
}

#[test]
fn identical_inputs_give_bit_identical_outputs() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let (qp, _) = mpc_shaped_qp(&mut rng, 62, 150, 1.0);
    let run = || {
        let mut s = load(&qp, Settings::default());
        s.solve(Start::Cold).unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
        (
            bits(s.x()),
            bits(s.y_bounds()),
            bits(s.y_rows()),
            s.working_set().to_vec(),
            s.iterations(),
        )
    };
    assert_eq!(run(), run());
}
