//! The last link of the pipeline's chain candidate → proved → artifact: the proved funnel
//! with its basin and the summary that names the certified set, built once by the artifact's
//! typed steps (`Funnel::with_basin`, `Funnel::with_summary`), and the robust coverage of a
//! funnel proved over a parameter box.

use perch_shared::funnel::Funnel;

use super::artifact::ArtifactError;
use super::barrier::Region;
use super::pipeline::{
    FunnelOutcome, FunnelSettings, PhaseTimes, PipelineError, RobustCoverage, Tried,
};
use super::proved::{self, Proved};
use crate::truth::Truth;
use crate::truth::robust::{self, RobustSettings};

/// The last link of the chain: the proved funnel with its basin and the summary that names
/// the certified set (F ∪ basin) and what it covers, built once from the proved funnel by
/// the artifact's typed steps (`Funnel::with_basin`, `Funnel::with_summary`).
pub(super) fn assemble(
    proved: Proved,
    t: Truth,
    truth_s: f64,
    tried: Tried,
    core: Option<String>,
    settings: &FunnelSettings,
) -> Result<FunnelOutcome, PipelineError> {
    let Proved { c, funnel, proof } = proved;
    let mut summary = funnel.data().summary;
    summary.certified_area_deg2_s = proof.area_after_deg2_s;
    summary.funnel_area_deg2_s = proof.area_after_deg2_s;
    summary.coverage = Some((proof.area_after_deg2_s / t.area_deg2_per_s).clamp(0.0, 1.0));
    let (funnel, basin) = match &settings.basin {
        None => (funnel, None),
        // A basin refused (over a parameter box) leaves F as it was; the report says why.
        Some(b) => match crate::basin::attach(&funnel, &t, &c.region, b) {
            Err(e) => (funnel, Some(Err(e))),
            Ok((with_basin, outcome, area)) => {
                summary.certified_area_deg2_s = area;
                if let Some(true_area) = summary.true_area_deg2_s.filter(|a| *a > 0.0) {
                    summary.coverage = Some((area / true_area).clamp(0.0, 1.0));
                }
                (with_basin, Some(Ok(outcome)))
            }
        },
    };
    let robust = robust_coverage(&t, &funnel, &c.region, settings)?;
    if let Some(r) = &robust {
        // A robust funnel is measured against the robust true ROA, which its summary names.
        summary.true_area_deg2_s = Some(r.truth.area());
        summary.coverage = Some(r.coverage);
    }
    let funnel = funnel.with_summary(summary).map_err(ArtifactError::from)?;
    Ok(FunnelOutcome {
        funnel,
        proof,
        truth: t,
        barriers: c.barriers,
        scaling: c.scaling,
        region: c.region,
        dynamics: c.dynamics,
        algorithm: c.algorithm,
        chosen: c.chosen,
        validation: c.validation,
        iterate_areas: c.iterate_areas,
        times: PhaseTimes { truth_s, ..c.times },
        tried,
        robust,
        basin,
        core,
    })
}

/// With a parameter box: the robust true ROA (states that perch at every sampled parameter
/// value) and the funnel's coverage of it.
fn robust_coverage(
    t: &Truth,
    funnel: &Funnel,
    region: &Region,
    settings: &FunnelSettings,
) -> Result<Option<RobustCoverage>, PipelineError> {
    let parameter_box = &settings.parameter_box;
    if parameter_box.is_exact() {
        return Ok(None);
    }
    let rs = RobustSettings {
        truth: settings.truth.clone(),
        ..RobustSettings::default()
    };
    let r = robust::compute(t, parameter_box, &rs, &|_, _| {})
        .map_err(|e| PipelineError::RobustTruth(e.to_string()))?;
    let inside = proved::area_inside_deg2_s(funnel, region, &|q, r_| r.contains(q, r_));
    let coverage = if r.area() > 0.0 {
        (inside / r.area()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Ok(Some(RobustCoverage {
        truth: r,
        inside_deg2_s: inside,
        coverage,
    }))
}
