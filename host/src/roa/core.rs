//! The core of a robust synthesis: where a vertex field's V̇ cannot be negative.
//!
//! A vertex field f_k of a parameter box (`PolyProblem::vertex_dynamics`) has its equilibrium
//! near z = 0 but not at it. V has its minimum at z = 0, so V̇_k = ∇V · f_k vanishes at z = 0
//! and takes both signs around it: no V can decrease along f_k on a whole neighbourhood of
//! z = 0. For a quadratic V = zᵀPz and a linear f_k = A(z − z_k), V̇_k ≥ 0 exactly on a disc
//! through z = 0 of diameter 2|PAz_k|. Algorithm 2 therefore asks V̇_k < 0 only on
//! {γ ≤ V ≤ 1}, and leaves the core {V < γ} to the proof's local argument.
//!
//! This module measures, for a V, the core's level γ and the lowest level at which V̇_k ≥ 0
//! outside the core (which a start must push past 1), by marching rays from z = 0 through the
//! polynomial fields. It only chooses γ and the start's scale: the SOS conditions, and then
//! the proof on the true dynamics, decide whether they hold. Never panics.

// `!(a < b)` is deliberate: it is true for NaN, which counts as a failure.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::poly::Poly;

/// Rays marched from z = 0.
const RAYS: usize = 360;
/// Step along a ray (z units); z is normalised to the region's half-extent, so the funnel
/// spans |z| of order 1.
const STEP: f64 = 0.002;
/// Rays stop at this |z| whatever V is.
const MAX_RADIUS: f64 = 4.0;

/// Where the vertex fields' V̇ fails, as levels of V.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreLevels {
    /// The largest V on the stretches of rays, starting at z = 0, where some
    /// V̇_k + ε₂V ≥ 0: the core's level γ before any margin.
    pub core: f64,
    /// The smallest V (< 1) at which some V̇_k + ε₂V ≥ 0 beyond the core's stretch of its
    /// ray; `f64::INFINITY` when there is none.
    pub outer: f64,
}

/// The core levels of `v` along `fields` with decay rate `decay`, inside {V ≤ 1}.
pub fn core_levels(v: &Poly, fields: &[[Poly; 2]], decay: f64) -> CoreLevels {
    let mut out = CoreLevels {
        core: 0.0,
        outer: f64::INFINITY,
    };
    for f in fields {
        let vdot = v.lie_derivative(f);
        for ray in 0..RAYS {
            let theta = std::f64::consts::TAU * ray as f64 / RAYS as f64;
            let u = [theta.cos(), theta.sin()];
            let mut in_core = true;
            let mut r = STEP;
            while r <= MAX_RADIUS {
                let z = [r * u[0], r * u[1]];
                let vz = v.eval(&z);
                if !(vz < 1.0) {
                    break;
                }
                let failing = !(vdot.eval(&z) + decay * vz < 0.0);
                if in_core {
                    if failing {
                        out.core = out.core.max(vz);
                    } else {
                        in_core = false;
                    }
                } else if failing {
                    out.outer = out.outer.min(vz);
                    break;
                }
                r += STEP;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn var(i: usize) -> Poly {
        Poly::var(2, i)
    }

    /// V = |z|², f = −(z − z*): V̇ = −2|z|² + 2 z·z*, ≥ 0 exactly on the disc through 0 and
    /// z* with diameter |z*|, where V ≤ |z*|². The marching step (0.002) and the ray spacing
    /// bound the error of the measured core to a few steps' worth of V: 10 % here.
    #[test]
    fn the_core_of_a_shifted_linear_field_is_its_disc() {
        let v = &var(0).pow(2) + &var(1).pow(2);
        let shift = 0.1;
        let f = [
            &var(0).scale(-1.0) + &Poly::constant(2, shift),
            var(1).scale(-1.0),
        ];
        let c = core_levels(&v, &[f], 0.0);
        assert!(
            (c.core - shift * shift).abs() < 0.1 * shift * shift,
            "{c:?}"
        );
        assert_eq!(c.outer, f64::INFINITY);
    }

    /// A field that is not stabilising far out (ż = z for |z| large) shows as an outer level.
    #[test]
    fn an_outer_failure_is_reported_at_its_level() {
        let v = (&var(0).pow(2) + &var(1).pow(2)).scale(0.25);
        // ż = −z + z³ (per coordinate): V̇ ≥ 0 where |z_i| ≥ 1 on the axes, V = 0.25 there.
        let f = [
            &var(0).scale(-1.0) + &var(0).pow(3),
            &var(1).scale(-1.0) + &var(1).pow(3),
        ];
        let c = core_levels(&v, &[f], 0.0);
        assert!((c.outer - 0.25).abs() < 0.01, "{c:?}");
        assert!(c.core < 1e-4, "{c:?}");
    }
}
