//! Algorithm 2's funnel in one coordinate system: barriers → Taylor model → Algorithms 1
//! and 2 → the sampled validation on the true dynamics → the artifact of the chosen iterate.
//! The proof, the core and the basin are the pipeline's ([`super::pipeline`]).

use std::time::Instant;

use perch_shared::coords::StateMap;
use perch_shared::funnel::Funnel;
use perch_shared::model::{Airframe, ParameterBox};
use rayon::prelude::*;

use super::artifact;
use super::barrier::{self, Barrier, MarginGrids, Region};
use super::pipeline::{
    AREA_GRID, FunnelSettings, PhaseTimes, PipelineError, bounding_constraints, scaling_of,
};
use super::taylor::{self, Scaling};
use super::validation::{self, Validation, ValidationGrid};
use crate::poly::Poly;
use crate::roa::{self, AlgorithmResult, PolyProblem, StepKind};
use crate::truth::Truth;

/// The first link of the pipeline's chain candidate → proved → artifact: one coordinate
/// system's certified and validated funnel at level 1, not yet proved (its record says
/// `none`), with what built it. [`super::proved::prove_certified`] makes it a `Proved`.
pub(super) struct Candidate {
    pub(super) funnel: Funnel,
    pub(super) barriers: Vec<Barrier>,
    pub(super) scaling: Scaling,
    pub(super) region: Region,
    pub(super) dynamics: [Poly; 2],
    pub(super) algorithm: AlgorithmResult,
    pub(super) chosen: usize,
    pub(super) validation: Validation,
    pub(super) iterate_areas: Vec<Option<f64>>,
    pub(super) times: PhaseTimes,
}

/// The airframes the barriers are fitted for: every vertex of the box around `af` (just `af`
/// for an exact airframe). Each barrier is fitted to the smallest of their margins; the proof
/// covers the whole box whatever the barriers were fitted for, and this keeps it from cutting
/// the level at a barrier that one vertex crosses.
pub(super) fn barrier_airframes(af: &Airframe, parameter_box: &ParameterBox) -> Vec<Airframe> {
    (0..parameter_box.vertex_count())
        .map(|i| parameter_box.vertex(af, i))
        .collect()
}

/// The distinct vector fields of the box's vertices around the centre `af`: the vertices
/// with the margin-only parameters (α, μ, c, f_max) put back to the centre's values, without
/// repeats and without the centre itself. Empty when no uncertain parameter enters the
/// dynamics: then the nominal V̇ < 0 already holds for every parameter value.
fn vertex_field_airframes(af: &Airframe, parameter_box: &ParameterBox) -> Vec<Airframe> {
    let mut out: Vec<Airframe> = Vec::new();
    for i in 0..parameter_box.vertex_count() {
        let mut v = parameter_box.vertex(af, i);
        for p in parameter_box.parameters.iter() {
            let field = p.key.field();
            if field.role == perch_shared::model::FieldRole::MarginOnly {
                field.set(&mut v, field.get(af));
            }
        }
        if v != *af && !out.contains(&v) {
            out.push(v);
        }
    }
    out
}

/// The iterates validated on the true dynamics, largest first: validation only shrinks a
/// candidate, so its unvalidated area bounds its validated one (measured on the coarser area
/// grid, hence the 2 % allowance), and the search stops once the best validated area beats
/// every remaining bound. Each iterate's validation (None: skipped), and the best sound one
/// with its area.
fn validate_largest_first(
    prepared: &mut validation::PreparedValidation<'_>,
    result: &AlgorithmResult,
    area: &dyn Fn(&Poly) -> f64,
) -> (Vec<Option<Validation>>, Option<(usize, f64)>) {
    let mut order: Vec<(usize, f64)> = result
        .iterates
        .iter()
        .enumerate()
        .map(|(i, it)| (i, 1.02 * area(&it.v)))
        .collect();
    order.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut validations: Vec<Option<Validation>> = vec![None; result.iterates.len()];
    let mut best: Option<(usize, f64)> = None;
    for &(i, bound) in &order {
        if best.is_some_and(|(_, a)| a >= bound) {
            break;
        }
        let v = validation::validate_prepared(prepared, &result.iterates[i].v);
        if v.unsound_cells == 0 && v.level > 0.0 && best.is_none_or(|(_, a)| v.area_deg2_per_s > a)
        {
            best = Some((i, v.area_deg2_per_s));
        }
        validations[i] = Some(v);
    }
    (validations, best)
}

/// Certifies in the coordinates of `map`: barriers → Taylor model → Algorithms 1 and 2 →
/// validation on the true dynamics → the artifact.
pub(super) fn certify(
    af: &Airframe,
    t: &Truth,
    map: StateMap,
    settings: &FunnelSettings,
    margins: &MarginGrids,
) -> Result<Candidate, PipelineError> {
    let mut times = PhaseTimes::default();
    let t1 = Instant::now();
    let region = *margins.region();
    let scaling = scaling_of(t, map);
    let fitted: Result<Vec<Barrier>, _> = bounding_constraints(t)
        .par_iter()
        .map(|&c| barrier::fit_barrier_on(margins, c, &scaling, &settings.barriers))
        .collect();
    let mut barriers = vec![barrier::nose_barrier(&scaling)];
    barriers.extend(fitted?);
    times.barriers_s = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let dynamics = taylor::polynomial_dynamics(af, &scaling, settings.taylor_order)?;
    let vertex_fields = vertex_field_airframes(af, &settings.parameter_box);
    let vertex_dynamics = vertex_fields
        .iter()
        .map(|v| taylor::polynomial_dynamics_off_equilibrium(v, &scaling, settings.taylor_order))
        .collect::<Result<Vec<_>, _>>()?;
    times.taylor_s = t2.elapsed().as_secs_f64();

    let t3 = Instant::now();
    let problem = PolyProblem {
        dynamics: dynamics.clone(),
        barriers: barriers.iter().map(|b| b.poly.clone()).collect(),
        vertex_dynamics,
    };
    let area_points = ValidationGrid::new(t, &region, AREA_GRID).area_points(&scaling, &barriers);
    let area = |v: &Poly| -> f64 { area_points.area(v) };
    let result = roa::algorithm2::run_measured(&problem, &settings.algorithm, Some(&area))?;
    times.sos_s = t3.elapsed().as_secs_f64();

    let t4 = Instant::now();
    let grid = ValidationGrid::new(t, &region, settings.validation_grid);
    let mut prepared = grid.prepare(af, t, &scaling, &barriers);
    let (validations, best) = validate_largest_first(&mut prepared, &result, &area);
    let iterate_areas: Vec<Option<f64>> = validations
        .iter()
        .map(|v| v.as_ref().map(|v| v.area_deg2_per_s))
        .collect();
    let chosen = best.map(|(i, _)| i).ok_or(PipelineError::NoValidIterate)?;
    times.validation_s = t4.elapsed().as_secs_f64();
    let mut validation = validations[chosen]
        .clone()
        .ok_or(PipelineError::NoValidIterate)?;
    // Over a parameter box the sampled pre-filter also runs at every distinct vertex field
    // (outside the core that the synthesis left to the proof's local argument; the margins
    // enter only through the barriers, already fitted to every vertex) and keeps the lowest
    // level: the proof then starts where no vertex fails on the grid.
    for vertex in &vertex_fields {
        let at_vertex = validation::validate_outside(
            vertex,
            t,
            &scaling,
            &barriers,
            &result.iterates[chosen].v,
            &grid,
            result.core_level,
        );
        if at_vertex.level < validation.level {
            validation = at_vertex;
        }
    }
    // Steps up to and including the V-step that produced the chosen iterate: the last valid
    // one of its iteration (a refused V-step is retried with a larger Gram margin, and an
    // iteration whose extrapolated start led nowhere is run again).
    let chosen_steps = if chosen == 0 {
        1
    } else {
        result
            .steps
            .iter()
            .rposition(|s| {
                matches!(s.step, StepKind::VStep { iteration, .. } if iteration == chosen)
                    && s.valid
            })
            .map_or(result.steps.len(), |p| p + 1)
    };
    let funnel = artifact::build_artifact(
        af,
        &scaling,
        &result.iterates[chosen].v,
        &barriers,
        &result.steps,
        chosen_steps,
        chosen,
        &validation,
        t.area_deg2_per_s,
        settings.taylor_order,
    )?;
    Ok(Candidate {
        funnel,
        barriers,
        scaling,
        region,
        dynamics,
        algorithm: result,
        chosen,
        validation,
        iterate_areas,
        times,
    })
}
