//! Conversion between host polynomials and the fixed-capacity dense form of
//! `perch_shared::poly` ([`Poly2`]: two state variables, degree ≤ 8, grlex order) that the
//! funnel artifact and the firmware use. Both sides use the same monomial order; the tests
//! check that index by index. Conversion never rounds, drops or reorders a coefficient.

use perch_shared::poly::{EXPONENTS, Poly2, PolyError};

use super::{Monomial, Poly};

/// Why a host polynomial has no dense form.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DenseError {
    /// The dense form has two variables; this polynomial uses more.
    #[error("the dense form holds polynomials in 2 variables; this one uses {0}")]
    TooManyVariables(usize),
    /// The shared type refused it (degree above 8, non-finite coefficient).
    #[error("{0}")]
    Refused(String),
}

impl From<PolyError> for DenseError {
    fn from(e: PolyError) -> Self {
        DenseError::Refused(e.to_string())
    }
}

/// The dense form of `p` (in x1, x2), at the lowest storage degree that holds it.
pub fn to_dense(p: &Poly) -> Result<Poly2, DenseError> {
    let used = p.terms().map(|(m, _)| m.used_vars()).max().unwrap_or(0);
    if used > 2 {
        return Err(DenseError::TooManyVariables(used));
    }
    let terms = p
        .terms()
        .map(|(m, c)| ([u32::from(m.exponent(0)), u32::from(m.exponent(1))], c));
    Ok(Poly2::from_terms(terms)?)
}

/// The host polynomial (2 variables) of a dense one; zero coefficients are not stored.
pub fn from_dense(p: &Poly2) -> Poly {
    Poly::from_terms(
        2,
        p.terms()
            .filter_map(|([i, j], c)| Monomial::new(&[i, j]).map(|m| (m, c))),
    )
    .with_nvars(2)
}

/// Whether the host order and the shared dense order agree on every monomial of degree ≤ 8.
pub fn orders_agree() -> bool {
    let host = Monomial::all(2, 0, 8);
    host.len() == EXPONENTS.len()
        && host
            .iter()
            .zip(EXPONENTS.iter())
            .all(|(m, e)| m.exponent(0) == e[0] && m.exponent(1) == e[1] && m.used_vars() <= 2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::parse_poly;

    #[test]
    fn the_two_orders_are_the_same() {
        assert!(orders_agree());
    }

    #[test]
    fn round_trip_keeps_every_coefficient() {
        let names = vec!["x".to_string(), "y".to_string()];
        let p = parse_poly("1.5*x^2 - x*y + y^2 + 0.25*x^5*y^3 - 3", &names).unwrap();
        let d = to_dense(&p).unwrap();
        assert_eq!(d.degree(), 8);
        assert_eq!(d.coefficient(5, 3), 0.25);
        assert_eq!(d.coefficient(1, 1), -1.0);
        assert_eq!(from_dense(&d), p);
        for (x, y) in [(0.3, -0.7), (1.1, 0.2)] {
            // same terms, different summation order: a few ulp
            assert!((d.eval(x, y) - p.eval(&[x, y])).abs() < 1e-14);
        }
    }

    #[test]
    fn refusals() {
        let names = vec!["x".to_string(), "y".to_string(), "z".to_string()];
        let p = parse_poly("x + z", &names).unwrap();
        assert_eq!(to_dense(&p), Err(DenseError::TooManyVariables(3)));
        let q = parse_poly("x^9", &names).unwrap();
        assert!(matches!(to_dense(&q), Err(DenseError::Refused(_))));
        // an unused third variable is fine
        let r = parse_poly("x*y", &names).unwrap();
        assert!(to_dense(&r).is_ok());
    }
}
