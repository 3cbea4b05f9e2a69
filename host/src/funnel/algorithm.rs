//! The paper's Algorithms 1 and 2 on the polynomial model, in normalised coordinates z.
//!
//! Algorithm 1 (initial quadratic): P from A'P + PA = −I, the largest level ρ of z'Pz on which
//! V̇ ≤ −εV and that no barrier meets (program (13), through [`crate::roa::maximize_level`]).
//!
//! Algorithm 2 (grow V): a bilinear alternation between
//! - the **multiplier step** (V fixed): find λ, λ_i, τ (and the others) certifying
//!   (8) V̇ ≤ −ε₂V on Ω∩S:        −V̇ − ε₂V − λ(1 − V) − Σ σ_i B_i            is SOS,
//!   (9) Ḃ_i ≥ 0 on Ω∩S∩{B_i=0}:  Ḃ_i − μ_i B_i − λ_i(1 − V) − Σ_{j≠i} σ_ij B_j is SOS,
//!   (12) ellipse ⊆ Ω:            (1 − V) + τ (z'Sz + 2c'z + b)               is SOS,
//!   with the Gram matrices pushed away from the PSD boundary (maximal margin);
//! - the **V-step** (λ, λ_i, τ — the multipliers of 1 − V — fixed; V, b, c and every other
//!   multiplier free): the same conditions plus V − ε₁|z|² SOS, minimising b (program (15)).
//!
//! Every step's certificate is validated (`crate::sos::validate`) before the next step uses
//! it; a step that does not certify ends the alternation with the step and the status named.
//! The area of Ω∩S is tracked and the best validated iterate is kept (SOS-NOTES: ellipse growth
//! is not area growth). Multipliers that meet the equilibrium in (8) have no constant term.

use nalgebra::DMatrix;
use serde::Serialize;

use crate::poly::{Monomial, Poly};
use crate::roa::{self, LevelOptions, LevelOutcome, LevelProblem};
use crate::sos::{
    CertificateRecord, DecisionVar, LinExpr, PolyExpr, Program, SolveOutcome, SolverSettings,
    SolverStatus,
};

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
    /// SOS-NOTES found it raised the area markedly).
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
            solver: SolverSettings::default(),
        }
    }
}

/// One solved step, as recorded in the artifact.
#[derive(Debug, Clone, Serialize)]
pub struct StepRecord {
    /// Which step ("algorithm 1", "multipliers 3", "V-step 3").
    pub step: String,
    /// The solver's status.
    pub status: String,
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
    fn new(
        step: String,
        status: SolverStatus,
        record: Option<&CertificateRecord>,
        time_s: f64,
    ) -> Self {
        Self {
            step,
            status: format!("{status:?}"),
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
    #[error("{step} did not certify: solver status {status}{detail}")]
    Step {
        /// The step.
        step: String,
        /// The solver status.
        status: String,
        /// More detail (validation failures).
        detail: String,
    },
    /// Bad settings or input.
    #[error("{0}")]
    Input(String),
}

/// The polynomial problem: model, barriers (all in z).
#[derive(Debug, Clone)]
pub struct PolyProblem {
    /// ż = f̂(z).
    pub dynamics: [Poly; 2],
    /// B_i(z) ≥ 0 safe.
    pub barriers: Vec<Poly>,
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
    pub stop_reason: String,
}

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
/// they come from the fixed λ's degrees and the degree of the new V. (SOS-NOTES: multiplier
/// degrees must follow V's degree.)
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
    let sos_err = |e: crate::sos::SosError| AlgorithmError::Input(e.to_string());
    let one_minus_v = &PolyExpr::from_poly(&one()) - v;
    // λ · (1 − V) with λ a fresh unknown: affine in λ because V is fixed in this mode.
    let fixed_one_minus_v = match mode {
        Mode::Multipliers(vp) => Some(&one() - vp),
        Mode::VStep(_) => None,
    };
    // (8): −V̇ − ε₂V − λ(1 − V) − Σ σ_i B_i. Everything vanishes at z = 0, so λ, σ_i have no
    // constant term.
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
    prog.add_sos("(8) decrease on Omega and S", target)
        .map_err(sos_err)?;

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
        prog.add_sos(&format!("(9) barrier {i} flows inward"), t)
            .map_err(sos_err)?;
    }
    Ok((lambda_expr, lambda_barrier))
}

fn ellipse_poly(shape: &[[f64; 2]; 2], c: [f64; 2], b: f64) -> Poly {
    let z1 = Poly::var(2, 0);
    let z2 = Poly::var(2, 1);
    let quad = &(&z1.pow(2).scale(shape[0][0]) + &(&z1 * &z2).scale(2.0 * shape[0][1]))
        + &z2.pow(2).scale(shape[1][1]);
    &(&quad + &(&z1.scale(2.0 * c[0]) + &z2.scale(2.0 * c[1]))) + &Poly::constant(2, b)
}

fn radius_sq(shape: &[[f64; 2]; 2], c: [f64; 2], b: f64) -> f64 {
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
fn record_of(outcome: &SolveOutcome) -> Option<&CertificateRecord> {
    match outcome {
        SolveOutcome::Certified(sol) | SolveOutcome::Rejected(sol) => Some(&sol.record),
        _ => None,
    }
}

fn step_error(step: &str, outcome: &SolveOutcome) -> AlgorithmError {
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
        step: step.into(),
        status: format!("{:?}", outcome.status()),
        detail,
    }
}

/// The multiplier step for a fixed V and ellipse.
fn multiplier_step(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    it: &Iterate,
    shape: &[[f64; 2]; 2],
    name: &str,
    steps: &mut Vec<StepRecord>,
) -> Result<Fixed, AlgorithmError> {
    let sos_err = |e: crate::sos::SosError| AlgorithmError::Input(e.to_string());
    let deg = &Degrees::for_multiplier_step(problem, &it.v, s);
    let mut prog = Program::new(2);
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
    // τ has the degree that (1 − V) + τ·E needs when V has the target degree.
    let (tau, _) = prog.new_sos_poly(
        "ellipse/tau",
        &sos_basis(s.v_degree.saturating_sub(2), true),
    );
    let ell = ellipse_poly(shape, it.c, it.b);
    let target = &PolyExpr::from_poly(&(&one() - &it.v)) + &tau.mul_poly(&ell);
    prog.add_sos("(12) ellipse inside Omega", target)
        .map_err(sos_err)?;
    prog.maximize_gram_margin(1.0).map_err(sos_err)?;
    let outcome = prog.solve(&s.solver).map_err(sos_err)?;
    let time = outcome.info().total_time_s;
    steps.push(StepRecord::new(
        name.into(),
        outcome.status(),
        record_of(&outcome),
        time,
    ));
    let Some(sol) = outcome.certified() else {
        return Err(step_error(name, &outcome));
    };
    let lambda = lambda
        .map(|l| sol.eval_poly(&l))
        .unwrap_or_else(|| Poly::zero(2));
    Ok(Fixed {
        lambda,
        lambda_barrier: lambda_barrier.iter().map(|l| sol.eval_poly(l)).collect(),
        tau: sol.eval_poly(&tau),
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
    name: &str,
    steps: &mut Vec<StepRecord>,
) -> Result<Iterate, AlgorithmError> {
    let mut last = None;
    for (attempt, &margin) in s.gram_margins.iter().enumerate() {
        let label = if attempt == 0 {
            name.to_string()
        } else {
            format!("{name} (Gram margin {margin:.0e})")
        };
        let (outcome, v, b, c) = v_step_program(problem, s, fixed, shape, margin)?;
        let record = record_of(&outcome);
        steps.push(StepRecord::new(
            label.clone(),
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
        last = Some(step_error(&label, &outcome));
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
) -> Result<VStepProgram, AlgorithmError> {
    let sos_err = |e: crate::sos::SosError| AlgorithmError::Input(e.to_string());
    let deg = &Degrees::for_v_step(fixed, s.v_degree);
    let mut prog = Program::new(2);
    let v = prog.new_free_poly(&Monomial::all(2, 2, deg.v));
    let vdot = lie_expr(&v, &problem.dynamics);
    // V − ε₁|z|² is SOS.
    prog.add_sos(
        "V positive",
        &v - &PolyExpr::from_poly(&z_norm_sq().scale(s.positivity)),
    )
    .map_err(sos_err)?;
    add_invariance(
        &mut prog,
        problem,
        deg,
        s.decay_rate,
        &v,
        &vdot,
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
    prog.add_sos("(12) ellipse inside Omega", target)
        .map_err(sos_err)?;
    prog.minimize(LinExpr::var(b));
    prog.require_gram_margin(gram_margin).map_err(sos_err)?;
    let outcome = prog.solve(&s.solver).map_err(sos_err)?;
    Ok((outcome, v, b, c))
}

/// Algorithm 1: the initial quadratic and its level.
pub fn initial_quadratic(
    problem: &PolyProblem,
    s: &AlgorithmSettings,
    steps: &mut Vec<StepRecord>,
) -> Result<(Iterate, [[f64; 2]; 2]), AlgorithmError> {
    let a = Poly::jacobian_at(&problem.dynamics, &[0.0, 0.0]);
    let p = roa::solve_lyapunov(&a, &DMatrix::identity(2, 2))
        .map_err(|e| AlgorithmError::Input(e.to_string()))?;
    let v0 = Poly::quadratic_form(&p, &[0.0, 0.0]);
    let level_problem = LevelProblem {
        dynamics: problem.dynamics.to_vec(),
        equilibrium: vec![0.0, 0.0],
        v: v0.clone(),
        barriers: problem.barriers.clone(),
    };
    let opts = LevelOptions {
        decay_rate: s.decay_rate,
        settings: s.solver.clone(),
        ..LevelOptions::default()
    };
    let outcome = roa::maximize_level(&level_problem, &opts)
        .map_err(|e| AlgorithmError::Input(e.to_string()))?;
    match outcome {
        LevelOutcome::Certified(cert) => {
            steps.push(StepRecord::new(
                "algorithm 1 (level of the quadratic)".into(),
                cert.certificate_info.status,
                Some(&cert.certificate),
                cert.solve_time_s,
            ));
            let rho = cert.rho;
            let v = v0.scale(1.0 / rho);
            let shape = [
                [p[(0, 0)] / rho, p[(0, 1)] / rho],
                [p[(1, 0)] / rho, p[(1, 1)] / rho],
            ];
            let b = -s.initial_ellipse_level;
            Ok((
                Iterate {
                    v,
                    c: [0.0, 0.0],
                    b,
                    radius_sq: radius_sq(&shape, [0.0, 0.0], b),
                },
                shape,
            ))
        }
        LevelOutcome::NotCertified {
            reason,
            optimum_status,
            ..
        } => Err(AlgorithmError::Step {
            step: "algorithm 1 (level of the quadratic)".into(),
            status: format!("{optimum_status:?}"),
            detail: format!(" ({reason})"),
        }),
    }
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
/// iteration: SOS-NOTES found that the area keeps growing after the ellipse has stalled
/// (the shifted ellipse stops, V keeps reshaping); or when `measure_patience` iterations in a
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
    let mut iterates = vec![initial.clone()];
    let mut current = initial.clone();
    let mut stop_reason = format!("iteration cap ({})", s.max_iterations);
    let mut best_measure = measure.map(|m| m(&initial.v));
    let mut stale = 0usize;
    for k in 1..=s.max_iterations {
        let fixed = match multiplier_step(
            problem,
            s,
            &current,
            &shape,
            &format!("multipliers {k}"),
            &mut steps,
        ) {
            Ok(f) => f,
            Err(e) if k > 1 => {
                stop_reason = format!("stopped at iteration {k}: {e}");
                break;
            }
            Err(e) => return Err(e),
        };
        let next = match v_step(
            problem,
            s,
            &fixed,
            &shape,
            &format!("V-step {k}"),
            &mut steps,
        ) {
            Ok(n) => n,
            Err(e) if k > 1 => {
                stop_reason = format!("stopped at iteration {k}: {e}");
                break;
            }
            Err(e) => return Err(e),
        };
        let growth = (next.radius_sq.max(0.0).sqrt() - current.radius_sq.max(0.0).sqrt())
            / current.radius_sq.max(f64::MIN_POSITIVE).sqrt();
        let measured = measure.map(|m| (m(&current.v), m(&next.v)));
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
        current = next;
        if stale >= s.measure_patience.max(1) {
            stop_reason = format!(
                "the area has not grown {:.2} % past its best ({:.1}) for {stale} iterations",
                100.0 * s.min_growth,
                best_measure.unwrap_or(0.0)
            );
            break;
        }
        if growth < s.min_growth && measure_growth.is_none_or(|g| g < s.min_growth) {
            stop_reason = match measure_growth {
                Some(g) => format!(
                    "ellipse radius grew {:.2} % and the area {:.2} % in iteration {k} (< {:.2} %)",
                    100.0 * growth,
                    100.0 * g,
                    100.0 * s.min_growth
                ),
                None => format!(
                    "ellipse radius grew {:.2} % in iteration {k} (< {:.2} %)",
                    100.0 * growth,
                    100.0 * s.min_growth
                ),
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
    })
}
