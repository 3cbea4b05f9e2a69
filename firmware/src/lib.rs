//! perch-firmware: the flight-side touchdown supervisor.
//!
//! `#![no_std]`, no `alloc`: it turns MAVLink telemetry into the touchdown state and decides
//! GO / NO-GO against the certified funnel. It must never issue GO on untrusted data, never
//! allocate, never panic, and never read a clock (time is always injected as `now_us`).
//!
//! # API summary (for SITL / HIL / replay hosts)
//!
//! ```text
//! let mut sup = Supervisor::new(config, artifact_bytes); // never fails; config.artifact_trust
//!                                     //   names the trusted keys (default: none, so every
//!                                     //   artifact is refused) or allows unsigned (development)
//! sup.funnel_error()                  // Some(&FunnelError) if the artifact was refused
//!                                     //   (then every decision is NO-GO UntrustedFunnel for
//!                                     //   its seal, NoValidFunnel for its content)
//! sup.push_bytes(&chunk, now_us)      // raw MAVLink v2 bytes, any chunking -> Option<Decision>
//! sup.push_bytes_with(&chunk, now_us, |d: Decision| ..)   // every decision, in order
//! sup.step(Input::Attitude{..} | Input::Landed(..) | .. | Input::Tick, now_us) -> Option<Decision>
//! sup.verdict()                       // Verdict::Go only while a GO contact verdict is latched
//! sup.phase()                         // Phase::{NoData, Approach, Contact}
//! sup.latched()                       // Option<&Decision>: the contact verdict
//! sup.counters()                      // Counters { decoder: DecoderCounters { frames_ok, bad_crc,
//!                                     //   unknown_id, unsupported_flags, garbage_bytes },
//!                                     //   ignored, malformed, foreign_system, attitude_rejected,
//!                                     //   decisions }
//! decision.write_mavlink(header, time_boot_ms, target_sys, target_comp, &mut buf) -> Result<usize, _>
//! ```
//!
//! A [`Decision`] (`Copy`, no heap) carries: `time_us`, `kind` (`EarlyGoAround` before
//! contact, `ContactVerdict` at wall contact), `verdict` (`Go` / `NoGo`), `reason`
//! ([`Reason`]: `InsideFunnel`, `OutsideLevel`, `Barrier{index, constraint}`,
//! `PredictedOutsideLevel`, `PredictedBarrier{..}`, `StaleAttitude`, `StaleHeartbeat`,
//! `InvalidData`, `AttitudeOutOfPlane`, `InvalidTiming`, `NoValidFunnel`, `UntrustedFunnel`, `InvalidConfig`,
//! `OutsideKinematicRange`, `PredictedOutsideKinematicRange` (a leg-angle funnel's box reaches past
//! the straight-leg limit), `SensorMismatch` (the samples fail the estimator's residual test);
//! `reason.code()` is a stable number), `state` ([`StateBox`]: q_A, q̇_A centre and radius,
//! SI), `v` (V at the centre), `v_upper` (sup of V over the box), `level`, `margins` (barrier
//! values at the centre), `margins_lower` (inf over the box), `n_barriers`. Fields not
//! evaluated are NaN.
//!
//! Decisions are emitted on events only: at most one early go-around per approach (while
//! landed_state is LANDING) and one contact verdict per contact (first ON_GROUND after being
//! airborne; latched until airborne again). No decision means NO-GO. Call `push_bytes` (or
//! `step(Input::Tick, now)`) periodically even without data so that staleness is noticed.
//!
//! MAVLink encoding of a decision (see [`decision`]): early NO-GO = `COMMAND_LONG`
//! `MAV_CMD_DO_GO_AROUND`; every decision = `NAMED_VALUE_INT "PERCH_VRD"` (+1 GO, −code
//! NO-GO), `NAMED_VALUE_FLOAT "PERCH_V"` (sup V over the box) and `STATUSTEXT "PERCH GO …"` /
//! `"PERCH NOGO <reason> …"`.
//!
//! Every uncertainty comes from the declared sensor model in the configuration
//! ([`SensorModel`]): the estimator ([`estimator`]) fits the newest attitude and gyro samples
//! and bounds the touchdown state with the declared confidence; the boxes are judged with
//! subdivision ([`membership`]).
//!
//! Modules: [`decoder`] (frame boundaries, CRC, counters), [`input`] (MAVLink message →
//! [`Input`]), [`attitude`] (quaternion → q_A, q̇_A), [`config`] (thresholds, the sensor
//! model, defaults and their check), [`estimator`] (window fit of the pitch state and its
//! boxes), [`prediction`] (time to contact, the boxes over a span of times), [`membership`]
//! (box judgement with subdivision), [`supervisor`] (the state machine), [`decision`] (record
//! and encoding).
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]
// `!(a <= b)` is deliberate: it is true for NaN, so NaN always takes the refusing branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod attitude;
pub mod config;
pub mod decision;
pub mod decoder;
pub mod estimator;
pub mod input;
pub mod membership;
pub mod prediction;
pub mod supervisor;
#[cfg(test)]
mod test_frames;

pub use config::{ConfigError, SensorModel, SupervisorConfig};
pub use decision::{Decision, DecisionKind, Reason, StateBox, Verdict};
pub use decoder::{DecoderCounters, FrameDecoder};
pub use input::{Input, LandedState};
/// The mavlink crate as this firmware builds it (embedded + dialect-common), for hosts that
/// build frames.
pub use mavlink;
/// The shared crate (funnel artifact types), re-exported for hosts.
pub use perch_shared;
pub use supervisor::{Counters, Phase, Supervisor};
