//! perch-firmware: the flight-side touchdown supervisor.
//!
//! `#![no_std]`, no `alloc`: it turns MAVLink telemetry into the touchdown state and decides
//! GO / NO-GO against the certified funnel. It must never issue GO on untrusted data.
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
