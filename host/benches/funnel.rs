//! Benchmark of the whole nominal `perch funnel` pipeline (truth, barriers, Taylor model,
//! Algorithms 1 and 2, validation, artifact), without file output.
use criterion::{Criterion, criterion_group, criterion_main};
use perch_host::funnel::pipeline::{self, FunnelSettings};
use perch_shared::model::Airframe;

fn benches(c: &mut Criterion) {
    let af = Airframe::nominal();
    let mut g = c.benchmark_group("funnel");
    g.sample_size(10);
    g.bench_function("nominal perch funnel pipeline", |b| {
        b.iter(|| pipeline::generate(&af, &FunnelSettings::default(), &|_, _, _| {}).unwrap())
    });
    g.finish();
}

criterion_group!(funnel_benches, benches);
criterion_main!(funnel_benches);
