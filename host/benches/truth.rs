//! Benchmarks of the true ROA: one trajectory, and the whole converged nominal truth.
use criterion::{Criterion, criterion_group, criterion_main};
use perch_host::truth::{self, TruthSettings};
use perch_shared::model::{self, Airframe, RAD_PER_DEG};
use perch_shared::sim::{self, SimSettings};

fn benches(c: &mut Criterion) {
    let af = Airframe::nominal();
    let eq = model::equilibrium(&af).unwrap();
    let s = SimSettings::default();
    let x0 = [96.0 * RAD_PER_DEG, -60.0 * RAD_PER_DEG];
    c.bench_function("one trajectory (96°, -60°/s) to perched", |b| {
        b.iter(|| sim::simulate(&af, &eq, std::hint::black_box(x0), &s, |_, _| {}))
    });
    let mut g = c.benchmark_group("truth");
    g.sample_size(10);
    g.bench_function("nominal converged truth", |b| {
        b.iter(|| truth::compute(&af, &TruthSettings::default(), &|_, _, _| {}).unwrap())
    });
    g.finish();
}

criterion_group!(truth_benches, benches);
criterion_main!(truth_benches);
