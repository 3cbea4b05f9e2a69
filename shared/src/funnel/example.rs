//! Hand-built, **uncertified** example funnels for tests, benchmarks and integration (HIL,
//! firmware). Their model identifier says `example-uncertified`; they prove nothing about any
//! aircraft and must never be flown.
//!
//! Never allocates or panics (the construction is total: every input here is a constant).

use heapless::{String, Vec};

use super::{
    Barrier, Certificate, Constraint, Coordinates, Funnel, FunnelData, FunnelError, Header,
    PolyRole, PostHocCheck, ProofRecord, Summary,
};
use crate::coords::StateMap;
use crate::model::{Airframe, RAD_PER_DEG};
use crate::poly::Poly2;

/// Model identifier of the example funnels.
pub const EXAMPLE_MODEL_ID: &str = "example-uncertified";

/// Equilibrium of the example, degrees: q_A = 97°, q̇_A = 0.
pub const EXAMPLE_EQUILIBRIUM_DEG: [f64; 2] = [97.0, 0.0];

/// Scaling of the example, degrees and degrees/s: D = diag(7°, 60°/s).
pub const EXAMPLE_SCALING_DEG: [f64; 2] = [7.0, 60.0];

/// The example funnel, in normalised coordinates z = D⁻¹(x − x0) with x0 = (97°, 0) and
/// D = diag(7°, 60°/s):
/// - V(z) = ½ z1² + ½ z2², level 1 (an ellipse: q_A ∈ 97° ± 9.9°, q̇_A ∈ ±84.9°/s);
/// - barrier 0, `NoseHitting`, exact: B0(z) = 1 + z1 ≥ 0, i.e. q_A ≥ 90° (up to rounding of
///   the degree conversion);
/// - barrier 1, `TailForce` (stand-in, not exact): B1(z) = 1.2 − z2 − 0.1 z1² ≥ 0, an upper
///   rate limit of 72°/s at the equilibrium angle.
///
/// Returns `Result` only because construction goes through the ordinary validating
/// constructors; with these constants it always succeeds (tested).
pub fn ellipse_with_nose_barrier() -> Result<Funnel, FunnelError> {
    let mut data = ellipse(&Ellipse {
        model_id: EXAMPLE_MODEL_ID,
        airframe: Airframe::nominal(),
        centre: [
            EXAMPLE_EQUILIBRIUM_DEG[0] * RAD_PER_DEG,
            EXAMPLE_EQUILIBRIUM_DEG[1] * RAD_PER_DEG,
        ],
        scaling: [
            EXAMPLE_SCALING_DEG[0] * RAD_PER_DEG,
            EXAMPLE_SCALING_DEG[1] * RAD_PER_DEG,
        ],
        weight: 0.5,
        rho: 0.0,
        nose_offset: 1.0,
        check: "hand-built",
    })?;
    let tail = poly(
        Poly2::from_terms([([0, 0], 1.2), ([0, 1], -1.0), ([2, 0], -0.1)]),
        PolyRole::Barrier(1),
    )?;
    data.barriers
        .push(Barrier {
            name: s("tail (example)"),
            constraint: Constraint::Tail,
            exact: false,
            poly: tail,
        })
        .map_err(|_| FunnelError::TooManyBarriers)?;
    Funnel::new(data)
}

/// A hand-built elliptic funnel in pitch coordinates, the shape of every example here: in
/// z = D⁻¹(x − x0),
/// - V(z) = w·(z1² + 2ρ z1 z2 + z2²), level 1 (an ellipse for |ρ| < 1, within
///   x0 ± D/√(w(1 − ρ²)) on each axis);
/// - barrier 0, `NoseHitting`, marked exact: B0(z) = c + z1 ≥ 0, which is q_A ≥ 90° for
///   c = [`Ellipse::exact_nose_offset`];
/// - one post-hoc check, passed, whose name says how the funnel was made;
/// - an empty certificate and summary: it certifies nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse<'a> {
    /// Model identifier of the header (it should say `uncertified`).
    pub model_id: &'a str,
    /// Airframe of the header.
    pub airframe: Airframe,
    /// Centre x0 = (q_A rad, q̇_A rad/s), the funnel's equilibrium field.
    pub centre: [f64; 2],
    /// Scaling D (rad, rad/s).
    pub scaling: [f64; 2],
    /// Weight w of V.
    pub weight: f64,
    /// Correlation ρ of V in z.
    pub rho: f64,
    /// Constant c of the nose barrier.
    pub nose_offset: f64,
    /// Name of the one post-hoc check.
    pub check: &'a str,
}

impl Ellipse<'_> {
    /// The nose-barrier constant that makes B0 exactly q_A ≥ 90° for a centre pitch and a
    /// pitch scaling (rad): (q0 − 90°)/D1.
    pub fn exact_nose_offset(centre_q_a_rad: f64, scaling_q_a_rad: f64) -> f64 {
        (centre_q_a_rad - 90.0 * RAD_PER_DEG) / scaling_q_a_rad
    }
}

/// The data of the funnel `shape` describes, for [`Funnel::new`] once the caller has added
/// what else it needs (more barriers). Errors as the validating constructors do, and
/// [`FunnelError::BadCertificateValue`] for a check name longer than its capacity.
pub fn ellipse(shape: &Ellipse<'_>) -> Result<FunnelData, FunnelError> {
    let w = shape.weight;
    let v = poly(
        Poly2::from_terms([([2, 0], w), ([1, 1], 2.0 * shape.rho * w), ([0, 2], w)]),
        PolyRole::Lyapunov,
    )?;
    let nose = poly(
        Poly2::from_terms([([0, 0], shape.nose_offset), ([1, 0], 1.0)]),
        PolyRole::Barrier(0),
    )?;
    let mut barriers = Vec::new();
    barriers
        .push(Barrier {
            name: s("nose q_A >= 90deg"),
            constraint: Constraint::Nose,
            exact: true,
            poly: nose,
        })
        .map_err(|_| FunnelError::TooManyBarriers)?;
    let bad_check = FunnelError::BadCertificateValue { field: "checks" };
    let mut checks = Vec::new();
    checks
        .push(PostHocCheck {
            name: String::try_from(shape.check).map_err(|_| bad_check.clone())?,
            passed: true,
            worst_value: None,
        })
        .map_err(|_| bad_check)?;
    Ok(FunnelData {
        header: Header::new(shape.model_id, shape.airframe)?,
        coordinates: Coordinates::Pitch,
        scaling: shape.scaling,
        equilibrium: shape.centre,
        v,
        level: 1.0,
        barriers,
        certificate: Certificate {
            steps: Vec::new(),
            worst_coefficient_residual: 0.0,
            min_gram_eigenvalue: 0.0,
            alternation_steps: 0,
            checks,
        },
        summary: Summary {
            certified_area_deg2_s: 0.0,
            funnel_area_deg2_s: 0.0,
            true_area_deg2_s: None,
            coverage: None,
        },
        proof: ProofRecord {
            method: s("none"),
            proved: false,
            boxes: 0,
            smallest_box: 0.0,
            time_s: 0.0,
            parameter_box: crate::model::ParameterBox::exact(),
        },
        basin: crate::basin::Basin::empty(),
    })
}

/// `data` re-labelled as a leg-angle funnel, for tests and benchmarks of the leg-angle
/// evaluation path: coordinates `LegAngle`, the equilibrium carried through the map and D
/// scaled by |dφ/dq_A| there (so z near the equilibrium is what it was). The polynomials are
/// kept as they are, so they now describe other sets. Errors if the equilibrium is outside
/// the kinematic range.
pub fn in_leg_coordinates(data: &FunnelData) -> Result<FunnelData, FunnelError> {
    let map = StateMap::new(Coordinates::LegAngle, &data.header.airframe)
        .map_err(|_| FunnelError::InvalidAirframe { field: "airframe" })?;
    let unit_rate = [data.equilibrium[0], 1.0];
    let [_, slope] = map
        .forward(unit_rate)
        .ok_or(FunnelError::NonFiniteEquilibrium { axis: 0 })?;
    let [phi, _] = map
        .forward([data.equilibrium[0], 0.0])
        .ok_or(FunnelError::NonFiniteEquilibrium { axis: 0 })?;
    let mut out = data.clone();
    out.coordinates = Coordinates::LegAngle;
    out.equilibrium = [phi, slope * data.equilibrium[1]];
    out.scaling = [slope.abs() * data.scaling[0], slope.abs() * data.scaling[1]];
    Ok(out)
}

fn poly(p: Result<Poly2, crate::poly::PolyError>, role: PolyRole) -> Result<Poly2, FunnelError> {
    p.map_err(|e| FunnelError::from_poly(role, e))
}

fn s<const N: usize>(x: &str) -> String<N> {
    String::try_from(x).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn example_builds() {
        assert!(super::ellipse_with_nose_barrier().is_ok());
    }

    #[test]
    fn the_example_is_the_documented_ellipse() {
        let f = ellipse_with_nose_barrier().unwrap();
        let d = f.data();
        let terms = |t: &[([u32; 2], f64)]| Poly2::from_terms(t.iter().copied()).unwrap();
        assert_eq!(d.v, terms(&[([2, 0], 0.5), ([0, 2], 0.5)]));
        assert_eq!(d.barriers.len(), 2);
        assert_eq!(d.barriers[0].poly, terms(&[([0, 0], 1.0), ([1, 0], 1.0)]));
        assert_eq!(
            (d.barriers[0].constraint, d.barriers[0].exact),
            (Constraint::Nose, true)
        );
        assert_eq!(
            d.barriers[1].poly,
            terms(&[([0, 0], 1.2), ([0, 1], -1.0), ([2, 0], -0.1)])
        );
        assert_eq!(d.certificate.checks[0].name.as_str(), "hand-built");
        assert_eq!(d.header.model_id.as_str(), EXAMPLE_MODEL_ID);
    }

    #[test]
    fn an_ellipse_with_the_exact_nose_offset_has_its_barrier_at_90_degrees() {
        let (q0, d1) = (95.0 * RAD_PER_DEG, 4.0 * RAD_PER_DEG);
        let shape = Ellipse {
            model_id: "test-uncertified",
            airframe: Airframe::nominal(),
            centre: [q0, 0.0],
            scaling: [d1, 1.0],
            weight: 1.0,
            rho: 0.5,
            nose_offset: Ellipse::exact_nose_offset(q0, d1),
            check: "test",
        };
        let f = Funnel::new(ellipse(&shape).unwrap()).unwrap();
        let nose = &f.data().barriers[0].poly;
        assert!(nose.eval((90.0 * RAD_PER_DEG - q0) / d1, 0.7).abs() < 1e-12);
        assert_eq!(f.data().v, {
            let t = [([2, 0], 1.0), ([1, 1], 1.0), ([0, 2], 1.0)];
            Poly2::from_terms(t).unwrap()
        });
        let too_long = Ellipse {
            check: "a check name much longer than its capacity",
            ..shape
        };
        assert!(matches!(
            ellipse(&too_long),
            Err(FunnelError::BadCertificateValue { field: "checks" })
        ));
    }
}
