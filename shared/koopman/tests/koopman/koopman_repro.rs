//! Reproducibility and coverage: the same seed gives the same model file bytes; other seeds give
//! other matrices with nearly the same NRMSE curve; LHS fills every stratum exactly once.

use kmpc_koopman::validate::{binned_nrmse, rate_ranges};
use kmpc_koopman::{file, train, KoopmanModel, Method, TrainSpec};
use kmpc_vehicle::params::Params;
use kmpc_vehicle::vehicle::{Vehicle, PSI, R, U, V};

fn spec(method: Method, samples: usize, seed: u64) -> TrainSpec {
    let mut s = TrainSpec::standard("lhs-cr70").unwrap();
    s.method = method;
    s.samples = samples;
    s.seed = seed;
    s
}

fn bytes(s: &TrainSpec) -> String {
    file::to_text(&train(s, &Params::hmmwv()).unwrap()).unwrap()
}

#[test]
fn same_seed_gives_identical_file_bytes() {
    for method in [Method::Lhs, Method::Ol1, Method::Ol2] {
        let s = spec(method, 800, 42);
        assert_eq!(bytes(&s), bytes(&s), "{method}");
    }
}

#[test]
fn other_seeds_differ_in_matrices_but_agree_in_nrmse() {
    let params = Params::hmmwv();
    let models: Vec<KoopmanModel> = [11, 12]
        .iter()
        .map(|&seed| train(&spec(Method::Lhs, 2500, seed), &params).unwrap())
        .collect();
    assert_ne!(models[0].a, models[1].a);
    let test = spec(Method::Lhs, 2000, 99).snapshots(&params);
    let vehicle = Vehicle::new(params, kmpc_vehicle::tire::TireKind::Ntf);
    let alpha: Vec<f64> = test
        .iter()
        .map(|s| vehicle.tire_state(&s.xi, &s.u).alpha_f.abs())
        .collect();
    let ranges = rate_ranges(&test);
    let curves: Vec<Vec<Option<f64>>> = models
        .iter()
        .map(|m| binned_nrmse(m, &test, &alpha, &ranges, 8, 0.05).means(50))
        .collect();
    let mut compared = 0;
    for (a, b) in curves[0].iter().zip(&curves[1]) {
        if let (Some(a), Some(b)) = (a, b) {
            compared += 1;
            let rel = (a - b).abs() / a.max(*b);
            assert!(rel < 0.15, "NRMSE {a} vs {b} ({rel:.3} apart)");
        }
    }
    assert!(compared >= 6, "only {compared} bins populated");
}

#[test]
fn lhs_fills_every_stratum_of_every_dimension_once() {
    let params = Params::hmmwv();
    for n in [1, 13, 1000] {
        let s = spec(Method::Lhs, n, n as u64);
        let snaps = s.snapshots(&params);
        let (bx, cr, act) = (s.training_box, s.cr / 100.0, params.actuator);
        let unit: Vec<[f64; 6]> = snaps
            .iter()
            .map(|p| {
                let u = p.xi[U];
                let (lo, hi) = (cr * act.ax_min(u), cr * act.ax_max(u));
                let mut w = [0.0; 6];
                for (k, i) in [R, V, PSI, U].into_iter().enumerate() {
                    w[k] = (p.xi[i] - bx.lo[k]) / (bx.hi[k] - bx.lo[k]);
                }
                w[4] = (p.u[0] - lo) / (hi - lo);
                w[5] = (p.u[1] / (cr * act.delta_max) + 1.0) / 2.0;
                w
            })
            .collect();
        for d in 0..6 {
            let mut hits = vec![0; n];
            for w in &unit {
                // Stratum of the sample, robust to the rounding of the box map.
                let k = ((w[d] * n as f64) - 1e-9)
                    .floor()
                    .clamp(0.0, n as f64 - 1.0) as usize;
                hits[k] += 1;
            }
            assert!(
                hits.iter().all(|&h| h == 1),
                "n = {n}, dimension {d}: {hits:?}"
            );
        }
    }
}
