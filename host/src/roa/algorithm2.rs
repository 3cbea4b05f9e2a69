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

use std::sync::Arc;

use super::algorithm::{
    AlgorithmError, AlgorithmResult, AlgorithmSettings, Iterate, PolyProblem, StepKind, StepRecord,
    StopReason, radius_sq, record_of, step_error,
};
use super::algorithm1::initial_quadratic;
use super::core::core_levels;
use crate::poly::{Monomial, Poly};
use crate::sos::{DecisionVar, LinExpr, PolyExpr, Program, SolveOutcome};

fn z_norm_sq() -> Poly {
    &Poly::var(2, 0).pow(2) + &Poly::var(2, 1).pow(2)
}

/// ∇V · f for V with decision coefficients.
fn lie_expr(v: &PolyExpr, f: &[Poly; 2]) -> PolyExpr {
    let mut out = PolyExpr::zero(2);
    for (m, coeff) in v.terms() {
        for (i, fi) in f.iter().enumerate() {
            if let Some((k, dm)) = m.derivative(i) {
                let mut term = PolyExpr::zero(2);
                term.add_term(dm, &coeff.scale(f64::from(k)));
                out += &term.mul_poly(fi);
            }
        }
    }
    out
}

fn one() -> Poly {
    Poly::constant(2, 1.0)
}

fn even_up(d: u32) -> u32 {
    d + d % 2
}

/// Total degrees of the SOS conditions (8) and (9) in one program.
///
/// Every multiplier's degree follows from them: λ and λ_i are `decrease − deg V` and
/// `barrier[i] − deg V`, σ and μ fill the rest. In the multiplier step they come from the
/// current V (deg V + deg f − 1, rounded up to even, plus the extra degree), so that the
/// top-degree part of each condition is led by λ·V rather than forced to zero; in the V-step
/// they come from the fixed λ's degrees and the degree of the new V. (Multiplier degrees must
/// follow V's degree: `docs/sos-notes.md`.)
#[derive(Debug, Clone)]
struct Degrees {
    v: u32,
    decrease: u32,
    barrier: Vec<u32>,
}

impl Degrees {
    fn for_multiplier_step(problem: &PolyProblem, v: &Poly, s: &AlgorithmSettings) -> Self {
        let deg_f = problem.dynamics.iter().map(Poly::degree).max().unwrap_or(1);
        let dv = v.degree();
        Self {
            v: dv,
            decrease: even_up(dv + deg_f - 1) + s.multiplier_extra_degree,
            barrier: problem
                .barriers
                .iter()
                .map(|b| even_up((b.degree() + deg_f - 1).max(dv)) + s.multiplier_extra_degree)
                .collect(),
        }
    }

    fn for_v_step(fixed: &Fixed, dv: u32) -> Self {
        Self {
            v: dv,
            decrease: fixed.lambda.degree() + dv,
            barrier: fixed
                .lambda_barrier
                .iter()
                .map(|l| l.degree() + dv)
                .collect(),
        }
    }
}

/// SOS multiplier basis for total degree `deg` (even); `constant` keeps the constant monomial.
fn sos_basis(deg: u32, constant: bool) -> Vec<Monomial> {
    Monomial::all(2, if constant { 0 } else { 1 }, deg / 2)
}

/// The multipliers the V-step holds fixed.
#[derive(Debug, Clone)]
struct Fixed {
    lambda: Poly,
    lambda_barrier: Vec<Poly>,
    tau: Poly,
    /// Per vertex field (`PolyProblem::vertex_dynamics`), in order.
    vertex: Vec<VertexGains<Poly>>,
}

/// The multipliers of one vertex field's conditions that multiply V: λ_k of (1 − V) and ρ_k
/// of (V − γ) in (8k), and λ_ik of (1 − V) in (9k) for each barrier i whose Ḃ depends on the
/// field (`None` where Ḃ_i is the nominal's, whose (9) already holds).
#[derive(Debug, Clone)]
struct VertexGains<T> {
    lambda: T,
    core: T,
    lambda_barrier: Vec<Option<T>>,
}

/// Which step the invariance conditions are built for.
#[derive(Debug, Clone, Copy)]
enum Mode<'a> {
    /// V is this fixed polynomial; the multipliers of (1 − V) are fresh SOS unknowns.
    Multipliers(&'a Poly),
    /// V is a decision; the multipliers of (1 − V) are these fixed polynomials.
    VStep(&'a Fixed),
}

/// Adds the decrease (8) and barrier (9) conditions for V (an expression: constant in the
/// multiplier step, a decision in the V-step). Returns the fresh multipliers of (1 − V).
fn add_invariance(
    prog: &mut Program,
    problem: &PolyProblem,
    deg: &Degrees,
    decay: f64,
    v: &PolyExpr,
    vdot: &PolyExpr,
    mode: Mode<'_>,
) -> Result<(Option<PolyExpr>, Vec<PolyExpr>), AlgorithmError> {
    let one_minus_v = &PolyExpr::from_poly(&one()) - v;
    // λ · (1 − V) with λ a fresh unknown: affine in λ because V is fixed in this mode.
    let fixed_one_minus_v = match mode {
        Mode::Multipliers(vp) => Some(&one() - vp),
        Mode::VStep(_) => None,
    };
    // (8): −V̇ − ε₂V − λ(1 − V) − Σ σ_i B_i. Everything vanishes at z = 0, so λ, σ_i have no
    // constant term (one would make the program infeasible or badly conditioned:
    // `docs/sos-notes.md`).
    let mut target = &vdot.scale(-1.0) - &v.scale(decay);
    let lambda_expr = match mode {
        Mode::VStep(f) => {
            target -= &one_minus_v.mul_poly(&f.lambda);
            None
        }
        Mode::Multipliers(_) => {
            let (lam, _) =
                prog.new_sos_poly("decrease/lambda", &sos_basis(deg.decrease - deg.v, false));
            if let Some(p) = &fixed_one_minus_v {
                target -= &lam.mul_poly(p);
            }
            Some(lam)
        }
    };
    for (i, b) in problem.barriers.iter().enumerate() {
        let d = deg.decrease.saturating_sub(b.degree());
        let (sigma, _) =
            prog.new_sos_poly(&format!("decrease/sigma{i}"), &sos_basis(d - d % 2, false));
        target -= &sigma.mul_poly(b);
    }
    prog.add_sos("(8) decrease on Omega and S", target)?;

    // (9) for every barrier.
    let mut lambda_barrier = Vec::new();
    for (i, b) in problem.barriers.iter().enumerate() {
        let bdot = b.lie_derivative(&problem.dynamics);
        let mut t = PolyExpr::from_poly(&bdot);
        let d_i = deg.barrier[i];
        let mu = prog.new_free_poly(&Monomial::all(2, 0, d_i.saturating_sub(b.degree())));
        t -= &mu.mul_poly(b);
        match mode {
            Mode::VStep(f) => t -= &one_minus_v.mul_poly(&f.lambda_barrier[i]),
            Mode::Multipliers(_) => {
                let (lam, _) =
                    prog.new_sos_poly(&format!("barrier{i}/lambda"), &sos_basis(d_i - deg.v, true));
                if let Some(p) = &fixed_one_minus_v {
                    t -= &lam.mul_poly(p);
                }
                lambda_barrier.push(lam);
            }
        }
        for (j, bj) in problem.barriers.iter().enumerate() {
            if j == i {
                continue;
            }
            let d = d_i.saturating_sub(bj.degree());
            let (sigma, _) =
                prog.new_sos_poly(&format!("barrier{i}/sigma{j}"), &sos_basis(d - d % 2, true));
            t -= &sigma.mul_poly(bj);
        }
        prog.add_sos(&format!("(9) barrier {i} flows inward"), t)?;
    }
    Ok((lambda_expr, lambda_barrier))
}

/// The robust conditions of each vertex field f_k of `problem.vertex_dynamics`, whose
/// equilibrium lies near z = 0 but not at it (so V̇_k takes both signs near z = 0 and cannot
/// be asked to be negative there):
///
/// ```text
///   (8k) −V̇_k − ε₂V − λ_k(1 − V) − ρ_k(V − γ) − Σ σ_ki B_i   is SOS:  V̇_k < 0 on {γ ≤ V ≤ 1} ∩ S,
///   (9k) Ḃ_i,k − μ_ik B_i − λ_ik(1 − V) − Σ_{j≠i} σ_ijk B_j  is SOS  (each barrier i whose
///        Lie derivative along f_k differs from the nominal's; the nose's does not).
/// ```
///
/// The core {V < γ} is left to the proof's local argument near the equilibria
/// (`docs/proof.md`). In the multiplier step the gains are fresh SOS unknowns (with a
/// constant term: nothing vanishes at z = 0 here) and are returned; in the V-step they are
/// the fixed ones.
#[allow(clippy::too_many_arguments)]
fn add_vertex_conditions(
    prog: &mut Program,
    problem: &PolyProblem,
    deg: &Degrees,
    decay: f64,
    core_level: f64,
    v: &PolyExpr,
    mode: Mode<'_>,
) -> Result<Vec<VertexGains<PolyExpr>>, AlgorithmError> {
    let one_minus_v = &PolyExpr::from_poly(&one()) - v;
    let v_minus_core = v - &PolyExpr::from_poly(&Poly::constant(2, core_level));
    let mut fresh = Vec::new();
    for (k, fk) in problem.vertex_dynamics.iter().enumerate() {
        let vdot = match mode {
            Mode::Multipliers(vp) => PolyExpr::from_poly(&vp.lie_derivative(fk)),
            Mode::VStep(_) => lie_expr(v, fk),
        };
        let mut target = &vdot.scale(-1.0) - &v.scale(decay);
        let (lambda, core) = match mode {
            Mode::VStep(f) => {
                let g = &f.vertex[k];
                target -= &one_minus_v.mul_poly(&g.lambda);
                target -= &v_minus_core.mul_poly(&g.core);
                (None, None)
            }
            Mode::Multipliers(vp) => {
                let basis = sos_basis(deg.decrease - deg.v, true);
                let (lam, _) = prog.new_sos_poly(&format!("vertex{k}/lambda"), &basis);
                let (rho, _) = prog.new_sos_poly(&format!("vertex{k}/core"), &basis);
                target -= &lam.mul_poly(&(&one() - vp));
                target -= &rho.mul_poly(&(vp - &Poly::constant(2, core_level)));
                (Some(lam), Some(rho))
            }
        };
        for (i, b) in problem.barriers.iter().enumerate() {
            let d = deg.decrease.saturating_sub(b.degree());
            let (sigma, _) = prog.new_sos_poly(
                &format!("vertex{k}/decrease/sigma{i}"),
                &sos_basis(d - d % 2, true),
            );
            target -= &sigma.mul_poly(b);
        }
        prog.add_sos(
            &format!("(8) decrease outside the core, vertex {k}"),
            target,
        )?;

        let mut lambda_barrier = Vec::new();
        for (i, b) in problem.barriers.iter().enumerate() {
            let bdot = b.lie_derivative(fk);
            if bdot == b.lie_derivative(&problem.dynamics) {
                lambda_barrier.push(None);
                continue;
            }
            let mut t = PolyExpr::from_poly(&bdot);
            let d_i = deg.barrier[i];
            let mu = prog.new_free_poly(&Monomial::all(2, 0, d_i.saturating_sub(b.degree())));
            t -= &mu.mul_poly(b);
            match mode {
                Mode::VStep(f) => {
                    if let Some(Some(l)) = f.vertex[k].lambda_barrier.get(i) {
                        t -= &one_minus_v.mul_poly(l);
                    }
                    lambda_barrier.push(None);
                }
                Mode::Multipliers(vp) => {
                    let (lam, _) = prog.new_sos_poly(
                        &format!("vertex{k}/barrier{i}/lambda"),
                        &sos_basis(d_i - deg.v, true),
                    );
                    t -= &lam.mul_poly(&(&one() - vp));
                    lambda_barrier.push(Some(lam));
                }
            }
            for (j, bj) in problem.barriers.iter().enumerate() {
                if j == i {
                    continue;
                }
                let d = d_i.saturating_sub(bj.degree());
                let (sigma, _) = prog.new_sos_poly(
                    &format!("vertex{k}/barrier{i}/sigma{j}"),
                    &sos_basis(d - d % 2, true),
                );
                t -= &sigma.mul_poly(bj);
            }
            prog.add_sos(&format!("(9) barrier {i} flows inward, vertex {k}"), t)?;
        }
        if let (Some(lambda), Some(core)) = (lambda, core) {
            fresh.push(VertexGains {
                lambda,
                core,
                lambda_barrier,
            });
        }
    }
    Ok(fresh)
}

fn ellipse_poly(shape: &[[f64; 2]; 2], c: [f64; 2], b: f64) -> Poly {
    let z1 = Poly::var(2, 0);
    let z2 = Poly::var(2, 1);
    let quad = &(&z1.pow(2).scale(shape[0][0]) + &(&z1 * &z2).scale(2.0 * shape[0][1]))
        + &z2.pow(2).scale(shape[1][1]);
    &(&quad + &(&z1.scale(2.0 * c[0]) + &z2.scale(2.0 * c[1]))) + &Poly::constant(2, b)
}

/// The multiplier step for a fixed V and ellipse.
fn multiplier_step(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    it: &Iterate,
    shape: &[[f64; 2]; 2],
    (iteration, core_level): (usize, f64),
    steps: &mut Vec<StepRecord>,
    extrapolated: bool,
) -> Result<Fixed, AlgorithmError> {
    let step = if extrapolated {
        StepKind::Extrapolated { iteration }
    } else {
        StepKind::Multipliers { iteration }
    };
    let deg = &Degrees::for_multiplier_step(problem, &it.v, s);
    let mut prog = Program::new(2);
    // V came from a V-step, which certified V − ε₁|z|² SOS; an extrapolated V did not.
    if extrapolated {
        prog.add_sos(
            "V positive",
            PolyExpr::from_poly(&(&it.v - &z_norm_sq().scale(s.positivity))),
        )?;
    }
    let v = PolyExpr::from_poly(&it.v);
    let vdot = PolyExpr::from_poly(&it.v.lie_derivative(&problem.dynamics));
    let (lambda, lambda_barrier) = add_invariance(
        &mut prog,
        problem,
        deg,
        s.decay_rate,
        &v,
        &vdot,
        Mode::Multipliers(&it.v),
    )?;
    let vertex = add_vertex_conditions(
        &mut prog,
        problem,
        deg,
        s.decay_rate,
        core_level,
        &v,
        Mode::Multipliers(&it.v),
    )?;
    // τ has the degree that (1 − V) + τ·E needs when V has the target degree.
    let (tau, _) = prog.new_sos_poly(
        "ellipse/tau",
        &sos_basis(s.v_degree.saturating_sub(2), true),
    );
    let ell = ellipse_poly(shape, it.c, it.b);
    let target = &PolyExpr::from_poly(&(&one() - &it.v)) + &tau.mul_poly(&ell);
    prog.add_sos("(12) ellipse inside Omega", target)?;
    prog.maximize_gram_margin(1.0)?;
    let outcome = prog.solve(&s.solver)?;
    let time = outcome.info().total_time_s;
    steps.push(StepRecord::new(
        step,
        outcome.status(),
        record_of(&outcome),
        time,
    ));
    let Some(sol) = outcome.certified() else {
        return Err(step_error(step, &outcome));
    };
    let lambda = lambda
        .map(|l| sol.eval_poly(&l))
        .unwrap_or_else(|| Poly::zero(2));
    Ok(Fixed {
        lambda,
        lambda_barrier: lambda_barrier.iter().map(|l| sol.eval_poly(l)).collect(),
        tau: sol.eval_poly(&tau),
        vertex: vertex
            .iter()
            .map(|g| VertexGains {
                lambda: sol.eval_poly(&g.lambda),
                core: sol.eval_poly(&g.core),
                lambda_barrier: g
                    .lambda_barrier
                    .iter()
                    .map(|l| l.as_ref().map(|l| sol.eval_poly(l)))
                    .collect(),
            })
            .collect(),
    })
}

/// The V-step for fixed multipliers of (1 − V). Its optimum is solved with every Gram matrix
/// ⪰ t·I; when validation refuses it (the residuals outgrew t), it is solved again with the
/// next larger t of [`AlgorithmSettings::gram_margins`].
fn v_step(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    fixed: &Fixed,
    shape: &[[f64; 2]; 2],
    (iteration, core_level): (usize, f64),
    steps: &mut Vec<StepRecord>,
) -> Result<Iterate, AlgorithmError> {
    let mut last = None;
    for (attempt, &margin) in s.gram_margins.iter().enumerate() {
        let step = StepKind::VStep {
            iteration,
            gram_margin: (attempt > 0).then_some(margin),
        };
        let (outcome, v, b, c) = v_step_program(problem, s, fixed, shape, margin, core_level)?;
        let record = record_of(&outcome);
        steps.push(StepRecord::new(
            step,
            outcome.status(),
            record,
            outcome.info().total_time_s,
        ));
        if let Some(sol) = outcome.certified() {
            let vp = sol.eval_poly(&v);
            let (cv, bv) = ([sol.value(c[0]), sol.value(c[1])], sol.value(b));
            return Ok(Iterate {
                v: vp,
                c: cv,
                b: bv,
                radius_sq: radius_sq(shape, cv, bv),
            });
        }
        let retry = matches!(outcome, SolveOutcome::Rejected(_));
        last = Some(step_error(step, &outcome));
        if !retry {
            break;
        }
    }
    Err(last.unwrap_or_else(|| AlgorithmError::Input("no Gram margins configured".into())))
}

type VStepProgram = (SolveOutcome, PolyExpr, DecisionVar, [DecisionVar; 2]);

fn v_step_program(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    fixed: &Fixed,
    shape: &[[f64; 2]; 2],
    gram_margin: f64,
    core_level: f64,
) -> Result<VStepProgram, AlgorithmError> {
    let deg = &Degrees::for_v_step(fixed, s.v_degree);
    let mut prog = Program::new(2);
    let v = prog.new_free_poly(&Monomial::all(2, 2, deg.v));
    let vdot = lie_expr(&v, &problem.dynamics);
    // V − ε₁|z|² is SOS.
    prog.add_sos(
        "V positive",
        &v - &PolyExpr::from_poly(&z_norm_sq().scale(s.positivity)),
    )?;
    add_invariance(
        &mut prog,
        problem,
        deg,
        s.decay_rate,
        &v,
        &vdot,
        Mode::VStep(fixed),
    )?;
    add_vertex_conditions(
        &mut prog,
        problem,
        deg,
        s.decay_rate,
        core_level,
        &v,
        Mode::VStep(fixed),
    )?;
    let b: DecisionVar = prog.new_var();
    let c = [prog.new_var(), prog.new_var()];
    // (12): (1 − V) + τ (z'Sz + 2c'z + b).
    let mut ell = PolyExpr::from_poly(&ellipse_poly(shape, [0.0, 0.0], 0.0));
    ell += &PolyExpr::from_lin(2, &LinExpr::var(b));
    for (i, ci) in c.iter().enumerate() {
        let mut lin = PolyExpr::zero(2);
        lin.add_term(
            Monomial::var(i).unwrap_or_else(|| unreachable!("2 variables")),
            &LinExpr::term(*ci, 2.0),
        );
        ell += &lin;
    }
    let target = &(&PolyExpr::from_poly(&one()) - &v) + &ell.mul_poly(&fixed.tau);
    prog.add_sos("(12) ellipse inside Omega", target)?;
    prog.minimize(LinExpr::var(b));
    prog.require_gram_margin(gram_margin)?;
    let outcome = prog.solve(&s.solver)?;
    Ok((outcome, v, b, c))
}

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
    let mut iterates = vec![initial.clone()];
    let mut current = initial.clone();
    let mut stop_reason = StopReason::IterationCap {
        max_iterations: s.max_iterations,
    };
    let mut best_measure = measure.map(|m| m(&initial.v));
    // The measure of `current`, carried over from the iteration that produced it.
    let mut current_measure = best_measure;
    let mut stale = 0usize;
    let mut previous: Option<Iterate> = None;
    let mut factor = s.extrapolation;
    let mut k = 0;
    while k < s.max_iterations {
        k += 1;
        // The multiplier step, then (if it certified) the V-step with its multipliers.
        // From `extrapolate_from` on, the multiplier step is first tried where the last
        // V-step's change leads; a certificate there stands for this iteration's multiplier
        // step (the V-step that follows then starts further on), a failure costs one SDP and
        // halves the factor.
        let mut extrapolated = None;
        if let Some(p) = previous
            .as_ref()
            .filter(|_| factor > 0.0 && first_gains.is_none() && k >= s.extrapolate_from)
        {
            let ahead = extrapolate(p, &current, factor, &shape);
            match multiplier_step(
                problem,
                s,
                &ahead,
                &shape,
                (k, core_level),
                &mut steps,
                true,
            ) {
                Ok(g) => extrapolated = Some(g),
                Err(_) => {
                    factor *= 0.5;
                    if factor < EXTRAPOLATION_FLOOR {
                        factor = 0.0;
                        // The plain alternation gets its own patience from here (a jump can
                        // set a best it needs more iterations to pass).
                        stale = 0;
                    }
                }
            }
        }
        let from_extrapolated = extrapolated.is_some();
        let gains = match (first_gains.take(), extrapolated) {
            (Some(g), _) | (None, Some(g)) => Ok(g),
            (None, None) => multiplier_step(
                problem,
                s,
                &current,
                &shape,
                (k, core_level),
                &mut steps,
                false,
            ),
        };
        let alternation =
            gains.and_then(|fixed| v_step(problem, s, &fixed, &shape, (k, core_level), &mut steps));
        // An extrapolated start that led nowhere (its V-step failed, or its iterate has less
        // area than the current one) is dropped: the iteration is run again from the current
        // iterate, and the run extrapolates no more.
        let next = match alternation {
            Ok(n) => n,
            Err(_) if from_extrapolated => {
                (factor, k) = (0.0, k - 1);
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
        let growth = (next.radius_sq.max(0.0).sqrt() - current.radius_sq.max(0.0).sqrt())
            / current.radius_sq.max(f64::MIN_POSITIVE).sqrt();
        let after = measure.map(|m| m(&next.v));
        let measured = current_measure.zip(after);
        let fell = measured.map_or(next.radius_sq < current.radius_sq, |(b, a)| a < b);
        if from_extrapolated && fell {
            (factor, k) = (0.0, k - 1);
            continue;
        }
        current_measure = measured.map(|(_, after)| after);
        let measure_growth =
            measured.map(|(before, after)| (after - before) / before.max(f64::MIN_POSITIVE));
        if let (Some((_, after)), Some(best)) = (measured, best_measure.as_mut()) {
            if after > *best * (1.0 + s.min_growth) {
                stale = 0;
            } else {
                stale += 1;
            }
            *best = best.max(after);
        }
        iterates.push(next.clone());
        previous = Some(std::mem::replace(&mut current, next));
        // A stall while extrapolating ends the extrapolation, not the run: an extrapolated
        // jump can set a best that the alternation needs more than `measure_patience`
        // iterations to pass; the plain alternation gets its own patience from here.
        if stale >= s.measure_patience.max(1) && factor > 0.0 && k > s.extrapolate_from {
            factor = 0.0;
            stale = 0;
        }
        if stale >= s.measure_patience.max(1) {
            stop_reason = StopReason::MeasureStalled {
                min_growth: s.min_growth,
                best: best_measure.unwrap_or(0.0),
                iterations: stale,
            };
            break;
        }
        if growth < s.min_growth && measure_growth.is_none_or(|g| g < s.min_growth) {
            stop_reason = StopReason::GrowthStalled {
                iteration: k,
                radius_growth: growth,
                measure_growth,
                min_growth: s.min_growth,
            };
            break;
        }
    }
    Ok(AlgorithmResult {
        initial,
        iterates,
        steps,
        shape,
        stop_reason,
        core_level,
    })
}
