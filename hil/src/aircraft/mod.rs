//! The simulated aircraft: a final approach toward the wall, a pitch-up manoeuvre scheduled to
//! end at a commanded touchdown state, disturbances, wall contact, and the true post-touchdown
//! dynamics to an outcome. It streams telemetry through a [`Link`] (`crate::link`) and obeys a
//! go-around.
//!
//! Geometry: the foot's horizontal distance to the wall along the wall normal is the range; the
//! aircraft closes at a nominal speed plus a smooth gust. The autopilot schedules a quintic
//! pitch manoeuvre from level flight to the commanded `(q_A, q̇_A)` at the *planned* contact
//! time; gusts on speed and pitch make the actual touchdown state differ from the commanded
//! one, and that actual state is what the true dynamics are integrated from.
//!
//! The true outcome is never taken from the supervisor: it comes from a [`TouchdownTruth`]
//! (`crate::truth`: the shared simulator in production), and a flight that went around is still judged on the
//! touchdown it would have made, so every decision can be scored.
//!
//! - [`plan`]: the approach, the manoeuvre and the gusts of one attempt.
//! - [`flight`]: one flight through a link, and the verdict it is scored on.
//! - [`process`]: the `perch-sitl aircraft` process, many flights over iceoryx2 and their
//!   reports.

pub mod flight;
pub mod plan;
pub mod process;

pub use flight::{
    Action, BOOT_LEAD_S, FLIGHT_SLOT_S, FlightReport, SIM_EPOCH_US, fly, receive_time_us,
};
pub use plan::{Command, FlightPlan, Stratum};
pub use process::AircraftError;

// What a flight needs from the floors below, for the crates that fly one (tests, benches).
pub use crate::approach::ApproachConfig;
pub use crate::link::{Link, LinkError};
pub use crate::truth::{SharedSimTruth, TouchdownState, TouchdownTruth, TrueOutcome};
