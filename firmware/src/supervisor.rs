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
//! Rules (each NO-GO names its [`Reason`]):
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

use perch_shared::funnel::{Funnel, FunnelError, FunnelSlot, MAX_BARRIERS};
use perch_shared::interval::Interval;

use crate::attitude::{AttitudeError, TouchdownState, touchdown_state};
use crate::config::{ConfigError, SupervisorConfig};
use crate::decision::{Decision, DecisionKind, Reason, StateBox, Verdict};
use crate::decoder::{DecoderCounters, FrameDecoder, RawFrame};
use crate::estimator::{EstimateError, PitchEstimate, PitchEstimator};
use crate::input::{Input, LandedState, input_from_frame};
use crate::membership::{Judgement, Question, judge_span};
use crate::prediction::{age_us, time_to_contact};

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

    /// Feed raw bytes (any chunking) received at `now_us`; `emit` receives every decision in
    /// order. Staleness is checked after the chunk is processed.
    pub fn push_bytes_with(&mut self, bytes: &[u8], now_us: u64, mut emit: impl FnMut(Decision)) {
        let mut decoder = core::mem::take(&mut self.rt.decoder);
        decoder.push(bytes, |frame| {
            if let Some(d) = self.handle_frame(&frame, now_us) {
                emit(d);
            }
        });
        self.rt.decoder = decoder;
        if let Some(d) = self.step(Input::Tick, now_us) {
            emit(d);
        }
    }

    /// Feed raw bytes received at `now_us`; returns the last decision they caused (a chunk
    /// normally causes at most one; use [`Supervisor::push_bytes_with`] to see all).
    pub fn push_bytes(&mut self, bytes: &[u8], now_us: u64) -> Option<Decision> {
        let mut last = None;
        self.push_bytes_with(bytes, now_us, |d| last = Some(d));
        last
    }

    /// Sequence gaps of the telemetry's sender (the sender of the attitude; frames of other
    /// senders, e.g. a ground station or recorded decisions, have their own counters and are
    /// not tracked).
    fn track_sequence(&mut self, frame: &RawFrame<'_>, now_us: u64) {
        let sender = (frame.system_id, frame.component_id);
        let is_attitude = crate::input::is_attitude_message(frame.message_id);
        match self.rt.last_sequence {
            Some((s, last, before_us)) if s == sender && frame.sequence != last.wrapping_add(1) => {
                if let Some(slot) = self.rt.gaps_us.get_mut(self.rt.gaps_head) {
                    *slot = before_us;
                }
                self.rt.gaps_head = (self.rt.gaps_head + 1) % GAPS_KEPT;
            }
            Some((s, _, _)) if s == sender => {}
            Some(_) if !is_attitude => return,
            _ => {}
        }
        self.rt.last_sequence = Some((sender, frame.sequence, now_us));
    }

    /// Map one CRC-valid frame to an input and step.
    fn handle_frame(&mut self, frame: &RawFrame<'_>, now_us: u64) -> Option<Decision> {
        if let Some(sys) = self.config.source_system
            && frame.system_id != sys
        {
            self.rt.counters.foreign_system = self.rt.counters.foreign_system.saturating_add(1);
            return None;
        }
        self.track_sequence(frame, now_us);
        let input = match input_from_frame(frame) {
            Ok(i) => i,
            Err(_) => {
                self.rt.counters.malformed = self.rt.counters.malformed.saturating_add(1);
                return None;
            }
        };
        match input {
            Some(i) => self.step(i, now_us),
            None => {
                self.rt.counters.ignored = self.rt.counters.ignored.saturating_add(1);
                None
            }
        }
    }

    /// One input at `now_us`: update the state and return a decision if one is due.
    pub fn step(&mut self, input: Input, now_us: u64) -> Option<Decision> {
        if let Some(last) = self.rt.last_now_us
            && now_us < last
        {
            self.rt.timing_fault = true;
        }
        self.rt.last_now_us = Some(self.rt.last_now_us.map_or(now_us, |l| l.max(now_us)));
        let mut contact = false;
        let mut new_attitude = false;
        match input {
            Input::Attitude {
                quaternion,
                body_rates_rad_s,
            } => {
                let q = quaternion.map(f64::from);
                let w = body_rates_rad_s.map(f64::from);
                let state =
                    touchdown_state(q, w, self.config.wall_heading_rad, &self.config.limits());
                match state {
                    Ok(s) => self.rt.estimator.push(now_us, s.q_a_rad, s.q_a_dot_rad_s),
                    Err(_) => {
                        self.rt.counters.attitude_rejected =
                            self.rt.counters.attitude_rejected.saturating_add(1)
                    }
                }
                self.rt.attitude = Some(AttitudeSample {
                    time_us: now_us,
                    state,
                });
                if self.rt.phase == Phase::NoData {
                    self.rt.phase = Phase::Approach;
                }
                new_attitude = true;
            }
            Input::Landed(s) => {
                let previous = self.rt.landed;
                self.rt.landed = Some(s);
                if s == LandedState::Landing && previous != Some(LandedState::Landing) {
                    // A new final approach (also after a go-around): its own early decision.
                    self.rt.landing_since_us = Some(now_us);
                    self.rt.early_issued = false;
                }
                if s != LandedState::Landing {
                    self.rt.landing_since_us = None;
                }
                if s.airborne() {
                    if self.rt.phase == Phase::Contact {
                        // Airborne again: a new approach, new verdict at the next contact.
                        self.rt.phase = if self.rt.attitude.is_some() {
                            Phase::Approach
                        } else {
                            Phase::NoData
                        };
                        self.rt.latched = None;
                        self.rt.early_issued = false;
                    }
                    self.rt.airborne_seen = true;
                } else if s == LandedState::OnGround
                    && self.rt.airborne_seen
                    && self.rt.phase != Phase::Contact
                {
                    contact = true;
                }
            }
            Input::Range {
                current_cm,
                min_cm,
                max_cm,
            } => {
                let valid =
                    current_cm > 0 && current_cm >= min_cm && (max_cm == 0 || current_cm <= max_cm);
                self.rt.range = valid.then_some((now_us, f64::from(current_cm) / 100.0));
            }
            Input::Velocity {
                north_mps,
                east_mps,
                down_mps,
            } => {
                let (n, e) = (f64::from(north_mps), f64::from(east_mps));
                let valid = n.is_finite() && e.is_finite() && down_mps.is_finite();
                let heading = self.config.wall_heading_rad;
                self.rt.closing_speed =
                    valid.then(|| (now_us, n * libm::cos(heading) + e * libm::sin(heading)));
            }
            Input::Heartbeat => self.rt.heartbeat_us = Some(now_us),
            Input::Tick => {}
        }
        let decision = if contact {
            let d = self.contact_verdict(now_us);
            self.rt.phase = Phase::Contact;
            self.rt.latched = Some(d);
            Some(d)
        } else if self.rt.phase != Phase::Contact
            && self.rt.landed == Some(LandedState::Landing)
            && !self.rt.early_issued
        {
            let d = self.early_check(now_us, new_attitude);
            if d.is_some() {
                self.rt.early_issued = true;
            }
            d
        } else {
            None
        };
        if decision.is_some() {
            self.rt.counters.decisions = self.rt.counters.decisions.saturating_add(1);
        }
        decision
    }

    /// The reason a precondition fails (funnel, config, timing, heartbeat, attitude), or the
    /// trusted sample. `grace_from` is when waiting started (start of LANDING), if any.
    fn preconditions(
        &self,
        now_us: u64,
        grace_from: Option<u64>,
    ) -> Result<(&Funnel, AttitudeSample, TouchdownState), Reason> {
        if self.config_error.is_some() {
            return Err(Reason::InvalidConfig);
        }
        let funnel = match self.funnel.get() {
            Ok(funnel) => funnel,
            Err(e) if e.is_untrusted() => return Err(Reason::UntrustedFunnel),
            Err(_) => return Err(Reason::NoValidFunnel),
        };
        if self.rt.timing_fault {
            return Err(Reason::InvalidTiming);
        }
        let stale = |t: Option<u64>, bound: u64| {
            let since = match (t, grace_from) {
                (Some(a), Some(g)) => a.max(g),
                (Some(a), None) => a,
                (None, Some(g)) => g,
                (None, None) => return true,
            };
            age_us(since, now_us) > bound
        };
        if stale(self.rt.heartbeat_us, self.config.heartbeat_stale_us) {
            return Err(Reason::StaleHeartbeat);
        }
        let attitude_time = self.rt.attitude.map(|a| a.time_us);
        if stale(attitude_time, self.config.attitude_stale_us) {
            return Err(Reason::StaleAttitude);
        }
        let Some(sample) = self.rt.attitude else {
            // Within the grace period of LANDING with no sample yet: nothing to judge, but
            // not (yet) stale; the caller treats this as "no decision".
            return Err(Reason::StaleAttitude);
        };
        match sample.state {
            Ok(s) => Ok((funnel, sample, s)),
            Err(AttitudeError::OutOfPlane) => Err(Reason::AttitudeOutOfPlane),
            Err(_) => Err(Reason::InvalidData),
        }
    }

    /// The earliest time the first ON_GROUND report can have arrived: the report at `now_us`,
    /// or just after the last frame before a sequence gap within `contact_latency_us` before
    /// it (the lost frame may have been the first report, and samples from its telemetry tick
    /// on measured after contact).
    fn earliest_report_us(&self, now_us: u64) -> u64 {
        let lookback = now_us.saturating_sub(self.config.sensors.contact_latency_us);
        self.rt
            .gaps_us
            .iter()
            .copied()
            .filter(|g| *g >= lookback && *g <= now_us && *g > 0)
            .fold(now_us, u64::min)
    }

    /// The estimate of the touchdown state: the window of samples received at least the
    /// contact guard before the earliest possible report, bounded over every contact instant
    /// from the newest of them to `now_us`. Not inlined: the two fits' estimates stay in its
    /// own frame, off the stack of the judgement that follows.
    #[inline(never)]
    fn contact_estimate(&self, now_us: u64) -> Result<PitchEstimate, Reason> {
        let m = &self.config.sensors;
        let until = self
            .earliest_report_us(now_us)
            .saturating_sub(m.contact_guard_us);
        let Some(from) = self.rt.estimator.newest(until) else {
            return Err(Reason::StaleAttitude);
        };
        if age_us(from, now_us) > self.config.attitude_stale_us {
            return Err(Reason::StaleAttitude);
        }
        let reference = 0.5 * from as f64 + 0.5 * now_us as f64;
        let span_s = (now_us - from) as f64 * 0.5e-6;
        self.rt
            .estimator
            .estimate_axes(m, self.rt.k_sigma, until, reference, span_s)
            .map_err(estimate_reason)
    }

    /// Inlined into its one caller, [`Supervisor::step`], to share its frame (stack budget).
    #[inline(always)]
    fn contact_verdict(&self, now_us: u64) -> Decision {
        let kind = DecisionKind::ContactVerdict;
        let funnel = match self.preconditions(now_us, None) {
            Ok((funnel, _, _)) => funnel,
            Err(reason) => return self.bare(kind, reason, now_us),
        };
        let est = match self.contact_estimate(now_us) {
            Ok(e) => e,
            Err(reason) => return self.bare(kind, reason, now_us),
        };
        let (hull, j) = judge_span(funnel, &est, CONTACT_BUDGET, Question::Inside);
        let reason = Reason::from_membership(j.membership, kind);
        self.judged(kind, reason, now_us, funnel, hull, &j)
    }

    fn early_check(&self, now_us: u64, new_attitude: bool) -> Option<Decision> {
        let kind = DecisionKind::EarlyGoAround;
        let grace = self.rt.landing_since_us;
        let funnel = match self.preconditions(now_us, grace) {
            Ok((funnel, _, _)) => funnel,
            Err(Reason::StaleAttitude)
                if self.rt.attitude.is_none() && !self.grace_expired(now_us) =>
            {
                return None;
            }
            Err(reason) => return Some(self.bare(kind, reason, now_us)),
        };
        if !new_attitude || self.config.prediction_horizon_s <= 0.0 {
            return None;
        }
        let t = time_to_contact(
            &self.config,
            self.rt.k_sigma,
            self.rt.range?,
            self.rt.closing_speed?,
            now_us,
        )?;
        if !(t.hi() <= self.config.prediction_horizon_s) {
            return None;
        }
        // The predicted touchdown: the estimate at now + [t_lo, t_hi].
        let reference = now_us as f64 + (0.5 * t.lo() + 0.5 * t.hi()) * 1e6;
        let span_s = (0.5 * t.hi() - 0.5 * t.lo()).next_up();
        let m = &self.config.sensors;
        let est = match self
            .rt
            .estimator
            .estimate(m, self.rt.k_sigma, now_us, reference, span_s)
        {
            Ok(e) => e,
            // Not enough samples yet, or samples that do not (yet) follow the approach model:
            // no prediction, the contact verdict still gates (with its own residual test).
            // The declared jerk bound holds only over the window before contact; further out
            // the window may still hold the end of the pitch-up manoeuvre, and a go-around
            // for that would throw away touchdowns the contact verdict can judge (measured: 29
            // of 39 304 touchdowns inside the nominal funnel, 10⁵ campaign, all 75–150 ms
            // before contact).
            Err(EstimateError::TooFewSamples | EstimateError::ModelMismatch) => return None,
            Err(e) => return Some(self.bare(kind, estimate_reason(e), now_us)),
        };
        // Go around only when the predicted touchdown is certainly outside the funnel.
        let (hull, j) = judge_span(funnel, &est, EARLY_BUDGET, Question::Outside);
        if !j.certainly_outside {
            return None;
        }
        let reason = Reason::from_membership(j.membership, kind);
        Some(self.judged(kind, reason, now_us, funnel, hull, &j))
    }

    fn grace_expired(&self, now_us: u64) -> bool {
        match self.rt.landing_since_us {
            Some(g) => age_us(g, now_us) > self.config.attitude_stale_us,
            None => true,
        }
    }

    fn bare(&self, kind: DecisionKind, reason: Reason, now_us: u64) -> Decision {
        Decision {
            time_us: now_us,
            kind,
            verdict: Verdict::NoGo,
            reason,
            state: StateBox::UNKNOWN,
            v: f64::NAN,
            v_upper: f64::NAN,
            level: self.funnel.funnel().map_or(f64::NAN, |f| f.data().level),
            margins: [f64::NAN; MAX_BARRIERS],
            margins_lower: [f64::NAN; MAX_BARRIERS],
            n_barriers: self.funnel.funnel().map_or(0, |f| f.n_barriers() as u8),
        }
    }

    fn judged(
        &self,
        kind: DecisionKind,
        reason: Reason,
        now_us: u64,
        funnel: &Funnel,
        bx: [Interval; 2],
        eval: &Judgement,
    ) -> Decision {
        let centre = |i: Interval| 0.5 * i.lo() + 0.5 * i.hi();
        let radius = |i: Interval| (0.5 * i.hi() - 0.5 * i.lo()).next_up();
        let c = [centre(bx[0]), centre(bx[1])];
        let point = funnel.evaluate(c);
        let n = funnel.n_barriers().min(MAX_BARRIERS);
        let mut margins_lower = [f64::NAN; MAX_BARRIERS];
        for (slot, m) in margins_lower.iter_mut().zip(eval.margins_lower).take(n) {
            *slot = m;
        }
        let mut margins = [f64::NAN; MAX_BARRIERS];
        for (slot, m) in margins.iter_mut().zip(point.margins()) {
            *slot = *m;
        }
        Decision {
            time_us: now_us,
            kind,
            verdict: if reason == Reason::InsideFunnel && kind == DecisionKind::ContactVerdict {
                Verdict::Go
            } else {
                Verdict::NoGo
            },
            reason,
            state: StateBox {
                q_a_rad: c[0],
                q_a_dot_rad_s: c[1],
                q_a_radius_rad: radius(bx[0]),
                q_a_dot_radius_rad_s: radius(bx[1]),
            },
            v: point.v,
            v_upper: eval.v_upper,
            level: funnel.data().level,
            margins,
            margins_lower,
            n_barriers: n as u8,
        }
    }
}

/// The reason an estimate could not be made.
fn estimate_reason(e: EstimateError) -> Reason {
    match e {
        EstimateError::TooFewSamples => Reason::StaleAttitude,
        EstimateError::ModelMismatch => Reason::SensorMismatch,
        EstimateError::Degenerate => Reason::InvalidData,
    }
}
