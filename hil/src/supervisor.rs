//! The supervisor process: hosts the touchdown decision engine (the no_std `perch-firmware`
//! core) in a std process, feeds it every telemetry frame with the frame's injected receive time
//! as `now_us`, and publishes one decision record per frame. A wall-clock watchdog adds NO-GO
//! records when the telemetry goes silent or its publisher dies, and reclaims a dead
//! publisher's shared memory so a restarted aircraft is served.
//!
//! Determinism: the frame decisions depend only on the frame bytes, their receive times and the
//! session boundaries, and session boundaries depend only on the frames (flight id changes and
//! jumps in receive time), so a live run and a replay of its log decide identically. Watchdog
//! records depend on wall-clock time; they are marked as such and never touch the engine.
//!
//! This module never turns an engine NO-GO into a GO, and the watchdog only ever says NO-GO.

use core::time::Duration;
use std::time::Instant;

use crate::transport::{
    self, DecisionPublisher, TelemetrySubscriber, Transport, TransportError,
};
use crate::wire::{DecisionRecord, TelemetryFrame, Verdict};

/// Reason codes on the wire. Codes below [`REASON_WATCHDOG_BASE`] come from the engine.
pub mod reason {
    /// Inside the funnel.
    pub const GO: u8 = 0;
    /// No touchdown estimate yet (not enough trusted telemetry).
    pub const NO_ESTIMATE: u8 = 1;
    /// The estimate is outside the funnel (or not robustly inside).
    pub const OUTSIDE_FUNNEL: u8 = 2;
    /// Attitude older than the staleness bound at the frame's receive time.
    pub const STALE_ATTITUDE: u8 = 3;
    /// A frame, field or timing could not be trusted.
    pub const UNTRUSTED: u8 = 4;
    /// The frame failed its CRC and was dropped (the verdict stays NO-GO until trusted data).
    pub const BAD_CRC: u8 = 5;
    /// Not on final approach or on the wall.
    pub const WRONG_PHASE: u8 = 6;
    /// Any other engine reason.
    pub const OTHER: u8 = 99;
    /// First watchdog code.
    pub const WATCHDOG_BASE: u8 = 200;
    /// Watchdog: no frame for longer than the staleness bound.
    pub const WATCHDOG_STALE: u8 = 200;
    /// Watchdog: the telemetry publisher's process died (its node was found dead).
    pub const WATCHDOG_PUBLISHER_DEAD: u8 = 201;
}

/// First watchdog reason code.
pub const REASON_WATCHDOG_BASE: u8 = reason::WATCHDOG_BASE;

/// The name of a reason code.
pub fn reason_name(code: u8) -> &'static str {
    match code {
        reason::GO => "go",
        reason::NO_ESTIMATE => "no-estimate",
        reason::OUTSIDE_FUNNEL => "outside-funnel",
        reason::STALE_ATTITUDE => "stale-attitude",
        reason::UNTRUSTED => "untrusted",
        reason::BAD_CRC => "bad-crc",
        reason::WRONG_PHASE => "wrong-phase",
        reason::WATCHDOG_STALE => "stale",
        reason::WATCHDOG_PUBLISHER_DEAD => "publisher-dead",
        _ => "other",
    }
}

/// The engine's estimate of the touchdown state behind a decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// q_A (rad).
    pub q_a_rad: f64,
    /// q̇_A (rad/s).
    pub q_a_dot_rad_s: f64,
    /// V at the estimate.
    pub v_value: f64,
    /// Signed margin to the funnel boundary (positive inside).
    pub margin: f64,
}

/// What the engine said after one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineOutput {
    /// GO or NO-GO.
    pub verdict: Verdict,
    /// Reason code (see [`reason`]).
    pub reason: u8,
    /// The estimate, if any.
    pub estimate: Option<Estimate>,
    /// True when this is the engine's touchdown decision (made on contact data).
    pub touchdown: bool,
}

/// A touchdown decision engine: bytes and `now_us` in, a decision out. Implemented for the
/// firmware core; anything implementing it is driven identically live and in replay.
pub trait DecisionEngine {
    /// Forgets everything (a new flight).
    fn reset(&mut self);
    /// Processes one received frame (possibly corrupted) at receive time `now_us`.
    fn process(&mut self, frame: &[u8], now_us: u64) -> EngineOutput;
    /// Frames the engine rejected for a bad CRC so far (since creation).
    fn crc_rejected(&self) -> u64;
}

/// Receive-time jump that starts a new session even without a flight-id change (µs): a
/// restarted aircraft or the next flight in a log. Much longer than any staleness bound and
/// much shorter than the gap between simulated flights.
pub const SESSION_GAP_US: u64 = 3_000_000;

/// Hosts an engine: session boundaries and decision records. Pure: no transport, no clock.
#[derive(Debug)]
pub struct SupervisorCore<E> {
    engine: E,
    session_flight: Option<u32>,
    last_receive_us: Option<u64>,
    sessions: u64,
    frames: u64,
}

impl<E: DecisionEngine> SupervisorCore<E> {
    /// A core around `engine`.
    pub fn new(engine: E) -> Self {
        Self { engine, session_flight: None, last_receive_us: None, sessions: 0, frames: 0 }
    }

    /// The engine.
    pub fn engine(&self) -> &E {
        &self.engine
    }

    /// Sessions started so far.
    pub fn sessions(&self) -> u64 {
        self.sessions
    }

    /// Frames processed so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Receive time of the last frame.
    pub fn last_receive_us(&self) -> Option<u64> {
        self.last_receive_us
    }

    /// Flight of the current session.
    pub fn session_flight(&self) -> Option<u32> {
        self.session_flight
    }

    /// True when `frame` must start a new session: first frame, another flight, or a jump in
    /// receive time (backwards, or forwards by more than [`SESSION_GAP_US`]).
    pub fn starts_session(&self, frame: &TelemetryFrame) -> bool {
        match (self.session_flight, self.last_receive_us) {
            (Some(f), Some(t)) => {
                f != frame.flight_id
                    || frame.receive_time_us < t
                    || frame.receive_time_us - t > SESSION_GAP_US
            }
            _ => true,
        }
    }

    /// Processes one frame into its decision record.
    pub fn on_frame(&mut self, frame: &TelemetryFrame) -> DecisionRecord {
        if self.starts_session(frame) {
            self.engine.reset();
            self.sessions += 1;
            self.session_flight = Some(frame.flight_id);
        }
        self.last_receive_us = Some(frame.receive_time_us);
        self.frames += 1;
        let out = self.engine.process(frame.frame_bytes(), frame.receive_time_us);
        let mut rec = DecisionRecord::empty();
        rec.time_us = frame.receive_time_us;
        rec.frame_published_mono_ns = frame.published_mono_ns;
        rec.flight_id = frame.flight_id;
        rec.frame_index = frame.frame_index;
        // Only an explicit GO from the engine is a GO; its reason code must agree.
        rec.verdict = u8::from(out.verdict == Verdict::Go);
        rec.reason = if out.reason >= REASON_WATCHDOG_BASE { reason::OTHER } else { out.reason };
        rec.source = 0;
        rec.touchdown = u8::from(out.touchdown);
        if let Some(e) = out.estimate {
            rec.state_valid = 1;
            rec.q_a_rad = e.q_a_rad;
            rec.q_a_dot_rad_s = e.q_a_dot_rad_s;
            rec.v_value = e.v_value;
            rec.margin = e.margin;
        }
        rec
    }

    /// A watchdog NO-GO for the current session, `silent_us` after the last frame.
    pub fn watchdog_record(&self, reason_code: u8, silent_us: u64) -> DecisionRecord {
        let mut rec = DecisionRecord::empty();
        rec.time_us = self.last_receive_us.unwrap_or(0).saturating_add(silent_us);
        rec.flight_id = self.session_flight.unwrap_or(0);
        rec.frame_index = u32::MAX;
        rec.verdict = 0;
        rec.reason = reason_code;
        rec.source = 1;
        rec
    }
}

/// Settings of the supervisor loop. Defaults are documented per field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorOptions {
    /// No frame for this long (wall clock) is NO-GO, stale (ms). Default 100.
    pub stale_ms: u64,
    /// Busy-poll this long after the last frame before sleeping between polls (µs). Default
    /// 20 000: frames at ≥ 100 Hz keep the loop spinning, so latency stays in microseconds.
    pub spin_us: u64,
    /// Sleep between polls once idle (µs). Default 200.
    pub idle_sleep_us: u64,
    /// Interval of the dead-node scan while silent (ms). Default 50.
    pub liveness_check_ms: u64,
}

impl Default for SupervisorOptions {
    fn default() -> Self {
        Self { stale_ms: 100, spin_us: 20_000, idle_sleep_us: 200, liveness_check_ms: 50 }
    }
}

/// What a supervisor run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SupervisorStats {
    /// Frames processed.
    pub frames: u64,
    /// Frames the engine rejected for a bad CRC.
    pub crc_rejected: u64,
    /// Sessions (flights) started.
    pub sessions: u64,
    /// Frame decisions published.
    pub decisions: u64,
    /// Watchdog stale records published.
    pub stale_events: u64,
    /// Dead publishers detected (and their nodes cleaned up).
    pub dead_publishers: u64,
    /// Frames the subscriber lost to buffer overflow (gaps in the frame index).
    pub lost_frames: u64,
}

/// Runs the supervisor until SIGINT/SIGTERM.
pub fn run<E: DecisionEngine>(
    transport: &Transport,
    core: &mut SupervisorCore<E>,
    options: SupervisorOptions,
) -> Result<SupervisorStats, TransportError> {
    let subscriber = transport.telemetry_subscriber()?;
    let publisher = transport.decision_publisher()?;
    run_with(transport, &subscriber, &publisher, core, options)
}

/// Runs with given ports (the loop body of [`run`]).
pub fn run_with<E: DecisionEngine>(
    transport: &Transport,
    subscriber: &TelemetrySubscriber,
    publisher: &DecisionPublisher,
    core: &mut SupervisorCore<E>,
    options: SupervisorOptions,
) -> Result<SupervisorStats, TransportError> {
    let mut stats = SupervisorStats::default();
    let mut last_frame_at: Option<Instant> = None;
    let mut stale_reported = false;
    let mut last_liveness = Instant::now();
    let mut last_index: Option<(u32, u32)> = None;
    let mut polls: u32 = 0;
    let stale = Duration::from_millis(options.stale_ms);
    let spin = Duration::from_micros(options.spin_us);
    let liveness = Duration::from_millis(options.liveness_check_ms);
    loop {
        let mut got = false;
        while let Some(frame) = transport::receive_frame(subscriber)? {
            got = true;
            if let Some((f, i)) = last_index
                && f == frame.flight_id
                && frame.frame_index > i + 1
            {
                stats.lost_frames += u64::from(frame.frame_index - i - 1);
            }
            last_index = Some((frame.flight_id, frame.frame_index));
            let rec = core.on_frame(&frame);
            transport::publish_decision(publisher, rec)?;
            stats.decisions += 1;
        }
        let now = Instant::now();
        if got {
            last_frame_at = Some(now);
            stale_reported = false;
            polls = polls.wrapping_add(1);
            // Signals are checked every few hundred polls while busy (the check takes a lock).
            if polls.is_multiple_of(256) && transport::shutdown_requested() {
                break;
            }
            continue;
        }
        let idle_for = last_frame_at.map(|t| now.duration_since(t));
        // Watchdog: silence after frames is stale.
        if let Some(idle) = idle_for
            && idle >= stale
            && !stale_reported
        {
            stale_reported = true;
            stats.stale_events += 1;
            let silent_us = u64::try_from(idle.as_micros()).unwrap_or(u64::MAX);
            transport::publish_decision(
                publisher,
                core.watchdog_record(reason::WATCHDOG_STALE, silent_us),
            )?;
            eprintln!(
                "supervisor: NO-GO stale: no telemetry for {} ms (flight {})",
                idle.as_millis(),
                core.session_flight().unwrap_or(0)
            );
        }
        // Liveness: a dead publisher's node is cleaned so its restart can connect.
        if idle_for.is_none_or(|i| i >= stale) && now.duration_since(last_liveness) >= liveness {
            last_liveness = now;
            if transport.dead_nodes() > 0 {
                let cleaned = transport.cleanup_dead_nodes();
                if cleaned > 0 {
                    stats.dead_publishers += cleaned;
                    let silent_us = idle_for
                        .map_or(0, |i| u64::try_from(i.as_micros()).unwrap_or(u64::MAX));
                    transport::publish_decision(
                        publisher,
                        core.watchdog_record(reason::WATCHDOG_PUBLISHER_DEAD, silent_us),
                    )?;
                    eprintln!("supervisor: NO-GO: publisher died; cleaned up {cleaned} dead node(s)");
                }
            }
        }
        if idle_for.is_some_and(|i| i < spin) {
            std::hint::spin_loop();
            polls = polls.wrapping_add(1);
            if polls.is_multiple_of(4096) && transport::shutdown_requested() {
                break;
            }
        } else if !transport.cycle(Duration::from_micros(options.idle_sleep_us)) {
            break;
        }
    }
    stats.frames = core.frames();
    stats.sessions = core.sessions();
    stats.crc_rejected = core.engine().crc_rejected();
    Ok(stats)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A test engine with a visible rule, to exercise the host (never used outside tests).
    #[derive(Debug, Default)]
    pub(crate) struct EchoEngine {
        pub resets: u32,
        pub seen: Vec<(usize, u64)>,
    }

    impl DecisionEngine for EchoEngine {
        fn reset(&mut self) {
            self.resets += 1;
            self.seen.clear();
        }
        fn process(&mut self, frame: &[u8], now_us: u64) -> EngineOutput {
            self.seen.push((frame.len(), now_us));
            EngineOutput {
                verdict: if frame.first() == Some(&1) { Verdict::Go } else { Verdict::NoGo },
                reason: if frame.first() == Some(&1) { reason::GO } else { 250 },
                estimate: None,
                touchdown: false,
            }
        }
        fn crc_rejected(&self) -> u64 {
            0
        }
    }

    fn frame(flight: u32, index: u32, t: u64, bytes: &[u8]) -> TelemetryFrame {
        TelemetryFrame::new(t, flight, index, bytes).unwrap()
    }

    #[test]
    fn sessions_follow_flight_ids_and_time_jumps() {
        let mut core = SupervisorCore::new(EchoEngine::default());
        let t0 = 1_000_000_000;
        core.on_frame(&frame(0, 0, t0, &[1]));
        core.on_frame(&frame(0, 1, t0 + 5_000, &[1]));
        assert_eq!(core.sessions(), 1);
        core.on_frame(&frame(1, 0, t0 + 10_000, &[1])); // new flight
        assert_eq!(core.sessions(), 2);
        core.on_frame(&frame(1, 1, t0 + 5_000, &[1])); // time went backwards: restart
        assert_eq!(core.sessions(), 3);
        core.on_frame(&frame(1, 2, t0 + 5_000 + SESSION_GAP_US + 1, &[1])); // long gap
        assert_eq!(core.sessions(), 4);
        core.on_frame(&frame(1, 3, t0 + 5_000 + 2 * SESSION_GAP_US, &[1])); // within the gap
        assert_eq!(core.sessions(), 4);
        assert_eq!(core.engine().resets, 4);
    }

    #[test]
    fn records_carry_the_frame_and_never_upgrade_a_no_go() {
        let mut core = SupervisorCore::new(EchoEngine::default());
        let mut f = frame(4, 9, 77, &[1, 2]);
        f.published_mono_ns = 123;
        let go = core.on_frame(&f);
        assert_eq!((go.verdict(), go.reason, go.flight_id, go.frame_index), (Verdict::Go, 0, 4, 9));
        assert_eq!((go.time_us, go.frame_published_mono_ns, go.source), (77, 123, 0));
        let no = core.on_frame(&frame(4, 10, 78, &[0]));
        assert_eq!(no.verdict(), Verdict::NoGo);
        // an engine reason in the watchdog range is folded into OTHER
        assert_eq!(no.reason, reason::OTHER);
        assert_eq!(core.engine().seen, vec![(2, 77), (1, 78)]);
        let w = core.watchdog_record(reason::WATCHDOG_STALE, 500);
        assert_eq!((w.verdict(), w.time_us, w.source, w.flight_id), (Verdict::NoGo, 578, 1, 4));
        assert_eq!(reason_name(w.reason), "stale");
    }
}
