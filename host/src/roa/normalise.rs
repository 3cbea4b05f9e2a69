//! The level problem of [`super::level`] checked and moved into well-scaled coordinates.
//!
//! The premises are checked first: dimensions, finite coefficients, f(x0) = 0, V vanishing
//! with zero gradient and a positive definite Hessian at x0, V̇ negative definite there, every
//! barrier positive at x0. Then x = x0 + D w, D = diag(√(ρ̂ / P_ii)), with P the Hessian/2 of
//! V at x0 and ρ̂ an upper bound on the level found by scanning rays for V̇ = 0 and B_i = 0;
//! V is divided by ρ̂ and V̇, B_i by their largest coefficient.
//!
//! Scaling only: nothing here decides a level, and a missed ray crossing makes the programs
//! less well scaled, never a certificate wrong.

use nalgebra::{DMatrix, DVector};

use super::error::RoaError;
use super::level_problem::{LevelOptions, LevelProblem};
use crate::poly::{Monomial, Poly};

/// Everything in the normalised coordinates w.
pub(super) struct Normalised {
    /// Number of states.
    pub(super) n: usize,
    /// V/ρ̂ in w.
    pub(super) v: Poly,
    /// V̇ + εV in w, divided by its largest coefficient.
    pub(super) vdot: Poly,
    /// The barriers in w, each divided by its largest coefficient.
    pub(super) barriers: Vec<Poly>,
    /// D of x = x0 + D w (diagonal).
    pub(super) scaling: Vec<f64>,
    /// ρ̂.
    pub(super) level_scale: f64,
    /// True when the ray scan found no crossing (ρ̂ = 1 then bounds nothing).
    pub(super) capped_scale: bool,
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

/// The premises that need no change of coordinates: dimensions, finite coefficients, a
/// non-negative decay rate, and f(x0) = 0 to the equilibrium tolerance.
fn check_premises(problem: &LevelProblem, opts: &LevelOptions) -> Result<(), RoaError> {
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
    Ok(())
}

/// D0 = diag(1/√P_ii) with P the Hessian/2 of V at x0, after checking that V vanishes with
/// zero gradient there and that P is positive definite.
fn unit_hessian_scaling(problem: &LevelProblem, tol: f64) -> Result<Vec<f64>, RoaError> {
    let n = problem.equilibrium.len();
    // V's quadratic part at x0.
    let shift = DMatrix::<f64>::identity(n, n);
    let x0v = DVector::from_column_slice(&problem.equilibrium);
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
    Ok((0..n).map(|i| 1.0 / p_mat[(i, i)].sqrt()).collect())
}

/// The problem in z, x = x0 + D0 z.
struct InZ {
    v: Poly,
    /// V̇ + εV.
    vdot: Poly,
    barriers: Vec<Poly>,
}

/// The problem moved to z (x = x0 + D0 z; V without its negligible terms below degree 2, f
/// below degree 1), after checking that V̇ + εV is negative definite at the equilibrium and
/// every barrier positive there.
fn in_z(problem: &LevelProblem, opts: &LevelOptions, d0: &[f64]) -> Result<InZ, RoaError> {
    let n = problem.equilibrium.len();
    let x0v = DVector::from_column_slice(&problem.equilibrium);
    // z coordinates: x = x0 + D0 z.
    let to_z = |p: &Poly| -> Result<Poly, RoaError> {
        p.affine_substitute(
            &DMatrix::from_diagonal(&DVector::from_column_slice(d0)),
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
    Ok(InZ {
        v: v_z,
        vdot: vdot_z,
        barriers: barriers_z,
    })
}

/// ρ̂: the least V on the rays' first crossings of V̇ = 0 and of each B_i = 0 (`None` when no
/// ray crosses at a positive level).
fn level_from_rays(z: &InZ, n: usize) -> Option<f64> {
    let mut level = f64::INFINITY;
    for u in ray_directions(n) {
        if let Some(r) = first_crossing(&z.vdot, &u, true) {
            level = level.min(z.v.eval(&scaled(&u, r)));
        }
        for b in &z.barriers {
            if let Some(r) = first_crossing(b, &u, false) {
                level = level.min(z.v.eval(&scaled(&u, r)));
            }
        }
    }
    (level.is_finite() && level > 0.0).then_some(level)
}

/// Checks the problem and moves it to normalised coordinates.
pub(super) fn normalise(
    problem: &LevelProblem,
    opts: &LevelOptions,
) -> Result<Normalised, RoaError> {
    check_premises(problem, opts)?;
    let n = problem.equilibrium.len();
    let d0 = unit_hessian_scaling(problem, opts.equilibrium_tolerance)?;
    let z = in_z(problem, opts, &d0)?;
    let found = level_from_rays(&z, n);
    let capped_scale = found.is_none();
    let level = found.unwrap_or(1.0);
    let s = level.sqrt();
    // w coordinates: z = s w.
    let sw = DMatrix::from_diagonal_element(n, n, s);
    let zero = DVector::zeros(n);
    let to_w = |p: &Poly| -> Result<Poly, RoaError> {
        p.affine_substitute(&sw, &zero)
            .map(|q| q.with_nvars(n))
            .ok_or_else(|| RoaError::BadSystem("change of variables failed".into()))
    };
    let v_w = to_w(&z.v)?.scale(1.0 / level);
    let vdot_w = to_w(&z.vdot)?;
    let vdot_w = vdot_w.scale(1.0 / vdot_w.max_abs_coeff());
    let barriers: Vec<Poly> = z
        .barriers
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
