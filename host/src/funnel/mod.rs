//! The certified perching funnel: the perching-specific parts around [`crate::roa`]'s
//! Algorithms 1 and 2 — the exact Taylor model of the dynamics, conservative polynomial
//! barriers for the constraints of Table II, the validation on the true dynamics, the
//! artifact, and the pipeline that runs them. Nothing certified here reaches the artifact
//! without passing validation on the true dynamics.

pub mod artifact;
mod assemble;
pub mod barrier;
pub mod certify;
pub mod pipeline;
pub mod plot;
pub mod proved;
pub mod quadratic;
pub mod report;
pub mod taylor;
pub mod validation;
