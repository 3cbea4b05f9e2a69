//! The proof over a parameter box (`shared::proof` on an artifact whose proof record names
//! uncertain parameters): the robust funnel `perch funnel --uncertain friction_mu=0.24:0.36
//! --uncertain adhesion_alpha=0.8:1.2` wrote (`tests/data/robust_mu_alpha.funnel.json`) is
//! proved over its box; the same funnel with the box widened by hand past what holds is
//! refuted with a counterexample at a parameter value of the widened box, which the f64
//! model confirms; and a box that does not hold the header's airframe, or names a geometric
//! parameter in the leg angle, is refused.

use std::path::PathBuf;

use perch_shared::coords::Coordinates;
use perch_shared::funnel::{Funnel, FunnelData, file};
use perch_shared::model::{Constraint, Margins};
use perch_shared::proof::{self, Condition, Outcome, Settings};

fn robust() -> Funnel {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/robust_mu_alpha.funnel.json");
    match file::load(&path) {
        Ok(l) => l.funnel,
        Err(e) => panic!("{e} (regenerate tests/data with perch funnel --uncertain ...)"),
    }
}

/// The artifact with parameter `key`'s interval set to [lo, hi].
fn with_interval(f: &Funnel, key: &str, lo: f64, hi: f64) -> Result<Funnel, String> {
    let mut d: FunnelData = f.data().clone();
    let p = d
        .proof
        .parameter_box
        .parameters
        .iter_mut()
        .find(|p| p.key.field().key == key)
        .ok_or("no such key")?;
    p.lo = lo;
    p.hi = hi;
    Funnel::new(d).map_err(|e| e.to_string())
}

#[test]
fn the_robust_funnel_is_proved_over_its_box() {
    let f = robust();
    assert_eq!(f.data().proof.parameter_box.parameters.len(), 2);
    let r = proof::prove(&f, Settings::default());
    assert!(r.outcome.is_proved(), "{:?}", r.outcome);
    // The box's vertices are airframes too: the same funnel is proved for each exactly.
    let mut exact = f.data().clone();
    let vertex = exact.proof.parameter_box.vertex(&exact.header.airframe, 0);
    exact.header =
        perch_shared::funnel::Header::new(exact.header.model_id.as_str(), vertex).unwrap();
    exact.proof.parameter_box = Default::default();
    let r = proof::prove(&Funnel::new(exact).unwrap(), Settings::default());
    assert!(r.outcome.is_proved(), "at the vertex: {:?}", r.outcome);
}

/// Widened to α ∈ [0.5, 1.2], the funnel is unsafe for the weakest spines: the prover names
/// the adhesion margin and a point where, at some parameter value of the widened box, the
/// f64 model's adhesion margin is negative.
#[test]
fn a_box_widened_by_hand_is_refuted_with_a_true_counterexample() {
    let f = robust();
    let widened = with_interval(&f, "adhesion_alpha", 0.5, 1.2).unwrap();
    let r = proof::prove(&widened, Settings::default());
    let Outcome::Refuted {
        condition, point, ..
    } = r.outcome
    else {
        panic!("not refuted: {:?}", r.outcome);
    };
    assert_eq!(condition, Condition::Safety(Constraint::Adhesion));
    let d = widened.data();
    let y = [
        d.equilibrium[0] + d.scaling[0] * point[0],
        d.equilibrium[1] + d.scaling[1] * point[1],
    ];
    let x = widened.state_map().inverse(y).unwrap();
    let b = &d.proof.parameter_box;
    let negative = (0..b.vertex_count()).any(|i| {
        let af = b.vertex(&d.header.airframe, i);
        Margins::at(&af, x[0], x[1]).unwrap().adhesion_n < 0.0
    });
    assert!(negative, "no vertex violates adhesion at {x:?}");
    // The recorded box itself, narrowed, still holds: the refutation is the widening's.
    let narrowed = with_interval(&f, "adhesion_alpha", 0.9, 1.1).unwrap();
    assert!(
        proof::prove(&narrowed, Settings::default())
            .outcome
            .is_proved()
    );
}

#[test]
fn a_box_without_the_header_airframe_or_geometry_in_the_leg_angle_is_refused() {
    let f = robust();
    // The header's α is 1.0: a box above it is refused when the artifact is built or read.
    assert!(with_interval(&f, "adhesion_alpha", 1.05, 1.2).is_err());
    // lo > hi is refused too.
    assert!(with_interval(&f, "adhesion_alpha", 1.2, 0.8).is_err());
    // A geometric key in the leg angle: not proved, by name.
    let mut d = f.data().clone();
    d.coordinates = Coordinates::LegAngle;
    let leg = perch_shared::model::UncertainParameter::parse("leg_length_m=0.149:0.151").unwrap();
    d.proof.parameter_box =
        perch_shared::model::ParameterBox::new(&d.header.airframe, &[leg]).unwrap();
    let f = Funnel::new(d).unwrap();
    let r = proof::prove(&f, Settings::default());
    assert!(
        matches!(
            r.outcome,
            Outcome::Undecided {
                condition: Condition::UnsupportedParameters,
                ..
            }
        ),
        "{:?}",
        r.outcome
    );
}
