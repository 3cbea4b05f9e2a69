//! The SOS conditions of Algorithm 2 in one program: the multiplier degrees, the decrease
//! (8) and barrier (9) conditions for the nominal field and each vertex field, and the
//! ellipse of (12), for either step ([`Mode`]). Shared by the multiplier step and the V-step
//! (`super::steps`); decides nothing itself.

use super::super::algorithm::{AlgorithmError, AlgorithmSettings, PolyProblem};
use crate::poly::{Monomial, Poly};
use crate::sos::{PolyExpr, Program};

pub(super) fn z_norm_sq() -> Poly {
    &Poly::var(2, 0).pow(2) + &Poly::var(2, 1).pow(2)
}

/// ∇V · f for V with decision coefficients.
pub(super) fn lie_expr(v: &PolyExpr, f: &[Poly; 2]) -> PolyExpr {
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

pub(super) fn one() -> Poly {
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
pub(super) struct Degrees {
    pub(super) v: u32,
    pub(super) decrease: u32,
    pub(super) barrier: Vec<u32>,
}

impl Degrees {
    pub(super) fn for_multiplier_step(
        problem: &PolyProblem,
        v: &Poly,
        s: &AlgorithmSettings,
    ) -> Self {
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

    pub(super) fn for_v_step(fixed: &Fixed, dv: u32) -> Self {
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
pub(super) fn sos_basis(deg: u32, constant: bool) -> Vec<Monomial> {
    Monomial::all(2, if constant { 0 } else { 1 }, deg / 2)
}

/// The multipliers the V-step holds fixed.
#[derive(Debug, Clone)]
pub(super) struct Fixed {
    pub(super) lambda: Poly,
    pub(super) lambda_barrier: Vec<Poly>,
    pub(super) tau: Poly,
    /// Per vertex field (`PolyProblem::vertex_dynamics`), in order.
    pub(super) vertex: Vec<VertexGains<Poly>>,
}

/// The multipliers of one vertex field's conditions that multiply V: λ_k of (1 − V) and ρ_k
/// of (V − γ) in (8k), and λ_ik of (1 − V) in (9k) for each barrier i whose Ḃ depends on the
/// field (`None` where Ḃ_i is the nominal's, whose (9) already holds).
#[derive(Debug, Clone)]
pub(super) struct VertexGains<T> {
    pub(super) lambda: T,
    pub(super) core: T,
    pub(super) lambda_barrier: Vec<Option<T>>,
}

/// Which step the invariance conditions are built for.
#[derive(Debug, Clone, Copy)]
pub(super) enum Mode<'a> {
    /// V is this fixed polynomial; the multipliers of (1 − V) are fresh SOS unknowns.
    Multipliers(&'a Poly),
    /// V is a decision; the multipliers of (1 − V) are these fixed polynomials.
    VStep(&'a Fixed),
}

/// Adds the decrease (8) and barrier (9) conditions for V (an expression: constant in the
/// multiplier step, a decision in the V-step). Returns the fresh multipliers of (1 − V).
pub(super) fn add_invariance(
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
pub(super) fn add_vertex_conditions(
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

pub(super) fn ellipse_poly(shape: &[[f64; 2]; 2], c: [f64; 2], b: f64) -> Poly {
    let z1 = Poly::var(2, 0);
    let z2 = Poly::var(2, 1);
    let quad = &(&z1.pow(2).scale(shape[0][0]) + &(&z1 * &z2).scale(2.0 * shape[0][1]))
        + &z2.pow(2).scale(shape[1][1]);
    &(&quad + &(&z1.scale(2.0 * c[0]) + &z2.scale(2.0 * c[1]))) + &Poly::constant(2, b)
}
