//! Monomials x^α in up to [`MAX_VARS`] indeterminates and their fixed order.
//!
//! The order is graded lexicographic with x1 > x2 > …: by total degree ascending, then by
//! exponent vector lexicographically *descending* (n = 2: 1, x, y, x², xy, y², x³, x²y, …).
//! It is the order of the dense form in `perch_shared::poly` and must never change: the
//! funnel artifact and the firmware index coefficients by it.

use std::cmp::Ordering;
use std::fmt;

/// Largest number of indeterminates a monomial can carry.
pub const MAX_VARS: usize = 8;

/// A monomial x1^α1 ⋯ xn^αn, stored as a fixed-size exponent array (unused slots are 0).
///
/// Equality and hashing are on the exponents only, so a monomial does not know how many
/// indeterminates its polynomial has: trailing zero exponents are the same monomial.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Monomial {
    exps: [u8; MAX_VARS],
}

/// x^e by binary exponentiation: the products of compiler-rt's `__powidf2` (which
/// `f64::powi` calls for a run-time exponent) in the same order, so the same bits, without
/// the call. `Monomial::eval` is the inner loop of every grid evaluation of a polynomial.
#[inline]
pub(crate) fn pow_u8(mut a: f64, mut e: u8) -> f64 {
    let mut r = 1.0;
    loop {
        if e & 1 == 1 {
            r *= a;
        }
        e >>= 1;
        if e == 0 {
            return r;
        }
        a *= a;
    }
}

/// The powers x_i^e (e < [`PowerTable::CACHED`]) of one point, each computed once on first use.
pub(crate) struct PowerTable {
    powers: [[f64; PowerTable::CACHED]; MAX_VARS],
    filled: [u16; MAX_VARS],
}

impl PowerTable {
    /// Exponents below this are cached; larger ones are computed at each use.
    const CACHED: usize = 16;

    /// An empty table.
    pub(crate) fn new() -> Self {
        Self {
            powers: [[0.0; Self::CACHED]; MAX_VARS],
            filled: [0; MAX_VARS],
        }
    }

    #[inline]
    fn get(&mut self, i: usize, e: u8, x_i: impl Fn() -> f64) -> f64 {
        let k = usize::from(e);
        if k >= Self::CACHED {
            return pow_u8(x_i(), e);
        }
        if self.filled[i] & (1 << k) == 0 {
            self.powers[i][k] = pow_u8(x_i(), e);
            self.filled[i] |= 1 << k;
        }
        self.powers[i][k]
    }
}

impl Monomial {
    /// The constant monomial 1.
    pub const ONE: Monomial = Monomial {
        exps: [0; MAX_VARS],
    };

    /// A monomial from its exponents; `None` if there are more than [`MAX_VARS`].
    pub fn new(exponents: &[u8]) -> Option<Self> {
        if exponents.len() > MAX_VARS {
            return None;
        }
        let mut exps = [0u8; MAX_VARS];
        exps[..exponents.len()].copy_from_slice(exponents);
        Some(Monomial { exps })
    }

    /// The indeterminate x_i as a monomial; `None` if `i ≥ MAX_VARS`.
    pub fn var(i: usize) -> Option<Self> {
        let mut exps = [0u8; MAX_VARS];
        *exps.get_mut(i)? = 1;
        Some(Monomial { exps })
    }

    /// Exponent of x_i (0 for i beyond the stored range).
    pub fn exponent(&self, i: usize) -> u8 {
        self.exps.get(i).copied().unwrap_or(0)
    }

    /// All [`MAX_VARS`] exponents.
    pub fn exponents(&self) -> &[u8; MAX_VARS] {
        &self.exps
    }

    /// Total degree |α|.
    pub fn degree(&self) -> u32 {
        self.exps.iter().map(|&e| u32::from(e)).sum()
    }

    /// Number of the highest indeterminate that occurs, plus one (0 for the constant).
    pub fn used_vars(&self) -> usize {
        self.exps.iter().rposition(|&e| e != 0).map_or(0, |i| i + 1)
    }

    /// Product x^α x^β; `None` if an exponent would exceed 255.
    pub fn checked_mul(&self, other: &Monomial) -> Option<Monomial> {
        let mut exps = [0u8; MAX_VARS];
        for (k, slot) in exps.iter_mut().enumerate() {
            *slot = self.exps[k].checked_add(other.exps[k])?;
        }
        Some(Monomial { exps })
    }

    /// Product x^α x^β.
    ///
    /// # Panics
    /// If an exponent would exceed 255: far beyond any degree this crate handles; user input
    /// is bounded before it gets here (see [`crate::poly::parse`]).
    pub fn mul(&self, other: &Monomial) -> Monomial {
        self.checked_mul(other)
            .unwrap_or_else(|| panic!("monomial exponent overflow in {self:?} * {other:?}"))
    }

    /// ∂/∂x_i: the coefficient α_i and the monomial with α_i − 1; `None` if α_i = 0.
    pub fn derivative(&self, i: usize) -> Option<(u8, Monomial)> {
        let e = *self.exps.get(i)?;
        if e == 0 {
            return None;
        }
        let mut m = *self;
        m.exps[i] = e - 1;
        Some((e, m))
    }

    /// Whether every exponent is even (so the monomial is a square).
    pub fn is_even(&self) -> bool {
        self.exps.iter().all(|e| e % 2 == 0)
    }

    /// Half of an even monomial; `None` if some exponent is odd.
    pub fn half(&self) -> Option<Monomial> {
        if !self.is_even() {
            return None;
        }
        let mut m = *self;
        for e in m.exps.iter_mut() {
            *e /= 2;
        }
        Some(m)
    }

    /// x^α evaluated at `x` (indeterminates beyond `x.len()` count as 1 only if unused).
    pub fn eval(&self, x: &[f64]) -> f64 {
        let mut v = 1.0;
        for (i, &e) in self.exps.iter().enumerate() {
            if e != 0 {
                v *= pow_u8(x.get(i).copied().unwrap_or(0.0), e);
            }
        }
        v
    }

    /// x^α with each power x_i^e taken from `powers` (filled on first use by the same
    /// `pow_u8` as [`Monomial::eval`], so the same bits): a polynomial's terms share the powers
    /// of one point instead of recomputing them per term.
    #[inline]
    pub(crate) fn eval_with(&self, x: &[f64], powers: &mut PowerTable) -> f64 {
        let mut v = 1.0;
        for (i, &e) in self.exps.iter().enumerate() {
            if e != 0 {
                v *= powers.get(i, e, || x.get(i).copied().unwrap_or(0.0));
            }
        }
        v
    }

    /// Every monomial in `nvars` indeterminates with total degree in `min_degree..=max_degree`,
    /// in the fixed graded lexicographic order.
    pub fn all(nvars: usize, min_degree: u32, max_degree: u32) -> Vec<Monomial> {
        let nvars = nvars.min(MAX_VARS);
        let mut out = Vec::new();
        for d in min_degree..=max_degree {
            let mut exps = [0u8; MAX_VARS];
            push_degree(nvars, 0, d, &mut exps, &mut out);
        }
        out
    }

    /// Number of monomials of total degree exactly `degree` in `nvars` indeterminates.
    pub fn count_of_degree(nvars: usize, degree: u32) -> usize {
        if nvars == 0 {
            return usize::from(degree == 0);
        }
        // binomial(degree + nvars - 1, nvars - 1)
        let (n, k) = (degree as usize + nvars - 1, nvars - 1);
        let mut c = 1usize;
        for i in 0..k {
            c = c * (n - i) / (i + 1);
        }
        c
    }
}

/// Appends all monomials of total degree `remaining` in indeterminates `var..nvars`, with the
/// earlier exponents fixed in `exps`, in lexicographically descending order.
fn push_degree(
    nvars: usize,
    var: usize,
    remaining: u32,
    exps: &mut [u8; MAX_VARS],
    out: &mut Vec<Monomial>,
) {
    if nvars == 0 {
        if remaining == 0 {
            out.push(Monomial::ONE);
        }
        return;
    }
    if var + 1 == nvars {
        let Ok(e) = u8::try_from(remaining) else {
            return;
        };
        exps[var] = e;
        out.push(Monomial { exps: *exps });
        exps[var] = 0;
        return;
    }
    for e in (0..=remaining.min(255)).rev() {
        exps[var] = e as u8;
        push_degree(nvars, var + 1, remaining - e, exps, out);
    }
    exps[var] = 0;
}

impl Ord for Monomial {
    /// Graded lexicographic: total degree ascending, then exponents lexicographically
    /// descending (the monomial with the larger power of x1 comes first).
    fn cmp(&self, other: &Self) -> Ordering {
        self.degree()
            .cmp(&other.degree())
            .then_with(|| other.exps.cmp(&self.exps))
    }
}

impl PartialOrd for Monomial {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl fmt::Debug for Monomial {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.used_vars();
        write!(f, "x^{:?}", &self.exps[..n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(e: &[u8]) -> Monomial {
        Monomial::new(e).unwrap()
    }

    #[test]
    fn pow_u8_has_the_bits_of_powi() {
        // Exact equality (no tolerance): pow_u8 exists to give powi's bits without the call,
        // so areas and levels computed through Monomial::eval do not move.
        let xs = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.3,
            -0.7,
            1.1,
            -2.9,
            1e-3,
            7.5e2,
            1e150,
            f64::NAN,
        ];
        for &x in &xs {
            for e in 0..=u8::MAX {
                let (a, b) = (pow_u8(x, e), x.powi(i32::from(e)));
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "{x}^{e}"
                );
            }
        }
    }

    #[test]
    fn order_matches_the_shared_dense_form() {
        // n = 2: 1, x, y, x², xy, y², x³, x²y, xy², y³
        let expected = [
            m(&[0, 0]),
            m(&[1, 0]),
            m(&[0, 1]),
            m(&[2, 0]),
            m(&[1, 1]),
            m(&[0, 2]),
            m(&[3, 0]),
            m(&[2, 1]),
            m(&[1, 2]),
            m(&[0, 3]),
        ];
        assert_eq!(Monomial::all(2, 0, 3), expected);
        let mut sorted = expected.to_vec();
        sorted.reverse();
        sorted.sort();
        assert_eq!(sorted, expected);
    }

    #[test]
    fn counts_match_binomials() {
        for n in 1..=6 {
            for d in 0..=8 {
                assert_eq!(
                    Monomial::all(n, d, d).len(),
                    Monomial::count_of_degree(n, d)
                );
            }
        }
        assert_eq!(Monomial::all(2, 0, 8).len(), 45);
        assert_eq!(Monomial::all(6, 0, 8).len(), 3003);
    }

    #[test]
    fn three_variable_order() {
        let got = Monomial::all(3, 2, 2);
        let expected = [
            m(&[2, 0, 0]),
            m(&[1, 1, 0]),
            m(&[1, 0, 1]),
            m(&[0, 2, 0]),
            m(&[0, 1, 1]),
            m(&[0, 0, 2]),
        ];
        assert_eq!(got, expected);
    }
}
