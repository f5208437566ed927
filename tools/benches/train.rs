//! Training benchmark: generate 100 000 LHS snapshots (CR 100 %, ntf vehicle) and fit one
//! bilinear Koopman model. Target: under 5 s on one core in a release build.
//!
//! Run pinned to one core: `taskset -c 1 cargo bench -p kmpc-tools --bench train`.
//! Criterion prints the median ("time: [low median high]"); the worst repeat is printed by the
//! bench itself after the criterion run.

use criterion::{criterion_group, criterion_main, Criterion};
use kmpc_koopman::{self as koopman, TrainSpec};
use kmpc_vehicle::params::Params;
use std::time::{Duration, Instant};

fn bench_train(c: &mut Criterion) {
    let params = Params::hmmwv();
    let spec = TrainSpec::standard("lhs-cr100").expect("standard model");
    let mut group = c.benchmark_group("train");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(20));
    group.bench_function("lhs-100k-generate", |b| b.iter(|| spec.snapshots(&params)));
    let snapshots = spec.snapshots(&params);
    group.bench_function("lhs-100k-fit", |b| {
        b.iter(|| koopman::fit_spec(&spec, &snapshots, &mut |_| {}).expect("fit"))
    });
    let mut worst = Duration::ZERO;
    group.bench_function("lhs-100k-generate-and-fit", |b| {
        b.iter(|| {
            let t = Instant::now();
            let m = koopman::train(&spec, &params).expect("fit");
            worst = worst.max(t.elapsed());
            m
        })
    });
    group.finish();
    println!(
        "lhs-100k-generate-and-fit: worst repeat {:.3} s",
        worst.as_secs_f64()
    );
}

criterion_group!(benches, bench_train);
criterion_main!(benches);
