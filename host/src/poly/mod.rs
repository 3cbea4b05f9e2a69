//! Multivariate polynomials with f64 coefficients: the algebra under the SOS engine.
//!
//! Exponent vectors in the fixed graded lexicographic order of `perch_shared::poly`
//! ([`Monomial`]), arithmetic, differentiation, the Lie derivative ∇p · f, affine changes of
//! variables, evaluation, and a parser for user-written expressions ([`parse`]).
//! Coefficients are plain f64: nothing here knows about decision variables (that is
//! [`crate::sos`]), and nothing here rounds or prunes coefficients unless asked to.
//! [`dense`] converts to and from the fixed-capacity form of `perch_shared::poly`.

pub mod dense;
pub mod monomial;
pub mod parse;
pub mod plane;
pub mod polynomial;

pub use dense::{DenseError, from_dense, to_dense};
pub use monomial::{MAX_VARS, Monomial};
pub use parse::{ParseError, parse_poly};
pub use plane::{PlanePoly, PointEval};
pub use polynomial::Poly;
