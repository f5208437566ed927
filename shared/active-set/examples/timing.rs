//! Solve times on a random condensed-MPC-shaped QP (n = 62, m = 150, 62 finite bounds, H's
//! diagonal spanning 0.002 .. 6e4, a few constraints active): median cold and warm (previous working set) solve time over
//! a sequence of slightly perturbed linear terms.
//!
//! `taskset -c 1 cargo run -p kmpc-active-set --release --example timing`

#[path = "../tests/common/mod.rs"]
#[allow(dead_code)]
mod common;

use std::time::Instant;

use kmpc_active_set::{Settings, Solver, Start, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 62;
const M: usize = 150;
const SOLVES: usize = 3000;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut qp = common::random_feasible_qp(&mut rng, N, M, 0.0);
    // dense H: diag spanning 0.002 .. 6e4 plus a rank-8 coupling
    let b: Vec<f64> = (0..8 * N).map(|_| rng.random_range(-1.0..1.0)).collect();
    for i in 0..N {
        for j in 0..N {
            let s: f64 = (0..8).map(|k| b[k * N + i] * b[k * N + j]).sum();
            qp.h[i * N + j] = 0.01 * s;
        }
        qp.h[i * N + i] += 10f64.powf(rng.random_range(0.002f64.log10()..6e4f64.log10()));
        qp.lb[i] = -1.5;
        qp.ub[i] = 1.5;
    }
    // rows: |a_i'x| <= c_i with c_i in [2, 6] (some one-sided); the unconstrained minimiser
    // x_unc ~ U(-SPREAD, SPREAD) leaves a few bounds and rows active
    let spread: f64 = std::env::var("SPREAD").map_or(1.0, |v| v.parse().unwrap());
    for i in 0..M {
        let c = rng.random_range(2.0..6.0);
        qp.bl[i] = if i % 3 == 0 { f64::NEG_INFINITY } else { -c };
        qp.bu[i] = c;
    }
    let x_unc: Vec<f64> = (0..N).map(|_| rng.random_range(-spread..spread)).collect();
    let f0: Vec<f64> = (0..N)
        .map(|i| -(0..N).map(|j| qp.h[i * N + j] * x_unc[j]).sum::<f64>())
        .collect();
    let mut cold = Solver::new(N, M, Settings::default()).unwrap();
    let mut warm = Solver::new(N, M, Settings::default()).unwrap();
    for s in [&mut cold, &mut warm] {
        s.set_hessian(&qp.h).unwrap();
        s.set_bounds(&qp.lb, &qp.ub).unwrap();
        s.set_rows(&qp.a, &qp.bl, &qp.bu).unwrap();
        s.set_linear(&f0).unwrap();
    }
    warm.solve(Start::Cold).unwrap();
    let (mut tc, mut tw, mut ic, mut iw, mut active) = (vec![], vec![], vec![], vec![], vec![]);
    let mut f = f0.clone();
    for k in 0..SOLVES {
        // slow drift of the linear term, as between MPC steps
        for (fi, f0i) in f.iter_mut().zip(&f0) {
            *fi = f0i * (1.0 + 0.05 * (k as f64 * 0.01).sin()) + 0.01 * rng.random_range(-1.0..1.0);
        }
        cold.set_linear(&f).unwrap();
        warm.set_linear(&f).unwrap();
        let t0 = Instant::now();
        let sc = cold.solve(Start::Cold).unwrap();
        let t1 = Instant::now();
        let sw = warm.solve(Start::Previous).unwrap();
        let t2 = Instant::now();
        assert!(sc == Status::Solved && sw == Status::Solved);
        assert!(
            (cold.objective() - warm.objective()).abs() <= 1e-8 * (1.0 + cold.objective().abs())
        );
        tc.push((t1 - t0).as_secs_f64() * 1e6);
        tw.push((t2 - t1).as_secs_f64() * 1e6);
        ic.push(cold.iterations() as f64);
        iw.push(warm.iterations() as f64);
        active.push(cold.working_set().len() as f64);
    }
    let p90 = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() * 9 / 10]
    };
    let (mc, mw) = (median(&mut tc), median(&mut tw));
    println!(
        "n={N} m={M} solves={SOLVES} active(median)={}",
        median(&mut active)
    );
    println!(
        "cold: median {mc:.1} us, p90 {:.1} us, iterations(median) {}",
        p90(&mut tc),
        median(&mut ic)
    );
    println!(
        "warm: median {mw:.1} us, p90 {:.1} us, iterations(median) {}",
        p90(&mut tw),
        median(&mut iw)
    );
}
