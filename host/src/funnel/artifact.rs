//! The funnel artifact of one certified candidate: its barriers, its V at the validated
//! level, the record of the SDP steps that built it and the checks it passed, and the model
//! identifier. Assembly only: it decides nothing, and everything it is given was validated.

use perch_shared::coords::Coordinates;
use perch_shared::funnel::{
    self as artifact, Certificate, Funnel, FunnelData, Header, PostHocCheck, ProofRecord,
    SolverStep, Summary,
};
use perch_shared::model::Airframe;
use perch_shared::poly::Poly2;

use super::barrier::Barrier;
use super::taylor::Scaling;
use super::validation::Validation;
use crate::poly::Poly;
use crate::poly::dense::to_dense;
use crate::roa::{StepKind, StepRecord};

/// Why the artifact could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    /// A name or a list longer than the artifact's fixed capacity.
    #[error("the {0} does not fit the artifact's capacity")]
    Capacity(&'static str),
    /// A polynomial outside the artifact's monomial order.
    #[error("{0}")]
    Dense(#[from] crate::poly::dense::DenseError),
    /// The assembled data is not a valid funnel.
    #[error("{0}")]
    Invalid(#[from] perch_shared::funnel::FunnelError),
}

/// The model identifier written into the artifact.
pub fn model_id(coordinates: Coordinates, order: u32) -> String {
    let c = match coordinates {
        Coordinates::Pitch => "pitch",
        Coordinates::LegAngle => "leg",
    };
    format!("perch-1dof-v1/{c}/taylor{order}")
}

/// A step's label in the artifact: [`StepKind::artifact_label`] cut to the label capacity.
fn step_label(step: StepKind) -> String {
    step.artifact_label()
        .chars()
        .take(artifact::STEP_LABEL_LEN)
        .collect()
}

/// The artifact of the candidate `v` (divided by its validated level, so the artifact's
/// level is 1) with its barriers, the first `chosen_steps` of `steps` (those that built it;
/// the artifact keeps the last that fit), the validation's checks and the summary.
#[allow(clippy::too_many_arguments)]
pub fn build_artifact(
    af: &Airframe,
    scaling: &Scaling,
    v: &Poly,
    barriers: &[Barrier],
    steps: &[StepRecord],
    chosen_steps: usize,
    alternations: usize,
    validation: &Validation,
    true_area: f64,
    order: u32,
) -> Result<Funnel, ArtifactError> {
    let err = ArtifactError::Capacity;
    let dense = |p: &Poly| -> Result<Poly2, ArtifactError> { Ok(to_dense(p)?) };
    let mut out_barriers = heapless::Vec::new();
    for b in barriers {
        let name =
            heapless::String::try_from(b.constraint.label()).map_err(|_| err("barrier name"))?;
        out_barriers
            .push(artifact::Barrier {
                name,
                constraint: b.constraint,
                exact: b.exact,
                poly: dense(&b.poly)?,
            })
            .map_err(|_| err("list of barriers"))?;
    }
    // The steps that built the chosen iterate; the artifact keeps the last that fit.
    let used = &steps[..chosen_steps.min(steps.len())];
    let mut out_steps = heapless::Vec::new();
    let skip = used.len().saturating_sub(artifact::MAX_SOLVER_STEPS);
    for s in used.iter().skip(skip) {
        let label = heapless::String::try_from(step_label(s.step).as_str())
            .map_err(|_| err("step label"))?;
        out_steps
            .push(SolverStep {
                label,
                status: s.status,
            })
            .map_err(|_| err("list of solver steps"))?;
    }
    let worst_residual = used
        .iter()
        .map(|s| s.worst_residual)
        .filter(|r| r.is_finite())
        .fold(0.0, f64::max);
    let min_eig = used
        .iter()
        .map(|s| s.min_gram_eigenvalue)
        .filter(|r| r.is_finite())
        .fold(f64::INFINITY, f64::min);
    let mut checks = heapless::Vec::new();
    for (name, worst) in [
        ("sos-certificates-validated", worst_residual),
        ("true-decrease-on-grid", validation.decrease_failures as f64),
        (
            "true-barrier-inflow-on-grid",
            validation.barrier_failures as f64,
        ),
        (
            "truth-cells-inside-succeed",
            validation.unsound_cells as f64,
        ),
        ("inside-truth-domain", validation.domain_failures as f64),
        ("level-after-validation", validation.level),
    ] {
        let check = PostHocCheck {
            name: heapless::String::try_from(name).map_err(|_| err("check name"))?,
            passed: true,
            worst_value: Some(worst),
        };
        checks.push(check).map_err(|_| err("list of checks"))?;
    }
    let data = FunnelData {
        header: Header::new(&model_id(scaling.map.coordinates(), order), *af)?,
        coordinates: scaling.map.coordinates(),
        scaling: scaling.d,
        equilibrium: scaling.x0,
        v: dense(&v.scale(1.0 / validation.level))?,
        level: 1.0,
        barriers: out_barriers,
        certificate: Certificate {
            steps: out_steps,
            worst_coefficient_residual: worst_residual,
            min_gram_eigenvalue: if min_eig.is_finite() { min_eig } else { 0.0 },
            alternation_steps: u16::try_from(alternations).unwrap_or(u16::MAX),
            checks,
        },
        summary: Summary {
            certified_area_deg2_s: validation.area_deg2_per_s,
            funnel_area_deg2_s: validation.area_deg2_per_s,
            true_area_deg2_s: Some(true_area),
            coverage: Some(validation.area_deg2_per_s / true_area),
        },
        // Filled in by `super::proved` once the proof on the true dynamics holds.
        proof: ProofRecord {
            method: heapless::String::try_from("none").map_err(|_| err("proof method"))?,
            proved: false,
            boxes: 0,
            smallest_box: 0.0,
            time_s: 0.0,
            parameter_box: perch_shared::model::ParameterBox::exact(),
        },
        // Filled in by the pipeline once F is proved (`crate::basin`).
        basin: perch_shared::basin::Basin::empty(),
    };
    Ok(Funnel::new(data)?)
}
