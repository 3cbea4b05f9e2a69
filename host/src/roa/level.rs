//! The largest certified level ρ of a fixed Lyapunov candidate V (the paper's program (13),
//! Drake's `RegionOfAttraction`), optionally inside barriers.
//!
//! With V̇ = ∇V · f (+ εV for a decay rate ε), the level is certified by
//!
//! ```text
//!   maximise ρ  s.t.  (w'w)^d (V − ρ) − λ(w) V̇(w)                 is SOS   (λ free)
//!                     (w'w)^e_i (V − ρ) − μ_i(w) B_i(w)           is SOS   (μ_i free)
//! ```
//!
//! The first says V̇ = 0, w ≠ 0 ⇒ V ≥ ρ, so V̇ < 0 on {0 < V < ρ} (V̇ is negative definite at
//! the equilibrium, which is checked); the second says B_i = 0, w ≠ 0 ⇒ V ≥ ρ, so the
//! connected sublevel set {V < ρ} around x0 (where B_i > 0, checked) never meets a barrier
//! (for a quadratic V the sublevel sets are ellipsoids, hence connected). Both are linear
//! in (ρ, λ, μ): one convex program, no bisection.
//!
//! The plain optimum lies on the boundary of the PSD cone, where validation cannot prove
//! anything. So the program is first solved with every Gram matrix ⪰ t₀·I for a small fixed
//! t₀ (`gram_margin`): its optimum keeps that distance from the boundary and usually
//! validates at once (one solve). If it does not, the plain optimum ρ* is computed and the
//! certificate comes from programs at ρ_c = (1 − δ)ρ* that maximise a margin t with every
//! Gram matrix ⪰ t·I; back-offs δ are tried in order until one validates (see
//! [`crate::sos::validate`]). If the optimisation itself is inconclusive (clarabel stalls
//! near the feasibility edge) or no back-off validates, the level is bisected over fixed-ρ
//! programs, a probe that does not certify counting as infeasible. Only a validated level is
//! ever returned.
//!
//! The paper writes (13) as ‖x − x0‖²(V0 − ρ) = 0 ⇒ V̇0 ≤ −εV0 and explains it as "except at
//! x0, V0 ≤ ρ ⇒ V̇0 + εV0 ≠ 0"; the program above is that explanation (Drake's form):
//! V̇ + εV = 0 ⇒ ‖w‖^{2d}(V − ρ) ≥ 0.
//!
//! Scaling: the programs are solved in w with x = x0 + D w, D = diag(√(ρ̂ / P_ii)) where P is
//! V's Hessian/2 at x0 and ρ̂ an upper bound on the level found by scanning rays for V̇ = 0
//! and B_i = 0; V is divided by ρ̂ and V̇, B_i by their largest coefficient. A uniform scaling
//! of the state therefore yields the same program up to rounding (see the `normalise` module).
//!
//! This module never returns a level that has not passed validation.

use super::error::RoaError;
use super::level_problem::{
    LevelAttempt, LevelCertificate, LevelMethod, LevelOptions, LevelOutcome, LevelProblem,
};
use super::normalise::{Normalised, normalise};
use super::size::{check_level_program, multiplier_degree};
use crate::poly::{Monomial, Poly};
use crate::sos::{LinExpr, PolyExpr, Program, SolveInfo, SolveOutcome, SolverSettings};

/// Builds the level program in w; `rho` fixed (certification) or free (optimisation).
/// `fixed_margin`: with a free ρ, require every Gram matrix ⪰ t₀·I.
fn build_program(
    norm: &Normalised,
    opts: &LevelOptions,
    rho: Option<f64>,
    rho_cap: f64,
    fixed_margin: Option<f64>,
) -> Result<(Program, Option<crate::sos::DecisionVar>), RoaError> {
    let n = norm.n;
    let mut prog = Program::new(n);
    let (rho_expr, rho_var) = match rho {
        Some(r) => (LinExpr::constant(r), None),
        None => {
            let v = prog.new_var();
            (LinExpr::var(v), Some(v))
        }
    };
    let deg_v = norm.v.degree();
    let deg_vdot = norm.vdot.degree();
    // λV̇ must have even top degree, or its top coefficients could only be matched by
    // forcing them to zero (rows no Gram entry reaches, which validation cannot accept)
    let lambda_deg = multiplier_degree(opts, deg_vdot);
    let d = (lambda_deg + deg_vdot).saturating_sub(deg_v) / 2;
    // refuse programs this engine cannot solve in reasonable time or memory, before building
    let barrier_degrees: Vec<u32> = norm.barriers.iter().map(Poly::degree).collect();
    check_level_program(n, deg_v, deg_vdot, &barrier_degrees, opts).map_err(RoaError::TooLarge)?;
    let ww: Poly = (0..n)
        .map(|i| Poly::var(n, i).pow(2))
        .fold(Poly::zero(n), |a, b| a + b);
    let v_minus_rho = &PolyExpr::from_poly(&norm.v) - &PolyExpr::from_lin(n, &rho_expr);
    let lambda = prog.new_free_poly(&Monomial::all(n, 0, lambda_deg));
    let decrease = &v_minus_rho.mul_poly(&ww.pow(d)) - &lambda.mul_poly(&norm.vdot);
    prog.add_sos("decrease: (w'w)^d (V - rho) - lambda Vdot", decrease)?;
    for (i, b) in norm.barriers.iter().enumerate() {
        let deg_b = b.degree();
        let e = deg_b.saturating_sub(deg_v).div_ceil(2) + opts.barrier_extra_degree;
        let mu_deg = (deg_v + 2 * e).saturating_sub(deg_b);
        let mu = prog.new_free_poly(&Monomial::all(n, 0, mu_deg));
        let cond = &v_minus_rho.mul_poly(&ww.pow(e)) - &mu.mul_poly(b);
        prog.add_sos(
            &format!("barrier {}: (w'w)^e (V - rho) - mu B", i + 1),
            cond,
        )?;
    }
    if let Some(v) = rho_var {
        prog.add_lin_ge("rho <= cap", &LinExpr::constant(rho_cap) - &LinExpr::var(v))?;
        prog.maximize(LinExpr::var(v));
        if let Some(t) = fixed_margin {
            prog.require_gram_margin(t)?;
        }
    } else {
        prog.maximize_gram_margin(opts.margin_cap)?;
    }
    Ok((prog, rho_var))
}

/// Refuses, from the degrees alone, a level program this engine cannot solve in reasonable
/// time or memory (normalising only drops terms, so the sizes are known before it).
fn check_sizes(problem: &LevelProblem, opts: &LevelOptions) -> Result<(), RoaError> {
    let n = problem.equilibrium.len();
    let deg_v = problem.v.degree();
    let mut deg_vdot = problem.v.lie_derivative(&problem.dynamics).degree();
    if opts.decay_rate > 0.0 {
        deg_vdot = deg_vdot.max(deg_v);
    }
    let barrier_degrees: Vec<u32> = problem.barriers.iter().map(Poly::degree).collect();
    check_level_program(n, deg_v, deg_vdot, &barrier_degrees, opts).map_err(RoaError::TooLarge)
}

/// Where a certificate was found, in normalised units: its level, the optimum it was taken
/// from, the back-off between them and the method.
struct Found {
    rho: f64,
    rho_optimum: f64,
    backoff: f64,
    method: LevelMethod,
}

/// One level search over a normalised problem: the steps of [`maximize_level`] share its
/// program, the cap on ρ, the robust solver settings and the clock.
struct Search<'a> {
    norm: &'a Normalised,
    opts: &'a LevelOptions,
    /// ρ's cap in normalised units.
    rho_cap: f64,
    /// The settings of every solve after the fixed-margin one (iterative refinement on).
    robust: SolverSettings,
    start: std::time::Instant,
}

impl Search<'_> {
    /// The certified outcome of `sol`, in the original units.
    fn certified(
        &self,
        found: Found,
        gram_margin: f64,
        optimum_info: SolveInfo,
        sol: crate::sos::Solution,
        attempts: Vec<LevelAttempt>,
    ) -> LevelOutcome {
        let norm = self.norm;
        LevelOutcome::Certified(Box::new(LevelCertificate {
            rho: found.rho * norm.level_scale,
            rho_optimum: found.rho_optimum * norm.level_scale,
            backoff: found.backoff,
            gram_margin,
            method: found.method,
            capped: found.rho_optimum >= self.rho_cap * (1.0 - 1e-6),
            scaling: norm.scaling.clone(),
            level_scale: norm.level_scale,
            optimum_info,
            certificate_info: sol.info.clone(),
            certificate: sol.record,
            attempts,
            solve_time_s: self.start.elapsed().as_secs_f64(),
        }))
    }

    /// The first try: the optimum with every Gram matrix ⪰ t₀·I (`gram_margin`), a
    /// certificate when it validates at a positive level (`None` otherwise).
    fn fixed_margin(
        &self,
        attempts: &mut Vec<LevelAttempt>,
    ) -> Result<Option<LevelOutcome>, RoaError> {
        let opts = self.opts;
        let (prog, rho_var) =
            build_program(self.norm, opts, None, self.rho_cap, Some(opts.gram_margin))?;
        let outcome = prog.solve(&opts.settings)?;
        let rho_t0 = match (&outcome, rho_var) {
            (SolveOutcome::Certified(s) | SolveOutcome::Rejected(s), Some(v)) => s.value(v),
            _ => f64::NAN,
        };
        attempts.push(LevelAttempt {
            backoff: 0.0,
            rho: rho_t0 * self.norm.level_scale,
            status: outcome.status(),
            valid: matches!(outcome, SolveOutcome::Certified(_)) && rho_t0 > 0.0,
        });
        let (SolveOutcome::Certified(sol), true) = (outcome, rho_t0 > 0.0) else {
            return Ok(None);
        };
        let found = Found {
            rho: rho_t0,
            rho_optimum: rho_t0,
            backoff: 0.0,
            method: LevelMethod::FixedMargin,
        };
        let info = sol.info.clone();
        Ok(Some(self.certified(
            found,
            opts.gram_margin,
            info,
            sol,
            std::mem::take(attempts),
        )))
    }

    /// The plain optimum ρ* (no Gram margin): the solve's outcome and, when it solved, ρ*
    /// with the solve's account.
    fn plain_optimum(&self) -> Result<(SolveOutcome, Option<(f64, SolveInfo)>), RoaError> {
        let (prog, rho_var) = build_program(self.norm, self.opts, None, self.rho_cap, None)?;
        let outcome = prog.solve(&self.robust)?;
        let plain = match (&outcome, rho_var) {
            (SolveOutcome::Certified(s) | SolveOutcome::Rejected(s), Some(v)) => {
                Some((s.value(v), s.info.clone()))
            }
            _ => None,
        };
        Ok((outcome, plain))
    }

    /// The fixed-ρ certification program at `rho`, solved and recorded as an attempt with
    /// the given back-off; the solution when it certifies.
    fn probe(
        &self,
        rho: f64,
        backoff: f64,
        attempts: &mut Vec<LevelAttempt>,
    ) -> Result<Option<crate::sos::Solution>, RoaError> {
        let (prog, _) = build_program(self.norm, self.opts, Some(rho), self.rho_cap, None)?;
        let out = prog.solve(&self.robust)?;
        attempts.push(LevelAttempt {
            backoff,
            rho: rho * self.norm.level_scale,
            status: out.status(),
            valid: matches!(out, SolveOutcome::Certified(_)),
        });
        Ok(match out {
            SolveOutcome::Certified(sol) => Some(sol),
            _ => None,
        })
    }

    /// The back-offs in order: ρ_c = (1 − δ)ρ* certified by a maximal-margin program; the
    /// first that validates (`None` when none does).
    fn back_off(
        &self,
        rho_opt: f64,
        optimum_info: &SolveInfo,
        attempts: &mut Vec<LevelAttempt>,
    ) -> Result<Option<LevelOutcome>, RoaError> {
        for &delta in &self.opts.backoffs {
            if !(delta > 0.0 && delta < 1.0) {
                return Err(RoaError::BadSystem(format!(
                    "back-off must be in (0, 1), got {delta}"
                )));
            }
            let rho_c = rho_opt * (1.0 - delta);
            if let Some(sol) = self.probe(rho_c, delta, attempts)? {
                let found = Found {
                    rho: rho_c,
                    rho_optimum: rho_opt,
                    backoff: delta,
                    method: LevelMethod::BackOff,
                };
                let attempts = std::mem::take(attempts);
                return Ok(Some(self.certified(
                    found,
                    0.0,
                    optimum_info.clone(),
                    sol,
                    attempts,
                )));
            }
        }
        Ok(None)
    }

    /// Bisection of [0, `upper`] over fixed levels: a probe that does not certify counts as
    /// infeasible, which can only lower the level (clarabel often stalls near the
    /// feasibility edge: `docs/sos-notes.md`). The highest certified level and its solution.
    fn bisect(
        &self,
        upper: f64,
        attempts: &mut Vec<LevelAttempt>,
    ) -> Result<Option<(f64, crate::sos::Solution)>, RoaError> {
        let opts = self.opts;
        let (mut lo, mut hi) = (0.0f64, upper);
        let mut best: Option<(f64, crate::sos::Solution)> = None;
        for _ in 0..opts.bisection_probes {
            if best.is_some() && hi - lo <= opts.bisection_tolerance * hi {
                break;
            }
            let mid = 0.5 * (lo + hi);
            if let Some(sol) = self.probe(mid, 1.0 - mid / upper, attempts)? {
                lo = mid;
                best = Some((mid, sol));
            } else {
                hi = mid;
            }
        }
        Ok(best)
    }
}

/// Computes the largest validated level of `problem.v` (see the module documentation): the
/// fixed-margin optimum, else the plain optimum's back-offs, else a bisection.
pub fn maximize_level(
    problem: &LevelProblem,
    opts: &LevelOptions,
) -> Result<LevelOutcome, RoaError> {
    let start = std::time::Instant::now();
    check_sizes(problem, opts)?;
    let norm = normalise(problem, opts)?;
    // ρ in normalised units is ≤ 1 when the ray scan found a crossing (ρ̂ is then an upper
    // bound on the level); the cap only bounds the program.
    let rho_cap = if norm.capped_scale { 1e6 } else { 2.0 };
    let search = Search {
        norm: &norm,
        opts,
        rho_cap,
        robust: SolverSettings {
            iterative_refinement: true,
            ..opts.settings.clone()
        },
        start,
    };
    let mut attempts = Vec::new();
    if opts.gram_margin > 0.0
        && let Some(certified) = search.fixed_margin(&mut attempts)?
    {
        return Ok(certified);
    }
    let (outcome, plain) = search.plain_optimum()?;
    let optimum_status = outcome.status();
    if let SolveOutcome::Infeasible(_) | SolveOutcome::Unbounded(_) = outcome {
        return Ok(LevelOutcome::NotCertified {
            reason: format!("the level optimisation ended {optimum_status:?}"),
            optimum_status,
            attempts,
        });
    }
    let mut upper = rho_cap;
    if let Some((rho_opt, optimum_info)) = &plain {
        let rho_opt = *rho_opt;
        if !(rho_opt.is_finite() && rho_opt > 0.0) {
            return Ok(LevelOutcome::NotCertified {
                reason: format!("the optimal level is not positive ({rho_opt:.3e})"),
                optimum_status,
                attempts,
            });
        }
        upper = rho_opt.min(rho_cap);
        if let Some(certified) = search.back_off(rho_opt, optimum_info, &mut attempts)? {
            return Ok(certified);
        }
    }
    match search.bisect(upper, &mut attempts)? {
        Some((rho_c, sol)) => {
            let optimum_info = plain.map_or_else(|| sol.info.clone(), |(_, info)| info);
            let found = Found {
                rho: rho_c,
                rho_optimum: upper,
                backoff: 1.0 - rho_c / upper,
                method: LevelMethod::Bisection,
            };
            Ok(search.certified(found, 0.0, optimum_info, sol, attempts))
        }
        None => Ok(LevelOutcome::NotCertified {
            reason: "neither the optimum, its back-offs nor a bisection of the level passed \
                     validation"
                .into(),
            optimum_status,
            attempts,
        }),
    }
}
