//! Forward-mode dual numbers over any [`Scalar`]: a value and its gradient with respect to
//! N independent variables, carried through the generic model exactly (no finite
//! differences).
//!
//! `Dual<f64, N>` gives point derivatives; `Dual<Interval, N>` gives enclosures of the value
//! *and* of the gradient over a box, which is what the mean-value form needs
//! (f(X) ⊆ f(c) + ∇f(X)·(X − c), `crate::enclosure`); `Dual<Dual<Interval, N>, N>` (alias
//! [`Dual2`]) adds the Hessian, for second-order remainder bounds near the equilibrium.
//! Each rule is the chain rule on the scalar's own operations, so the gradient is as sound
//! as the scalar: over an interval, a derivative that does not exist somewhere in the box
//! (sqrt at 0, acos at ±1, a division by an interval containing 0) comes out as
//! [`crate::Interval::ENTIRE`], never as a narrow wrong bound.
//!
//! Why not `num-dual` (the host's Taylor jets use it): its dual numbers are generic over
//! `DualNum<F>` with `F: Float`, and an interval is not a `Float` (no total order, no
//! `floor`, ...); it also needs `std`. This module is `no_std`, allocation-free and
//! panic-free, and implements only what [`Scalar`] needs.

// The product and quotient rules use the other operators by definition.
#![allow(clippy::suspicious_arithmetic_impl)]

use core::ops::{Add, Div, Mul, Neg, Sub};

use crate::Scalar;
use crate::interval::Interval;
use crate::model::{AirframeOf, ModelError, Parameter, WithParameter};

/// A value with its gradient with respect to N variables: `value + Σ grad[i] ε_i`, ε_i ε_j = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dual<S, const N: usize> {
    /// The value.
    pub value: S,
    /// ∂value/∂x_i.
    pub grad: [S; N],
}

/// A second-order dual number: the value part carries (f, ∇f), the gradient part carries
/// (∇f, ∇²f). Seed it with [`Dual2::variables2`], read it with [`Dual2::hessian`].
pub type Dual2<S, const N: usize> = Dual<Dual<S, N>, N>;

/// `a` with `f` applied element-wise against `b`, without indexing.
#[inline]
fn zip<S: Copy, const N: usize>(a: [S; N], b: [S; N], f: impl Fn(S, S) -> S) -> [S; N] {
    let mut out = a;
    for (o, y) in out.iter_mut().zip(b) {
        *o = f(*o, y);
    }
    out
}

impl<S: Scalar, const N: usize> Dual<S, N> {
    /// A constant: zero gradient.
    #[inline]
    pub fn constant(value: S) -> Self {
        Self {
            value,
            grad: [S::cst(0.0); N],
        }
    }

    /// The variable x_index at `value`: gradient e_index. An index ≥ N gives a constant.
    #[inline]
    pub fn variable(value: S, index: usize) -> Self {
        let mut d = Self::constant(value);
        if let Some(g) = d.grad.get_mut(index) {
            *g = S::cst(1.0);
        }
        d
    }

    /// The N variables x_0 … x_{N−1} at `values`.
    #[inline]
    pub fn variables(values: [S; N]) -> [Self; N] {
        let mut out = values.map(Self::constant);
        for (i, d) in out.iter_mut().enumerate() {
            if let Some(g) = d.grad.get_mut(i) {
                *g = S::cst(1.0);
            }
        }
        out
    }

    /// g(self) for a function g with g(value) = `value` and g′(value) = `slope`.
    #[inline]
    fn chain(self, value: S, slope: S) -> Self {
        Self {
            value,
            grad: self.grad.map(|g| g * slope),
        }
    }
}

impl<S: Scalar, const N: usize> Dual2<S, N> {
    /// The N variables at `values`, seeded for second derivatives.
    #[inline]
    pub fn variables2(values: [S; N]) -> [Self; N] {
        let inner = Dual::<S, N>::variables(values);
        let mut out = inner.map(Self::constant);
        for (i, d) in out.iter_mut().enumerate() {
            if let Some(g) = d.grad.get_mut(i) {
                *g = Dual::cst(1.0);
            }
        }
        out
    }

    /// f.
    #[inline]
    pub fn value2(&self) -> S {
        self.value.value
    }

    /// ∇f.
    #[inline]
    pub fn gradient2(&self) -> [S; N] {
        self.value.grad
    }

    /// ∇²f, row i = ∂(∇f)/∂x_i (symmetric up to the scalar's rounding).
    #[inline]
    pub fn hessian(&self) -> [[S; N]; N] {
        self.grad.map(|g| g.grad)
    }
}

impl<S: Scalar, const N: usize> Add for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn add(self, rhs: Self) -> Self {
        Self {
            value: self.value + rhs.value,
            grad: zip(self.grad, rhs.grad, |a, b| a + b),
        }
    }
}

impl<S: Scalar, const N: usize> Sub for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn sub(self, rhs: Self) -> Self {
        Self {
            value: self.value - rhs.value,
            grad: zip(self.grad, rhs.grad, |a, b| a - b),
        }
    }
}

impl<S: Scalar, const N: usize> Mul for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn mul(self, rhs: Self) -> Self {
        let (a, b) = (self.value, rhs.value);
        Self {
            value: a * b,
            grad: zip(self.grad, rhs.grad, |da, db| da * b + a * db),
        }
    }
}

impl<S: Scalar, const N: usize> Div for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn div(self, rhs: Self) -> Self {
        // (a/b)′ = (a′ − (a/b) b′) / b: one quotient shared with the value.
        let q = self.value / rhs.value;
        let b = rhs.value;
        Self {
            value: q,
            grad: zip(self.grad, rhs.grad, |da, db| (da - q * db) / b),
        }
    }
}

impl<S: Scalar, const N: usize> Neg for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Self {
            value: -self.value,
            grad: self.grad.map(|g| -g),
        }
    }
}

impl<S: Scalar, const N: usize> Add<f64> for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn add(self, rhs: f64) -> Self {
        Self {
            value: self.value + rhs,
            grad: self.grad,
        }
    }
}

impl<S: Scalar, const N: usize> Sub<f64> for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn sub(self, rhs: f64) -> Self {
        Self {
            value: self.value - rhs,
            grad: self.grad,
        }
    }
}

impl<S: Scalar, const N: usize> Mul<f64> for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn mul(self, rhs: f64) -> Self {
        Self {
            value: self.value * rhs,
            grad: self.grad.map(|g| g * rhs),
        }
    }
}

impl<S: Scalar, const N: usize> Div<f64> for Dual<S, N> {
    type Output = Self;
    #[inline]
    fn div(self, rhs: f64) -> Self {
        Self {
            value: self.value / rhs,
            grad: self.grad.map(|g| g / rhs),
        }
    }
}

/// A dual number combined with an interval constant (an uncertain airframe parameter, whose
/// derivative with respect to the state is 0): the value and every gradient entry meet the
/// interval through the scalar's own (outward-rounded) operation.
macro_rules! with_interval {
    ($tr:ident, $method:ident, $grad:expr) => {
        impl<S: WithParameter<Interval>, const N: usize> $tr<Interval> for Dual<S, N> {
            type Output = Self;
            #[inline]
            fn $method(self, rhs: Interval) -> Self {
                Self {
                    value: $tr::$method(self.value, rhs),
                    grad: self.grad.map(|g| $grad(g, rhs)),
                }
            }
        }
    };
}

with_interval!(Add, add, |g, _| g);
with_interval!(Sub, sub, |g, _| g);
with_interval!(Mul, mul, |g: S, p| g * p);
with_interval!(Div, div, |g: S, p| g / p);

impl<S: WithParameter<Interval>, const N: usize> WithParameter<Interval> for Dual<S, N> {}

/// Uncertain parameters as dual variables over their intervals: the model's gradient with
/// respect to them is then enclosed over the box, for the mean-value form in the parameters
/// (`crate::proof`). The airframe is physical when its intervals are.
impl<const N: usize> Parameter for Dual<Interval, N> {
    fn validate_airframe(af: &AirframeOf<Self>) -> Result<(), ModelError> {
        Interval::validate_airframe(&af.map_fields(|_, p| p.value))
    }
}

impl<const N: usize> WithParameter<Dual<Interval, N>> for Dual<Interval, N> {}

impl<S: Scalar, const N: usize> Scalar for Dual<S, N> {
    #[inline]
    fn cst(value: f64) -> Self {
        Self::constant(S::cst(value))
    }
    #[inline]
    fn re(&self) -> f64 {
        self.value.re()
    }
    #[inline]
    fn sin(self) -> Self {
        let v = self.value;
        self.chain(v.sin(), v.cos())
    }
    #[inline]
    fn cos(self) -> Self {
        let v = self.value;
        self.chain(v.cos(), -v.sin())
    }
    #[inline]
    fn sqrt(self) -> Self {
        // (√v)′ = 1 / (2√v): unbounded over an interval that reaches 0.
        let s = self.value.sqrt();
        self.chain(s, S::cst(1.0) / (s * 2.0))
    }
    #[inline]
    fn acos(self) -> Self {
        // acos′(v) = −1 / √(1 − v²): unbounded over an interval that reaches ±1.
        let v = self.value;
        let slope = S::cst(-1.0) / (-v.square() + 1.0).sqrt();
        self.chain(v.acos(), slope)
    }
    #[inline]
    fn square(self) -> Self {
        let v = self.value;
        self.chain(v.square(), v * 2.0)
    }
}
