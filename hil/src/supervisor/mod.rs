//! The supervisor process: hosts the touchdown decision engine (the no_std `perch-firmware`
//! core) in a std process, feeds it every telemetry frame with the frame's injected receive time
//! as `now_us`, and publishes one decision record per frame. A wall-clock watchdog adds NO-GO
//! records when the telemetry goes silent or its publisher dies, and reclaims a dead
//! publisher's shared memory so a restarted aircraft is served.
//!
//! Determinism: the frame decisions depend only on the frame bytes, their receive times and the
//! session boundaries, and session boundaries depend only on the frames (flight id changes and
//! jumps in receive time: [`starts_session_after`], by which replay assigns flights too), so a
//! live run and a replay of its log decide identically. Watchdog records depend on wall-clock
//! time; they are marked as such and never touch the engine.
//!
//! This module never turns an engine NO-GO into a GO, and the watchdog only ever says NO-GO.
//!
//! - [`engine`]: the decision engine the process hosts (the firmware, or a test engine) and
//!   SITL's firmware configuration.
//! - [`session`]: [`SupervisorCore`], the pure host of an engine: the one session rule and
//!   one decision record per frame.
//! - [`serve`](mod@serve): the `perch-sitl supervisor` process over iceoryx2, its watchdog, statistics
//!   and error.

pub mod engine;
pub mod serve;
pub mod session;

pub use engine::{
    DecisionEngine, EngineCounters, EngineDecision, FirmwareEngine, SITL_PREDICTION_HORIZON_S,
    report_signer, sitl_firmware_config,
};
pub use serve::{
    SupervisorError, SupervisorOptions, SupervisorRun, SupervisorStats, run, run_with, serve,
};
pub use session::{SESSION_GAP_US, SupervisorCore, starts_session_after};
