//! A polynomial in two indeterminates compiled for evaluation at many points ([`PlanePoly`]):
//! its terms in a flat array, in [`Poly`]'s term order, and the powers of each coordinate
//! computed once per point. The value is [`Poly::eval`]'s, bit for bit (the same powers,
//! products and summation order); the validation grids, the area measure and the barrier
//! fits evaluate the same few polynomials at tens of thousands of points, where walking the
//! term map and filling a power table per call cost more than the arithmetic.

use std::borrow::Cow;

use super::Poly;
use super::monomial::pow_u8;

/// Largest exponent of either indeterminate a [`PlanePoly`] holds (the funnel's
/// polynomials have degree ≤ 8).
const MAX_EXPONENT: usize = 16;

/// A polynomial in z₁, z₂ ready to be evaluated at many points ([`Poly::plane`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanePoly {
    /// (exponent of z₁, exponent of z₂, coefficient), in [`Poly`]'s term order.
    terms: Vec<(u8, u8, f64)>,
    /// Largest exponent of each indeterminate.
    top: [usize; 2],
}

impl PlanePoly {
    /// p(z), equal in every bit to [`Poly::eval`] at `[z₁, z₂]`.
    #[inline]
    pub fn eval(&self, z: &[f64; 2]) -> f64 {
        let mut p0 = [1.0; MAX_EXPONENT + 1];
        let mut p1 = [1.0; MAX_EXPONENT + 1];
        for (e, p) in p0.iter_mut().enumerate().take(self.top[0] + 1).skip(1) {
            *p = pow_u8(z[0], e as u8);
        }
        for (e, p) in p1.iter_mut().enumerate().take(self.top[1] + 1).skip(1) {
            *p = pow_u8(z[1], e as u8);
        }
        // Poly::eval multiplies 1.0 by each non-zero power in turn; the factors x^0 = 1.0
        // here change no bit.
        self.terms
            .iter()
            .map(|&(a, b, c)| c * (p0[usize::from(a)] * p1[usize::from(b)]))
            .sum()
    }
}

impl Poly {
    /// This polynomial compiled for evaluation at many points; `None` when it uses more
    /// than two indeterminates or an exponent above 16.
    pub fn plane(&self) -> Option<PlanePoly> {
        let mut top = [0usize; 2];
        let mut terms = Vec::with_capacity(self.len());
        for (m, c) in self.terms() {
            if m.used_vars() > 2 {
                return None;
            }
            let (a, b) = (m.exponent(0), m.exponent(1));
            if usize::from(a.max(b)) > MAX_EXPONENT {
                return None;
            }
            top = [top[0].max(usize::from(a)), top[1].max(usize::from(b))];
            terms.push((a, b, c));
        }
        Some(PlanePoly { terms, top })
    }
}

/// A polynomial's value at points of the plane: through its [`PlanePoly`] where it has one,
/// else through [`Poly::eval`]; the same bits either way.
#[derive(Debug, Clone)]
pub enum PointEval<'a> {
    /// The compiled form.
    Plane(PlanePoly),
    /// The polynomial itself (more than two indeterminates, or a huge exponent).
    General(Cow<'a, Poly>),
}

impl PointEval<'_> {
    /// p(z).
    #[inline]
    pub fn eval(&self, z: &[f64; 2]) -> f64 {
        match self {
            Self::Plane(p) => p.eval(z),
            Self::General(p) => p.eval(z),
        }
    }
}

impl Poly {
    /// The fastest exact way to evaluate this polynomial at many points of the plane.
    pub fn point_eval(&self) -> PointEval<'_> {
        self.plane()
            .map_or(PointEval::General(Cow::Borrowed(self)), PointEval::Plane)
    }

    /// [`Poly::point_eval`], owning the polynomial where it has no plane form.
    pub fn into_point_eval(self) -> PointEval<'static> {
        match self.plane() {
            Some(p) => PointEval::Plane(p),
            None => PointEval::General(Cow::Owned(self)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::Monomial;
    use proptest::prelude::*;

    fn poly_of(coeffs: &[f64], degree: u32) -> Poly {
        Poly::from_terms(
            2,
            Monomial::all(2, 0, degree)
                .into_iter()
                .zip(coeffs.iter().copied()),
        )
    }

    proptest! {
        /// Exact equality (no tolerance): the compiled form exists to give Poly::eval's bits
        /// faster, so validation levels and areas do not move.
        #[test]
        fn the_plane_form_has_the_bits_of_eval(
            coeffs in prop::collection::vec(-1e3f64..1e3, 45),
            degree in 0u32..=8,
            z0 in -3.0f64..3.0,
            z1 in -3.0f64..3.0,
        ) {
            let p = poly_of(&coeffs, degree);
            let plane = p.plane().expect("two variables");
            prop_assert_eq!(plane.eval(&[z0, z1]).to_bits(), p.eval(&[z0, z1]).to_bits());
        }
    }

    #[test]
    fn special_values_match_too() {
        let p = poly_of(&[1.5, -2.0, 0.25, 3.0, 0.0, -1.0, 7.0, 0.5, -0.5, 2.0], 3);
        let plane = p.plane().expect("two variables");
        for z in [
            [0.0, -0.0],
            [-0.0, 0.0],
            [f64::NAN, 1.0],
            [f64::INFINITY, 2.0],
            [1e200, -1e200],
        ] {
            let (a, b) = (plane.eval(&z), p.eval(&z));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "{z:?}: {a} vs {b}"
            );
        }
    }

    #[test]
    fn more_than_two_indeterminates_have_no_plane_form() {
        let p = &Poly::var(3, 2) + &Poly::var(3, 0);
        assert!(p.plane().is_none());
        assert!(
            Poly::var(3, 1).plane().is_some(),
            "a third indeterminate that is unused is fine"
        );
        assert_eq!(
            Poly::zero(2).plane().map(|p| p.eval(&[1.0, 2.0])),
            Some(0.0)
        );
    }
}
