//! perch-shared: the contract between the offline generator and the flight firmware.
//!
//! `#![no_std]` and heap-free: everything here must run on the aircraft. It never allocates,
//! never panics on bad input, and knows nothing of files, threads or clocks.
#![no_std]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod basin;
pub mod coords;
pub mod dual;
pub mod enclosure;
pub mod flow;
pub mod funnel;
#[cfg(feature = "std")]
pub mod input;
pub mod interval;
pub mod model;
#[cfg(feature = "std")]
pub mod output_set;
pub mod poly;
pub mod proof;
pub mod scalar;
pub mod sim;

pub use funnel::{Funnel, FunnelError};
pub use interval::Interval;
pub use poly::Poly2;
pub use scalar::Scalar;
