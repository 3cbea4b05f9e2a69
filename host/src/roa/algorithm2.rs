//! The paper's Algorithm 2 (grow V) on the polynomial problem in z, from Algorithm 1's
//! quadratic ([`super::algorithm1`]): a bilinear alternation between
//! - the **multiplier step** (V fixed): find λ, λ_i, τ (and the others) certifying
//!   (8) V̇ ≤ −ε₂V on Ω∩S:        −V̇ − ε₂V − λ(1 − V) − Σ σ_i B_i            is SOS,
//!   (9) Ḃ_i ≥ 0 on Ω∩S∩{B_i=0}:  Ḃ_i − μ_i B_i − λ_i(1 − V) − Σ_{j≠i} σ_ij B_j is SOS,
//!   (12) ellipse ⊆ Ω:            (1 − V) + τ (z'Sz + 2c'z + b)               is SOS,
//!   with the Gram matrices pushed away from the PSD boundary (maximal margin);
//! - the **V-step** (λ, λ_i, τ — the multipliers of 1 − V — fixed; V, b, c and every other
//!   multiplier free): the same conditions plus V − ε₁|z|² SOS, minimising b (program (15)).
//!   Only the multipliers of (1 − V) need fixing; keeping the others free helps
//!   (`docs/sos-notes.md`).
//!
//! Optionally ([`AlgorithmSettings::extrapolation`]) the multiplier step is first tried at
//! the iterate pushed on along the last V-step's change (with V's positivity certified there
//! too, as the V-step does): where the alternation crawls, each V-step then starts further on.
//! Measured on a 6 × 6 stiffness × damping grid, the high-damping designs whose funnels grew
//! by a few per cent per iteration up to the iteration cap reached 2 to 45 times the area.
//! An extrapolated start that leads nowhere (a failed V-step, or less area than the current
//! iterate) is dropped and the iteration run again plainly.
//!
//! Every step's certificate is validated (`crate::sos::validate`) before the next step uses
//! it; a step that does not certify ends the alternation with the step and the status named.
//! With a measure (the area of Ω∩S), the alternation also watches the measure and every
//! validated iterate is returned for the caller to keep the best: ellipse growth is not area
//! growth (`docs/sos-notes.md`). Multipliers that meet the equilibrium in (8) have no
//! constant term. Never returns an iterate whose certificate did not validate.
//!
//! The conditions of one program are built in `conditions`, the two steps (one SDP each)
//! in `steps`; this file runs the alternation, its extrapolation and the robust start.

mod conditions;
mod steps;

use std::sync::Arc;

use super::algorithm::{
    AlgorithmError, AlgorithmResult, AlgorithmSettings, Iterate, PolyProblem, StepRecord,
    StopReason, radius_sq,
};
use super::algorithm1::initial_quadratic;
use super::core::core_levels;
use crate::poly::Poly;
use conditions::Fixed;
use steps::{multiplier_step, v_step};

/// γ is the core's measured level times this: the SOS conditions are strict, and V̇_k's sign
/// set near z = 0 is measured on rays, not proved.
const CORE_MARGIN: f64 = 1.5;
/// Below this factor the alternation stops extrapolating (after two failures from 1).
const EXTRAPOLATION_FLOOR: f64 = 0.25;

/// The iterate `factor` times the last step further on: V + a·(V − V_prev), and the same for
/// the ellipse's c and b (whose shape is fixed).
fn extrapolate(
    previous: &Iterate,
    current: &Iterate,
    factor: f64,
    shape: &[[f64; 2]; 2],
) -> Iterate {
    let on = |now: f64, before: f64| now + factor * (now - before);
    let c = [
        on(current.c[0], previous.c[0]),
        on(current.c[1], previous.c[1]),
    ];
    let b = on(current.b, previous.b);
    Iterate {
        v: &current.v + &(&current.v - &previous.v).scale(factor),
        c,
        b,
        radius_sq: radius_sq(shape, c, b),
    }
}

/// A start whose vertex conditions do not certify is shrunk by this factor, at most
/// `START_SHRINKS` times.
const START_SHRINK: f64 = 0.7;
const START_SHRINKS: usize = 8;

/// Algorithm 1's quadratic for the vertex fields of a parameter box: V₀ shrunk (V₀/s, with
/// its ellipse) until no vertex field's V̇ fails outside the core (measured on rays, then
/// certified by the first multiplier step, shrinking further while it does not certify).
/// Returns the start, the core level γ (in the start's V, kept for the whole alternation so
/// that every V-step's multipliers prove the next multiplier step) and that certificate.
fn robust_start(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    initial: &Iterate,
    shape: &[[f64; 2]; 2],
    steps: &mut Vec<StepRecord>,
) -> Result<(Iterate, f64, Fixed), AlgorithmError> {
    let levels = core_levels(&initial.v, &problem.vertex_dynamics, s.decay_rate);
    // {V₀/s ≤ 1} = {V₀ ≤ s}: below the lowest outer failure, with room for the core.
    let mut scale = (0.9 * levels.outer).min(1.0);
    let mut last = None;
    for _ in 0..=START_SHRINKS {
        let core_level = CORE_MARGIN * levels.core / scale;
        // (NaN fails too.)
        if core_level.is_nan() || core_level >= 0.5 {
            break;
        }
        let start = Iterate {
            v: initial.v.scale(1.0 / scale),
            c: initial.c,
            b: initial.b * scale,
            radius_sq: radius_sq(shape, initial.c, initial.b * scale),
        };
        match multiplier_step(problem, s, &start, shape, (1, core_level), steps, false) {
            Ok(gains) => return Ok((start, core_level, gains)),
            Err(e) => last = Some(e),
        }
        scale *= START_SHRINK;
    }
    Err(last.unwrap_or_else(|| {
        AlgorithmError::Input(format!(
            "robust synthesis: the vertex fields' core (level {:.3e} of the initial quadratic) \
             leaves no room below their first failure outside it (level {:.3e})",
            levels.core, levels.outer
        ))
    }))
}

/// Runs Algorithms 1 and 2 with the paper's stopping rule (ellipse radius growth).
pub fn run(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
) -> Result<AlgorithmResult, AlgorithmError> {
    run_measured(problem, s, None)
}

/// What one iteration's new iterate does to the alternation.
enum Verdict {
    /// Kept; the alternation goes on.
    Kept,
    /// An extrapolated start that led to less than the current iterate: dropped, the
    /// iteration to be run again plainly.
    Dropped,
    /// Kept, and the alternation stops.
    Stop(StopReason),
}

/// The alternation between its iterations: the problem, the fixed start data, and what the
/// stopping rule and the extrapolation carry from one iteration to the next.
struct Alternation<'a> {
    problem: &'a PolyProblem,
    s: &'a AlgorithmSettings,
    measure: Option<&'a dyn Fn(&Poly) -> f64>,
    shape: [[f64; 2]; 2],
    core_level: f64,
    steps: Vec<StepRecord>,
    iterates: Vec<Iterate>,
    current: Iterate,
    previous: Option<Iterate>,
    /// The best measure so far.
    best_measure: Option<f64>,
    /// The measure of `current`, carried over from the iteration that produced it.
    current_measure: Option<f64>,
    /// Iterations in a row that have not raised the best measure.
    stale: usize,
    /// The extrapolation factor (0: off).
    factor: f64,
}

impl Alternation<'_> {
    /// From `extrapolate_from` on, the multiplier step tried where the last V-step's change
    /// leads: its certificate, or `None` (off, or it failed: a failure costs one SDP and
    /// halves the factor).
    fn extrapolated_multiplier_step(&mut self, k: usize) -> Option<Fixed> {
        let s = self.s;
        let p = self
            .previous
            .as_ref()
            .filter(|_| self.factor > 0.0 && k >= s.extrapolate_from)?;
        let ahead = extrapolate(p, &self.current, self.factor, &self.shape);
        match multiplier_step(
            self.problem,
            s,
            &ahead,
            &self.shape,
            (k, self.core_level),
            &mut self.steps,
            true,
        ) {
            Ok(g) => Some(g),
            Err(_) => {
                self.factor *= 0.5;
                if self.factor < EXTRAPOLATION_FLOOR {
                    self.factor = 0.0;
                    // The plain alternation gets its own patience from here (a jump can set
                    // a best it needs more iterations to pass).
                    self.stale = 0;
                }
                None
            }
        }
    }

    /// Iteration `k`: the multiplier step (the given certificate, else one from the current
    /// iterate), then the V-step with its multipliers.
    fn alternate(&mut self, k: usize, gains: Option<Fixed>) -> Result<Iterate, AlgorithmError> {
        let (problem, s, shape, core_level) = (self.problem, self.s, &self.shape, self.core_level);
        let gains = match gains {
            Some(g) => Ok(g),
            None => multiplier_step(
                problem,
                s,
                &self.current,
                shape,
                (k, core_level),
                &mut self.steps,
                false,
            ),
        };
        gains.and_then(|fixed| v_step(problem, s, &fixed, shape, (k, core_level), &mut self.steps))
    }

    /// Iteration `k`'s validated iterate `next` weighed: an extrapolated one with less area
    /// (or, without a measure, a smaller ellipse) than the current is dropped; otherwise it
    /// becomes the current iterate and the stopping rule is applied.
    fn accept(&mut self, k: usize, next: Iterate, from_extrapolated: bool) -> Verdict {
        let s = self.s;
        let current = &self.current;
        let growth = (next.radius_sq.max(0.0).sqrt() - current.radius_sq.max(0.0).sqrt())
            / current.radius_sq.max(f64::MIN_POSITIVE).sqrt();
        let after = self.measure.map(|m| m(&next.v));
        let measured = self.current_measure.zip(after);
        let fell = measured.map_or(next.radius_sq < current.radius_sq, |(b, a)| a < b);
        if from_extrapolated && fell {
            return Verdict::Dropped;
        }
        self.current_measure = measured.map(|(_, after)| after);
        let measure_growth =
            measured.map(|(before, after)| (after - before) / before.max(f64::MIN_POSITIVE));
        if let (Some((_, after)), Some(best)) = (measured, self.best_measure.as_mut()) {
            if after > *best * (1.0 + s.min_growth) {
                self.stale = 0;
            } else {
                self.stale += 1;
            }
            *best = best.max(after);
        }
        self.iterates.push(next.clone());
        self.previous = Some(std::mem::replace(&mut self.current, next));
        // A stall while extrapolating ends the extrapolation, not the run: an extrapolated
        // jump can set a best that the alternation needs more than `measure_patience`
        // iterations to pass; the plain alternation gets its own patience from here.
        if self.stale >= s.measure_patience.max(1) && self.factor > 0.0 && k > s.extrapolate_from {
            self.factor = 0.0;
            self.stale = 0;
        }
        if self.stale >= s.measure_patience.max(1) {
            return Verdict::Stop(StopReason::MeasureStalled {
                min_growth: s.min_growth,
                best: self.best_measure.unwrap_or(0.0),
                iterations: self.stale,
            });
        }
        if growth < s.min_growth && measure_growth.is_none_or(|g| g < s.min_growth) {
            return Verdict::Stop(StopReason::GrowthStalled {
                iteration: k,
                radius_growth: growth,
                measure_growth,
                min_growth: s.min_growth,
            });
        }
        Verdict::Kept
    }
}

/// Runs Algorithms 1 and 2. With `measure` (e.g. the area of {V ≤ 1} ∩ S), the alternation
/// stops when neither the ellipse radius nor the measure grew by `min_growth` in one
/// iteration: the area can keep growing after the ellipse has stalled (the shifted ellipse
/// stops, V keeps reshaping; `docs/sos-notes.md`); or when `measure_patience` iterations in a
/// row have not raised the best measure so far (the ellipse can also keep growing while the
/// measure falls). Every validated iterate is returned; the caller picks the best.
pub fn run_measured(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    measure: Option<&dyn Fn(&Poly) -> f64>,
) -> Result<AlgorithmResult, AlgorithmError> {
    if ![2, 4, 6].contains(&s.v_degree) {
        return Err(AlgorithmError::Input(format!(
            "V degree must be 2, 4 or 6, got {}",
            s.v_degree
        )));
    }
    let mut steps = Vec::new();
    let (initial, shape) = initial_quadratic(problem, s, &mut steps)?;
    // With vertex fields: the start shrunk until their conditions hold, the core's level,
    // and the first multiplier step's certificate (which proved the start).
    let (initial, core_level, mut first_gains) = if problem.vertex_dynamics.is_empty() {
        (initial, 0.0, None)
    } else {
        let (start, core_level, gains) = robust_start(problem, s, &initial, &shape, &mut steps)?;
        (start, core_level, Some(gains))
    };
    let best_measure = measure.map(|m| m(&initial.v));
    let mut alt = Alternation {
        problem,
        s,
        measure,
        shape,
        core_level,
        steps,
        iterates: vec![initial.clone()],
        current: initial.clone(),
        previous: None,
        best_measure,
        current_measure: best_measure,
        stale: 0,
        factor: s.extrapolation,
    };
    let mut stop_reason = StopReason::IterationCap {
        max_iterations: s.max_iterations,
    };
    let mut k = 0;
    while k < s.max_iterations {
        k += 1;
        // A certificate at the extrapolated iterate stands for this iteration's multiplier
        // step (the V-step that follows then starts further on).
        let extrapolated = if first_gains.is_none() {
            alt.extrapolated_multiplier_step(k)
        } else {
            None
        };
        let from_extrapolated = extrapolated.is_some();
        // An extrapolated start that led nowhere (its V-step failed, or its iterate has less
        // area than the current one) is dropped: the iteration is run again from the current
        // iterate, and the run extrapolates no more.
        let next = match alt.alternate(k, first_gains.take().or(extrapolated)) {
            Ok(n) => n,
            Err(_) if from_extrapolated => {
                (alt.factor, k) = (0.0, k - 1);
                continue;
            }
            Err(e) if k > 1 => {
                stop_reason = StopReason::StepFailed {
                    iteration: k,
                    error: Arc::new(e),
                };
                break;
            }
            Err(e) => return Err(e),
        };
        match alt.accept(k, next, from_extrapolated) {
            Verdict::Kept => {}
            Verdict::Dropped => (alt.factor, k) = (0.0, k - 1),
            Verdict::Stop(reason) => {
                stop_reason = reason;
                break;
            }
        }
    }
    Ok(AlgorithmResult {
        initial,
        iterates: alt.iterates,
        steps: alt.steps,
        shape,
        stop_reason,
        core_level,
    })
}
