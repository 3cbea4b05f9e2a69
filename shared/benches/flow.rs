//! The basin's validated integration (`perch_shared::flow`, `perch_shared::basin`): one step
//! of the C¹ Lohner integrator on a box near the nominal rest state, and one cell's proof
//! (`basin::prove_cell`) from a cell 0.05 wide at z = (0.5, −0.5) until its set lies in the
//! target |z| ≤ 0.3 (a stand-in for F: the cost of a cell, not a proof of one).

use std::hint::black_box;

use criterion::Criterion;
use perch_shared::basin::{CellSettings, Target, prove_cell};
use perch_shared::coords::Coordinates;
use perch_shared::flow::{FlowSet, IVec, System};
use perch_shared::interval::Interval;
use perch_shared::model::{self, Airframe, RAD_PER_DEG};

/// The box |z| ≤ 0.3.
struct Disc;

impl Target for Disc {
    fn holds(&self, z: &IVec) -> bool {
        z.iter().all(|s| s.lo() >= -0.3 && s.hi() <= 0.3)
    }
    fn may_hold(&self, z: &IVec) -> bool {
        z.iter().all(|s| s.hi() >= -0.3 && s.lo() <= 0.3)
    }
}

fn iv(lo: f64, hi: f64) -> Interval {
    Interval::new(lo, hi).expect("a valid interval")
}

fn main() {
    let af = Airframe::nominal();
    let eq = model::equilibrium(&af).expect("the nominal rest state");
    let sys = System {
        airframe: &af,
        coordinates: Coordinates::Pitch,
        y0: [eq.q_a_rad, 0.0],
        d: [7.0 * RAD_PER_DEG, 60.0 * RAD_PER_DEG],
    };
    let mut c = Criterion::default().configure_from_args();
    let near_rest = FlowSet::from_box(&[iv(0.09, 0.11), iv(-0.11, -0.09)]);
    c.bench_function("flow/one_step_2ms", |b| {
        b.iter(|| {
            sys.step(black_box(&near_rest), 0.002)
                .expect("a step near rest")
        })
    });
    let cell = [iv(0.475, 0.525), iv(-0.525, -0.475)];
    let settings = CellSettings::default();
    c.bench_function("basin/one_cell", |b| {
        b.iter(|| {
            let o = prove_cell(&sys, &Disc, black_box(&cell), &settings, settings.horizon_s);
            assert!(o.is_reached(), "{o:?}");
        })
    });
    c.final_summary();
}
