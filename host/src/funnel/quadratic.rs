//! The quadratic core: a proved invariant set around the rest state for a design that no
//! polynomial funnel fits (a barrier negative at the rest state, an SOS step that does not
//! solve, no iterate that survives validation, a proof refused at every level).
//!
//! V = z'Pz decreasing along A, the Jacobian of the true field at the rest state (the Taylor
//! model's linear part is the true Jacobian), in several shapes (`lyapunov_shapes`), and
//! no barriers at all: the margins are those of the true model, checked on the sampled grid
//! here and then exactly by the proof on the true dynamics that every funnel passes
//! (`super::proved`). The basin is then proved into it, so the certified set no longer
//! depends on a polynomial fitting the boundary.
//!
//! A design gets no core only when its rest state is unstable or violates a margin (the
//! error says which), or when the sampled validation leaves no level: never silently.

use nalgebra::DMatrix;
use perch_shared::coords::StateMap;
use perch_shared::model::{Airframe, Constraint, Margins};

use super::artifact;
use super::barrier::Region;
use super::certify::Candidate;
use super::pipeline::{FunnelSettings, PipelineError, region_of, scaling_of};
use super::proved::{Proved, prove_certified};
use super::taylor::{self, Scaling};
use super::validation::{self, ValidationGrid};
use crate::poly::Poly;
use crate::roa::{AlgorithmResult, Iterate, StopReason, solve_lyapunov};
use crate::truth::Truth;
use perch_shared::coords::Coordinates;

/// The radius, in z, of the ball that the first candidate {V ≤ 1} contains: twice the
/// region's half-extent (z is the state normalised by the true ROA's half-extent), so the
/// validation, not this choice, sets the level.
const START_RADIUS_Z: f64 = 2.0;

/// Why a design's rest state admits no core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RestStateError {
    /// An eigenvalue of the linearisation has a real part ≥ 0.
    #[error(
        "the perched rest state is not asymptotically stable: its linearisation has trace {trace:.4e} and determinant {det:.4e} (a stable rest needs trace < 0 and determinant > 0)"
    )]
    Unstable {
        /// Trace of A (z coordinates).
        trace: f64,
        /// Determinant of A (z coordinates).
        det: f64,
    },
    /// A Table II margin is not positive at the rest state.
    #[error("the perched rest state violates the {} margin ({margin:.4e})", constraint.label())]
    Unsafe {
        /// The constraint.
        constraint: Constraint,
        /// Its margin there (N, or rad for the nose).
        margin: f64,
    },
    /// The model cannot evaluate the margins at the rest state.
    #[error("the margins at the perched rest state cannot be evaluated: {0}")]
    Unevaluable(String),
}

/// Ratios of the ellipse's semi-axes tried along the eigenvectors (2^-6 to 2^6): a heavily
/// damped rest state approaches along its slow eigenvector, beside a constraint boundary, and
/// only a long thin ellipse along it fits there.
const AXIS_RATIOS_LOG2: std::ops::RangeInclusive<i32> = -6..=6;

/// Orientations of Q tried for complex eigenvalues (multiples of 180° / this).
const Q_ORIENTATIONS: usize = 4;

/// The positive definite P whose z'Pz decreases along the linearisation `a` (stable), in the
/// shapes the core tries. For real eigenvalues, P = W⁻ᵀ diag(1, r²) W⁻¹ with W the
/// eigenvectors, for each ratio r (each term of V decays on its own); and for every A, the
/// solutions of A'P + PA = −Q for Q = I and Q = R diag(1, w) R' over [`Q_ORIENTATIONS`] and
/// w = 1/16, 16.
fn lyapunov_shapes(a: &DMatrix<f64>) -> Result<Vec<DMatrix<f64>>, PipelineError> {
    let (tr, det) = (a[(0, 0)] + a[(1, 1)], a.determinant());
    let disc = tr * tr - 4.0 * det;
    let mut shapes = Vec::new();
    if disc > 1e-12 * tr * tr {
        let root = disc.sqrt();
        let eigenvector = |lambda: f64| {
            // (A − λI) w = 0: w = (a12, λ − a11), or (λ − a22, a21) when that is longer.
            let w1 = [a[(0, 1)], lambda - a[(0, 0)]];
            let w2 = [lambda - a[(1, 1)], a[(1, 0)]];
            let w = if w1[0].hypot(w1[1]) >= w2[0].hypot(w2[1]) {
                w1
            } else {
                w2
            };
            let n = w[0].hypot(w[1]);
            [w[0] / n, w[1] / n]
        };
        let (w_slow, w_fast) = (
            eigenvector(0.5 * (tr + root)),
            eigenvector(0.5 * (tr - root)),
        );
        let w = DMatrix::from_row_slice(2, 2, &[w_slow[0], w_fast[0], w_slow[1], w_fast[1]]);
        if let Some(w_inv) = w.try_inverse() {
            for k in AXIS_RATIOS_LOG2 {
                let r2 = 4f64.powi(k);
                let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, r2]));
                let p = w_inv.transpose() * d * &w_inv;
                shapes.push(0.5 * (&p + p.transpose()));
            }
        }
    }
    let mut qs = vec![DMatrix::identity(2, 2)];
    for k in 0..Q_ORIENTATIONS {
        let th = std::f64::consts::PI * k as f64 / Q_ORIENTATIONS as f64;
        let rot = DMatrix::from_row_slice(2, 2, &[th.cos(), -th.sin(), th.sin(), th.cos()]);
        for w in [1.0 / 16.0, 16.0] {
            let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1.0, w]));
            qs.push(&rot * d * rot.transpose());
        }
    }
    for q in qs {
        let p = solve_lyapunov(a, &q)
            .map_err(|e| PipelineError::Core(format!("Lyapunov equation: {e}")))?;
        shapes.push(p);
    }
    Ok(shapes
        .into_iter()
        .filter(|p| p.iter().all(|x| x.is_finite()) && p.symmetric_eigenvalues().min() > 0.0)
        .collect())
}

/// Checks that the rest state `q_a_rad` (at rest) is strictly safe: every margin > 0.
pub fn check_rest_safe(af: &Airframe, q_a_rad: f64) -> Result<(), RestStateError> {
    let m = Margins::<f64>::at(af, q_a_rad, 0.0)
        .map_err(|e| RestStateError::Unevaluable(e.to_string()))?;
    for c in Constraint::ALL {
        let margin = m.get(c);
        // A NaN margin is unsafe too.
        if margin.is_nan() || margin <= 0.0 {
            return Err(RestStateError::Unsafe {
                constraint: c,
                margin,
            });
        }
    }
    Ok(())
}

/// The candidate cores in the coordinates of `map`, the largest validated first (a very thin
/// ellipse may validate on the grid and still fail the proof's local argument at the rest
/// state, where a slow eigenvalue leaves little decay; the next shape then stands): for each
/// shape of [`lyapunov_shapes`], V = z'Pz scaled so that
/// {V ≤ 1} holds the ball of [`START_RADIUS_Z`], validated on the grid (which cuts the level
/// below every sampled failure: a margin violated, V̇ ≥ 0, a truth cell that fails), as the
/// artifact at the validated level. The proof on the true dynamics follows in the pipeline,
/// in this order, until one holds. `why` is the polynomial funnel's failure, kept in the
/// result's stop reason.
pub(super) fn candidate_cores(
    af: &Airframe,
    t: &Truth,
    map: StateMap,
    region: &Region,
    settings: &FunnelSettings,
    why: &str,
) -> Result<Vec<Result<Candidate, PipelineError>>, PipelineError> {
    check_rest_safe(af, t.equilibrium.q_a_rad)?;
    let scaling = scaling_of(t, map);
    let dynamics = taylor::polynomial_dynamics(af, &scaling, settings.taylor_order)?;
    let a = Poly::jacobian_at(&dynamics, &[0.0, 0.0]);
    let (trace, det) = (a[(0, 0)] + a[(1, 1)], a.determinant());
    if !(trace < 0.0 && det > 0.0) {
        return Err(RestStateError::Unstable { trace, det }.into());
    }
    let grid = ValidationGrid::new(t, region, settings.validation_grid);
    let mut prepared = grid.prepare(af, t, &scaling, &[]);
    let mut validated: Vec<(DMatrix<f64>, Poly, validation::Validation)> = Vec::new();
    for p in lyapunov_shapes(&a)? {
        let lambda_max = p.symmetric_eigenvalues().max();
        let v = Poly::quadratic_form(&p, &[0.0, 0.0])
            .scale(1.0 / (lambda_max * START_RADIUS_Z.powi(2)));
        let validation = validation::validate_prepared(&mut prepared, &v);
        if validation.unsound_cells == 0 && validation.level > 0.0 {
            validated.push((p, v, validation));
        }
    }
    if validated.is_empty() {
        return Err(PipelineError::Core(
            "the sampled validation left no level of any quadratic Lyapunov function".into(),
        ));
    }
    validated.sort_by(|x, y| y.2.area_deg2_per_s.total_cmp(&x.2.area_deg2_per_s));
    Ok(validated
        .into_iter()
        .map(|(p, v, validation)| {
            core_artifact(
                af, t, &scaling, region, settings, why, &dynamics, p, v, validation,
            )
        })
        .collect())
}

/// The artifact and record of one validated core.
#[allow(clippy::too_many_arguments)]
fn core_artifact(
    af: &Airframe,
    t: &Truth,
    scaling: &Scaling,
    region: &Region,
    settings: &FunnelSettings,
    why: &str,
    dynamics: &[Poly; 2],
    p: DMatrix<f64>,
    v: Poly,
    validation: validation::Validation,
) -> Result<Candidate, PipelineError> {
    let funnel = artifact::build_artifact(
        af,
        scaling,
        &v,
        &[],
        &[],
        0,
        0,
        &validation,
        t.area_deg2_per_s,
        settings.taylor_order,
    )?;
    let iterate = Iterate {
        v: v.clone(),
        c: [0.0, 0.0],
        b: -1.0,
        radius_sq: 1.0,
    };
    let shape = [[p[(0, 0)], p[(0, 1)]], [p[(1, 0)], p[(1, 1)]]];
    Ok(Candidate {
        funnel,
        barriers: Vec::new(),
        scaling: *scaling,
        region: *region,
        dynamics: dynamics.clone(),
        algorithm: AlgorithmResult {
            initial: iterate.clone(),
            iterates: vec![iterate],
            steps: Vec::new(),
            shape,
            stop_reason: StopReason::QuadraticCore {
                why: why.to_string(),
            },
            core_level: 0.0,
        },
        chosen: 0,
        validation,
        iterate_areas: vec![None],
        times: Default::default(),
    })
}

/// The largest proved quadratic core over the coordinates `candidates`; the first error
/// when none is proved (a rest state that is unstable or unsafe is the same in all).
pub(super) fn prove_core(
    af: &Airframe,
    t: &Truth,
    candidates: &[Coordinates],
    settings: &FunnelSettings,
    why: &str,
) -> Result<Box<Proved>, PipelineError> {
    let region = region_of(t, settings.region_padding);
    let mut best: Option<Box<Proved>> = None;
    let mut first_error = None;
    for &coordinates in candidates {
        let cores = StateMap::new(coordinates, af)
            .map_err(PipelineError::Coordinates)
            .and_then(|map| candidate_cores(af, t, map, &region, settings, why));
        let cores = match cores {
            Ok(c) => c,
            Err(e) => {
                first_error.get_or_insert(e);
                continue;
            }
        };
        // The largest validated core that the proof holds.
        let mut proved = Err(PipelineError::NoValidIterate);
        for core in cores {
            proved = core
                .and_then(|c| prove_certified(c, &settings.parameter_box, &settings.proof_search));
            if proved.is_ok() {
                break;
            }
        }
        match proved {
            Ok(p)
                if best
                    .as_ref()
                    .is_none_or(|b| p.proof.area_after_deg2_s > b.proof.area_after_deg2_s) =>
            {
                best = Some(p);
            }
            Ok(_) => {}
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    best.ok_or_else(|| {
        let e = first_error.unwrap_or(PipelineError::NoValidIterate);
        match e {
            PipelineError::RestState(_) => e,
            other => PipelineError::Core(format!("{why}; and the quadratic core: {other}")),
        }
    })
}

impl PipelineError {
    /// Whether the quadratic core may stand where this polynomial funnel failed: the
    /// polynomial's own steps (barriers, SOS, validation, proof), not the truth or the input.
    pub(super) fn core_may_help(&self) -> bool {
        matches!(
            self,
            Self::Barrier(_) | Self::Algorithm(_) | Self::NoValidIterate | Self::NotProved(_)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The nominal rest state is strictly safe; a pitch with the nose in the wall is not, and
    /// the error names the nose.
    #[test]
    fn the_rest_state_check_names_the_violated_margin() {
        let af = Airframe::nominal();
        let eq = perch_shared::model::equilibrium(&af).unwrap();
        assert_eq!(check_rest_safe(&af, eq.q_a_rad), Ok(()));
        // The nose margin is q_A − 90°: a pitch below it has the nose in the wall.
        let nose = check_rest_safe(&af, std::f64::consts::FRAC_PI_2 - 0.05);
        assert!(
            matches!(nose, Err(RestStateError::Unsafe { constraint: Constraint::Nose, margin }) if margin < 0.0),
            "{nose:?}"
        );
    }
}
