//! The certified perching funnel (issue 4): Taylor dynamics, conservative polynomial barriers,
//! Algorithms 1 and 2, validation on the true dynamics, and the artifact.

pub mod algorithm;
pub mod barrier;
pub mod pipeline;
pub mod plot;
pub mod taylor;
