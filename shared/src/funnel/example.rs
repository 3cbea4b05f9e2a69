//! Hand-built, **uncertified** example funnels for tests, benchmarks and integration (HIL,
//! firmware). Their model identifier says `example-uncertified`; they prove nothing about any
//! aircraft and must never be flown.
//!
//! Never allocates or panics (the construction is total: every input here is a constant).

use heapless::{String, Vec};

use super::{
    Barrier, Certificate, Constraint, Coordinates, Funnel, FunnelData, FunnelError, Header,
    PolyRole, PostHocCheck, Summary,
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
    let v = poly(
        Poly2::from_terms([([2, 0], 0.5), ([0, 2], 0.5)]),
        PolyRole::Lyapunov,
    )?;
    let nose = poly(
        Poly2::from_terms([([0, 0], 1.0), ([1, 0], 1.0)]),
        PolyRole::Barrier(0),
    )?;
    let tail = poly(
        Poly2::from_terms([([0, 0], 1.2), ([0, 1], -1.0), ([2, 0], -0.1)]),
        PolyRole::Barrier(1),
    )?;
    let mut barriers = Vec::new();
    barriers
        .push(Barrier {
            name: s("nose q_A >= 90deg"),
            constraint: Constraint::NoseHitting,
            exact: true,
            poly: nose,
        })
        .map_err(|_| FunnelError::TooManyBarriers)?;
    barriers
        .push(Barrier {
            name: s("tail (example)"),
            constraint: Constraint::TailForce,
            exact: false,
            poly: tail,
        })
        .map_err(|_| FunnelError::TooManyBarriers)?;
    let mut checks = Vec::new();
    checks
        .push(PostHocCheck {
            name: s("hand-built"),
            passed: true,
            worst_value: None,
        })
        .map_err(|_| FunnelError::BadCertificateValue { field: "checks" })?;
    let data = FunnelData {
        header: Header::new(EXAMPLE_MODEL_ID, Airframe::nominal())?,
        coordinates: Coordinates::Pitch,
        scaling: [
            EXAMPLE_SCALING_DEG[0] * RAD_PER_DEG,
            EXAMPLE_SCALING_DEG[1] * RAD_PER_DEG,
        ],
        equilibrium: [
            EXAMPLE_EQUILIBRIUM_DEG[0] * RAD_PER_DEG,
            EXAMPLE_EQUILIBRIUM_DEG[1] * RAD_PER_DEG,
        ],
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
            true_area_deg2_s: None,
            coverage: None,
        },
    };
    Funnel::new(data)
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
    #[test]
    fn example_builds() {
        assert!(super::ellipse_with_nose_barrier().is_ok());
    }
}
