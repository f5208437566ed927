//! Solve times on a random condensed-MPC-shaped QP (n = 62, m = 150, 62 finite bounds, H's
//! diagonal spanning 0.002 .. 6e4, a few constraints active): median cold and warm (previous working set) solve time over
//! a sequence of slightly perturbed linear terms.
//!
//! `taskset -c 1 cargo run -p kmpc-active-set --release --example timing`

#[path = "../tests/active_set/common/mod.rs"]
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
    let spread: f64 = std::env::var("SPREAD").map_or(0.8, |v| v.parse().unwrap());
    let (qp, f0) = common::mpc_shaped_qp(&mut rng, N, M, spread);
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
