//! The quadratic core (`funnel::quadratic`): a design that no polynomial funnel fits gets a
//! proved invariant core around its rest state instead of failing.

use perch_host::funnel::pipeline::{self, FunnelSettings, PipelineError};
use perch_host::sweep::run::funnel_settings;
use perch_host::sweep::spec::Resolution;
use perch_host::truth::CellLabel;
use perch_shared::model::{Airframe, RAD_PER_DEG};

/// The README sweep's highest damping: its tail barrier is negative at the rest state, so no
/// polynomial funnel fits (the sweep's "failed" designs).
fn high_damping() -> Airframe {
    Airframe {
        // 0.0048 N m s/deg
        damping_nms_per_rad: 0.0048 / RAD_PER_DEG,
        ..Airframe::nominal()
    }
}

/// The sweep's fast settings without the basin: the core alone is under test.
fn settings(quadratic_core: bool) -> FunnelSettings {
    FunnelSettings {
        basin: None,
        quadratic_core,
        ..funnel_settings(Resolution::Fast)
    }
}

#[test]
fn a_design_no_polynomial_funnel_fits_gets_a_proved_quadratic_core() {
    let af = high_damping();
    let o = pipeline::generate(&af, &settings(true), &|_, _, _| {}).expect("a proved core");
    let why = o.core.as_deref().expect("the funnel is the quadratic core");
    assert!(
        why.contains("not positive at the perched rest state"),
        "{why}"
    );
    assert!(o.funnel.data().proof.proved);
    assert!(o.funnel.data().barriers.is_empty());
    assert!(o.proof.area_after_deg2_s > 0.0);
    // The rest state is inside, and every truth cell whose centre is inside perches.
    let eq = o.truth.equilibrium.q_a_rad;
    assert!(o.funnel.inside([eq, 0.0]));
    let mut inside = 0;
    for c in &o.truth.cells {
        let (q, r) = o.truth.grid.centre(c.level, c.i, c.j);
        if o.funnel.inside([q * RAD_PER_DEG, r * RAD_PER_DEG]) {
            inside += 1;
            assert_eq!(
                c.label,
                CellLabel::Success,
                "({q}, {r}) is inside and fails"
            );
        }
    }
    assert!(inside > 0);
}

#[test]
fn with_the_core_off_the_design_fails_as_it_did() {
    let r = pipeline::generate(&high_damping(), &settings(false), &|_, _, _| {});
    assert!(matches!(r, Err(PipelineError::Barrier(_))), "{:?}", r.err());
}
