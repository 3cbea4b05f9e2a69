//! Condition (0) of the theorem: the funnel is bounded, {V ≤ ℓ} ⊂ the disc |z| < r0.
//!
//! V = Σ_k V_k (homogeneous parts, top degree d). On the ray z = ρ(cos θ, sin θ), ρ = 1/s,
//! V(z) = ρ^d p(θ, s) with p = Σ_k s^(d−k) V_k(cos θ, sin θ), so V(z) > ℓ for every ρ ≥ r0
//! exactly when q(θ, s) = p(θ, s) − ℓ s^d > 0 on θ ∈ [0, 2π], s ∈ (0, 1/r0]. That is proved by
//! interval bisection of the (θ, s) rectangle (natural interval extension; cos and sin are
//! the sound enclosures of `crate::interval`). r0 is proposed from sampled rays and
//! enlarged if the proof fails. Never allocates, never panics.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use core::f64::consts::PI;

use crate::Scalar;
use crate::dual::Dual;
use crate::interval::Interval;
use crate::poly::{MAX_DEGREE, Poly2};

/// What (0) found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Bound {
    /// {V ≤ ℓ} lies in the open disc of this radius (in z).
    Radius(f64),
    /// A point z with V(z) ≤ ℓ beyond every radius tried: the funnel is not bounded (or not
    /// provably so).
    Unbounded { point: [f64; 2], value: f64 },
    /// The bisection ran out of boxes.
    Undecided { radius: f64 },
}

/// Rays sampled to propose r0.
const RAYS: usize = 720;
/// The largest radius sampled on a ray (z units).
const FAR: f64 = 1.0e3;
/// Boxes one bisection may use.
const BOX_BUDGET: usize = 2_000_000;
/// Depth of the fixed bisection stack.
const STACK: usize = 96;

/// The top degree of V with a non-zero coefficient.
fn top_degree(v: &Poly2) -> u8 {
    let mut top = 0u8;
    for ([i, j], c) in v.terms() {
        if c != 0.0 {
            top = top.max(i + j);
        }
    }
    top.min(MAX_DEGREE)
}

/// Proves (0) for V ≤ `level`.
pub(crate) fn bound(v: &Poly2, level: f64) -> Bound {
    let d = top_degree(v);
    // The largest sampled radius with V ≤ ℓ, on a geometric ladder out to FAR.
    let mut r_max = 0.0f64;
    for k in 0..RAYS {
        let theta = 2.0 * PI * (k as f64) / (RAYS as f64);
        let (s, c) = (libm::sin(theta), libm::cos(theta));
        // V on the ray as a polynomial in ρ, by Horner: the same values as `v.eval` up to
        // rounding (this only proposes r0; `beyond` proves it).
        let on_ray = ray_polynomial(v, c, s);
        let at = |rho: f64| horner(&on_ray, rho);
        let mut rho = 1.0e-3;
        while rho <= FAR {
            if at(rho) <= level {
                r_max = r_max.max(rho);
            }
            rho *= 1.02;
        }
        if v.eval(FAR * c, FAR * s) <= level {
            return Bound::Unbounded {
                point: [FAR * c, FAR * s],
                value: v.eval(FAR * c, FAR * s),
            };
        }
    }
    let mut r0 = 1.05 * r_max * 1.02 + 0.05;
    for _ in 0..6 {
        match beyond(v, level, d, r0) {
            Some(true) => return Bound::Radius(r0),
            Some(false) | None => r0 *= 1.5,
        }
    }
    Bound::Undecided { radius: r0 }
}

/// The coefficients of ρ ↦ V(ρc, ρs): the homogeneous parts V_k at (c, s), by degree.
fn ray_polynomial(v: &Poly2, c: f64, s: f64) -> [f64; MAX_DEGREE as usize + 1] {
    let mut h = [0.0; MAX_DEGREE as usize + 1];
    for ([i, j], coeff) in v.terms() {
        if let Some(slot) = h.get_mut(usize::from(i + j)) {
            *slot += coeff * pow(c, i) * pow(s, j);
        }
    }
    h
}

/// Σ_k h_k ρ^k by Horner.
fn horner(h: &[f64], rho: f64) -> f64 {
    h.iter().rev().fold(0.0, |acc, &hk| acc * rho + hk)
}

/// Whether q(θ, s) > 0 on [0, 2π] × [0, 1/r0] (`Some(false)`: a point with q ≤ 0 found,
/// `None`: budget spent).
fn beyond(v: &Poly2, level: f64, d: u8, r0: f64) -> Option<bool> {
    // Rounded up: s ∈ [0, 1/r0] must be covered, and fl(1/r0) may lie below 1/r0.
    let s_max = (1.0 / r0).next_up();
    let theta = Interval::new(0.0, 2.0 * PI_HI)?;
    let s = Interval::new(0.0, s_max)?;
    let mut stack = [(theta, s); STACK];
    let mut top = 1usize;
    let mut boxes = 0usize;
    while top > 0 {
        top -= 1;
        let &(t, s) = stack.get(top)?;
        boxes += 1;
        if boxes > BOX_BUDGET {
            return None;
        }
        let q = q_of(v, level, d, t, s);
        if q.lo() > 0.0 {
            continue;
        }
        // A point with q ≤ 0 refutes this r0.
        let (tm, sm) = (t.midpoint(), s.midpoint());
        if q_of(v, level, d, Interval::point(tm), Interval::point(sm)).hi() <= 0.0 {
            return Some(false);
        }
        // Bisect the longer side, θ measured against 2π and s against 1/r0.
        let halves = if t.width() / (2.0 * PI) > s.width() / s_max {
            let (a, b) = split(t);
            [(a, s), (b, s)]
        } else {
            let (a, b) = split(s);
            [(t, a), (t, b)]
        };
        if top + 2 > STACK || t.width() < 1e-12 {
            return None;
        }
        for h in halves {
            if let Some(slot) = stack.get_mut(top) {
                *slot = h;
                top += 1;
            }
        }
    }
    Some(true)
}

/// The larger double next to 2π's half (π is between `PI` and its successor).
const PI_HI: f64 = f64::from_bits(PI.to_bits() + 1);

fn split(x: Interval) -> (Interval, Interval) {
    let m = x.midpoint();
    (
        Interval::new(x.lo(), m).unwrap_or(x),
        Interval::new(m, x.hi()).unwrap_or(x),
    )
}

/// q(θ, s) = Σ_k s^(d−k) V_k(cos θ, sin θ) − ℓ s^d over a (θ, s) box: the mean-value form
/// (centre value plus the `Dual<Interval, 2>` gradient over the box times the offset)
/// intersected with the natural one.
fn q_of(v: &Poly2, level: f64, d: u8, theta: Interval, s: Interval) -> Interval {
    let (tc, sc) = (theta.midpoint(), s.midpoint());
    let at_c = q_generic(v, level, d, Interval::point(tc), Interval::point(sc));
    let [t, sd] = Dual::<Interval, 2>::variables([theta, s]);
    let over = q_generic(v, level, d, t, sd);
    let mv = at_c + (over.grad[0] * (theta - tc) + over.grad[1] * (s - sc));
    mv.intersect(over.value)
}

fn pow<S: Scalar>(x: S, n: u8) -> S {
    let mut acc = S::cst(1.0);
    for _ in 0..n {
        acc = acc * x;
    }
    acc
}

/// x⁰ … x^d, each as [`pow`] computes it (so with its bits).
fn powers<S: Scalar>(x: S, d: u8) -> [S; MAX_DEGREE as usize + 1] {
    let mut out = [S::cst(1.0); MAX_DEGREE as usize + 1];
    let mut acc = S::cst(1.0);
    for slot in out
        .iter_mut()
        .take(usize::from(d.min(MAX_DEGREE)) + 1)
        .skip(1)
    {
        acc = acc * x;
        *slot = acc;
    }
    out
}

fn q_generic<S: Scalar>(v: &Poly2, level: f64, d: u8, theta: S, s: S) -> S {
    let (c, sn) = (theta.cos(), theta.sin());
    let (pc, psn, ps) = (powers(c, d), powers(sn, d), powers(s, d));
    let power = |table: &[S; MAX_DEGREE as usize + 1], n: u8| {
        table
            .get(usize::from(n))
            .copied()
            .unwrap_or_else(|| S::cst(f64::NAN))
    };
    let mut acc = -(power(&ps, d) * level);
    for ([i, j], coeff) in v.terms() {
        if coeff == 0.0 || i + j > d {
            continue;
        }
        acc = acc + power(&pc, i) * power(&psn, j) * power(&ps, d - (i + j)) * coeff;
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quartic with every monomial of degree 2 to 4 (grlex order, as `Poly2` stores it).
    fn quartic() -> Poly2 {
        let c = [
            0.0, 0.0, 0.0, 1.3, -0.4, 0.9, 0.2, -0.1, 0.05, 0.3, 0.7, -0.2, 0.4, 0.1, 0.6,
        ];
        Poly2::from_coefficients(4, &c).unwrap()
    }

    /// The power tables are `pow`'s products bit for bit, on intervals and on duals.
    #[test]
    fn power_tables_are_pow_bit_for_bit() {
        let x = Interval::new(-0.7, 1.3).unwrap();
        let t = powers(x, MAX_DEGREE);
        for n in 0..=MAX_DEGREE {
            assert_eq!(t[usize::from(n)], pow(x, n), "interval, n = {n}");
        }
        let [d, _] = Dual::<Interval, 2>::variables([x, Interval::point(0.2)]);
        let t = powers(d, MAX_DEGREE);
        for n in 0..=MAX_DEGREE {
            let (a, b) = (t[usize::from(n)], pow(d, n));
            assert_eq!((a.value, a.grad), (b.value, b.grad), "dual, n = {n}");
        }
    }

    /// On a ray, the Horner form in ρ is V to rounding (relative 1e-12: a few ulps of the
    /// largest term at these radii).
    #[test]
    fn the_ray_polynomial_is_v_on_the_ray() {
        let v = quartic();
        for k in 0..32 {
            let theta = 2.0 * PI * f64::from(k) / 32.0;
            let (c, s) = (libm::cos(theta), libm::sin(theta));
            let h = ray_polynomial(&v, c, s);
            for rho in [1e-3, 0.1, 1.0, 7.5, 1e3] {
                let on_ray = horner(&h, rho);
                let direct = v.eval(rho * c, rho * s);
                let scale = rho.powi(4).max(rho.powi(2));
                assert!(
                    (on_ray - direct).abs() <= 1e-12 * scale,
                    "{on_ray} vs {direct}"
                );
            }
        }
    }

    /// {z₁² + z₂² ≤ 1} is proved bounded by a radius just above 1; a V with a flat direction
    /// is refused as unbounded.
    #[test]
    fn the_disc_is_bounded_and_a_flat_v_is_not() {
        let disc = Poly2::from_coefficients(2, &[0.0, 0.0, 0.0, 1.0, 0.0, 1.0]).unwrap();
        match bound(&disc, 1.0) {
            Bound::Radius(r) => assert!(r > 1.0 && r < 1.3, "r = {r}"),
            other => panic!("{other:?}"),
        }
        let flat = Poly2::from_coefficients(2, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]).unwrap();
        assert!(matches!(bound(&flat, 1.0), Bound::Unbounded { .. }));
    }
}
