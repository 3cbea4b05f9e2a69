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
//! of the state therefore yields the same program up to rounding.
//!
//! This module never returns a level that has not passed validation.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::poly::{Monomial, Poly};
use crate::sos::{
    CertificateRecord, LinExpr, PolyExpr, Program, SolveInfo, SolveOutcome, SolverSettings,
    SolverStatus,
};

use super::RoaError;

/// Options of the level computation. Defaults are documented on each field.
#[derive(Debug, Clone)]
pub struct LevelOptions {
    /// ε ≥ 0 in V̇ ≤ −εV (default 0: the largest level on which V̇ < 0).
    pub decay_rate: f64,
    /// Degree of the free multiplier λ (default: deg V̇, as Drake does). Lowered by one if
    /// deg λ + deg V̇ would be odd.
    pub lambda_degree: Option<u32>,
    /// Extra powers of w'w on the barrier conditions (default 0: the least that makes
    /// degrees match).
    pub barrier_extra_degree: u32,
    /// Relative back-offs δ tried for the certificate, in order
    /// (default 1e-4, 1e-3, 1e-2, 5e-2).
    pub backoffs: Vec<f64>,
    /// Upper bound on the Gram margin t of the back-off programs (default 1, the programs
    /// being normalised).
    pub margin_cap: f64,
    /// Fixed Gram margin t₀ of the first, single-solve attempt (default 1e-6 in the
    /// normalised program, where coefficients are O(1) and residuals about 1e-13; 0 skips
    /// the attempt).
    pub gram_margin: f64,
    /// Largest Gram basis a condition may need (default 120: a 120×120 block
    /// already takes clarabel about a minute; the Van der Pol program needs 14).
    pub max_gram_size: usize,
    /// Largest number of bisection probes when the optimisation is inconclusive (default 30).
    pub bisection_probes: u32,
    /// Relative width at which the bisection stops (default 1e-4).
    pub bisection_tolerance: f64,
    /// Relative tolerance for f(x0) = 0, V(x0) = 0 and ∇V(x0) = 0 (default 1e-9, relative
    /// to the size of the coefficients involved).
    pub equilibrium_tolerance: f64,
    /// Solver settings of the fixed-margin attempt (default: [`SolverSettings`] defaults
    /// with iterative refinement off — about 30% faster; its residuals, ~1e-11, are far
    /// below the margin, and validation decides anyway). The fallback programs use the same
    /// settings with iterative refinement on.
    pub settings: SolverSettings,
}

impl Default for LevelOptions {
    fn default() -> Self {
        LevelOptions {
            decay_rate: 0.0,
            lambda_degree: None,
            barrier_extra_degree: 0,
            backoffs: vec![1e-4, 1e-3, 1e-2, 5e-2],
            margin_cap: 1.0,
            gram_margin: 1e-6,
            max_gram_size: 120,
            bisection_probes: 30,
            bisection_tolerance: 1e-4,
            equilibrium_tolerance: 1e-9,
            settings: SolverSettings {
                iterative_refinement: false,
                ..SolverSettings::default()
            },
        }
    }
}

/// One certification attempt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelAttempt {
    /// Relative back-off δ (0 for the fixed-margin optimisation).
    pub backoff: f64,
    /// Level tried (V units).
    pub rho: f64,
    /// Solver status.
    pub status: SolverStatus,
    /// Whether validation passed.
    pub valid: bool,
}

/// Which program produced the certificate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LevelMethod {
    /// The level optimisation with every Gram matrix ⪰ t₀·I (one solve).
    FixedMargin,
    /// A back-off (1 − δ)ρ* of the plain optimum, with a maximised Gram margin.
    BackOff,
    /// Bisection over fixed levels (when the optimisation was inconclusive).
    Bisection,
}

/// A validated level.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LevelCertificate {
    /// Certified level: {x : V(x) ≤ rho} is in the region of attraction (and inside every
    /// barrier). For a quadratic V this set is an ellipsoid; for a general V the claim is for
    /// the connected component of it that contains x0, when that component is bounded.
    pub rho: f64,
    /// The optimiser's level (not certified): of the fixed-margin program when that one
    /// validated (then equal to `rho`), of the plain program otherwise.
    pub rho_optimum: f64,
    /// Back-off δ of the certificate (0: the fixed-margin optimum itself).
    pub backoff: f64,
    /// Fixed Gram margin of the certifying program (0 when it maximised its margin).
    pub gram_margin: f64,
    /// Which program certified the level.
    pub method: LevelMethod,
    /// Whether ρ reached the cap of the program (the true level may be larger).
    pub capped: bool,
    /// D of x = x0 + D w (diagonal).
    pub scaling: Vec<f64>,
    /// ρ̂, the level scale the programs were normalised by.
    pub level_scale: f64,
    /// Solver report of the optimisation.
    pub optimum_info: SolveInfo,
    /// Solver report of the certification program.
    pub certificate_info: SolveInfo,
    /// Validation record of the certification program.
    pub certificate: CertificateRecord,
    /// Every certification attempt.
    pub attempts: Vec<LevelAttempt>,
    /// Wall time of everything (scaling, both programs, validation), seconds.
    pub solve_time_s: f64,
}

/// How the level computation ended.
#[derive(Debug, Clone)]
pub enum LevelOutcome {
    /// A validated level.
    Certified(Box<LevelCertificate>),
    /// No level could be certified (the reason, the optimiser's status, the attempts).
    NotCertified {
        /// Why.
        reason: String,
        /// Status of the optimisation program.
        optimum_status: SolverStatus,
        /// Certification attempts made.
        attempts: Vec<LevelAttempt>,
    },
}

/// The fixed-V level problem: dynamics ẋ = f(x), equilibrium x0, candidate V and barriers
/// (B_i ≥ 0 safe), all in the original coordinates.
#[derive(Debug, Clone)]
pub struct LevelProblem {
    /// f, one polynomial per state.
    pub dynamics: Vec<Poly>,
    /// x0.
    pub equilibrium: Vec<f64>,
    /// V, with V(x0) = 0 and a positive definite Hessian there.
    pub v: Poly,
    /// B_i; the certified set stays where every B_i > 0.
    pub barriers: Vec<Poly>,
}

/// Everything in the normalised coordinates w.
struct Normalised {
    n: usize,
    v: Poly,
    vdot: Poly,
    barriers: Vec<Poly>,
    scaling: Vec<f64>,
    level_scale: f64,
    capped_scale: bool,
}

/// Coefficient magnitude used by the relative tolerances.
fn coeff_scale(p: &Poly, x: &[f64]) -> f64 {
    p.terms()
        .map(|(m, c)| (c * m.eval(x)).abs())
        .sum::<f64>()
        .max(p.max_abs_coeff())
}

/// Removes the terms of degree < `below` (after they were checked to be negligible).
fn drop_low_degree(p: &Poly, below: u32) -> Poly {
    Poly::from_terms(
        p.nvars(),
        p.terms()
            .filter(|(m, _)| m.degree() >= below)
            .map(|(m, c)| (*m, c)),
    )
    .with_nvars(p.nvars())
}

fn hessian_at_zero(p: &Poly, n: usize) -> DMatrix<f64> {
    let zero = vec![0.0; n];
    DMatrix::from_fn(n, n, |i, j| p.derivative(i).derivative(j).eval(&zero))
}

/// Checks the problem and moves it to normalised coordinates.
fn normalise(problem: &LevelProblem, opts: &LevelOptions) -> Result<Normalised, RoaError> {
    let n = problem.equilibrium.len();
    if n == 0 || n > crate::poly::MAX_VARS {
        return Err(RoaError::BadSystem(format!(
            "need 1 to {} states, got {n}",
            crate::poly::MAX_VARS
        )));
    }
    if problem.dynamics.len() != n {
        return Err(RoaError::BadSystem(format!(
            "{} dynamics components for {n} states",
            problem.dynamics.len()
        )));
    }
    if problem.equilibrium.iter().any(|v| !v.is_finite()) {
        return Err(RoaError::BadSystem(
            "the equilibrium has a non-finite entry".into(),
        ));
    }
    let polys = problem
        .dynamics
        .iter()
        .chain(std::iter::once(&problem.v))
        .chain(problem.barriers.iter());
    for p in polys {
        if p.nvars() > n {
            return Err(RoaError::BadSystem(
                "a polynomial uses more variables than there are states".into(),
            ));
        }
        if p.terms().any(|(_, c)| !c.is_finite()) {
            return Err(RoaError::BadSystem(
                "a polynomial has a non-finite coefficient".into(),
            ));
        }
    }
    if !(opts.decay_rate.is_finite() && opts.decay_rate >= 0.0) {
        return Err(RoaError::BadSystem(format!(
            "decay rate must be ≥ 0, got {}",
            opts.decay_rate
        )));
    }
    let x0 = &problem.equilibrium;
    let tol = opts.equilibrium_tolerance;
    for (i, fi) in problem.dynamics.iter().enumerate() {
        let r = fi.eval(x0);
        if r.abs() > tol * coeff_scale(fi, x0).max(1.0) {
            return Err(RoaError::NotAnEquilibrium(format!(
                "component {} of the dynamics is {r:.6e} at the equilibrium, not 0",
                i + 1
            )));
        }
    }
    // V's quadratic part at x0.
    let shift = DMatrix::<f64>::identity(n, n);
    let x0v = DVector::from_column_slice(x0);
    let v_shift = problem
        .v
        .affine_substitute(&shift, &x0v)
        .ok_or_else(|| RoaError::BadSystem("V could not be shifted to the equilibrium".into()))?;
    let vscale = coeff_scale(&v_shift, &vec![1.0; n]);
    let low = v_shift
        .terms()
        .filter(|(m, _)| m.degree() < 2)
        .map(|(_, c)| c.abs())
        .fold(0.0, f64::max);
    if low > tol * vscale.max(1.0) {
        return Err(RoaError::BadSystem(
            "V must vanish with zero gradient at the equilibrium (it has constant or linear terms there)".into(),
        ));
    }
    let p_mat = hessian_at_zero(&v_shift, n) * 0.5;
    if p_mat.clone().cholesky().is_none() {
        return Err(RoaError::BadSystem(
            "V is not positive definite at the equilibrium".into(),
        ));
    }
    let d0: Vec<f64> = (0..n).map(|i| 1.0 / p_mat[(i, i)].sqrt()).collect();
    // z coordinates: x = x0 + D0 z.
    let to_z = |p: &Poly| -> Result<Poly, RoaError> {
        p.affine_substitute(
            &DMatrix::from_diagonal(&DVector::from_column_slice(&d0)),
            &x0v,
        )
        .map(|q| q.with_nvars(n))
        .ok_or_else(|| RoaError::BadSystem("change of variables failed".into()))
    };
    let v_z = drop_low_degree(&to_z(&problem.v)?, 2);
    let f_z: Vec<Poly> = problem
        .dynamics
        .iter()
        .enumerate()
        .map(|(i, fi)| to_z(fi).map(|q| drop_low_degree(&q, 1).scale(1.0 / d0[i])))
        .collect::<Result<_, _>>()?;
    let vdot_z = &v_z.lie_derivative(&f_z) + &v_z.scale(opts.decay_rate);
    let h = hessian_at_zero(&vdot_z, n) * -1.0;
    if h.clone().cholesky().is_none() {
        return Err(RoaError::NotStable(
            "V̇ is not negative definite at the equilibrium: the equilibrium is not exponentially \
             stable for this V (or the decay rate is too large)"
                .into(),
        ));
    }
    let barriers_z: Vec<Poly> = problem
        .barriers
        .iter()
        .map(&to_z)
        .collect::<Result<_, _>>()?;
    for (i, b) in barriers_z.iter().enumerate() {
        if b.coeff(&Monomial::ONE) <= 0.0 {
            return Err(RoaError::BadSystem(format!(
                "barrier {} is not positive at the equilibrium (B(x0) = {:.6e}): the equilibrium itself is unsafe",
                i + 1,
                b.coeff(&Monomial::ONE)
            )));
        }
    }
    // Level scale from rays.
    let mut level = f64::INFINITY;
    for u in ray_directions(n) {
        if let Some(r) = first_crossing(&vdot_z, &u, true) {
            level = level.min(v_z.eval(&scaled(&u, r)));
        }
        for b in &barriers_z {
            if let Some(r) = first_crossing(b, &u, false) {
                level = level.min(v_z.eval(&scaled(&u, r)));
            }
        }
    }
    let capped_scale = !(level.is_finite() && level > 0.0);
    if capped_scale {
        level = 1.0;
    }
    let s = level.sqrt();
    // w coordinates: z = s w.
    let sw = DMatrix::from_diagonal_element(n, n, s);
    let zero = DVector::zeros(n);
    let to_w = |p: &Poly| -> Result<Poly, RoaError> {
        p.affine_substitute(&sw, &zero)
            .map(|q| q.with_nvars(n))
            .ok_or_else(|| RoaError::BadSystem("change of variables failed".into()))
    };
    let v_w = to_w(&v_z)?.scale(1.0 / level);
    let vdot_w = to_w(&vdot_z)?;
    let vdot_w = vdot_w.scale(1.0 / vdot_w.max_abs_coeff());
    let barriers: Vec<Poly> = barriers_z
        .iter()
        .map(|b| to_w(b).map(|q| q.scale(1.0 / q.max_abs_coeff())))
        .collect::<Result<_, _>>()?;
    Ok(Normalised {
        n,
        v: v_w,
        vdot: vdot_w,
        barriers,
        scaling: d0.iter().map(|d| d * s).collect(),
        level_scale: level,
        capped_scale,
    })
}

fn scaled(u: &[f64], r: f64) -> Vec<f64> {
    u.iter().map(|c| c * r).collect()
}

/// A fixed, deterministic set of unit directions in R^n.
fn ray_directions(n: usize) -> Vec<Vec<f64>> {
    let mut out = Vec::new();
    if n == 1 {
        return vec![vec![1.0], vec![-1.0]];
    }
    if n == 2 {
        for k in 0..96 {
            let a = std::f64::consts::TAU * f64::from(k) / 96.0;
            out.push(vec![a.cos(), a.sin()]);
        }
        return out;
    }
    for i in 0..n {
        for sign in [1.0, -1.0] {
            let mut u = vec![0.0; n];
            u[i] = sign;
            out.push(u);
        }
    }
    // splitmix64 points in the cube, normalised
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..(64 * n) {
        let u: Vec<f64> = (0..n).map(|_| next()).collect();
        let norm = u.iter().map(|c| c * c).sum::<f64>().sqrt();
        if norm > 1e-3 {
            out.push(u.iter().map(|c| c / norm).collect());
        }
    }
    out
}

/// Smallest r > 0 (scanned geometrically over r ∈ [1e-8, 1e8], then bisected) where
/// p(r u) ≥ 0 (`to_nonnegative`) or p(r u) ≤ 0 (otherwise). Used only for scaling: a missed
/// crossing makes the programs less well scaled, never a certificate wrong.
fn first_crossing(p: &Poly, u: &[f64], to_nonnegative: bool) -> Option<f64> {
    let deg = p.degree() as usize;
    let mut a = vec![0.0; deg + 1];
    for (m, c) in p.terms() {
        a[m.degree() as usize] += c * m.eval(u);
    }
    let g = |r: f64| {
        let v = a.iter().rev().fold(0.0, |acc, c| acc * r + c);
        if to_nonnegative { v >= 0.0 } else { v <= 0.0 }
    };
    let mut r_prev = 1e-8;
    if g(r_prev) {
        return None;
    }
    let mut r = r_prev;
    while r < 1e8 {
        r *= 1.05;
        if g(r) {
            let (mut lo, mut hi) = (r_prev, r);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if g(mid) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return Some(hi);
        }
        r_prev = r;
    }
    None
}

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
    let mut lambda_deg = opts.lambda_degree.unwrap_or(deg_vdot);
    if (lambda_deg + deg_vdot) % 2 == 1 {
        lambda_deg = lambda_deg.saturating_sub(1);
    }
    let d = (lambda_deg + deg_vdot).saturating_sub(deg_v) / 2;
    // refuse programs this engine cannot solve in reasonable time or memory, before building
    let check_size = |what: &str, degree: u32| -> Result<(), RoaError> {
        let half = degree / 2;
        let bound = (0..=half)
            .map(|k| Monomial::count_of_degree(n, k))
            .sum::<usize>();
        if bound > opts.max_gram_size {
            return Err(RoaError::TooLarge(format!(
                "the {what} needs a Gram basis of up to {bound} monomials (degree {half} in \
                 {n} variables), above the limit of {}",
                opts.max_gram_size
            )));
        }
        Ok(())
    };
    check_size(
        "decrease condition",
        (2 * d + deg_v).max(lambda_deg + deg_vdot),
    )?;
    for b in &norm.barriers {
        let e = b.degree().saturating_sub(deg_v).div_ceil(2) + opts.barrier_extra_degree;
        check_size("barrier condition", (deg_v + 2 * e).max(b.degree()))?;
    }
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

/// Computes the largest validated level of `problem.v` (see the module documentation).
pub fn maximize_level(
    problem: &LevelProblem,
    opts: &LevelOptions,
) -> Result<LevelOutcome, RoaError> {
    let start = std::time::Instant::now();
    let norm = normalise(problem, opts)?;
    // ρ in normalised units is ≤ 1 when the ray scan found a crossing (ρ̂ is then an upper
    // bound on the level); the cap only bounds the program.
    let rho_cap = if norm.capped_scale { 1e6 } else { 2.0 };
    let mut attempts = Vec::new();
    if opts.gram_margin > 0.0 {
        let (prog, rho_var) = build_program(&norm, opts, None, rho_cap, Some(opts.gram_margin))?;
        let outcome = prog.solve(&opts.settings)?;
        let rho_t0 = match (&outcome, rho_var) {
            (SolveOutcome::Certified(s) | SolveOutcome::Rejected(s), Some(v)) => s.value(v),
            _ => f64::NAN,
        };
        attempts.push(LevelAttempt {
            backoff: 0.0,
            rho: rho_t0 * norm.level_scale,
            status: outcome.status(),
            valid: matches!(outcome, SolveOutcome::Certified(_)) && rho_t0 > 0.0,
        });
        if let (SolveOutcome::Certified(sol), true) = (outcome, rho_t0 > 0.0) {
            return Ok(LevelOutcome::Certified(Box::new(LevelCertificate {
                rho: rho_t0 * norm.level_scale,
                rho_optimum: rho_t0 * norm.level_scale,
                backoff: 0.0,
                gram_margin: opts.gram_margin,
                method: LevelMethod::FixedMargin,
                capped: rho_t0 >= rho_cap * (1.0 - 1e-6),
                scaling: norm.scaling.clone(),
                level_scale: norm.level_scale,
                optimum_info: sol.info.clone(),
                certificate_info: sol.info.clone(),
                certificate: sol.record,
                attempts,
                solve_time_s: start.elapsed().as_secs_f64(),
            })));
        }
    }
    let robust = SolverSettings {
        iterative_refinement: true,
        ..opts.settings.clone()
    };
    let (prog, rho_var) = build_program(&norm, opts, None, rho_cap, None)?;
    let outcome = prog.solve(&robust)?;
    let optimum_status = outcome.status();
    let plain = match (&outcome, rho_var) {
        (SolveOutcome::Certified(s) | SolveOutcome::Rejected(s), Some(v)) => {
            Some((s.value(v), s.info.clone()))
        }
        _ => None,
    };
    if let SolveOutcome::Infeasible(_) | SolveOutcome::Unbounded(_) = outcome {
        return Ok(LevelOutcome::NotCertified {
            reason: format!("the level optimisation ended {optimum_status:?}"),
            optimum_status,
            attempts,
        });
    }
    let mut upper = rho_cap;
    let certificate = |rho_c: f64,
                       rho_opt: f64,
                       backoff: f64,
                       method: LevelMethod,
                       optimum_info: SolveInfo,
                       sol: crate::sos::Solution,
                       attempts: Vec<LevelAttempt>| {
        LevelOutcome::Certified(Box::new(LevelCertificate {
            rho: rho_c * norm.level_scale,
            rho_optimum: rho_opt * norm.level_scale,
            backoff,
            gram_margin: 0.0,
            method,
            capped: rho_opt >= rho_cap * (1.0 - 1e-6),
            scaling: norm.scaling.clone(),
            level_scale: norm.level_scale,
            optimum_info,
            certificate_info: sol.info.clone(),
            certificate: sol.record,
            attempts,
            solve_time_s: start.elapsed().as_secs_f64(),
        }))
    };
    if let Some((rho_opt, optimum_info)) = plain.clone() {
        if !(rho_opt.is_finite() && rho_opt > 0.0) {
            return Ok(LevelOutcome::NotCertified {
                reason: format!("the optimal level is not positive ({rho_opt:.3e})"),
                optimum_status,
                attempts,
            });
        }
        upper = rho_opt.min(rho_cap);
        for &delta in &opts.backoffs {
            if !(delta > 0.0 && delta < 1.0) {
                return Err(RoaError::BadSystem(format!(
                    "back-off must be in (0, 1), got {delta}"
                )));
            }
            let rho_c = rho_opt * (1.0 - delta);
            let (prog, _) = build_program(&norm, opts, Some(rho_c), rho_cap, None)?;
            let out = prog.solve(&robust)?;
            attempts.push(LevelAttempt {
                backoff: delta,
                rho: rho_c * norm.level_scale,
                status: out.status(),
                valid: matches!(out, SolveOutcome::Certified(_)),
            });
            if let SolveOutcome::Certified(sol) = out {
                return Ok(certificate(
                    rho_c,
                    rho_opt,
                    delta,
                    LevelMethod::BackOff,
                    optimum_info,
                    sol,
                    attempts,
                ));
            }
        }
    }
    // Bisection over fixed levels: a probe that does not certify counts as infeasible, which
    // can only lower the level (clarabel often stalls near the feasibility edge).
    let (mut lo, mut hi) = (0.0f64, upper);
    let mut best: Option<(f64, crate::sos::Solution)> = None;
    for _ in 0..opts.bisection_probes {
        if best.is_some() && hi - lo <= opts.bisection_tolerance * hi {
            break;
        }
        let mid = 0.5 * (lo + hi);
        let (prog, _) = build_program(&norm, opts, Some(mid), rho_cap, None)?;
        let out = prog.solve(&robust)?;
        attempts.push(LevelAttempt {
            backoff: 1.0 - mid / upper,
            rho: mid * norm.level_scale,
            status: out.status(),
            valid: matches!(out, SolveOutcome::Certified(_)),
        });
        if let SolveOutcome::Certified(sol) = out {
            lo = mid;
            best = Some((mid, sol));
        } else {
            hi = mid;
        }
    }
    match best {
        Some((rho_c, sol)) => {
            let optimum_info = plain.map_or_else(|| sol.info.clone(), |(_, info)| info);
            Ok(certificate(
                rho_c,
                upper,
                1.0 - rho_c / upper,
                LevelMethod::Bisection,
                optimum_info,
                sol,
                attempts,
            ))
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
