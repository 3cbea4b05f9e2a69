//! Sparse multivariate polynomials with f64 coefficients, in the fixed monomial order.

use std::collections::BTreeMap;
use std::fmt;
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

use nalgebra::{DMatrix, DVector};

use super::monomial::{MAX_VARS, Monomial, PowerTable};

/// A polynomial in `nvars` indeterminates x1..xn with f64 coefficients.
///
/// Terms are kept in the fixed graded lexicographic order; exact zeros are never stored.
/// Arithmetic between polynomials with different `nvars` is defined (the result has the
/// larger count: an indeterminate that does not occur is just absent).
#[derive(Clone, PartialEq, Default)]
pub struct Poly {
    nvars: usize,
    terms: BTreeMap<Monomial, f64>,
}

impl Poly {
    /// The zero polynomial in `nvars` indeterminates (clamped to [`MAX_VARS`]).
    pub fn zero(nvars: usize) -> Self {
        Poly {
            nvars: nvars.min(MAX_VARS),
            terms: BTreeMap::new(),
        }
    }

    /// The constant `c`.
    pub fn constant(nvars: usize, c: f64) -> Self {
        Self::from_terms(nvars, [(Monomial::ONE, c)])
    }

    /// The indeterminate x_i (0-based); the zero polynomial if `i ≥ nvars`.
    pub fn var(nvars: usize, i: usize) -> Self {
        match Monomial::var(i) {
            Some(m) if i < nvars => Self::from_terms(nvars, [(m, 1.0)]),
            _ => Self::zero(nvars),
        }
    }

    /// c·x^α.
    pub fn monomial(nvars: usize, m: Monomial, c: f64) -> Self {
        Self::from_terms(nvars, [(m, c)])
    }

    /// A polynomial from (monomial, coefficient) pairs; repeated monomials are added.
    /// The indeterminate count grows to cover every monomial given.
    pub fn from_terms(nvars: usize, terms: impl IntoIterator<Item = (Monomial, f64)>) -> Self {
        let mut p = Self::zero(nvars);
        for (m, c) in terms {
            p.nvars = p.nvars.max(m.used_vars());
            p.add_term(m, c);
        }
        p
    }

    /// The quadratic form (x − x0)' P (x − x0) for a square `P` (symmetrised).
    pub fn quadratic_form(p: &DMatrix<f64>, x0: &[f64]) -> Self {
        let n = p.nrows().min(p.ncols()).min(MAX_VARS);
        let shifted: Vec<Poly> = (0..n)
            .map(|i| Poly::var(n, i) - Poly::constant(n, x0.get(i).copied().unwrap_or(0.0)))
            .collect();
        let mut out = Poly::zero(n);
        for i in 0..n {
            for j in 0..n {
                let pij = 0.5 * (p[(i, j)] + p[(j, i)]);
                if pij != 0.0 {
                    out += &(&shifted[i] * &shifted[j]).scale(pij);
                }
            }
        }
        out
    }

    /// Number of indeterminates.
    pub fn nvars(&self) -> usize {
        self.nvars
    }

    /// Adds c·x^α in place (dropping the term if it cancels exactly).
    pub fn add_term(&mut self, m: Monomial, c: f64) {
        if c == 0.0 {
            return;
        }
        self.nvars = self.nvars.max(m.used_vars());
        let entry = self.terms.entry(m).or_insert(0.0);
        *entry += c;
        if *entry == 0.0 {
            self.terms.remove(&m);
        }
    }

    /// Terms in the fixed order.
    pub fn terms(&self) -> impl Iterator<Item = (&Monomial, f64)> + '_ {
        self.terms.iter().map(|(m, &c)| (m, c))
    }

    /// Number of non-zero terms.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Whether there are no terms (the zero polynomial).
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Whether this is the zero polynomial.
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }

    /// Coefficient of x^α (0 if absent).
    pub fn coeff(&self, m: &Monomial) -> f64 {
        self.terms.get(m).copied().unwrap_or(0.0)
    }

    /// Total degree (0 for the zero polynomial).
    pub fn degree(&self) -> u32 {
        self.terms.keys().map(Monomial::degree).max().unwrap_or(0)
    }

    /// Smallest total degree of a term (0 for the zero polynomial).
    pub fn min_degree(&self) -> u32 {
        self.terms.keys().map(Monomial::degree).min().unwrap_or(0)
    }

    /// Largest absolute coefficient (0 for the zero polynomial).
    pub fn max_abs_coeff(&self) -> f64 {
        self.terms.values().fold(0.0, |a, c| a.max(c.abs()))
    }

    /// c·p.
    pub fn scale(&self, c: f64) -> Poly {
        if c == 0.0 {
            return Poly::zero(self.nvars);
        }
        Poly {
            nvars: self.nvars,
            terms: self
                .terms
                .iter()
                .map(|(m, v)| (*m, v * c))
                .filter(|(_, v)| *v != 0.0)
                .collect(),
        }
    }

    /// Product; `None` if an exponent would exceed 255.
    pub fn checked_mul(&self, other: &Poly) -> Option<Poly> {
        let mut out = Poly::zero(self.nvars.max(other.nvars));
        for (ma, ca) in &self.terms {
            for (mb, cb) in &other.terms {
                out.add_term(ma.checked_mul(mb)?, ca * cb);
            }
        }
        Some(out)
    }

    /// p^k; `None` if an exponent would exceed 255.
    pub fn checked_pow(&self, k: u32) -> Option<Poly> {
        let mut out = Poly::constant(self.nvars, 1.0);
        let mut base = self.clone();
        let mut k = k;
        while k > 0 {
            if k & 1 == 1 {
                out = out.checked_mul(&base)?;
            }
            k >>= 1;
            if k > 0 {
                base = base.checked_mul(&base)?;
            }
        }
        Some(out)
    }

    /// p^k.
    ///
    /// # Panics
    /// If an exponent would exceed 255 (see [`Monomial::mul`]).
    pub fn pow(&self, k: u32) -> Poly {
        self.checked_pow(k)
            .unwrap_or_else(|| panic!("polynomial power overflows the exponent range"))
    }

    /// ∂p/∂x_i.
    pub fn derivative(&self, i: usize) -> Poly {
        let mut out = Poly::zero(self.nvars);
        for (m, c) in &self.terms {
            if let Some((e, dm)) = m.derivative(i) {
                out.add_term(dm, c * f64::from(e));
            }
        }
        out
    }

    /// ∇p as one polynomial per indeterminate.
    pub fn gradient(&self) -> Vec<Poly> {
        (0..self.nvars).map(|i| self.derivative(i)).collect()
    }

    /// ∇p · f, the derivative of p along the vector field f (the Lie derivative ṗ).
    /// Components of `f` beyond `nvars` are ignored; missing ones count as zero.
    pub fn lie_derivative(&self, field: &[Poly]) -> Poly {
        let mut out = Poly::zero(self.nvars);
        for (i, fi) in field.iter().enumerate().take(self.nvars) {
            let d = self.derivative(i);
            if !d.is_zero() {
                out += &(&d * fi);
            }
        }
        out
    }

    /// p(x): Σ c·x^α in the fixed term order, each x_i^e computed once per call (the bits of
    /// evaluating every term with [`Monomial::eval`]).
    pub fn eval(&self, x: &[f64]) -> f64 {
        let mut powers = PowerTable::new();
        self.terms
            .iter()
            .map(|(m, c)| c * m.eval_with(x, &mut powers))
            .sum()
    }

    /// p(q1(z), …, qn(z)): substitutes polynomial `subs[i]` for x_i (missing ones: x_i → 0).
    /// The result has as many indeterminates as the substitutes; `None` on exponent overflow.
    ///
    /// Nested Horner: p = Σ_k x1^k p_k(x2, …) is evaluated as (…(p_d q1 + p_{d−1}) q1 + …),
    /// each p_k recursively in the next variable, so every step multiplies by one substitute
    /// instead of forming powers and products of them per term.
    pub fn compose(&self, subs: &[Poly]) -> Option<Poly> {
        let nz = subs.iter().map(Poly::nvars).max().unwrap_or(0);
        let terms: Vec<(Monomial, f64)> = self.terms.iter().map(|(m, c)| (*m, *c)).collect();
        let zero = Poly::zero(nz);
        horner(&terms, 0, self.nvars, subs, &zero)
    }

    /// p(M z + c): the affine change of variables x = M z + c (M is n×m, z has m entries).
    /// `None` on a dimension mismatch or exponent overflow.
    pub fn affine_substitute(&self, m: &DMatrix<f64>, c: &DVector<f64>) -> Option<Poly> {
        if m.nrows() < self.nvars || c.len() != m.nrows() || m.ncols() > MAX_VARS {
            return None;
        }
        let nz = m.ncols();
        let subs: Vec<Poly> = (0..self.nvars)
            .map(|i| {
                let mut q = Poly::constant(nz, c[i]);
                for j in 0..nz {
                    if m[(i, j)] != 0.0 {
                        q.add_term(Monomial::var(j)?, m[(i, j)]);
                    }
                }
                q.nvars = nz;
                Some(q)
            })
            .collect::<Option<_>>()?;
        let mut out = self.compose(&subs)?;
        out.nvars = nz;
        Some(out)
    }

    /// The linear part's Jacobian at the origin for a vector field: row i is ∇f_i(0).
    pub fn jacobian_at(field: &[Poly], x: &[f64]) -> DMatrix<f64> {
        let n = field.len();
        DMatrix::from_fn(n, n, |i, j| field[i].derivative(j).eval(x))
    }

    /// The polynomial with every coefficient of magnitude ≤ `tol` dropped. Explicit only:
    /// nothing in the engine prunes silently.
    pub fn without_small_terms(&self, tol: f64) -> Poly {
        Poly {
            nvars: self.nvars,
            terms: self
                .terms
                .iter()
                .filter(|(_, c)| c.abs() > tol)
                .map(|(m, c)| (*m, *c))
                .collect(),
        }
    }

    /// Sets the number of indeterminates (at least those used).
    pub fn with_nvars(mut self, nvars: usize) -> Poly {
        let used = self
            .terms
            .keys()
            .map(Monomial::used_vars)
            .max()
            .unwrap_or(0);
        self.nvars = nvars.max(used).min(MAX_VARS);
        self
    }
}

/// Σ over `terms` of c·Π_{i ≥ var} subs[i]^{α_i} (the exponents of earlier variables are
/// ignored: they were consumed by the caller).
fn horner(
    terms: &[(Monomial, f64)],
    var: usize,
    nvars: usize,
    subs: &[Poly],
    zero: &Poly,
) -> Option<Poly> {
    if var >= nvars {
        let c: f64 = terms.iter().map(|(_, c)| c).sum();
        let mut out = zero.clone();
        out.add_term(Monomial::ONE, c);
        return Some(out);
    }
    let max_e = terms
        .iter()
        .map(|(m, _)| m.exponent(var))
        .max()
        .unwrap_or(0);
    let mut groups: Vec<Vec<(Monomial, f64)>> = vec![Vec::new(); usize::from(max_e) + 1];
    for &(m, c) in terms {
        groups[usize::from(m.exponent(var))].push((m, c));
    }
    let base = subs.get(var).unwrap_or(zero);
    let mut acc = zero.clone();
    for group in groups.iter().rev() {
        if !acc.is_zero() {
            acc = acc.checked_mul(base)?;
        }
        if !group.is_empty() {
            acc += &horner(group, var + 1, nvars, subs, zero)?;
        }
    }
    Some(acc)
}

impl fmt::Debug for Poly {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Poly[{}]({self})", self.nvars)
    }
}

impl fmt::Display for Poly {
    /// Human-readable form with indeterminates named x1, x2, …
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let names: Vec<String> = (1..=self.nvars.max(1)).map(|i| format!("x{i}")).collect();
        f.write_str(&self.to_string_with(&names))
    }
}

impl Poly {
    /// Human-readable form with the given indeterminate names (`x1`, … where missing),
    /// in the syntax [`crate::poly::parse`] reads back (`^` for powers, `*` for products).
    pub fn to_string_with(&self, names: &[String]) -> String {
        if self.terms.is_empty() {
            return "0".into();
        }
        let mut s = String::new();
        for (k, (m, c)) in self.terms.iter().enumerate() {
            let neg = *c < 0.0;
            if k == 0 {
                if neg {
                    s.push('-');
                }
            } else {
                s.push_str(if neg { " - " } else { " + " });
            }
            let a = c.abs();
            let mut factors = Vec::new();
            for i in 0..MAX_VARS {
                let e = m.exponent(i);
                if e == 0 {
                    continue;
                }
                let name = names
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("x{}", i + 1));
                factors.push(if e == 1 { name } else { format!("{name}^{e}") });
            }
            if factors.is_empty() {
                s.push_str(&format!("{a:?}"));
            } else if a == 1.0 {
                s.push_str(&factors.join("*"));
            } else {
                s.push_str(&format!("{a:?}*{}", factors.join("*")));
            }
        }
        s
    }
}

impl AddAssign<&Poly> for Poly {
    fn add_assign(&mut self, rhs: &Poly) {
        self.nvars = self.nvars.max(rhs.nvars);
        for (m, c) in &rhs.terms {
            self.add_term(*m, *c);
        }
    }
}

impl SubAssign<&Poly> for Poly {
    fn sub_assign(&mut self, rhs: &Poly) {
        self.nvars = self.nvars.max(rhs.nvars);
        for (m, c) in &rhs.terms {
            self.add_term(*m, -*c);
        }
    }
}

impl Add<&Poly> for &Poly {
    type Output = Poly;
    fn add(self, rhs: &Poly) -> Poly {
        let mut out = self.clone();
        out += rhs;
        out
    }
}

impl Sub<&Poly> for &Poly {
    type Output = Poly;
    fn sub(self, rhs: &Poly) -> Poly {
        let mut out = self.clone();
        out -= rhs;
        out
    }
}

impl Add for Poly {
    type Output = Poly;
    fn add(mut self, rhs: Poly) -> Poly {
        self += &rhs;
        self
    }
}

impl Sub for Poly {
    type Output = Poly;
    fn sub(mut self, rhs: Poly) -> Poly {
        self -= &rhs;
        self
    }
}

impl Mul<&Poly> for &Poly {
    type Output = Poly;
    /// # Panics
    /// On exponent overflow (see [`Monomial::mul`]); use [`Poly::checked_mul`] on untrusted
    /// degrees.
    fn mul(self, rhs: &Poly) -> Poly {
        self.checked_mul(rhs)
            .unwrap_or_else(|| panic!("polynomial product overflows the exponent range"))
    }
}

impl Mul for Poly {
    type Output = Poly;
    fn mul(self, rhs: Poly) -> Poly {
        &self * &rhs
    }
}

impl Neg for &Poly {
    type Output = Poly;
    fn neg(self) -> Poly {
        self.scale(-1.0)
    }
}

impl Neg for Poly {
    type Output = Poly;
    fn neg(self) -> Poly {
        self.scale(-1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn x(n: usize, i: usize) -> Poly {
        Poly::var(n, i)
    }

    /// Exact equality (no tolerance): `eval` shares each point's powers between terms only
    /// to save work, so it must give the bits of the per-term sum it replaced (areas, levels
    /// and barriers computed through it must not move). Exponents past the cache (16) and
    /// three indeterminates are included.
    #[test]
    fn eval_has_the_bits_of_the_per_term_sum() {
        let mut p = (&(&x(3, 0).scale(0.37) + &x(3, 1).scale(-1.3)) + &x(3, 2)).pow(5);
        p += &x(3, 0).pow(17).scale(1e-3);
        p += &(&x(3, 1).pow(6) * &x(3, 2).pow(3)).scale(-2.5);
        let points = [
            [0.0, -0.0, 1.0],
            [0.3, -1.7, 2.9],
            [-3.1e-3, 7.5, -0.61],
            [1e10, -1e-10, 3.0],
            [f64::MAX.sqrt(), 0.5, -0.5],
        ];
        for z in &points {
            let per_term: f64 = p.terms().map(|(m, c)| c * m.eval(z)).sum();
            assert_eq!(p.eval(z).to_bits(), per_term.to_bits(), "at {z:?}");
        }
    }

    #[test]
    fn product_and_derivative() {
        // (x + y)^2 = x² + 2xy + y²
        let p = (&x(2, 0) + &x(2, 1)).pow(2);
        assert_eq!(p.coeff(&Monomial::new(&[2, 0]).unwrap()), 1.0);
        assert_eq!(p.coeff(&Monomial::new(&[1, 1]).unwrap()), 2.0);
        assert_eq!(p.coeff(&Monomial::new(&[0, 2]).unwrap()), 1.0);
        // ∂/∂x = 2x + 2y
        let d = p.derivative(0);
        assert_eq!(d, (&x(2, 0) + &x(2, 1)).scale(2.0));
    }

    #[test]
    fn lie_derivative_of_quadratic() {
        // V = x², f = -x + x³: V̇ = -2x² + 2x⁴
        let v = x(1, 0).pow(2);
        let f = &x(1, 0).pow(3) - &x(1, 0);
        let vdot = v.lie_derivative(&[f]);
        let expected = &x(1, 0).pow(4).scale(2.0) - &x(1, 0).pow(2).scale(2.0);
        assert_eq!(vdot, expected);
    }

    #[test]
    fn affine_substitution_shifts() {
        // p(x) = x², x = 2z + 1 → 4z² + 4z + 1
        let p = x(1, 0).pow(2);
        let m = DMatrix::from_element(1, 1, 2.0);
        let c = DVector::from_element(1, 1.0);
        let q = p.affine_substitute(&m, &c).unwrap();
        assert_eq!(q.coeff(&Monomial::new(&[2]).unwrap()), 4.0);
        assert_eq!(q.coeff(&Monomial::new(&[1]).unwrap()), 4.0);
        assert_eq!(q.coeff(&Monomial::ONE), 1.0);
    }

    #[test]
    fn six_variables_degree_eight_substitution() {
        // every monomial of degree ≤ 8 in 6 variables (3003 terms), a full 6×6 map and a
        // shift: the expanded result agrees with evaluating at M z + c (1e-9 relative: the
        // expansion sums thousands of terms of mixed sign)
        let n = 6;
        let p = Poly::from_terms(
            n,
            Monomial::all(n, 0, 8)
                .into_iter()
                .enumerate()
                .map(|(k, m)| (m, 1.0 + (k % 7) as f64 - 3.0)),
        );
        assert_eq!(p.len(), 3003 - 429); // every seventh coefficient is 0
        let m = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                0.9
            } else {
                0.05 * (i + j) as f64 - 0.2
            }
        });
        let c = DVector::from_fn(n, |i, _| 0.1 * i as f64 - 0.2);
        let q = p.affine_substitute(&m, &c).unwrap();
        let z = [0.3, -0.2, 0.1, 0.4, -0.5, 0.25];
        let x: Vec<f64> = (&m * DVector::from_column_slice(&z) + &c)
            .iter()
            .copied()
            .collect();
        let (a, b) = (q.eval(&z), p.eval(&x));
        assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
    }

    #[test]
    fn quadratic_form_matches_evaluation() {
        let p = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]);
        let v = Poly::quadratic_form(&p, &[1.0, -1.0]);
        let at = [0.3, 0.7];
        let d = [at[0] - 1.0, at[1] + 1.0];
        let direct = 2.0 * d[0] * d[0] + 2.0 * 0.5 * d[0] * d[1] + d[1] * d[1];
        // a handful of roundings on O(1) numbers
        assert!((v.eval(&at) - direct).abs() < 1e-14);
    }
}
