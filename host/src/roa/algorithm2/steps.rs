//! The two steps of the alternation: the multiplier step (V fixed) and the V-step (the
//! multipliers of 1 − V fixed), each one SDP, validated before it is returned.

use super::super::algorithm::{
    AlgorithmError, AlgorithmSettings, Iterate, PolyProblem, StepKind, StepRecord, radius_sq,
    record_of, step_error,
};
use super::conditions::{
    Degrees, Fixed, Mode, VertexGains, add_invariance, add_vertex_conditions, ellipse_poly,
    lie_expr, one, sos_basis, z_norm_sq,
};
use crate::poly::{Monomial, Poly};
use crate::sos::{DecisionVar, LinExpr, PolyExpr, Program, SolveOutcome};

/// The multiplier step for a fixed V and ellipse.
pub(super) fn multiplier_step(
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
pub(super) fn v_step(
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

pub(super) type VStepProgram = (SolveOutcome, PolyExpr, DecisionVar, [DecisionVar; 2]);

pub(super) fn v_step_program(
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
