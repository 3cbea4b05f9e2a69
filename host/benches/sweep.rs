//! Benchmark of one design through the sweep path (`sweep::run::run_design`: truth, funnel,
//! proof, row), at the sweep's default resolution `full` (`perch funnel`'s numbers: both
//! coordinate systems at once) and at `fast` (the leg angle first and the pitch only where
//! needed, a cheaper truth, validation, proof level search and barrier LP; the same Algorithm 2
//! and prover). `full` keeps both cores busy with one design; `fast` runs its coordinate
//! systems one after the other, so its wall time here is about its CPU time, and a sweep's
//! designs/s on 2 cores is about 2 / (CPU-s per design) for either.
use criterion::{Criterion, criterion_group, criterion_main};
use perch_host::sweep::run::{funnel_settings, run_design};
use perch_host::sweep::spec::{Design, Resolution};
use perch_shared::model::Airframe;

fn benches(c: &mut Criterion) {
    let design = Design {
        index: 0,
        values: vec![0.0041],
        airframe: Airframe::nominal(),
    };
    let keys = vec!["stiffness_nm_per_deg".to_string()];
    let mut g = c.benchmark_group("sweep");
    g.sample_size(10);
    for (name, resolution) in [("fast", Resolution::Fast), ("full", Resolution::Full)] {
        let settings = funnel_settings(resolution);
        g.bench_function(format!("one nominal design, {name} resolution"), |b| {
            b.iter(|| run_design(&keys, &design, &settings))
        });
    }
    g.finish();
}

criterion_group!(sweep_benches, benches);
criterion_main!(sweep_benches);
