//! Interval arithmetic that stays sound under IEEE-754 double rounding, for robust (box)
//! membership in the certified funnel.
//!
//! Every operation computes its end points in ordinary round-to-nearest and then widens the
//! result outward by one unit in the last place (`f64::next_down` on the lower end,
//! `f64::next_up` on the upper end). A correctly rounded result lies strictly closer to the
//! exact value than to either neighbouring double, so the widened interval always contains
//! the exact real result. Chained operations widen once per operation; the enclosure is
//! therefore valid for every real number the inputs contain, whatever the rounding did.
//!
//! NaN never escapes as a "narrow" interval: any operation that would produce a NaN end point
//! returns [`Interval::ENTIRE`] (−∞, +∞), which fails every membership test. This module must
//! never return an interval that excludes a value the exact arithmetic could produce, and never
//! panics.

// `!(a <= b)` is deliberate throughout: it is true for NaN, so NaN always fails membership.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use core::ops::{Add, Mul, Neg, Sub};

/// A closed interval `[lo, hi]` of real numbers with `lo ≤ hi` (or [`Interval::ENTIRE`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
}

/// Widen a freshly rounded lower end point outward by one ulp (no-op on −∞).
#[inline]
fn down(x: f64) -> f64 {
    x.next_down()
}

/// Widen a freshly rounded upper end point outward by one ulp (no-op on +∞).
#[inline]
fn up(x: f64) -> f64 {
    x.next_up()
}

impl Interval {
    /// The whole real line: the result of any operation that lost track of its value.
    pub const ENTIRE: Self = Self {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// The degenerate interval `[x, x]` (exact: no widening). A NaN gives [`Interval::ENTIRE`].
    #[inline]
    pub fn point(x: f64) -> Self {
        if x.is_nan() {
            Self::ENTIRE
        } else {
            Self { lo: x, hi: x }
        }
    }

    /// `[lo, hi]`; end points are taken as exact. Returns `None` if either is NaN or `lo > hi`.
    #[inline]
    pub fn new(lo: f64, hi: f64) -> Option<Self> {
        if lo.is_nan() || hi.is_nan() || lo > hi {
            None
        } else {
            Some(Self { lo, hi })
        }
    }

    /// `[centre − radius, centre + radius]`, rounded outward so the true real interval is
    /// contained. A negative or NaN radius, or a NaN centre, gives [`Interval::ENTIRE`].
    #[inline]
    pub fn around(centre: f64, radius: f64) -> Self {
        if !(radius >= 0.0) || centre.is_nan() {
            return Self::ENTIRE;
        }
        if radius == 0.0 {
            return Self::point(centre);
        }
        Self::checked(down(centre - radius), up(centre + radius))
    }

    /// Lower end point.
    #[inline]
    pub fn lo(self) -> f64 {
        self.lo
    }

    /// Upper end point.
    #[inline]
    pub fn hi(self) -> f64 {
        self.hi
    }

    /// Whether `x` lies in the interval (false for NaN).
    #[inline]
    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// Whether `0` lies in the interval.
    #[inline]
    pub fn contains_zero(self) -> bool {
        self.contains(0.0)
    }

    /// Width `hi − lo`, rounded up (+∞ for unbounded intervals).
    #[inline]
    pub fn width(self) -> f64 {
        up(self.hi - self.lo)
    }

    /// Both end points finite.
    #[inline]
    pub fn is_bounded(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// The intersection of two enclosures of the same quantity (both sound, so the overlap is
    /// too). Disjoint inputs cannot both be sound; this returns [`Interval::ENTIRE`] then rather
    /// than an empty set, so a bug upstream can only make membership fail.
    #[inline]
    pub fn intersect(self, other: Self) -> Self {
        let lo = if self.lo > other.lo {
            self.lo
        } else {
            other.lo
        };
        let hi = if self.hi < other.hi {
            self.hi
        } else {
            other.hi
        };
        if lo <= hi {
            Self { lo, hi }
        } else {
            Self::ENTIRE
        }
    }

    /// Build from computed end points, mapping NaN (e.g. ∞ − ∞, 0 · ∞) to ENTIRE.
    #[inline]
    fn checked(lo: f64, hi: f64) -> Self {
        if lo.is_nan() || hi.is_nan() {
            Self::ENTIRE
        } else {
            Self { lo, hi }
        }
    }

    /// Multiply by an exact scalar, rounded outward.
    #[inline]
    pub fn scale(self, c: f64) -> Self {
        if c.is_nan() {
            return Self::ENTIRE;
        }
        if c == 0.0 {
            // 0 · [lo, hi] = 0 exactly for bounded inputs; 0 · ∞ is undefined.
            return if self.is_bounded() {
                Self::point(0.0)
            } else {
                Self::ENTIRE
            };
        }
        let (a, b) = if c > 0.0 {
            (self.lo * c, self.hi * c)
        } else {
            (self.hi * c, self.lo * c)
        };
        Self::checked(down(a), up(b))
    }

    /// Divide by an exact strictly positive scalar, rounded outward. A non-positive or NaN
    /// divisor gives [`Interval::ENTIRE`].
    #[inline]
    pub fn div_positive(self, d: f64) -> Self {
        if !(d > 0.0) {
            return Self::ENTIRE;
        }
        Self::checked(down(self.lo / d), up(self.hi / d))
    }

    /// Add an exact scalar, rounded outward.
    #[inline]
    pub fn add_scalar(self, c: f64) -> Self {
        if c == 0.0 {
            return self;
        }
        Self::checked(down(self.lo + c), up(self.hi + c))
    }

    /// `self^n` for a small non-negative integer power, rounded outward. Even powers of an
    /// interval that contains 0 start at 0 (not at a negative product), which keeps even
    /// monomials non-negative as they really are.
    pub fn powi(self, n: u32) -> Self {
        if n == 0 {
            return Self::point(1.0);
        }
        if n == 1 {
            return self;
        }
        let a = abs_pow(self.lo, n);
        let b = abs_pow(self.hi, n);
        if n.is_multiple_of(2) {
            if self.contains_zero() {
                Self::checked(0.0, if a.hi > b.hi { a.hi } else { b.hi })
            } else if self.lo > 0.0 {
                Self::checked(a.lo, b.hi)
            } else {
                // Entirely negative: |lo| > |hi|.
                Self::checked(b.lo, a.hi)
            }
        } else {
            // Odd powers are monotone: sign(lo)·|lo|^n ≤ x^n ≤ sign(hi)·|hi|^n.
            let lo = if self.lo < 0.0 { -a.hi } else { a.lo };
            let hi = if self.hi < 0.0 { -b.lo } else { b.hi };
            Self::checked(lo, hi)
        }
    }
}

/// An enclosure of `|x|^n` (n ≥ 1) by repeated multiplication with directed (outward) steps
/// on the end points only: `lo_{k+1} = down(lo_k·|x|)`, `hi_{k+1} = up(hi_k·|x|)` (all
/// non-negative, so the order of end points never changes).
fn abs_pow(x: f64, n: u32) -> Interval {
    let a = x.abs();
    let mut lo = a;
    let mut hi = a;
    for _ in 1..n {
        lo = down(lo * a);
        hi = up(hi * a);
    }
    // |x|^n ≥ 0 exactly; next_down may have stepped below 0 from a tiny value.
    Interval::checked(if lo < 0.0 { 0.0 } else { lo }, hi)
}

impl Add for Interval {
    type Output = Self;
    #[inline]
    fn add(self, rhs: Self) -> Self {
        Self::checked(down(self.lo + rhs.lo), up(self.hi + rhs.hi))
    }
}

impl Sub for Interval {
    type Output = Self;
    #[inline]
    fn sub(self, rhs: Self) -> Self {
        Self::checked(down(self.lo - rhs.hi), up(self.hi - rhs.lo))
    }
}

impl Neg for Interval {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        // Negation is exact in IEEE-754.
        Self {
            lo: -self.hi,
            hi: -self.lo,
        }
    }
}

impl Mul for Interval {
    type Output = Self;
    #[inline]
    fn mul(self, rhs: Self) -> Self {
        let p = [
            self.lo * rhs.lo,
            self.lo * rhs.hi,
            self.hi * rhs.lo,
            self.hi * rhs.hi,
        ];
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for v in p {
            if v.is_nan() {
                // 0 · ∞: the product set is not bounded by the end-point products.
                return Self::ENTIRE;
            }
            if v < lo {
                lo = v;
            }
            if v > hi {
                hi = v;
            }
        }
        Self::checked(down(lo), up(hi))
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn point_and_new() {
        assert_eq!(Interval::point(2.0).lo(), 2.0);
        assert_eq!(Interval::point(f64::NAN), Interval::ENTIRE);
        assert!(Interval::new(1.0, 0.0).is_none());
        assert!(Interval::new(f64::NAN, 0.0).is_none());
        assert!(Interval::new(0.0, 1.0).is_some());
    }

    #[test]
    fn outward_rounding_contains_exact_tenth_sum() {
        // 0.1 + 0.2 is not exactly representable; the exact sum of the two doubles must lie
        // inside the widened result, and the result is strictly wider than a point.
        let s = Interval::point(0.1) + Interval::point(0.2);
        assert!(s.lo() < s.hi());
        assert!(s.contains(0.1 + 0.2));
        // The exact sum 0.3000000000000000166… lies above the double nearest 0.3.
        assert!(s.lo() <= 0.3 && 0.3 < s.hi());
    }

    #[test]
    fn even_power_of_interval_across_zero_starts_at_zero() {
        let x = Interval::new(-2.0, 1.0).unwrap();
        let sq = x.powi(2);
        assert_eq!(sq.lo(), 0.0);
        assert!(sq.hi() >= 4.0 && sq.hi() < 4.0 + 1e-12);
        let neg = Interval::new(-3.0, -2.0).unwrap().powi(2);
        assert!(neg.lo() <= 4.0 && neg.lo() > 4.0 - 1e-12);
        assert!(neg.hi() >= 9.0);
        let cube = Interval::new(-3.0, -2.0).unwrap().powi(3);
        assert!(cube.lo() <= -27.0 && cube.hi() >= -8.0 && cube.hi() < -8.0 + 1e-12);
    }

    #[test]
    fn nan_producing_operations_give_entire() {
        let inf = Interval::new(0.0, f64::INFINITY).unwrap();
        assert_eq!(inf.scale(0.0), Interval::ENTIRE);
        let z = Interval::point(0.0);
        let whole = Interval::new(f64::NEG_INFINITY, f64::INFINITY).unwrap();
        assert_eq!(z * whole, Interval::ENTIRE);
        assert_eq!(Interval::point(1.0).div_positive(0.0), Interval::ENTIRE);
        assert_eq!(Interval::around(0.0, f64::NAN), Interval::ENTIRE);
        assert_eq!(Interval::around(0.0, -1.0), Interval::ENTIRE);
    }

    #[test]
    fn intersect_keeps_overlap() {
        let a = Interval::new(0.0, 2.0).unwrap();
        let b = Interval::new(1.0, 3.0).unwrap();
        assert_eq!(a.intersect(b), Interval::new(1.0, 2.0).unwrap());
        let c = Interval::new(5.0, 6.0).unwrap();
        assert_eq!(a.intersect(c), Interval::ENTIRE);
    }

    fn interval_and_member() -> impl Strategy<Value = (Interval, f64)> {
        (-1e3f64..1e3, 0.0f64..10.0, 0.0f64..=1.0).prop_map(|(c, r, t)| {
            let iv = Interval::around(c, r);
            let x = iv.lo() + t * (iv.hi() - iv.lo());
            (iv, x.clamp(iv.lo(), iv.hi()))
        })
    }

    proptest! {
        // Soundness of each operation: the result encloses the f64 result of the same
        // operation on members (which differs from the exact result by at most half an ulp;
        // the enclosure contains the exact one, so it contains the rounded one too unless the
        // rounded one sits exactly on the boundary, which `contains` accepts).
        #[test]
        fn ops_enclose_sampled_values((a, x) in interval_and_member(), (b, y) in interval_and_member(), c in -10.0f64..10.0, n in 0u32..9) {
            prop_assert!((a + b).contains(x + y));
            prop_assert!((a - b).contains(x - y));
            prop_assert!((a * b).contains(x * y));
            prop_assert!((-a).contains(-x));
            prop_assert!(a.scale(c).contains(x * c));
            prop_assert!(a.add_scalar(c).contains(x + c));
            prop_assert!(a.powi(n).contains(x.powi(n as i32)));
            if c > 0.0 {
                prop_assert!(a.div_positive(c).contains(x / c));
            }
        }
    }
}
