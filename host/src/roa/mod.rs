//! Region-of-attraction building blocks on the SOS engine: the Lyapunov equation, the
//! quadratic candidate of Algorithm 1, the largest certified level of a fixed V inside
//! barriers, and the JSON system format of `perch roa`.
//!
//! Everything returned as certified here went through [`crate::sos::validate`]; this module
//! never reports a level that a solver merely claimed.

pub mod level;
pub mod lyapunov;
pub mod system;

use nalgebra::DMatrix;

use crate::poly::Poly;
use crate::sos::SosError;

pub use level::{
    LevelAttempt, LevelCertificate, LevelMethod, LevelOptions, LevelOutcome, LevelProblem,
    maximize_level,
};
pub use lyapunov::solve_lyapunov;
pub use system::{PolySystem, SystemError};

/// Errors of the ROA layer: the problem is malformed or its premises fail. A program that
/// does not certify is not an error (see [`LevelOutcome`]).
#[derive(Debug, thiserror::Error)]
pub enum RoaError {
    /// The system description is unusable (dimensions, non-finite values, V not positive).
    #[error("bad system: {0}")]
    BadSystem(String),
    /// f(x0) ≠ 0.
    #[error("not an equilibrium: {0}")]
    NotAnEquilibrium(String),
    /// The equilibrium is not exponentially stable (for this V).
    #[error("not exponentially stable: {0}")]
    NotStable(String),
    /// The program would be too large to solve (degree and dimension too high).
    #[error("program too large: {0}")]
    TooLarge(String),
    /// The SOS layer refused the program.
    #[error(transparent)]
    Sos(#[from] SosError),
}

/// Jacobian ∂f/∂x at `x`.
pub fn jacobian(dynamics: &[Poly], x: &[f64]) -> DMatrix<f64> {
    let n = dynamics.len();
    DMatrix::from_fn(n, n, |i, j| dynamics[i].derivative(j).eval(x))
}

/// The quadratic candidate of Algorithm 1: P from A'P + PA = −Q with A = ∂f/∂x(x0), and
/// V(x) = (x − x0)' P (x − x0).
pub fn quadratic_lyapunov(
    dynamics: &[Poly],
    x0: &[f64],
    q: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, Poly), RoaError> {
    if dynamics.len() != x0.len() {
        return Err(RoaError::BadSystem(format!(
            "{} dynamics components for {} states",
            dynamics.len(),
            x0.len()
        )));
    }
    let a = jacobian(dynamics, x0);
    let p = solve_lyapunov(&a, q)?;
    let v = Poly::quadratic_form(&p, x0).with_nvars(x0.len());
    Ok((p, v))
}
