//! perch-hil: the aircraft, the transport and the logs around the supervisor.
//!
//! Software in the loop for the touchdown supervisor: a simulated aircraft streams real MAVLink
//! v2 frames through iceoryx2 shared memory to a process hosting `perch-firmware`, touches down
//! on the true post-touchdown dynamics, and every decision is scored against what happened.
//! Recorded `.tlog` files replay through the same path, and [`mav`] puts the same supervisor
//! and aircraft on live MAVLink links (UDP, TCP) for ground stations and real autopilots. Nothing in here decides GO / NO-GO:
//! that is the firmware's job, and this crate only carries its inputs and outputs.

pub mod aircraft;
pub mod approach;
pub mod campaign;
pub mod children;
pub mod cli;
pub mod decision_frames;
pub mod domain;
pub mod error;
pub mod funnel_io;
pub mod link;
pub mod log_census;
pub mod mav;
pub mod plot;
pub mod reason;
pub mod record;
pub mod replay;
pub mod report;
pub mod seed;
pub mod sensors;
pub mod supervisor;
pub mod telemetry;
pub mod tlog;
pub mod transport;
pub mod truth;
pub mod wire;
