//! The vocabulary of the paper's Algorithms 1 and 2 ([`super::algorithm1`],
//! [`super::algorithm2`]) on a polynomial system ż = f̂(z) in normalised coordinates z with
//! barriers B_i(z) ≥ 0: the problem and settings, the iterates, the record of every solved
//! step, why the alternation stopped, and why it failed.
//!
//! Steps, solver statuses and stopping reasons are typed here ([`StepKind`],
//! [`SolverStatus`], [`StopReason`]); their prose is only their `Display`, never something to
//! match on. Nothing here solves a program.

use std::fmt;
use std::sync::Arc;

use serde::Serialize;

use super::error::RoaError;
use crate::poly::Poly;
use crate::sos::{CertificateRecord, SolveOutcome, SolverSettings, SolverStatus, SosError};

/// Settings of Algorithms 1 and 2; defaults documented per field.
#[derive(Debug, Clone)]
pub struct AlgorithmSettings {
    /// Degree of V in Algorithm 2: 2, 4 or 6 (default 4).
    pub v_degree: u32,
    /// ε₂ in V̇ ≤ −ε₂V, 1/s (default 0.05: a slow but certain decay; the linearisation decays
    /// at 5.8/s).
    pub decay_rate: f64,
    /// ε₁ in V ≥ ε₁|z|² (default 1e-3; it also bounds Ω inside |z| ≤ 1/√ε₁).
    pub positivity: f64,
    /// Extra degree of the multipliers above the least that matches degrees (default 2:
    /// raising it by 2 raised the area markedly, `docs/sos-notes.md`).
    pub multiplier_extra_degree: u32,
    /// Largest number of alternations (default 12).
    pub max_iterations: usize,
    /// Stop when the contained ellipse's radius grows by less than this fraction in one
    /// alternation (default 0.005), the paper's rule.
    pub min_growth: f64,
    /// With a measure: stop once this many alternations in a row have not raised the best
    /// measure so far by `min_growth` (default 3). The shifted ellipse can keep growing into
    /// a part of the plane the measure hardly counts while the measure falls (seen in leg
    /// coordinates, where the corner near the straight leg is stretched): the iterates past
    /// the best are then only cost.
    pub measure_patience: usize,
    /// The initial ellipse is {V₀ ≤ r} with this r < 1 (default 0.95).
    pub initial_ellipse_level: f64,
    /// Fixed Gram margins t of the V-step (Q ⪰ t·I), tried in order until the optimum
    /// validates (default 1e-7, 1e-5, 1e-3: the first usually passes; a larger t costs a
    /// little area in that step).
    pub gram_margins: Vec<f64>,
    /// Extrapolation of the alternation (default 0: none). With a factor a > 0, each
    /// iteration from `extrapolate_from` on first tries the multiplier step at the iterate
    /// pushed on along the last V-step's change, V + a·(V − V_prev) (with its ellipse),
    /// certifying V's positivity too; a failure halves a, and below 0.25 the run stops
    /// extrapolating. An iteration whose extrapolated start ends in a failed V-step or in
    /// less area (radius, without a measure) than the current iterate is run again plainly.
    pub extrapolation: f64,
    /// The first iteration that extrapolates (default 5).
    pub extrapolate_from: usize,
    /// Solver settings for every SDP.
    pub solver: SolverSettings,
}

impl Default for AlgorithmSettings {
    fn default() -> Self {
        Self {
            v_degree: 4,
            decay_rate: 0.05,
            positivity: 1e-3,
            multiplier_extra_degree: 2,
            max_iterations: 12,
            min_growth: 0.005,
            measure_patience: 3,
            initial_ellipse_level: 0.95,
            gram_margins: vec![1e-7, 1e-5, 1e-3],
            extrapolation: 0.0,
            extrapolate_from: 5,
            solver: SolverSettings::default(),
        }
    }
}

/// Which step of Algorithms 1 and 2 an SDP solved.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum StepKind {
    /// Algorithm 1: the level of the quadratic (program (13)).
    Algorithm1,
    /// Algorithm 2's multiplier step of this iteration (from 1).
    Multipliers {
        /// The iteration.
        iteration: usize,
    },
    /// The multiplier step of this iteration (from 1) tried at the extrapolated iterate
    /// ([`AlgorithmSettings::extrapolation`]); when it certifies, it stands for the
    /// iteration's multiplier step.
    Extrapolated {
        /// The iteration.
        iteration: usize,
    },
    /// Algorithm 2's V-step of this iteration (from 1).
    VStep {
        /// The iteration.
        iteration: usize,
        /// `Some(t)` for a retry with this larger fixed Gram margin t after validation
        /// refused the previous attempt; the first attempt (at the first margin) has none.
        gram_margin: Option<f64>,
    },
}

impl StepKind {
    /// The step's label in the funnel artifact's certificate record (`alg1`, `mult-3`, `V-3`,
    /// `V-3/t1e-5`), before the artifact's length limit.
    pub fn artifact_label(self) -> String {
        match self {
            Self::Algorithm1 => "alg1".into(),
            Self::Multipliers { iteration } => format!("mult-{iteration}"),
            Self::Extrapolated { iteration } => format!("extra-{iteration}"),
            Self::VStep {
                iteration,
                gram_margin: None,
            } => format!("V-{iteration}"),
            Self::VStep {
                iteration,
                gram_margin: Some(t),
            } => format!("V-{iteration}/t{t:.0e}"),
        }
    }
}

impl fmt::Display for StepKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Algorithm1 => f.write_str("algorithm 1 (level of the quadratic)"),
            Self::Multipliers { iteration } => write!(f, "multipliers {iteration}"),
            Self::Extrapolated { iteration } => {
                write!(f, "multipliers {iteration} at the extrapolated iterate")
            }
            Self::VStep {
                iteration,
                gram_margin: None,
            } => write!(f, "V-step {iteration}"),
            Self::VStep {
                iteration,
                gram_margin: Some(t),
            } => write!(f, "V-step {iteration} (Gram margin {t:.0e})"),
        }
    }
}

/// One solved step, as recorded in the artifact.
#[derive(Debug, Clone, Serialize)]
pub struct StepRecord {
    /// Which step.
    pub step: StepKind,
    /// The solver's status.
    pub status: SolverStatus,
    /// Largest coefficient residual of any SOS identity.
    pub worst_residual: f64,
    /// Smallest eigenvalue of any Gram matrix.
    pub min_gram_eigenvalue: f64,
    /// The certificate passed validation.
    pub valid: bool,
    /// Solve time (s), assembly and validation included.
    pub time_s: f64,
}

impl StepRecord {
    pub(super) fn new(
        step: StepKind,
        status: SolverStatus,
        record: Option<&CertificateRecord>,
        time_s: f64,
    ) -> Self {
        Self {
            step,
            status,
            worst_residual: record.map(|r| r.worst_residual()).unwrap_or(f64::NAN),
            min_gram_eigenvalue: record.map(|r| r.min_gram_eigenvalue()).unwrap_or(f64::NAN),
            valid: record.is_some_and(|r| r.valid),
            time_s,
        }
    }
}

/// Why the algorithm stopped without a certificate.
#[derive(Debug, thiserror::Error)]
pub enum AlgorithmError {
    /// A step did not certify.
    #[error("{step} did not certify: solver status {status:?}{detail}")]
    Step {
        /// The step.
        step: StepKind,
        /// The solver status.
        status: SolverStatus,
        /// More detail (validation failures).
        detail: String,
    },
    /// Bad settings.
    #[error("{0}")]
    Input(String),
    /// The ROA layer refused Algorithm 1's problem (e.g. the equilibrium is not
    /// exponentially stable).
    #[error(transparent)]
    Roa(#[from] RoaError),
    /// The SOS layer refused a program.
    #[error(transparent)]
    Sos(#[from] SosError),
}

/// The polynomial problem: model, barriers (all in z).
#[derive(Debug, Clone)]
pub struct PolyProblem {
    /// ż = f̂(z), with its equilibrium at z = 0.
    pub dynamics: [Poly; 2],
    /// B_i(z) ≥ 0 safe.
    pub barriers: Vec<Poly>,
    /// Further vector fields V must decrease along (robust synthesis: the vertices of a
    /// parameter box about the centre's equilibrium). Their equilibria lie near z = 0 but not
    /// at it, so for them V̇ < 0 is asked only outside a core {V < γ} around z = 0, whose
    /// level γ Algorithm 2 chooses ([`super::core`]). Empty for one exact airframe.
    pub vertex_dynamics: Vec<[Poly; 2]>,
}

/// One validated iterate of Algorithm 2.
#[derive(Debug, Clone)]
pub struct Iterate {
    /// V (the funnel is {V ≤ 1} ∩ S).
    pub v: Poly,
    /// Ellipse linear term c.
    pub c: [f64; 2],
    /// Ellipse offset b.
    pub b: f64,
    /// Ellipse "radius²" c'S⁻¹c − b (monotone in the ellipse size).
    pub radius_sq: f64,
}

/// Why the alternation of Algorithm 2 stopped (after at least one validated iterate).
#[derive(Debug, Clone)]
pub enum StopReason {
    /// `max_iterations` alternations ran.
    IterationCap {
        /// The cap.
        max_iterations: usize,
    },
    /// A step of this iteration (past the first) did not certify; the iterates before it
    /// stand.
    StepFailed {
        /// The iteration.
        iteration: usize,
        /// What failed (shared, so that the result stays cloneable).
        error: Arc<AlgorithmError>,
    },
    /// The measure has not risen `min_growth` past its best for `iterations` iterations in
    /// a row.
    MeasureStalled {
        /// The growth asked for (fraction).
        min_growth: f64,
        /// The best measure so far.
        best: f64,
        /// Iterations in a row without it.
        iterations: usize,
    },
    /// The ellipse radius (and the measure, when there is one) grew less than `min_growth`
    /// in this iteration: the paper's rule.
    GrowthStalled {
        /// The iteration.
        iteration: usize,
        /// Relative growth of the ellipse radius.
        radius_growth: f64,
        /// Relative growth of the measure, when there is one.
        measure_growth: Option<f64>,
        /// The growth asked for (fraction).
        min_growth: f64,
    },
    /// Algorithm 2 was not run to completion for the written funnel: no polynomial funnel
    /// fitted, and the funnel is the quadratic core of the linearisation (`funnel::quadratic`).
    QuadraticCore {
        /// Why no polynomial funnel was used.
        why: String,
    },
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::IterationCap { max_iterations } => write!(f, "iteration cap ({max_iterations})"),
            Self::StepFailed { iteration, error } => {
                write!(f, "stopped at iteration {iteration}: {error}")
            }
            Self::MeasureStalled {
                min_growth,
                best,
                iterations,
            } => write!(
                f,
                "the area has not grown {:.2} % past its best ({best:.1}) for {iterations} iterations",
                100.0 * min_growth
            ),
            Self::GrowthStalled {
                iteration,
                radius_growth,
                measure_growth: Some(g),
                min_growth,
            } => write!(
                f,
                "ellipse radius grew {:.2} % and the area {:.2} % in iteration {iteration} (< {:.2} %)",
                100.0 * radius_growth,
                100.0 * g,
                100.0 * min_growth
            ),
            Self::GrowthStalled {
                iteration,
                radius_growth,
                measure_growth: None,
                min_growth,
            } => write!(
                f,
                "ellipse radius grew {:.2} % in iteration {iteration} (< {:.2} %)",
                100.0 * radius_growth,
                100.0 * min_growth
            ),
            Self::QuadraticCore { why } => write!(
                f,
                "F is the quadratic core of the linearisation, not Algorithm 2's funnel: {why}"
            ),
        }
    }
}

/// The result of Algorithms 1 and 2.
#[derive(Debug, Clone)]
pub struct AlgorithmResult {
    /// Algorithm 1's quadratic: z'P z with the level folded in (V₀ = z'Pz/ρ).
    pub initial: Iterate,
    /// Every validated iterate, Algorithm 1's first.
    pub iterates: Vec<Iterate>,
    /// Every SDP solved, in order.
    pub steps: Vec<StepRecord>,
    /// The ellipse shape S.
    pub shape: [[f64; 2]; 2],
    /// Why the alternation stopped.
    pub stop_reason: StopReason,
    /// The core level γ of the vertex fields (`PolyProblem::vertex_dynamics`): every
    /// iterate's certificate proves V̇_k < 0 on {γ ≤ V ≤ 1} ∩ S for each of them. 0 without
    /// vertex fields.
    pub core_level: f64,
}

/// The ellipse "radius²" c'S⁻¹c − b of z'Sz + 2c'z + b ≤ 0.
pub(super) fn radius_sq(shape: &[[f64; 2]; 2], c: [f64; 2], b: f64) -> f64 {
    let det = shape[0][0] * shape[1][1] - shape[0][1] * shape[1][0];
    let inv = [
        [shape[1][1] / det, -shape[0][1] / det],
        [-shape[1][0] / det, shape[0][0] / det],
    ];
    let cs =
        c[0] * (inv[0][0] * c[0] + inv[0][1] * c[1]) + c[1] * (inv[1][0] * c[0] + inv[1][1] * c[1]);
    cs - b
}

/// The validation record of a solve that produced a solution (certified or refused).
pub(super) fn record_of(outcome: &SolveOutcome) -> Option<&CertificateRecord> {
    match outcome {
        SolveOutcome::Certified(sol) | SolveOutcome::Rejected(sol) => Some(&sol.record),
        _ => None,
    }
}

/// The error of a step whose solve gave no certificate, with validation's account when the
/// solver's solution was refused.
pub(super) fn step_error(step: StepKind, outcome: &SolveOutcome) -> AlgorithmError {
    let detail = match outcome {
        SolveOutcome::Rejected(s) => {
            let worst = s
                .record
                .sos
                .iter()
                .filter(|c| !c.passed)
                .map(|c| {
                    format!(
                        "{}: min eig {:.2e}, residual norm {:.2e}, unrepresentable {:.2e}",
                        c.name, c.min_eigenvalue, c.residual_norm, c.unrepresentable_residual
                    )
                })
                .collect::<Vec<_>>();
            format!(
                " (validation refused it: {}; {})",
                s.record.failures().join("; "),
                worst.join("; ")
            )
        }
        _ => String::new(),
    };
    AlgorithmError::Step {
        step,
        status: outcome.status(),
        detail,
    }
}
