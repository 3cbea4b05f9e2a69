//! perch-host: the offline side of perch.
//!
//! Models the airframe, computes the true region of attraction by simulation, and certifies
//! an inner estimate with sums-of-squares programs. Runs on the host only; never on the
//! aircraft, so it may allocate, use threads and write files (always atomically).

pub mod airframe;
pub mod basin;
pub mod cli;
pub mod funnel;
pub mod plot;
pub mod poly;
pub mod proof;
pub mod roa;
pub mod sos;
pub mod sweep;
pub mod truth;
