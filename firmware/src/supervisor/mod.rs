//! The touchdown supervisor: a pure state machine from telemetry (and injected time) to
//! decisions.
//!
//! Phases: [`Phase::NoData`] (no attitude yet) → [`Phase::Approach`] → [`Phase::Contact`]
//! (verdict latched until the aircraft is airborne again). Inputs are decoded MAVLink messages
//! ([`Input`]) or raw bytes ([`Supervisor::push_bytes`]); time is always an argument, there is
//! no clock inside, so tests, SITL, HIL and log replay drive the identical code. This module
//! holds the state and the rules only: the thresholds are [`SupervisorConfig`] (in
//! [`crate::config`]), the MAVLink mapping is [`crate::input`], and the time to contact and
//! the propagated touchdown box are [`crate::prediction`].
//!
//! [`Supervisor::step`] is three named steps: the input is observed (`observe.rs`: time,
//! attitude, landed state, range, velocity, heartbeat), then the rules decide (`rules.rs`:
//! the contact verdict, latched, or the early check once per LANDING episode, with their
//! preconditions and estimates). The bytes side, frames in and sequence gaps, is apart from
//! the state machine (`frames.rs`).
//!
//! Rules (each NO-GO names its [`Reason`](crate::Reason)):
//! - **Contact verdict** on the first `EXTENDED_SYS_STATE.landed_state = ON_GROUND` after the
//!   aircraft was seen airborne (IN_AIR, TAKEOFF or LANDING): GO iff the funnel and
//!   configuration are valid, time never went backwards, a HEARTBEAT and a *trusted* attitude
//!   (the latest sample, not an older good one) are fresh, the estimator ([`crate::estimator`])
//!   has enough samples that follow the declared sensor model (else `SensorMismatch`), and
//!   the touchdown box is inside the funnel. The touchdown box holds the true state at the
//!   contact instant with the declared confidence: the window fits (q̇_A over
//!   `estimator_window_us`, q_A over `pitch_window_us`) of the samples received at
//!   least `contact_guard_us` before the ON_GROUND report (later ones may be after contact;
//!   when a frame was lost — a MAVLink sequence gap — within `contact_latency_us` before the
//!   report, the lost frame may have been the first report, so `contact_guard_us` before the
//!   last frame received before the gap), bounded over every contact instant from the newest of them to the report, cut
//!   into [`crate::prediction::TIME_PIECES`] boxes; each box is judged with subdivision ([`crate::membership`])
//!   and GO needs every one proven inside.
//! - **Early NO-GO** (go-around), at most once per LANDING episode (a new LANDING after a
//!   go-around gets its own), while landed_state is LANDING:
//!   no valid funnel/config, timing fault, stale heartbeat or attitude (measured from the
//!   later of the last sample and the start of LANDING), an untrusted latest attitude, or a
//!   predicted touchdown box
//!   (the estimate over time-to-contact = range ÷ closing speed, with their declared
//!   uncertainty, once the whole time-to-contact interval is within the prediction horizon)
//!   that is *certainly outside* the funnel: every piece proven outside. A predicted box that
//!   straddles the funnel's edge does not send the aircraft around (the contact verdict, with
//!   the tighter contact box, decides), so a go-around never costs a GO the contact verdict
//!   would have given, except with the declared miss probability. No prediction is made when
//!   range or closing speed is missing, stale or implausible, or the window has too few
//!   samples or fails the residual test (before contact the window may still hold the end of
//!   the pitch-up manoeuvre, outside the declared approach model); the contact verdict still
//!   gates, and says `SensorMismatch` if the samples before contact fail the test.
//! - A timing fault (time going backwards) is latched until the supervisor is rebuilt: replay
//!   a new log with a new supervisor.
//! - The contact verdict judges the touchdown itself, whether or not a go-around was
//!   commanded before.
//! - No decision at all means NO-GO: [`Supervisor::verdict`] is [`Verdict::Go`] only while a
//!   GO contact verdict is latched.
//!
//! ```
//! use perch_firmware::perch_shared::funnel::signature::{self, Seal, TRAILER_LEN, Trust};
//! use perch_firmware::perch_shared::funnel::{MAX_ENCODED_LEN, example};
//! use perch_firmware::{Input, LandedState, Reason, Supervisor, SupervisorConfig, Verdict};
//!
//! // The host signs the artifact (`perch funnel --sign KEY`); the firmware trusts the key.
//! let secret = [7u8; 32];
//! let mut artifact = [0u8; MAX_ENCODED_LEN + TRAILER_LEN];
//! let n = example::ellipse_with_nose_barrier()?.encode(&mut artifact)?;
//! let seal = Seal::sign(&secret, &artifact[..n]);
//! artifact[n..n + TRAILER_LEN].copy_from_slice(&seal.to_trailer());
//! let trust = Trust::none().with_key(&signature::public_key_of(&secret))?;
//! let config = SupervisorConfig { artifact_trust: trust, ..SupervisorConfig::default() };
//! let mut sup = Supervisor::new(config, &artifact[..n + TRAILER_LEN]);
//!
//! // 97° nose-up, no rates (yaw 0 = wall heading 0): quaternion of a rotation about y,
//! // 20 samples at 200 Hz (the estimator fits the newest 50 ms of them).
//! let h = 97f64.to_radians() / 2.0;
//! let attitude = Input::Attitude { quaternion: [h.cos() as f32, 0.0, h.sin() as f32, 0.0], body_rates_rad_s: [0.0; 3] };
//! assert!(sup.step(Input::Heartbeat, 0).is_none());
//! assert!(sup.step(Input::Landed(LandedState::Landing), 0).is_none());
//! for k in 1..=20 {
//!     assert!(sup.step(attitude, k * 5_000).is_none());
//! }
//! let d = sup.step(Input::Landed(LandedState::OnGround), 105_000).unwrap();
//! assert_eq!((d.verdict, d.reason), (Verdict::Go, Reason::InsideFunnel));
//! # Ok::<(), perch_firmware::perch_shared::funnel::FunnelError>(())
//! ```
//!
//! Never allocates, never panics, never issues GO from data it could not check.

mod frames;
mod observe;
mod rules;

use perch_shared::funnel::{Funnel, FunnelError, FunnelSlot};

use crate::attitude::{AttitudeError, TouchdownState};
use crate::config::{ConfigError, SupervisorConfig};
use crate::decision::{Decision, Verdict};
use crate::decoder::{DecoderCounters, FrameDecoder};
use crate::estimator::PitchEstimator;
use crate::input::{Input, LandedState};

/// Interval evaluations allowed per time piece for the contact verdict.
pub const CONTACT_BUDGET: u32 = 48;
/// Interval evaluations allowed per time piece for an early check.
pub const EARLY_BUDGET: u32 = 12;

/// Supervisor phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// No attitude received yet.
    NoData,
    /// Attitude flowing, no contact yet.
    Approach,
    /// Contact happened; the verdict is latched until airborne again.
    Contact,
}

/// Counters of what the supervisor received and refused, since boot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Frame decoder counters (ok, bad CRC, unknown id, unsupported flags, garbage bytes).
    pub decoder: DecoderCounters,
    /// Valid frames of messages the supervisor does not use (or DISTANCE_SENSOR not facing
    /// forward).
    pub ignored: u32,
    /// Valid-CRC frames whose payload did not parse (e.g. an invalid enum value).
    pub malformed: u32,
    /// Frames from a system other than `source_system`.
    pub foreign_system: u32,
    /// Attitude samples refused as untrustworthy.
    pub attitude_rejected: u32,
    /// Decisions emitted.
    pub decisions: u32,
}

#[derive(Debug, Clone, Copy)]
struct AttitudeSample {
    time_us: u64,
    state: Result<TouchdownState, AttitudeError>,
}

/// The touchdown supervisor (see module docs).
#[derive(Debug, Clone)]
pub struct Supervisor {
    config: SupervisorConfig,
    config_error: Option<ConfigError>,
    /// The funnel, decoded in place at boot; refused until it passed validation.
    funnel: FunnelSlot,
    /// Everything that changes in flight (small: rebuilt by value at [`Supervisor::init`]).
    rt: Runtime,
}

/// The supervisor's in-flight state.
#[derive(Debug, Clone)]
struct Runtime {
    decoder: FrameDecoder,
    counters: Counters,
    phase: Phase,
    last_now_us: Option<u64>,
    timing_fault: bool,
    heartbeat_us: Option<u64>,
    attitude: Option<AttitudeSample>,
    range: Option<(u64, f64)>,
    closing_speed: Option<(u64, f64)>,
    landed: Option<LandedState>,
    landing_since_us: Option<u64>,
    airborne_seen: bool,
    early_issued: bool,
    latched: Option<Decision>,
    estimator: PitchEstimator,
    k_sigma: f64,
    /// Sender (system, component), sequence number and receive time of the last frame of the
    /// telemetry's sender.
    last_sequence: Option<((u8, u8), u8, u64)>,
    /// Receive times of the last frame before each of the newest sequence gaps (a lost or
    /// corrupted frame came after it: it may have been the first ON_GROUND report).
    gaps_us: [u64; GAPS_KEPT],
    gaps_head: usize,
}

/// Sequence gaps remembered.
const GAPS_KEPT: usize = 4;

impl Runtime {
    fn new(config: &SupervisorConfig) -> Self {
        Self {
            decoder: FrameDecoder::new(),
            counters: Counters::default(),
            phase: Phase::NoData,
            last_now_us: None,
            timing_fault: false,
            heartbeat_us: None,
            attitude: None,
            range: None,
            closing_speed: None,
            landed: None,
            landing_since_us: None,
            airborne_seen: false,
            early_issued: false,
            latched: None,
            estimator: PitchEstimator::new(),
            k_sigma: config.sensors.box_sigmas(),
            last_sequence: None,
            gaps_us: [0; GAPS_KEPT],
            gaps_head: 0,
        }
    }
}

/// Load the funnel of `artifact` into `slot`, in place, if `config.artifact_trust` accepts its
/// seal (judged on the raw bytes first) and it decodes and validates; else refuse the slot.
#[inline(never)]
fn load_into(slot: &mut FunnelSlot, config: &SupervisorConfig, artifact: &[u8]) {
    match config.artifact_trust.check(artifact) {
        Ok(accepted) => drop(slot.decode_into(accepted.canonical)),
        Err(e) => slot.refuse(e),
    }
}

impl Supervisor {
    /// A supervisor for `config` and the binary funnel artifact `artifact` (e.g.
    /// `include_bytes!` of a built-in artifact, or a slice supplied at boot). Never fails: a
    /// refused artifact or configuration leaves it in a permanent NO-GO naming the reason
    /// ([`Supervisor::funnel_error`], [`Supervisor::config_error`]).
    /// The artifact's seal is judged by `config.artifact_trust` before anything is decoded.
    pub fn new(config: SupervisorConfig, artifact: &[u8]) -> Self {
        let mut sup = Self {
            config_error: config.validate().err(),
            config,
            funnel: FunnelSlot::empty(),
            rt: Runtime::new(&config),
        };
        load_into(&mut sup.funnel, &config, artifact);
        sup
    }

    /// Boot in place: decode `artifact` and take `config`, as [`Supervisor::new`] does, into
    /// this supervisor wherever the application placed it (a static, say), so no second
    /// supervisor is built on the stack. Everything learned in flight is forgotten.
    pub fn init(&mut self, config: SupervisorConfig, artifact: &[u8]) {
        load_into(&mut self.funnel, &config, artifact);
        self.config_error = config.validate().err();
        self.config = config;
        self.rt = Runtime::new(&config);
    }

    /// The configuration.
    pub fn config(&self) -> &SupervisorConfig {
        &self.config
    }

    /// The funnel, if the artifact was accepted.
    pub fn funnel(&self) -> Option<&Funnel> {
        self.funnel.funnel()
    }

    /// Why the artifact was refused, if it was.
    pub fn funnel_error(&self) -> Option<&FunnelError> {
        self.funnel.error()
    }

    /// Why the configuration was refused, if it was.
    pub fn config_error(&self) -> Option<ConfigError> {
        self.config_error
    }

    /// Current phase.
    pub fn phase(&self) -> Phase {
        self.rt.phase
    }

    /// The latched contact verdict, if contact happened.
    pub fn latched(&self) -> Option<&Decision> {
        self.rt.latched.as_ref()
    }

    /// GO only while a GO contact verdict is latched; NO-GO otherwise (including "no
    /// decision yet").
    pub fn verdict(&self) -> Verdict {
        match &self.rt.latched {
            Some(d) if d.verdict == Verdict::Go => Verdict::Go,
            _ => Verdict::NoGo,
        }
    }

    /// Counters since boot (decoder counters included).
    pub fn counters(&self) -> Counters {
        let mut c = self.rt.counters;
        c.decoder = self.rt.decoder.counters();
        c
    }

    /// The measured touchdown state of the latest attitude sample, if it was trusted.
    pub fn touchdown_state(&self) -> Option<TouchdownState> {
        self.rt.attitude.and_then(|a| a.state.ok())
    }

    /// One input at `now_us`: update the state and return a decision if one is due.
    pub fn step(&mut self, input: Input, now_us: u64) -> Option<Decision> {
        self.observe_time(now_us);
        let observed = self.observe(input, now_us);
        self.decide(observed, now_us)
    }
}
