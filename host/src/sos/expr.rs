//! Decision variables, affine expressions in them, and polynomials whose coefficients are
//! such expressions.
//!
//! Indeterminates (the x of p(x)) are polynomial variables of [`crate::poly`]; decision
//! variables are the unknown scalars of a program. The two never mix: a [`PolyExpr`] is a
//! polynomial in the indeterminates whose coefficients are affine in decision variables, and
//! products of two decision-dependent polynomials are deliberately not offered (they would be
//! bilinear, which a convex program cannot express).

use std::collections::BTreeMap;
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

use crate::poly::{MAX_VARS, Monomial, Poly};

/// A scalar decision variable of one [`crate::sos::Program`] (its index there).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct DecisionVar(pub(crate) usize);

impl DecisionVar {
    /// Position of the variable in the program's solution vector.
    pub fn index(self) -> usize {
        self.0
    }
}

/// c + Σ a_k v_k: an affine expression in decision variables (terms sorted, merged,
/// without exact zeros).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinExpr {
    constant: f64,
    terms: Vec<(DecisionVar, f64)>,
}

impl LinExpr {
    /// The constant c.
    pub fn constant(c: f64) -> Self {
        LinExpr {
            constant: c,
            terms: Vec::new(),
        }
    }

    /// 1·v.
    pub fn var(v: DecisionVar) -> Self {
        Self::term(v, 1.0)
    }

    /// a·v.
    pub fn term(v: DecisionVar, a: f64) -> Self {
        LinExpr {
            constant: 0.0,
            terms: if a == 0.0 { Vec::new() } else { vec![(v, a)] },
        }
    }

    /// c + Σ a_k v_k from terms in any order (repeated variables are added, exact zeros
    /// dropped): one sort instead of a merge per term.
    pub fn from_terms(constant: f64, mut terms: Vec<(DecisionVar, f64)>) -> Self {
        terms.sort_by_key(|t| t.0);
        let mut merged: Vec<(DecisionVar, f64)> = Vec::with_capacity(terms.len());
        for (v, c) in terms {
            match merged.last_mut() {
                Some(last) if last.0 == v => last.1 += c,
                _ => merged.push((v, c)),
            }
        }
        merged.retain(|t| t.1 != 0.0);
        LinExpr {
            constant,
            terms: merged,
        }
    }

    /// The constant part.
    pub fn constant_part(&self) -> f64 {
        self.constant
    }

    /// The (variable, coefficient) terms, sorted by variable.
    pub fn terms(&self) -> &[(DecisionVar, f64)] {
        &self.terms
    }

    /// Whether the expression is identically zero (no constant, no terms).
    pub fn is_zero(&self) -> bool {
        self.constant == 0.0 && self.terms.is_empty()
    }

    /// Whether the expression does not depend on any decision variable.
    pub fn is_constant(&self) -> bool {
        self.terms.is_empty()
    }

    /// a·self.
    pub fn scale(&self, a: f64) -> LinExpr {
        if a == 0.0 {
            return LinExpr::default();
        }
        LinExpr {
            constant: self.constant * a,
            terms: self
                .terms
                .iter()
                .map(|&(v, c)| (v, c * a))
                .filter(|&(_, c)| c != 0.0)
                .collect(),
        }
    }

    /// self += a·other, merging sorted term lists.
    pub fn add_scaled(&mut self, other: &LinExpr, a: f64) {
        if a == 0.0 {
            return;
        }
        self.constant += a * other.constant;
        if other.terms.is_empty() {
            return;
        }
        let mut merged = Vec::with_capacity(self.terms.len() + other.terms.len());
        let (mut i, mut j) = (0, 0);
        while i < self.terms.len() || j < other.terms.len() {
            let take_left = j >= other.terms.len()
                || (i < self.terms.len() && self.terms[i].0 < other.terms[j].0);
            let take_right = i >= self.terms.len()
                || (j < other.terms.len() && other.terms[j].0 < self.terms[i].0);
            if take_left {
                merged.push(self.terms[i]);
                i += 1;
            } else if take_right {
                merged.push((other.terms[j].0, a * other.terms[j].1));
                j += 1;
            } else {
                let c = self.terms[i].1 + a * other.terms[j].1;
                if c != 0.0 {
                    merged.push((self.terms[i].0, c));
                }
                i += 1;
                j += 1;
            }
        }
        self.terms = merged;
    }

    /// The value at the decision values `x` (indexed by [`DecisionVar::index`]; missing
    /// values count as NaN so that a wrong vector never passes silently).
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant
            + self
                .terms
                .iter()
                .map(|&(v, c)| c * x.get(v.0).copied().unwrap_or(f64::NAN))
                .sum::<f64>()
    }

    /// Σ |terms| at `x`: the magnitude that bounds the rounding error of [`LinExpr::eval`].
    pub fn eval_magnitude(&self, x: &[f64]) -> f64 {
        self.constant.abs()
            + self
                .terms
                .iter()
                .map(|&(v, c)| (c * x.get(v.0).copied().unwrap_or(f64::NAN)).abs())
                .sum::<f64>()
    }
}

impl From<f64> for LinExpr {
    fn from(c: f64) -> Self {
        LinExpr::constant(c)
    }
}

impl From<DecisionVar> for LinExpr {
    fn from(v: DecisionVar) -> Self {
        LinExpr::var(v)
    }
}

impl AddAssign<&LinExpr> for LinExpr {
    fn add_assign(&mut self, rhs: &LinExpr) {
        self.add_scaled(rhs, 1.0);
    }
}

impl SubAssign<&LinExpr> for LinExpr {
    fn sub_assign(&mut self, rhs: &LinExpr) {
        self.add_scaled(rhs, -1.0);
    }
}

impl Add<&LinExpr> for &LinExpr {
    type Output = LinExpr;
    fn add(self, rhs: &LinExpr) -> LinExpr {
        let mut out = self.clone();
        out += rhs;
        out
    }
}

impl Sub<&LinExpr> for &LinExpr {
    type Output = LinExpr;
    fn sub(self, rhs: &LinExpr) -> LinExpr {
        let mut out = self.clone();
        out -= rhs;
        out
    }
}

impl Add for LinExpr {
    type Output = LinExpr;
    fn add(mut self, rhs: LinExpr) -> LinExpr {
        self += &rhs;
        self
    }
}

impl Sub for LinExpr {
    type Output = LinExpr;
    fn sub(mut self, rhs: LinExpr) -> LinExpr {
        self -= &rhs;
        self
    }
}

impl Neg for LinExpr {
    type Output = LinExpr;
    fn neg(self) -> LinExpr {
        self.scale(-1.0)
    }
}

impl Mul<f64> for LinExpr {
    type Output = LinExpr;
    fn mul(self, rhs: f64) -> LinExpr {
        self.scale(rhs)
    }
}

/// A polynomial in the indeterminates whose coefficients are affine in decision variables.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PolyExpr {
    nvars: usize,
    terms: BTreeMap<Monomial, LinExpr>,
}

impl PolyExpr {
    /// The zero polynomial in `nvars` indeterminates.
    pub fn zero(nvars: usize) -> Self {
        PolyExpr {
            nvars: nvars.min(MAX_VARS),
            terms: BTreeMap::new(),
        }
    }

    /// A fixed polynomial (no decision variables).
    pub fn from_poly(p: &Poly) -> Self {
        let mut out = PolyExpr::zero(p.nvars());
        for (m, c) in p.terms() {
            out.add_term(*m, &LinExpr::constant(c));
        }
        out
    }

    /// The constant polynomial whose value is the affine expression `e` (e.g. a level ρ).
    pub fn from_lin(nvars: usize, e: &LinExpr) -> Self {
        let mut out = PolyExpr::zero(nvars);
        out.add_term(Monomial::ONE, e);
        out
    }

    /// Number of indeterminates.
    pub fn nvars(&self) -> usize {
        self.nvars
    }

    /// Adds e·x^α.
    pub fn add_term(&mut self, m: Monomial, e: &LinExpr) {
        if e.is_zero() {
            return;
        }
        self.nvars = self.nvars.max(m.used_vars());
        let entry = self.terms.entry(m).or_default();
        *entry += e;
        if entry.is_zero() {
            self.terms.remove(&m);
        }
    }

    /// Terms in the fixed monomial order.
    pub fn terms(&self) -> impl Iterator<Item = (&Monomial, &LinExpr)> + '_ {
        self.terms.iter()
    }

    /// Coefficient of x^α.
    pub fn coeff(&self, m: &Monomial) -> LinExpr {
        self.terms.get(m).cloned().unwrap_or_default()
    }

    /// Monomials whose coefficient is not identically zero (the structural support).
    pub fn support(&self) -> impl Iterator<Item = &Monomial> + '_ {
        self.terms.keys()
    }

    /// Total degree of the structural support.
    pub fn degree(&self) -> u32 {
        self.terms.keys().map(Monomial::degree).max().unwrap_or(0)
    }

    /// Whether the polynomial is structurally zero.
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    /// a·self.
    pub fn scale(&self, a: f64) -> PolyExpr {
        let mut out = PolyExpr::zero(self.nvars);
        for (m, e) in &self.terms {
            out.add_term(*m, &e.scale(a));
        }
        out
    }

    /// self · p for a fixed polynomial p (the product that stays affine in the decisions).
    ///
    /// # Panics
    /// On exponent overflow (degrees above 255; see [`Monomial::mul`]).
    pub fn mul_poly(&self, p: &Poly) -> PolyExpr {
        // gather every contribution per monomial, merge once
        let mut acc: std::collections::HashMap<Monomial, (f64, Vec<(DecisionVar, f64)>)> =
            std::collections::HashMap::new();
        for (mp, cp) in p.terms() {
            for (m, e) in &self.terms {
                let entry = acc.entry(m.mul(mp)).or_default();
                entry.0 += e.constant * cp;
                entry.1.extend(e.terms.iter().map(|&(v, c)| (v, c * cp)));
            }
        }
        let mut out = PolyExpr::zero(self.nvars.max(p.nvars()));
        for (m, (c0, terms)) in acc {
            out.add_term(m, &LinExpr::from_terms(c0, terms));
        }
        out
    }

    /// ∂/∂x_i (still affine in the decisions).
    pub fn derivative(&self, i: usize) -> PolyExpr {
        let mut out = PolyExpr::zero(self.nvars);
        for (m, e) in &self.terms {
            if let Some((k, dm)) = m.derivative(i) {
                out.add_term(dm, &e.scale(f64::from(k)));
            }
        }
        out
    }

    /// ∇p · f for a fixed vector field f: the derivative along the flow of a decision
    /// polynomial (e.g. V̇ of an unknown V), affine in the decisions.
    pub fn lie_derivative(&self, field: &[Poly]) -> PolyExpr {
        let mut out = PolyExpr::zero(self.nvars);
        for (i, fi) in field.iter().enumerate().take(self.nvars) {
            let d = self.derivative(i);
            if !d.is_zero() {
                out += &d.mul_poly(fi);
            }
        }
        out
    }

    /// The value at the point `x` of the indeterminates: an affine expression in the
    /// decisions (e.g. for V(x0) = 0 or a sample constraint).
    pub fn eval_point(&self, x: &[f64]) -> LinExpr {
        let mut out = LinExpr::default();
        for (m, e) in &self.terms {
            out.add_scaled(e, m.eval(x));
        }
        out
    }

    /// The fixed polynomial obtained at the decision values `x`.
    pub fn eval(&self, x: &[f64]) -> Poly {
        Poly::from_terms(self.nvars, self.terms.iter().map(|(m, e)| (*m, e.eval(x))))
    }
}

impl From<&Poly> for PolyExpr {
    fn from(p: &Poly) -> Self {
        PolyExpr::from_poly(p)
    }
}

impl AddAssign<&PolyExpr> for PolyExpr {
    fn add_assign(&mut self, rhs: &PolyExpr) {
        self.nvars = self.nvars.max(rhs.nvars);
        for (m, e) in &rhs.terms {
            self.add_term(*m, e);
        }
    }
}

impl SubAssign<&PolyExpr> for PolyExpr {
    fn sub_assign(&mut self, rhs: &PolyExpr) {
        self.nvars = self.nvars.max(rhs.nvars);
        for (m, e) in &rhs.terms {
            self.add_term(*m, &e.scale(-1.0));
        }
    }
}

impl AddAssign<&Poly> for PolyExpr {
    fn add_assign(&mut self, rhs: &Poly) {
        *self += &PolyExpr::from_poly(rhs);
    }
}

impl SubAssign<&Poly> for PolyExpr {
    fn sub_assign(&mut self, rhs: &Poly) {
        *self -= &PolyExpr::from_poly(rhs);
    }
}

impl Add<&PolyExpr> for &PolyExpr {
    type Output = PolyExpr;
    fn add(self, rhs: &PolyExpr) -> PolyExpr {
        let mut out = self.clone();
        out += rhs;
        out
    }
}

impl Sub<&PolyExpr> for &PolyExpr {
    type Output = PolyExpr;
    fn sub(self, rhs: &PolyExpr) -> PolyExpr {
        let mut out = self.clone();
        out -= rhs;
        out
    }
}

impl Add<&Poly> for &PolyExpr {
    type Output = PolyExpr;
    fn add(self, rhs: &Poly) -> PolyExpr {
        let mut out = self.clone();
        out += rhs;
        out
    }
}

impl Sub<&Poly> for &PolyExpr {
    type Output = PolyExpr;
    fn sub(self, rhs: &Poly) -> PolyExpr {
        let mut out = self.clone();
        out -= rhs;
        out
    }
}

impl Mul<&Poly> for &PolyExpr {
    type Output = PolyExpr;
    fn mul(self, rhs: &Poly) -> PolyExpr {
        self.mul_poly(rhs)
    }
}

impl Mul<&PolyExpr> for &Poly {
    type Output = PolyExpr;
    fn mul(self, rhs: &PolyExpr) -> PolyExpr {
        rhs.mul_poly(self)
    }
}

impl Neg for &PolyExpr {
    type Output = PolyExpr;
    fn neg(self) -> PolyExpr {
        self.scale(-1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lin_expr_merges_and_cancels() {
        let (a, b, c) = (DecisionVar(0), DecisionVar(1), DecisionVar(2));
        let e1 = LinExpr::term(a, 1.0) + LinExpr::term(c, 2.0) + LinExpr::constant(1.0);
        let e2 = LinExpr::term(b, 3.0) + LinExpr::term(c, -2.0);
        let s = &e1 + &e2;
        assert_eq!(s.terms(), &[(a, 1.0), (b, 3.0)]);
        assert_eq!(s.eval(&[1.0, 2.0, 100.0]), 1.0 + 1.0 + 6.0);
    }

    #[test]
    fn from_terms_sorts_merges_and_drops_zeros() {
        let (a, b, c) = (DecisionVar(0), DecisionVar(1), DecisionVar(2));
        let e = LinExpr::from_terms(1.5, vec![(c, 1.0), (a, 2.0), (c, -1.0), (b, 0.5), (a, 1.0)]);
        assert_eq!(e.terms(), &[(a, 3.0), (b, 0.5)]);
        assert_eq!(e.constant_part(), 1.5);
    }

    #[test]
    fn lie_derivative_of_a_decision_polynomial() {
        // V = a x² + b x⁴ with decisions a, b; f = −x + x³: V̇ = 2a(−x² + x⁴) + 4b(−x⁴ + x⁶)
        let (a, b) = (DecisionVar(0), DecisionVar(1));
        let mut v = PolyExpr::zero(1);
        v.add_term(Monomial::new(&[2]).unwrap(), &LinExpr::var(a));
        v.add_term(Monomial::new(&[4]).unwrap(), &LinExpr::var(b));
        let f = &Poly::var(1, 0).pow(3) - &Poly::var(1, 0);
        let vdot = v.lie_derivative(std::slice::from_ref(&f));
        let (av, bv) = (1.5, -0.25);
        let fixed = Poly::from_terms(
            1,
            [
                (Monomial::new(&[2]).unwrap(), av),
                (Monomial::new(&[4]).unwrap(), bv),
            ],
        );
        assert_eq!(vdot.eval(&[av, bv]), fixed.lie_derivative(&[f]));
        // V(2) = 4a + 16b
        assert_eq!(v.eval_point(&[2.0]).eval(&[av, bv]), 4.0 * av + 16.0 * bv);
    }

    #[test]
    fn poly_expr_times_fixed_poly() {
        // (v·x) * (1 + x) = v x + v x²
        let v = DecisionVar(0);
        let mut e = PolyExpr::zero(1);
        e.add_term(Monomial::var(0).unwrap(), &LinExpr::var(v));
        let p = &Poly::constant(1, 1.0) + &Poly::var(1, 0);
        let q = e.mul_poly(&p);
        assert_eq!(
            q.eval(&[3.0]),
            (&Poly::var(1, 0) + &Poly::var(1, 0).pow(2)).scale(3.0)
        );
    }
}
