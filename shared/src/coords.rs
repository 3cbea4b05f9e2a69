//! The coordinates a certificate is written in, and the map to them from the aircraft's state.
//!
//! The aircraft reports its state as x = (q_A, q̇_A). The pitch is a poor coordinate near the
//! straight leg: there q_A reaches its maximum q_lim over the configurations (the leg is
//! perpendicular to the wall), so dφ/dq_A = κ sin q_A / sin φ blows up and the dynamics in
//! q_A have a square-root branch point at q_lim. No polynomial follows them there, and the
//! Taylor model of the 200 g airframe misses the true q̈ by tens of z-units per second 1.5°
//! short of the limit. The leg angle φ (`cos φ = κ cos q_A`, `κ = −(l_t − l_h)/l_f`) is a
//! regular coordinate through the straight leg: q_A = acos(cos φ / κ) is analytic in φ for
//! every real φ (|cos φ / κ| ≤ 1/|κ| < 1), and so are the dynamics in (φ, φ̇): their nearest
//! singularities are complex (zeros of the generalised mass M_φ off the real axis), and a
//! Taylor expansion about the perched equilibrium follows the dynamics across the region of
//! interest (`leg_coordinates_follow_the_dynamics_near_the_straight_leg` in the host).
//!
//! [`Coordinates`] names the choice in the artifact; [`StateMap`] carries it out: a point map
//! x ↦ y with its inverse and its push-forward of velocities, and a sound interval extension
//! for box membership. Everything here is no_std, allocation-free and panic-free; a state the
//! map cannot take (outside the kinematic range, NaN) gives `None` or an unbounded interval,
//! which is never inside a funnel.

// `!(a <= b)` is deliberate throughout: it is true for NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use serde::{Deserialize, Serialize};

use crate::interval::Interval;
use crate::model::{Airframe, ModelError};

/// The coordinates y of a certificate, before the normalisation z = D⁻¹(y − y0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Coordinates {
    /// y = x = (q_A, q̇_A) (rad, rad/s).
    Pitch,
    /// y = (φ, φ̇) (rad, rad/s), φ the leg angle from the wall normal, cos φ = κ cos q_A.
    LegAngle,
}

/// The map from the aircraft state x = (q_A, q̇_A) to certificate coordinates y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StateMap {
    /// The identity.
    Pitch,
    /// x ↦ (φ, φ̇) with `cos φ = κ cos q_A` on the branch φ ∈ (0, π) and
    /// `φ̇ = G(q_A) q̇_A`, `G = dφ/dq_A = κ sin q_A / sin φ`.
    LegAngle {
        /// κ = −(l_t − l_h)/l_f < −1 (−4 for Table I).
        kappa: f64,
    },
}

/// Absolute widening of a computed cosine product (|κ cos q| ≤ |κ|, libm's cos is within one
/// ulp of the exact value and the product adds half an ulp): 8 ulps of |κ| ≤ 16 covers it.
fn cos_slack(kappa: f64) -> f64 {
    8.0 * f64::EPSILON * kappa.abs().max(1.0)
}

/// Absolute widening of one libm `acos`/`sqrt`/division result in [0, π] or O(|κ|): several
/// ulps of the largest value it can take.
const RESULT_SLACK: f64 = 64.0 * f64::EPSILON;

impl StateMap {
    /// The map for `coordinates` on the airframe `af` (validated first).
    pub fn new(coordinates: Coordinates, af: &Airframe) -> Result<Self, ModelError> {
        af.validate()?;
        Ok(match coordinates {
            Coordinates::Pitch => Self::Pitch,
            Coordinates::LegAngle => Self::LegAngle {
                kappa: af.leg_ratio(),
            },
        })
    }

    /// Which coordinates this map produces.
    pub fn coordinates(&self) -> Coordinates {
        match self {
            Self::Pitch => Coordinates::Pitch,
            Self::LegAngle { .. } => Coordinates::LegAngle,
        }
    }

    /// y of the state x; `None` outside the kinematic range or for non-finite input.
    #[inline]
    pub fn forward(&self, x: [f64; 2]) -> Option<[f64; 2]> {
        match *self {
            Self::Pitch => Some(x),
            Self::LegAngle { kappa } => {
                // The modelled pitches lie in (0, π); no wrapping by 2π.
                if !(x[0] > 0.0 && x[0] < core::f64::consts::PI) {
                    return None;
                }
                // One range reduction for both (this is the membership fast path).
                let (sin_q, cos_q) = libm::sincos(x[0]);
                let c = kappa * cos_q;
                if !(c.abs() < 1.0) || !(sin_q > 0.0) || !x[1].is_finite() {
                    return None;
                }
                let sin_phi = libm::sqrt(1.0 - c * c);
                Some([libm::acos(c), kappa * sin_q / sin_phi * x[1]])
            }
        }
    }

    /// x of the coordinates y; `None` where y names no state of the modelled branch
    /// (φ outside (0, π)) or for non-finite input.
    pub fn inverse(&self, y: [f64; 2]) -> Option<[f64; 2]> {
        match *self {
            Self::Pitch => Some(y),
            Self::LegAngle { kappa } => {
                let phi = y[0];
                if !(phi > 0.0 && phi < core::f64::consts::PI && y[1].is_finite()) {
                    return None;
                }
                let q = libm::acos(libm::cos(phi) / kappa);
                // dq/dφ = sin φ / (κ sin q), the reciprocal of G.
                let dq = libm::sin(phi) / (kappa * libm::sin(q));
                Some([q, dq * y[1]])
            }
        }
    }

    /// ẏ of a motion ẋ = (q̇_A, q̈_A) through the state x: the push-forward
    /// (φ̇, φ̈) = (G q̇, G′ q̇² + G q̈) with G′ = dG/dq_A = cos φ (1 − G²) / sin φ.
    pub fn push_forward(&self, x: [f64; 2], x_dot: [f64; 2]) -> Option<[f64; 2]> {
        match *self {
            Self::Pitch => Some(x_dot),
            Self::LegAngle { kappa } => {
                let (g, g_d) = leg_slope(kappa, x[0])?;
                Some([g * x_dot[0], g_d * x_dot[0] * x_dot[0] + g * x_dot[1]])
            }
        }
    }

    /// ẋ of a motion ẏ through the state x: the inverse of [`StateMap::push_forward`],
    /// q̇ = φ̇ / G, q̈ = (φ̈ − G′ q̇²) / G.
    pub fn pull_back(&self, x: [f64; 2], y_dot: [f64; 2]) -> Option<[f64; 2]> {
        match *self {
            Self::Pitch => Some(y_dot),
            Self::LegAngle { kappa } => {
                let (g, g_d) = leg_slope(kappa, x[0])?;
                let q_dot = y_dot[0] / g;
                Some([q_dot, (y_dot[1] - g_d * q_dot * q_dot) / g])
            }
        }
    }

    /// A sound enclosure of y over the box x ∈ `x[0]` × `x[1]`: every state of the box maps
    /// into the result. `None` where the box is unbounded or leaves the kinematic range.
    pub fn forward_box(&self, x: [Interval; 2]) -> Option<[Interval; 2]> {
        match *self {
            Self::Pitch => Some(x),
            Self::LegAngle { kappa } => leg_box(kappa, x),
        }
    }
}

/// G = dφ/dq_A = κ sin q / sin φ and G′ = dG/dq_A = cos φ (1 − G²) / sin φ at the pitch `q`;
/// `None` outside the kinematic range.
fn leg_slope(kappa: f64, q: f64) -> Option<(f64, f64)> {
    if !(q > 0.0 && q < core::f64::consts::PI) {
        return None;
    }
    let (sin_q, cos_q) = libm::sincos(q);
    let c = kappa * cos_q;
    if !(c.abs() < 1.0) || !(sin_q > 0.0) {
        return None;
    }
    let sin_phi = libm::sqrt(1.0 - c * c);
    let g = kappa * sin_q / sin_phi;
    Some((g, c * (1.0 - g * g) / sin_phi))
}

/// The interval extension of the leg map, or `None` when the box is not inside the kinematic
/// range. On q ∈ (0, π) with κ < 0, c = κ cos q increases with q, so φ = acos c decreases:
/// its range comes from the box's end points. |G|² = κ²(1 − u)/(1 − κ²u) with u = cos² q
/// increases with u, so |G| is smallest where the box comes closest to 90° and largest at the
/// end farther from it; G itself is negative (κ < 0, sin q > 0, sin φ > 0). Each end point is
/// computed in f64 and widened by more than libm's and the arithmetic's error (see
/// [`cos_slack`] and [`RESULT_SLACK`]).
fn leg_box(kappa: f64, x: [Interval; 2]) -> Option<[Interval; 2]> {
    use core::f64::consts::{FRAC_PI_2, PI};
    if !(kappa < -1.0) || !x[0].is_bounded() || !x[1].is_bounded() {
        return None;
    }
    let (q_lo, q_hi) = (x[0].lo(), x[0].hi());
    if !(q_lo > 0.0 && q_hi < PI) {
        return None;
    }
    let cs = cos_slack(kappa);
    let c_lo = kappa * libm::cos(q_lo) - cs;
    let c_hi = kappa * libm::cos(q_hi) + cs;
    if !(c_lo > -1.0 && c_hi < 1.0) {
        return None;
    }
    let phi = Interval::new(
        libm::acos(c_hi) - RESULT_SLACK,
        libm::acos(c_lo) + RESULT_SLACK,
    )?;
    let abs_g = |u: f64| libm::sqrt(kappa * kappa * (1.0 - u) / (1.0 - kappa * kappa * u));
    let u_of = |q: f64| {
        let c = libm::cos(q);
        c * c
    };
    // u ≥ 0 and κ²u < 1 on the box (checked above through c); slack as for c, divided by κ².
    let us = cs / (kappa * kappa);
    let u_max = u_of(q_lo).max(u_of(q_hi)) + us;
    let u_min = if q_lo <= FRAC_PI_2 && FRAC_PI_2 <= q_hi {
        0.0
    } else {
        (u_of(q_lo).min(u_of(q_hi)) - us).max(0.0)
    };
    if !(kappa * kappa * u_max < 1.0) {
        return None;
    }
    let (g_small, g_large) = (abs_g(u_min), abs_g(u_max));
    // Relative widening: the quotient and square root are each within an ulp or two, the
    // inputs' errors are inside the widened u.
    let g = Interval::new(
        -(g_large * (1.0 + RESULT_SLACK)),
        -(g_small * (1.0 - RESULT_SLACK)),
    )?;
    let rate = g * x[1];
    if !phi.is_bounded() || !rate.is_bounded() {
        return None;
    }
    Some([phi, rate])
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::model::{self, RAD_PER_DEG};
    use proptest::prelude::*;

    fn leg_map() -> StateMap {
        StateMap::new(Coordinates::LegAngle, &Airframe::nominal()).unwrap()
    }

    #[test]
    fn leg_map_is_the_kinematics_leg_angle() {
        let af = Airframe::nominal();
        let m = leg_map();
        for q_deg in [90.0, 93.4, 100.0, 104.0] {
            let q = q_deg * RAD_PER_DEG;
            let k = model::kinematics(&af, q).unwrap();
            let y = m.forward([q, 1.3]).unwrap();
            assert!((y[0] - k.leg_angle).abs() < 1e-14, "{q_deg}");
            // φ̇ = φ′(q) q̇, φ′ from the model's own derivative.
            assert!((y[1] - k.leg_angle_d1 * 1.3).abs() < 1e-12 * k.leg_angle_d1.abs());
        }
        // The nose condition q = 90° is φ = 90°, and the straight leg is φ = 0.
        assert!(
            (m.forward([90.0 * RAD_PER_DEG, 0.0]).unwrap()[0] - 90.0 * RAD_PER_DEG).abs() < 1e-15
        );
        assert!(m.forward([af.kinematic_limit_rad() + 1e-9, 0.0]).is_none());
        assert!(m.forward([f64::NAN, 0.0]).is_none());
        // No wrapping: the same pitch one turn on is not a modelled state.
        assert!(
            m.forward([93.0 * RAD_PER_DEG + 2.0 * core::f64::consts::PI, 0.0])
                .is_none()
        );
        assert!(m.forward([1.6, f64::INFINITY]).is_none());
        assert!(m.inverse([0.0, 0.0]).is_none());
        assert_eq!(
            StateMap::new(Coordinates::Pitch, &af)
                .unwrap()
                .forward([1.0, 2.0]),
            Some([1.0, 2.0])
        );
    }

    #[test]
    fn push_forward_is_the_derivative_of_the_map() {
        // Central differences of y(x(t)) along a straight motion; step 1e-6 s gives a
        // truncation error ~1e-12 · |y‴| and rounding ~1e-10: tolerance 1e-6 relative.
        let m = leg_map();
        for (q_deg, r, acc) in [(93.0, 0.5, -3.0), (103.5, -2.6, 40.0), (91.0, 1.0, 0.0)] {
            let x = [q_deg * RAD_PER_DEG, r];
            let at = |t: f64| {
                m.forward([x[0] + r * t + 0.5 * acc * t * t, r + acc * t])
                    .unwrap()
            };
            let h = 1e-6;
            let (a, b) = (at(-h), at(h));
            let fd = [(b[0] - a[0]) / (2.0 * h), (b[1] - a[1]) / (2.0 * h)];
            let pf = m.push_forward(x, [r, acc]).unwrap();
            for k in 0..2 {
                assert!(
                    (pf[k] - fd[k]).abs() < 1e-6 * pf[k].abs().max(1.0),
                    "{q_deg}: {pf:?} vs {fd:?}"
                );
            }
            let back = m.pull_back(x, pf).unwrap();
            assert!(
                (back[0] - r).abs() < 1e-12 && (back[1] - acc).abs() < 1e-11,
                "{back:?}"
            );
        }
    }

    proptest! {
        #[test]
        fn inverse_undoes_forward(q in 75.6f64..104.47, r in -10.0f64..10.0) {
            let m = leg_map();
            let x = [q * RAD_PER_DEG, r];
            let y = m.forward(x).unwrap();
            let back = m.inverse(y).unwrap();
            // Near the limit acos loses digits like 1/sin φ: 1e-9 covers φ ≥ 1°.
            prop_assert!((back[0] - x[0]).abs() < 1e-9);
            prop_assert!((back[1] - x[1]).abs() < 1e-9 * (1.0 + r.abs()));
        }

        /// Soundness of the box map: sampled states of a box map inside its enclosure.
        #[test]
        fn forward_box_encloses_sampled_states(
            q in 76.0f64..104.4, wq in 0.0f64..3.0, r in -5.0f64..5.0, wr in 0.0f64..2.0,
            s in 0.0f64..=1.0, t in 0.0f64..=1.0,
        ) {
            let m = leg_map();
            let qi = Interval::around(q * RAD_PER_DEG, wq * RAD_PER_DEG);
            let ri = Interval::around(r, wr);
            let b = m.forward_box([qi, ri]);
            let x = [qi.lo() + s * (qi.hi() - qi.lo()), ri.lo() + t * (ri.hi() - ri.lo())];
            match (m.forward(x), b) {
                (Some(y), Some(b)) => {
                    prop_assert!(b[0].contains(y[0]), "{:?} {:?}", y, b);
                    prop_assert!(b[1].contains(y[1]), "{:?} {:?}", y, b);
                }
                // A state of the box outside the range: the box must be refused.
                (None, b) => prop_assert!(b.is_none()),
                (Some(_), None) => {}
            }
        }
    }

    /// Two independent derivations of the leg-angle dynamics agree: the push-forward of the
    /// pitch field (chain rule on x ↦ y) and `model::leg_vector_field` (Lagrange's
    /// coefficients re-expressed through q = Q(φ)). Both are rational in libm values; at
    /// these states they agree to ~1e-12 relative, so 1e-9 leaves room for cancellation.
    #[test]
    fn leg_field_is_the_push_forward_of_the_pitch_field() {
        for af in [
            Airframe::nominal(),
            Airframe {
                mass_kg: 0.2,
                ..Airframe::nominal()
            },
        ] {
            let m = StateMap::new(Coordinates::LegAngle, &af).unwrap();
            for (q_deg, r_deg) in [
                (90.5, -150.0),
                (94.0, 0.0),
                (99.0, 80.0),
                (103.0, -155.0),
                (104.3, -20.0),
            ] {
                let x = [q_deg * RAD_PER_DEG, r_deg * RAD_PER_DEG];
                let pf = m
                    .push_forward(x, model::vector_field(&af, &x).unwrap())
                    .unwrap();
                let y = m.forward(x).unwrap();
                let direct = model::leg_vector_field(&af, &y).unwrap();
                for k in 0..2 {
                    assert!(
                        (pf[k] - direct[k]).abs() < 1e-9 * pf[k].abs().max(1.0),
                        "{q_deg}, {r_deg}: {pf:?} vs {direct:?}"
                    );
                }
            }
            // The leg form stays finite through the straight leg, where the pitch form is not
            // defined.
            let near = model::leg_vector_field(&af, &[1e-3, 2.0]).unwrap();
            assert!(near.iter().all(|v| v.is_finite()));
            assert!(model::leg_vector_field(&af, &[-0.1, 0.0]).is_err());
        }
    }

    #[test]
    fn forward_box_refuses_boxes_beyond_the_kinematic_range() {
        let m = leg_map();
        let lim = Airframe::nominal().kinematic_limit_rad();
        assert!(
            m.forward_box([Interval::around(lim, 1e-3), Interval::point(0.0)])
                .is_none()
        );
        assert!(
            m.forward_box([Interval::ENTIRE, Interval::point(0.0)])
                .is_none()
        );
        assert!(
            m.forward_box([Interval::point(1.6), Interval::ENTIRE])
                .is_none()
        );
        let inside = m.forward_box([Interval::around(1.6, 1e-3), Interval::point(0.0)]);
        assert!(inside.is_some_and(|b| b[0].is_bounded() && b[1].is_bounded()));
    }
}
