//! Solve time on the MPC-shaped problem (n = 62, m = 150, about 10 constraints active), cold
//! and warm-started from the previous working set, the linear term alternating between two
//! nearby values so each solve has work to do.
//!
//! `taskset -c 1 cargo bench -p kmpc-active-set --bench solve`

#[path = "../tests/active_set/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use kmpc_active_set::{Settings, Start, Status};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn bench_solve(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (qp, f0) = common::mpc_shaped_qp(&mut rng, 62, 150, 0.8);
    let f1: Vec<f64> = f0.iter().map(|v| 1.03 * v + 0.01).collect();
    let mut s = common::load(&qp, Settings::default());
    let mut group = c.benchmark_group("active-set-62x150");
    for (name, start) in [("cold", Start::Cold), ("warm", Start::Previous)] {
        let mut k = 0usize;
        group.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                s.set_linear(if k % 2 == 0 { &f0 } else { &f1 }).unwrap();
                assert_eq!(s.solve(start).unwrap(), Status::Solved);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_solve);
criterion_main!(benches);
