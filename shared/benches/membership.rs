//! One funnel membership evaluation (target < 50 ns) and one box evaluation, on the example
//! funnel (quadratic V, two barriers) and on a full-size one (quartic V, six quartic barriers).
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use perch_shared::funnel::{Funnel, example};
use perch_shared::model::RAD_PER_DEG;
use perch_shared::poly::Poly2;

/// The example funnel with V and six barriers replaced by dense quartics (same level sets near
/// the centre): the size of the paper's Algorithm 2 output.
fn quartic_funnel() -> Funnel {
    let base = example::ellipse_with_nose_barrier().expect("example funnel");
    let mut data = base.data().clone();
    let quartic = |c0: f64, s: f64| {
        let terms = perch_shared::poly::EXPONENTS
            .iter()
            .take(perch_shared::poly::n_monomials(4))
            .enumerate()
            .map(|(k, [i, j])| ([u32::from(*i), u32::from(*j)], if k == 0 { c0 } else { s / (k as f64 + 1.0) }));
        Poly2::from_terms(terms).expect("quartic")
    };
    data.v = quartic(0.0, 0.05);
    data.barriers.clear();
    for i in 0..6 {
        let mut b = base.data().barriers[0].clone();
        b.poly = quartic(5.0, -0.01 * (i as f64 + 1.0));
        data.barriers.push(b).expect("capacity");
    }
    Funnel::new(data).expect("valid")
}

fn bench(c: &mut Criterion) {
    let ex = example::ellipse_with_nose_barrier().expect("example funnel");
    let q = quartic_funnel();
    let x = [95.0 * RAD_PER_DEG, 10.0 * RAD_PER_DEG];
    assert!(ex.inside(x));
    let r = [0.5 * RAD_PER_DEG, 2.0 * RAD_PER_DEG];
    c.bench_function("inside/example (quadratic V, 2 barriers)", |b| b.iter(|| black_box(&ex).inside(black_box(x))));
    c.bench_function("inside/quartic (quartic V, 6 quartic barriers)", |b| b.iter(|| black_box(&q).inside(black_box(x))));
    c.bench_function("evaluate/quartic (V + all margins)", |b| b.iter(|| black_box(&q).evaluate(black_box(x))));
    c.bench_function("inside_box/example", |b| b.iter(|| black_box(&ex).inside_box(black_box(x), black_box(r))));
    c.bench_function("inside_box/quartic", |b| b.iter(|| black_box(&q).inside_box(black_box(x), black_box(r))));
}

criterion_group!(benches, bench);
criterion_main!(benches);
