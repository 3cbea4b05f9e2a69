//! Sums-of-squares programming: modelling, lowering to clarabel, and validation.
//!
//! Layers, each in its own module:
//! - [`expr`]: decision variables, affine expressions, polynomials with affine coefficients;
//! - [`program`]: what is to be proved — SOS unknowns (Gram matrices), free polynomials,
//!   `p is SOS` (Newton-polytope basis), `p == q`, linear constraints, objective;
//! - [`sprocedure`]: p ≥ 0 on {g ≥ 0, h = 0} via multipliers;
//! - [`svec`]: the single definition of clarabel's PSD-triangle vectorisation;
//! - [`lower`]: assembly of the cones and the solve; solver outcomes as data;
//! - [`validate`]: the f64 check that decides whether a solution is a certificate.
//!
//! This module must never call a certificate valid because the solver said "solved": only a
//! [`SolveOutcome::Certified`] (status `Solved` *and* a passing [`CertificateRecord`]) is one.
//!
//! ```
//! use perch_host::poly::{Monomial, Poly};
//! use perch_host::sos::{LinExpr, PolyExpr, Program, SolverSettings};
//!
//! // Largest γ with x⁴ − 2x² + 1 ≥ γ... i.e. maximise γ s.t. x⁴ − 2x² + 1 − γ is SOS (γ = 0).
//! let x = Poly::var(1, 0);
//! let p = &(&x.pow(4) - &x.pow(2).scale(2.0)) + &Poly::constant(1, 1.0);
//! let mut prog = Program::new(1);
//! let gamma = prog.new_var();
//! let target = &PolyExpr::from_poly(&p) - &PolyExpr::from_lin(1, &LinExpr::var(gamma));
//! prog.add_sos("p - gamma", target).unwrap();
//! prog.maximize(LinExpr::var(gamma));
//! let out = prog.solve(&SolverSettings::default()).unwrap();
//! // the optimum sits on the PSD boundary, so validation may rightly refuse it: look at the
//! // solver's value either way
//! assert!(out.info().objective.abs() < 1e-6);
//! ```

pub mod expr;
pub mod lower;
pub mod program;
pub mod sprocedure;
pub mod svec;
pub mod validate;

pub use expr::{DecisionVar, LinExpr, PolyExpr};
pub use lower::{
    Lowered, Solution, SolveInfo, SolveOutcome, SolverSettings, SolverSettingsBuilder,
    SolverStatus, lower,
};
pub use program::{GramBlock, GramId, GramMargin, Program, SosId, newton_basis};
pub use sprocedure::{MultiplierDegree, SProcedure, s_procedure};
pub use validate::{CertificateRecord, GramCheck, SosCheck, ToleranceCheck, ValidationSettings};

/// Errors of the SOS layer: bad input or a solver that could not be set up. How a solve
/// ended is not an error (see [`SolveOutcome`]).
#[derive(Debug, thiserror::Error)]
pub enum SosError {
    /// A coefficient or parameter is unusable (non-finite, out of range).
    #[error("bad input: {0}")]
    BadInput(String),
    /// A solver setting is out of range.
    #[error("bad solver settings: {0}")]
    BadSettings(String),
    /// clarabel refused the problem data.
    #[error("solver set-up failed: {0}")]
    Solver(String),
}
