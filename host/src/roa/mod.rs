//! Region-of-attraction building blocks on the SOS engine: the Lyapunov equation, the
//! quadratic candidate of Algorithm 1, the largest certified level of a fixed V inside
//! barriers, the paper's Algorithms 1 and 2 on a planar polynomial system with barriers, and
//! the JSON system format of `perch roa`. Nothing here knows the perching model.
//!
//! Everything returned as certified here went through [`crate::sos::validate`]; this module
//! never reports a level or an iterate that a solver merely claimed.

pub mod algorithm;
pub mod algorithm1;
pub mod algorithm2;
pub mod core;
pub mod error;
pub mod level;
pub mod level_problem;
pub mod lyapunov;
mod normalise;
pub mod size;
pub mod system;

pub use algorithm::{
    AlgorithmError, AlgorithmResult, AlgorithmSettings, Iterate, PolyProblem, StepKind, StepRecord,
    StopReason,
};
pub use algorithm1::initial_quadratic;
pub use error::RoaError;
pub use level::maximize_level;
pub use level_problem::{
    LevelAttempt, LevelCertificate, LevelMethod, LevelOptions, LevelOutcome, LevelProblem,
};
pub use lyapunov::{jacobian, quadratic_lyapunov, solve_lyapunov};
pub use size::{SizeLimit, SizeRefusal};
pub use system::{PolySystem, SystemError};
