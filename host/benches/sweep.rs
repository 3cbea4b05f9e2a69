//! Benchmark of one design through the sweep path (`sweep::run::run_design`: truth, funnel in
//! both coordinate systems, proof, row), at the sweep's default resolution `full` (`perch
//! funnel`'s numbers) and at `fast` (cheaper validation, proof level search and barrier LP;
//! the same truth and prover). Designs/s on 2 cores is about 2 / (CPU-s per design): a design
//! keeps both cores busy.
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
