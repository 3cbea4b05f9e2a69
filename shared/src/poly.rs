//! Fixed-capacity dense polynomials in the two state variables, for the funnel artifact.
//!
//! A [`Poly2`] is `p(x, y) = Σ c_k x^i y^j` of total degree at most [`MAX_DEGREE`] (8), stored
//! densely: one coefficient per monomial up to its degree, [`MAX_TERMS`] (45) at most. The
//! monomial order is fixed and is part of the artifact format: **graded lexicographic with
//! x > y** — by total degree ascending, then by exponent vector lexicographically descending:
//!
//! `1, x, y, x², xy, y², x³, x²y, xy², y³, x⁴, …` (index `k` ↔ [`EXPONENTS`]`[k]`).
//!
//! Evaluation is allocation-free: the monomials are computed once from precomputed powers
//! ([`Monomials`]), then every polynomial of a funnel is a dot product with them. The interval
//! evaluation ([`Poly2::eval_box`]) is the intersection of the natural interval extension and
//! the mean-value form, both sound under floating-point rounding (see [`crate::interval`]).
//!
//! ```
//! use perch_shared::poly::{Poly2, PolyError};
//! use perch_shared::interval::Interval;
//!
//! // p = 1 + 2x − y² from (exponents, coefficient) pairs, in any order.
//! let p = Poly2::from_terms([([0, 2], -1.0), ([0, 0], 1.0), ([1, 0], 2.0)])?;
//! assert_eq!(p.degree(), 2);
//! assert_eq!(p.coefficients(), &[1.0, 2.0, 0.0, 0.0, 0.0, -1.0]); // 1, x, y, x², xy, y²
//! assert_eq!(p.eval(0.5, 2.0), -2.0);
//! let b = p.eval_box(Interval::around(0.5, 0.1), Interval::around(2.0, 0.1));
//! assert!(b.contains(-2.0));
//! assert!(matches!(Poly2::from_terms([([9, 0], 1.0)]), Err(PolyError::DegreeTooHigh { .. })));
//! # Ok::<(), PolyError>(())
//! ```
//!
//! This module never allocates and never panics on bad input: constructors return
//! [`PolyError`], and a polynomial that came from deserialisation is checked by
//! [`Poly2::check`] (the funnel loaders call it) before it is trusted.

use core::fmt;

use heapless::Vec;
use serde::{Deserialize, Serialize};

use crate::interval::Interval;

/// Highest total degree a [`Poly2`] can hold.
pub const MAX_DEGREE: u8 = 8;

/// Number of monomials of total degree ≤ [`MAX_DEGREE`] in two variables: (8+1)(8+2)/2.
pub const MAX_TERMS: usize = n_monomials(MAX_DEGREE);

/// Number of monomials of total degree ≤ `degree` in two variables.
pub const fn n_monomials(degree: u8) -> usize {
    let d = degree as usize;
    (d + 1) * (d + 2) / 2
}

/// Exponents `[i, j]` (of `x^i y^j`) of every monomial index, in the artifact's grlex order.
pub const EXPONENTS: [[u8; 2]; MAX_TERMS] = build_exponents();

const fn build_exponents() -> [[u8; 2]; MAX_TERMS] {
    let mut out = [[0u8; 2]; MAX_TERMS];
    // Slot by slot: degree d, and within it the exponent vectors lexicographically
    // descending, (d,0), (d-1,1), ..., (0,d). MAX_TERMS slots end exactly after (0, MAX_DEGREE).
    let mut d = 0u8;
    let mut j = 0u8;
    let mut rest: &mut [[u8; 2]] = &mut out;
    while let [slot, tail @ ..] = rest {
        *slot = [d - j, j];
        if j == d {
            d += 1;
            j = 0;
        } else {
            j += 1;
        }
        rest = tail;
    }
    out
}

/// Index of the monomial `x^i y^j` in the grlex order, or `None` beyond [`MAX_DEGREE`].
pub const fn monomial_index(i: u8, j: u8) -> Option<usize> {
    let d = i as u16 + j as u16;
    if d > MAX_DEGREE as u16 {
        return None;
    }
    // All monomials of lower degree come first, then (d,0), (d-1,1), ... so x^i y^j is the
    // j-th of its degree.
    Some(n_monomials(d as u8) - (d as usize + 1) + j as usize)
}

/// Why a polynomial was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum PolyError {
    /// A term's total degree exceeds [`MAX_DEGREE`].
    DegreeTooHigh {
        /// The offending total degree.
        degree: u32,
    },
    /// The coefficient count does not match the number of monomials of the stated degree.
    WrongTermCount {
        /// The stated degree.
        degree: u8,
        /// Coefficients required for that degree.
        expected: usize,
        /// Coefficients present.
        found: usize,
    },
    /// A coefficient is NaN or infinite.
    NonFiniteCoefficient {
        /// Its index in grlex order.
        index: usize,
    },
    /// The same monomial was given twice.
    DuplicateTerm {
        /// Its exponents.
        exponents: [u8; 2],
    },
}

impl fmt::Display for PolyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::DegreeTooHigh { degree } => {
                write!(
                    f,
                    "polynomial term of degree {degree} exceeds the maximum degree {MAX_DEGREE}"
                )
            }
            Self::WrongTermCount {
                degree,
                expected,
                found,
            } => write!(
                f,
                "polynomial of degree {degree} needs {expected} coefficients in grlex order, found {found}"
            ),
            Self::NonFiniteCoefficient { index } => {
                write!(f, "polynomial coefficient {index} is not finite")
            }
            Self::DuplicateTerm { exponents } => {
                write!(
                    f,
                    "monomial x^{} y^{} given twice",
                    exponents[0], exponents[1]
                )
            }
        }
    }
}

/// A dense polynomial in `(x, y)` of degree ≤ 8, coefficients in grlex order (module docs).
///
/// Invariant for values from the constructors: `coefficients.len() == n_monomials(degree)`,
/// `degree ≤ 8`, every coefficient finite. Deserialised values are checked by [`Poly2::check`];
/// evaluation never panics even on an unchecked value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Poly2 {
    /// Total degree (the storage size, not necessarily the highest non-zero term).
    degree: u8,
    /// Coefficients, one per monomial of degree ≤ `degree`, in grlex order.
    coefficients: Vec<f64, MAX_TERMS>,
}

impl Default for Poly2 {
    /// The zero polynomial of degree 0 (one coefficient, 0): a placeholder that storage
    /// decoded in place starts from.
    fn default() -> Self {
        let mut coefficients = Vec::new();
        // Cannot overflow: MAX_TERMS ≥ 1.
        let _ = coefficients.push(0.0);
        Self {
            degree: 0,
            coefficients,
        }
    }
}

impl Poly2 {
    /// The zero polynomial stored at `degree` (all coefficients 0).
    pub fn zero(degree: u8) -> Result<Self, PolyError> {
        if degree > MAX_DEGREE {
            return Err(PolyError::DegreeTooHigh {
                degree: u32::from(degree),
            });
        }
        let mut coefficients = Vec::new();
        for _ in 0..n_monomials(degree) {
            // Cannot overflow: n_monomials(degree) ≤ MAX_TERMS.
            let _ = coefficients.push(0.0);
        }
        Ok(Self {
            degree,
            coefficients,
        })
    }

    /// From the dense coefficient list of a polynomial of `degree`, in grlex order.
    pub fn from_coefficients(degree: u8, coefficients: &[f64]) -> Result<Self, PolyError> {
        if degree > MAX_DEGREE {
            return Err(PolyError::DegreeTooHigh {
                degree: u32::from(degree),
            });
        }
        let expected = n_monomials(degree);
        if coefficients.len() != expected {
            return Err(PolyError::WrongTermCount {
                degree,
                expected,
                found: coefficients.len(),
            });
        }
        let coefficients =
            Vec::from_slice(coefficients).map_err(|_| PolyError::WrongTermCount {
                degree,
                expected,
                found: coefficients.len(),
            })?;
        let p = Self {
            degree,
            coefficients,
        };
        p.check()?;
        Ok(p)
    }

    /// From sparse `([i, j], c)` terms meaning `c x^i y^j`, in any order (the host's SOS engine
    /// converts its polynomials through this). The degree is the highest total degree among
    /// the terms given (zero coefficients included); absent monomials are 0. Refuses degree
    /// above 8, non-finite coefficients and a monomial given twice.
    pub fn from_terms<I>(terms: I) -> Result<Self, PolyError>
    where
        I: IntoIterator<Item = ([u32; 2], f64)>,
    {
        let mut dense = [0.0f64; MAX_TERMS];
        let mut seen = [false; MAX_TERMS];
        let mut degree = 0u8;
        for ([i, j], c) in terms {
            let d = i.saturating_add(j);
            if d > u32::from(MAX_DEGREE) {
                return Err(PolyError::DegreeTooHigh { degree: d });
            }
            // d ≤ 8, so both fit in u8.
            let (i8_, j8_) = (i as u8, j as u8);
            let Some(k) = monomial_index(i8_, j8_) else {
                return Err(PolyError::DegreeTooHigh { degree: d });
            };
            if !c.is_finite() {
                return Err(PolyError::NonFiniteCoefficient { index: k });
            }
            match (seen.get_mut(k), dense.get_mut(k)) {
                (Some(s), Some(slot)) => {
                    if *s {
                        return Err(PolyError::DuplicateTerm {
                            exponents: [i8_, j8_],
                        });
                    }
                    *s = true;
                    *slot = c;
                }
                _ => return Err(PolyError::DegreeTooHigh { degree: d }),
            }
            if d as u8 > degree {
                degree = d as u8;
            }
        }
        let n = n_monomials(degree);
        Self::from_coefficients(degree, dense.get(..n).unwrap_or(&[]))
    }

    /// Check the invariants (degree, coefficient count, finiteness). The funnel loaders call
    /// this on every deserialised polynomial.
    pub fn check(&self) -> Result<(), PolyError> {
        if self.degree > MAX_DEGREE {
            return Err(PolyError::DegreeTooHigh {
                degree: u32::from(self.degree),
            });
        }
        let expected = n_monomials(self.degree);
        if self.coefficients.len() != expected {
            return Err(PolyError::WrongTermCount {
                degree: self.degree,
                expected,
                found: self.coefficients.len(),
            });
        }
        if let Some(index) = self.coefficients.iter().position(|c| !c.is_finite()) {
            return Err(PolyError::NonFiniteCoefficient { index });
        }
        Ok(())
    }

    /// Stored total degree.
    pub fn degree(&self) -> u8 {
        self.degree
    }

    /// Coefficients in grlex order.
    pub fn coefficients(&self) -> &[f64] {
        &self.coefficients
    }

    /// The coefficient of `x^i y^j` (0 for monomials beyond the stored degree).
    pub fn coefficient(&self, i: u8, j: u8) -> f64 {
        monomial_index(i, j)
            .and_then(|k| self.coefficients.get(k).copied())
            .unwrap_or(0.0)
    }

    /// Every stored term as `([i, j], c)`, zero coefficients included, in grlex order.
    pub fn terms(&self) -> impl Iterator<Item = ([u8; 2], f64)> + '_ {
        EXPONENTS
            .iter()
            .copied()
            .zip(self.coefficients.iter().copied())
    }

    /// `p(x, y)`.
    #[inline]
    pub fn eval(&self, x: f64, y: f64) -> f64 {
        self.eval_monomials(&Monomials::new(x, y, self.degree))
    }

    /// `p` from precomputed monomials (which must be of at least this polynomial's degree;
    /// missing monomials count as 0). Four independent accumulators for throughput.
    #[inline]
    pub fn eval_monomials(&self, m: &Monomials) -> f64 {
        let mut acc = [0.0f64; 4];
        // Monomials beyond `m`'s degree are stored as 0, so a shorter `m` reads as zeros.
        let values = m.values.get(..self.coefficients.len()).unwrap_or(&m.values);
        let mut cs = self.coefficients.chunks_exact(4);
        let mut ms = values.chunks_exact(4);
        for (c, v) in (&mut cs).zip(&mut ms) {
            for ((a, ci), vi) in acc.iter_mut().zip(c).zip(v) {
                *a += ci * vi;
            }
        }
        let mut tail = 0.0;
        for (ci, vi) in cs.remainder().iter().zip(ms.remainder()) {
            tail += ci * vi;
        }
        // Any coefficient left over beyond the monomial vector is ignored, never read out of bounds.
        let [a0, a1, a2, a3] = acc;
        ((a0 + a1) + (a2 + a3)) + tail
    }

    /// The natural interval extension over the box `x × y` (sound, possibly loose).
    pub fn eval_box_natural(&self, x: Interval, y: Interval) -> Interval {
        self.eval_interval_monomials(&IntervalMonomials::new(x, y, self.degree))
    }

    fn eval_interval_monomials(&self, m: &IntervalMonomials) -> Interval {
        let mut acc = Interval::point(0.0);
        for (c, v) in self.coefficients.iter().zip(m.values.iter()) {
            if *c != 0.0 {
                acc = acc + v.scale(*c);
            }
        }
        if self.coefficients.len() > m.values.len() {
            return Interval::ENTIRE;
        }
        acc
    }

    /// A sound enclosure of `{ p(x, y) : x ∈ X, y ∈ Y }`: the intersection of the natural
    /// extension and the mean-value form `p(c) + ∂p/∂x(X, Y)(X − c_x) + ∂p/∂y(X, Y)(Y − c_y)`
    /// (`c` the box centre), which is much tighter on the small boxes of sensor uncertainty.
    pub fn eval_box(&self, x: Interval, y: Interval) -> Interval {
        let m = IntervalMonomials::new(x, y, self.degree);
        self.eval_box_with(&m, x, y)
    }

    /// [`Poly2::eval_box`] from precomputed interval monomials of the same box (at least this
    /// polynomial's degree).
    pub fn eval_box_with(&self, m: &IntervalMonomials, x: Interval, y: Interval) -> Interval {
        let natural = self.eval_interval_monomials(m);
        if !x.is_bounded() || !y.is_bounded() {
            return natural;
        }
        let cx = midpoint(x);
        let cy = midpoint(y);
        // p(c) enclosed by evaluating on the point box (rounding accounted for).
        let pc = self.eval_interval_monomials(&IntervalMonomials::new(
            Interval::point(cx),
            Interval::point(cy),
            self.degree,
        ));
        // Gradient enclosures over the box: ∂/∂x of c x^i y^j is i c x^(i-1) y^j (scaled by c
        // and then by i, each outward-rounded, because c·i itself may round).
        let mut gx = Interval::point(0.0);
        let mut gy = Interval::point(0.0);
        for ([i, j], c) in self.terms() {
            if c == 0.0 {
                continue;
            }
            if i > 0 {
                let v = monomial_index(i - 1, j).and_then(|k| m.values.get(k).copied());
                gx = gx + v.unwrap_or(Interval::ENTIRE).scale(c).scale(f64::from(i));
            }
            if j > 0 {
                let v = monomial_index(i, j - 1).and_then(|k| m.values.get(k).copied());
                gy = gy + v.unwrap_or(Interval::ENTIRE).scale(c).scale(f64::from(j));
            }
        }
        let mean_value = pc + gx * x.add_scalar(-cx) + gy * y.add_scalar(-cy);
        natural.intersect(mean_value)
    }
}

/// A point of the box; any point works for the mean-value form, the centre is tightest.
fn midpoint(x: Interval) -> f64 {
    let c = 0.5 * x.lo() + 0.5 * x.hi();
    c.clamp(x.lo(), x.hi())
}

/// Monomial values `x^i y^j` in grlex order up to a degree, computed once and shared by every
/// polynomial evaluated at the same point.
#[derive(Debug, Clone, Copy)]
pub struct Monomials {
    values: [f64; MAX_TERMS],
    len: usize,
}

impl Monomials {
    /// All monomials of `(x, y)` of total degree ≤ `degree` (clamped to 8), row by row: the
    /// degree-d row is the degree-(d−1) row times x, plus its last entry times y (one
    /// multiplication per monomial).
    #[inline]
    pub fn new(x: f64, y: f64, degree: u8) -> Self {
        let degree = if degree > MAX_DEGREE {
            MAX_DEGREE
        } else {
            degree
        };
        let mut values = [0.0f64; MAX_TERMS];
        values[0] = 1.0;
        build_rows(&mut values, degree, |p| p * x, |p| p * y);
        Self {
            values,
            len: n_monomials(degree),
        }
    }

    /// The monomial values, grlex order.
    pub fn values(&self) -> &[f64] {
        self.values.get(..self.len).unwrap_or(&self.values)
    }
}

/// Fill grlex rows 1..=degree of `values` from row 0: row d = (row d−1)·x, then
/// (last of row d−1)·y. Never indexes out of bounds (all access through `split_at_mut`/`zip`).
#[inline(always)]
fn build_rows<T: Copy>(
    values: &mut [T; MAX_TERMS],
    degree: u8,
    times_x: impl Fn(T) -> T,
    times_y: impl Fn(T) -> T,
) {
    let mut prev_start = 0usize;
    for d in 1..=usize::from(degree) {
        let start = prev_start + d;
        let (head, tail) = values.split_at_mut(start);
        let prev = head.get(prev_start..).unwrap_or(&[]);
        let mut last = None;
        for (cur, p) in tail.iter_mut().zip(prev) {
            *cur = times_x(*p);
            last = Some(*p);
        }
        if let (Some(slot), Some(p)) = (tail.get_mut(d), last) {
            *slot = times_y(p);
        }
        prev_start = start;
    }
}

/// Interval enclosures of the monomials `X^i Y^j` over a box, grlex order.
#[derive(Debug, Clone, Copy)]
pub struct IntervalMonomials {
    values: [Interval; MAX_TERMS],
}

impl IntervalMonomials {
    /// Enclosures of every monomial of degree ≤ `degree` (clamped to 8) over `x × y`; even
    /// powers are non-negative by construction ([`Interval::powi`]). Pure powers `x^d`, `y^d`
    /// use the tight [`Interval::powi`]; mixed ones are products of those.
    pub fn new(x: Interval, y: Interval, degree: u8) -> Self {
        let degree = if degree > MAX_DEGREE {
            MAX_DEGREE
        } else {
            degree
        };
        let mut xp = [Interval::point(1.0); MAX_DEGREE as usize + 1];
        let mut yp = [Interval::point(1.0); MAX_DEGREE as usize + 1];
        for (k, (a, b)) in xp
            .iter_mut()
            .zip(yp.iter_mut())
            .enumerate()
            .skip(1)
            .take(usize::from(degree))
        {
            *a = x.powi(k as u32);
            *b = y.powi(k as u32);
        }
        let mut values = [Interval::ENTIRE; MAX_TERMS];
        let len = n_monomials(degree);
        for (v, [i, j]) in values.iter_mut().zip(EXPONENTS.iter()).take(len) {
            let (Some(a), Some(b)) = (xp.get(usize::from(*i)), yp.get(usize::from(*j))) else {
                continue;
            };
            *v = if *j == 0 {
                *a
            } else if *i == 0 {
                *b
            } else {
                *a * *b
            };
        }
        Self { values }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn grlex_order_is_the_documented_one() {
        let first: [[u8; 2]; 10] = [
            [0, 0],
            [1, 0],
            [0, 1],
            [2, 0],
            [1, 1],
            [0, 2],
            [3, 0],
            [2, 1],
            [1, 2],
            [0, 3],
        ];
        assert_eq!(&EXPONENTS[..10], &first);
        assert_eq!(EXPONENTS[44], [0, 8]);
        assert_eq!(EXPONENTS[36], [8, 0]);
        for (k, [i, j]) in EXPONENTS.iter().enumerate() {
            assert_eq!(monomial_index(*i, *j), Some(k));
        }
        assert_eq!(monomial_index(5, 4), None);
        assert_eq!(MAX_TERMS, 45);
    }

    #[test]
    fn from_terms_places_coefficients_and_evaluates() {
        // p = 1 + 2x - 3y + 0.5 x^2 y + y^4
        let p = Poly2::from_terms([
            ([0, 0], 1.0),
            ([1, 0], 2.0),
            ([0, 1], -3.0),
            ([2, 1], 0.5),
            ([0, 4], 1.0),
        ])
        .unwrap();
        assert_eq!(p.degree(), 4);
        assert_eq!(p.coefficients().len(), 15);
        assert_eq!(p.coefficient(2, 1), 0.5);
        assert_eq!(p.coefficient(1, 1), 0.0);
        let (x, y) = (0.7, -1.3);
        let exact = 1.0 + 2.0 * x - 3.0 * y + 0.5 * x * x * y + y * y * y * y;
        assert!((p.eval(x, y) - exact).abs() <= 1e-14 * exact.abs().max(1.0));
        let back: std::vec::Vec<_> = p.terms().filter(|(_, c)| *c != 0.0).collect();
        assert_eq!(
            back,
            [
                ([0, 0], 1.0),
                ([1, 0], 2.0),
                ([0, 1], -3.0),
                ([2, 1], 0.5),
                ([0, 4], 1.0)
            ]
        );
    }

    #[test]
    fn refuses_bad_input() {
        assert_eq!(
            Poly2::from_terms([([9, 0], 1.0)]),
            Err(PolyError::DegreeTooHigh { degree: 9 })
        );
        assert_eq!(
            Poly2::from_terms([([u32::MAX, 1], 1.0)]),
            Err(PolyError::DegreeTooHigh { degree: u32::MAX })
        );
        assert_eq!(
            Poly2::from_terms([([1, 0], f64::NAN)]),
            Err(PolyError::NonFiniteCoefficient { index: 1 })
        );
        assert_eq!(
            Poly2::from_terms([([1, 1], 1.0), ([1, 1], 2.0)]),
            Err(PolyError::DuplicateTerm { exponents: [1, 1] })
        );
        assert_eq!(
            Poly2::from_coefficients(1, &[1.0, 2.0]),
            Err(PolyError::WrongTermCount {
                degree: 1,
                expected: 3,
                found: 2
            })
        );
        assert_eq!(
            Poly2::from_coefficients(9, &[]),
            Err(PolyError::DegreeTooHigh { degree: 9 })
        );
        assert_eq!(
            Poly2::from_coefficients(0, &[f64::INFINITY]),
            Err(PolyError::NonFiniteCoefficient { index: 0 })
        );
    }

    fn arb_poly() -> impl Strategy<Value = Poly2> {
        (0u8..=MAX_DEGREE).prop_flat_map(|d| {
            proptest::collection::vec(-10.0f64..10.0, n_monomials(d))
                .prop_map(move |c| Poly2::from_coefficients(d, &c).unwrap())
        })
    }

    /// Reference evaluation straight from the definition, independent of `Monomials`.
    fn eval_reference(p: &Poly2, x: f64, y: f64) -> f64 {
        p.terms()
            .map(|([i, j], c)| c * x.powi(i32::from(i)) * y.powi(i32::from(j)))
            .sum()
    }

    proptest! {
        #[test]
        fn eval_matches_definition(p in arb_poly(), x in -2.0f64..2.0, y in -2.0f64..2.0) {
            let scale: f64 = p.terms().map(|([i, j], c)| (c * x.powi(i32::from(i)) * y.powi(i32::from(j))).abs()).sum();
            // Both are sums of ≤ 45 rounded products: agree to 1e-13 of the absolute sum.
            prop_assert!((p.eval(x, y) - eval_reference(&p, x, y)).abs() <= 1e-13 * scale.max(1e-300));
        }

        #[test]
        fn box_bound_contains_every_sample(
            p in arb_poly(),
            cx in -2.0f64..2.0, cy in -2.0f64..2.0, rx in 0.0f64..0.5, ry in 0.0f64..0.5,
            samples in proptest::collection::vec((0.0f64..=1.0, 0.0f64..=1.0), 16),
        ) {
            let bx = Interval::around(cx, rx);
            let by = Interval::around(cy, ry);
            let enc = p.eval_box(bx, by);
            let nat = p.eval_box_natural(bx, by);
            prop_assert!(enc.lo() >= nat.lo() && enc.hi() <= nat.hi());
            // Corners, centre and random points.
            let mut pts = std::vec![(bx.lo(), by.lo()), (bx.lo(), by.hi()), (bx.hi(), by.lo()), (bx.hi(), by.hi()), (cx, cy)];
            pts.extend(samples.iter().map(|(s, t)| (bx.lo() + s * (bx.hi() - bx.lo()), by.lo() + t * (by.hi() - by.lo()))));
            for (x, y) in pts {
                let (x, y) = (x.clamp(bx.lo(), bx.hi()), y.clamp(by.lo(), by.hi()));
                let v = p.eval(x, y);
                // The enclosure holds the exact value; the f64 evaluation differs from it by
                // rounding, bounded by 1e-13 of the absolute term sum (stated tolerance).
                let slack = 1e-13 * p.terms().map(|([i, j], c)| (c * x.powi(i32::from(i)) * y.powi(i32::from(j))).abs()).sum::<f64>();
                prop_assert!(enc.lo() - slack <= v && v <= enc.hi() + slack, "{v} not in {enc:?}");
            }
        }
    }

    #[test]
    fn mean_value_form_is_tight_on_small_boxes() {
        // x^2 - 2xy + y^2 = (x - y)^2: the natural extension suffers from dependency, the
        // mean-value form should be within O(r^2 + r) of the true range on a small box.
        let p = Poly2::from_terms([([2, 0], 1.0), ([1, 1], -2.0), ([0, 2], 1.0)]).unwrap();
        let b = Interval::around(1.0, 1e-3);
        let enc = p.eval_box(b, b);
        // True range over the box: [0, (2e-3)^2] = [0, 4e-6].
        assert!(enc.lo() <= 0.0 && enc.hi() >= 4e-6);
        assert!(enc.hi() - enc.lo() < 1e-4, "{enc:?}");
        let nat = p.eval_box_natural(b, b);
        assert!(nat.hi() - nat.lo() > enc.hi() - enc.lo());
    }
}
