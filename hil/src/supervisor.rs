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

use core::time::Duration;
use std::path::PathBuf;
use std::time::Instant;

use perch_shared::funnel::file::{self, FileError};

use crate::error::Exit;
use crate::funnel_io::FunnelIoError;
use crate::reason;
use crate::report::{self, ReportError};
use crate::transport::{self, DecisionPublisher, TelemetrySubscriber, Transport, TransportError};
use crate::wire::{DecisionEvent, DecisionRecord, TelemetryFrame, Verdict, event_code};

/// Why the supervisor process could not serve, or stopped on a failure.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    /// Bad input: a funnel or configuration the firmware refuses.
    #[error("{0}")]
    Input(String),
    /// The funnel file.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Its statistics could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
}

impl From<FileError> for SupervisorError {
    fn from(e: FileError) -> Self {
        SupervisorError::Funnel(e.into())
    }
}

impl Exit for SupervisorError {
    fn is_input(&self) -> bool {
        match self {
            SupervisorError::Input(_) | SupervisorError::Funnel(_) => true,
            SupervisorError::Transport(e) => e.is_input(),
            SupervisorError::Report(e) => e.is_input(),
        }
    }
}

/// One decision as the engine reports it, already in wire terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineDecision {
    /// Early go-around or contact verdict.
    pub event: DecisionEvent,
    /// GO or NO-GO.
    pub verdict: Verdict,
    /// Reason code.
    pub reason: u8,
    /// Judged box `[q, q̇, radius q, radius q̇]` (SI), if any.
    pub state: Option<[f64; 4]>,
    /// V at the centre, sup V over the box, level, smallest barrier lower bound (NaN if not
    /// evaluated).
    pub funnel_values: [f64; 4],
}

/// Counters an engine keeps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EngineCounters {
    /// Frames that passed the CRC.
    pub frames_ok: u64,
    /// Frames dropped for a bad CRC.
    pub bad_crc: u64,
    /// Bytes outside any frame.
    pub garbage_bytes: u64,
    /// Decisions emitted.
    pub decisions: u64,
}

/// A touchdown decision engine: bytes and `now_us` in, decisions out. Implemented for the
/// firmware core; anything implementing it is driven identically live and in replay.
pub trait DecisionEngine {
    /// Forgets everything (a new flight); counters keep running.
    fn reset(&mut self);
    /// Processes one received frame (possibly corrupted) at receive time `now_us`, appending
    /// the decisions it caused.
    fn process(&mut self, frame: &[u8], now_us: u64, out: &mut Vec<EngineDecision>);
    /// Only time passed (staleness); appends any decision that caused.
    fn tick(&mut self, now_us: u64, out: &mut Vec<EngineDecision>);
    /// The standing verdict and its reason and values (the latched contact verdict, if any).
    fn standing(&self) -> Option<EngineDecision>;
    /// Counters since creation.
    fn counters(&self) -> EngineCounters;
}

/// `perch-firmware`'s supervisor as a [`DecisionEngine`].
#[derive(Debug, Clone)]
pub struct FirmwareEngine {
    pristine: perch_firmware::Supervisor,
    live: perch_firmware::Supervisor,
    carried: EngineCounters,
}

impl FirmwareEngine {
    /// An engine for a binary funnel artifact and a firmware configuration. A refused artifact
    /// or configuration is an error here (the firmware itself would only ever say NO-GO).
    pub fn new(config: perch_firmware::SupervisorConfig, artifact: &[u8]) -> Result<Self, String> {
        let sup = perch_firmware::Supervisor::new(config, artifact);
        if let Some(e) = sup.funnel_error() {
            return Err(format!("the firmware refused the funnel artifact: {e}"));
        }
        if let Some(e) = sup.config_error() {
            return Err(format!("the firmware refused its configuration: {e}"));
        }
        Ok(Self {
            pristine: sup.clone(),
            live: sup,
            carried: EngineCounters::default(),
        })
    }

    fn convert(d: &perch_firmware::Decision) -> EngineDecision {
        let code = d.reason.code();
        let reason = u8::try_from(code)
            .ok()
            .filter(|c| *c < reason::WATCHDOG_BASE)
            .unwrap_or(reason::UNKNOWN);
        let s = d.state;
        let state_known = [s.q_a_rad, s.q_a_dot_rad_s].iter().all(|v| v.is_finite());
        let n = usize::from(d.n_barriers).min(d.margins_lower.len());
        let margin = d
            .margins_lower
            .get(..n)
            .unwrap_or(&[])
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let margin = if n == 0 || !d.v_upper.is_finite() {
            f64::NAN
        } else {
            margin
        };
        EngineDecision {
            event: match d.kind {
                perch_firmware::DecisionKind::EarlyGoAround => DecisionEvent::EarlyGoAround,
                perch_firmware::DecisionKind::ContactVerdict => DecisionEvent::ContactVerdict,
            },
            // GO only when the firmware says GO for the one GO reason.
            verdict: if d.verdict == perch_firmware::Verdict::Go && reason == reason::INSIDE_FUNNEL
            {
                Verdict::Go
            } else {
                Verdict::NoGo
            },
            reason,
            state: state_known.then_some([
                s.q_a_rad,
                s.q_a_dot_rad_s,
                s.q_a_radius_rad,
                s.q_a_dot_radius_rad_s,
            ]),
            funnel_values: [d.v, d.v_upper, d.level, margin],
        }
    }

    fn live_counters(&self) -> EngineCounters {
        let c = self.live.counters();
        EngineCounters {
            frames_ok: u64::from(c.decoder.frames_ok),
            bad_crc: u64::from(c.decoder.bad_crc),
            garbage_bytes: u64::from(c.decoder.garbage_bytes),
            decisions: u64::from(c.decisions),
        }
    }
}

impl DecisionEngine for FirmwareEngine {
    fn reset(&mut self) {
        let c = self.live_counters();
        self.carried.frames_ok += c.frames_ok;
        self.carried.bad_crc += c.bad_crc;
        self.carried.garbage_bytes += c.garbage_bytes;
        self.carried.decisions += c.decisions;
        self.live = self.pristine.clone();
    }

    fn process(&mut self, frame: &[u8], now_us: u64, out: &mut Vec<EngineDecision>) {
        self.live
            .push_bytes_with(frame, now_us, |d| out.push(Self::convert(&d)));
    }

    fn tick(&mut self, now_us: u64, out: &mut Vec<EngineDecision>) {
        if let Some(d) = self.live.step(perch_firmware::Input::Tick, now_us) {
            out.push(Self::convert(&d));
        }
    }

    fn standing(&self) -> Option<EngineDecision> {
        self.live.latched().map(Self::convert)
    }

    fn counters(&self) -> EngineCounters {
        let c = self.live_counters();
        EngineCounters {
            frames_ok: self.carried.frames_ok + c.frames_ok,
            bad_crc: self.carried.bad_crc + c.bad_crc,
            garbage_bytes: self.carried.garbage_bytes + c.garbage_bytes,
            decisions: self.carried.decisions + c.decisions,
        }
    }
}

/// Says on stderr who vouches for the funnel the firmware accepted (the key ID, or that it is
/// unsigned and allowed for development).
pub fn report_signer(
    path: &std::path::Path,
    config: &perch_firmware::SupervisorConfig,
    artifact: &[u8],
) {
    if let Ok(accepted) = config.artifact_trust.check(artifact) {
        eprintln!("funnel {}: {}", path.display(), accepted.signer);
    }
}

/// Prediction horizon SITL gives the firmware by default (s); see [`sitl_firmware_config`].
pub const SITL_PREDICTION_HORIZON_S: f64 = 0.1;

/// The firmware configuration SITL uses by default: the firmware's defaults, except a
/// prediction horizon of 100 ms. The early go-around fires only on a predicted box certainly
/// outside the funnel, so a longer horizon sends more doomed approaches around without costing
/// GOs. Measured (`campaign --in-process --n 2000 --seed 5`, nominal certified funnel): horizon
/// 30 ms → 32 go-arounds, 100 ms → 781, 150 ms → 781, all with go_recall_inside 87.7 % and no
/// false go-around (further out the window may still hold the pitch-up manoeuvre, and the
/// firmware makes no prediction from samples that fail its residual test). At 3 m/s, 100 ms is
/// 30 cm from the wall.
pub fn sitl_firmware_config() -> perch_firmware::SupervisorConfig {
    perch_firmware::SupervisorConfig {
        prediction_horizon_s: SITL_PREDICTION_HORIZON_S,
        ..Default::default()
    }
}

/// Receive-time jump that starts a new session even without a flight-id change (µs): a
/// restarted aircraft or the next flight in a log. Much longer than any staleness bound and
/// much shorter than the gap between simulated flights.
pub const SESSION_GAP_US: u64 = 3_000_000;

/// The session rule, the one for live runs and replays: after a session whose flight and last
/// receive time are `current`, `frame` starts a new session when there is no session yet, it
/// belongs to another flight, or its receive time jumps (backwards, or forwards by more than
/// [`SESSION_GAP_US`]).
pub fn starts_session_after(current: Option<(u32, u64)>, frame: &TelemetryFrame) -> bool {
    match current {
        Some((flight, t)) => {
            flight != frame.flight_id
                || frame.receive_time_us < t
                || frame.receive_time_us - t > SESSION_GAP_US
        }
        None => true,
    }
}

fn fill(rec: &mut DecisionRecord, d: &EngineDecision) {
    rec.verdict = u8::from(d.verdict == Verdict::Go);
    rec.event = match d.event {
        DecisionEvent::Status => event_code::STATUS,
        DecisionEvent::EarlyGoAround => event_code::EARLY_GO_AROUND,
        DecisionEvent::ContactVerdict => event_code::CONTACT_VERDICT,
        DecisionEvent::Watchdog => event_code::WATCHDOG,
    };
    rec.reason = d.reason;
    if let Some([q, qd, rq, rqd]) = d.state {
        rec.state_valid = 1;
        rec.q_a_rad = q;
        rec.q_a_dot_rad_s = qd;
        rec.q_a_radius_rad = rq;
        rec.q_a_dot_radius_rad_s = rqd;
    }
    [rec.v_value, rec.v_upper, rec.level, rec.margin] = d.funnel_values;
}

/// Hosts an engine: session boundaries and decision records. Pure: no transport, no clock.
#[derive(Debug)]
pub struct SupervisorCore<E> {
    engine: E,
    session_flight: Option<u32>,
    last_receive_us: Option<u64>,
    sessions: u64,
    frames: u64,
    scratch: Vec<EngineDecision>,
}

impl<E: DecisionEngine> SupervisorCore<E> {
    /// A core around `engine`.
    pub fn new(engine: E) -> Self {
        Self {
            engine,
            session_flight: None,
            last_receive_us: None,
            sessions: 0,
            frames: 0,
            scratch: Vec::with_capacity(4),
        }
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

    /// Receive time of the last frame (or watchdog tick).
    pub fn last_receive_us(&self) -> Option<u64> {
        self.last_receive_us
    }

    /// Flight of the current session.
    pub fn session_flight(&self) -> Option<u32> {
        self.session_flight
    }

    /// True when `frame` must start a new session (see [`starts_session_after`]).
    pub fn starts_session(&self, frame: &TelemetryFrame) -> bool {
        starts_session_after(self.session_flight.zip(self.last_receive_us), frame)
    }

    /// Processes one frame; `emit` receives its records in order, the last flagged
    /// `frame_last` (a status record when the frame caused no decision).
    pub fn on_frame(&mut self, frame: &TelemetryFrame, mut emit: impl FnMut(DecisionRecord)) {
        if self.starts_session(frame) {
            self.engine.reset();
            self.sessions += 1;
            self.session_flight = Some(frame.flight_id);
        }
        self.last_receive_us = Some(frame.receive_time_us);
        self.frames += 1;
        self.scratch.clear();
        self.engine.process(
            frame.frame_bytes(),
            frame.receive_time_us,
            &mut self.scratch,
        );
        let mut base = DecisionRecord::empty();
        base.time_us = frame.receive_time_us;
        base.frame_published_mono_ns = frame.published_mono_ns;
        base.flight_id = frame.flight_id;
        base.frame_index = frame.frame_index;
        let n = self.scratch.len();
        for (i, d) in self.scratch.iter().enumerate() {
            let mut rec = base;
            fill(&mut rec, d);
            rec.frame_last = u8::from(i + 1 == n);
            emit(rec);
        }
        if n == 0 {
            let mut rec = base;
            match self.engine.standing() {
                Some(latched) => {
                    fill(&mut rec, &latched);
                    rec.event = event_code::STATUS;
                }
                None => rec.reason = reason::NO_DECISION,
            }
            rec.frame_last = 1;
            emit(rec);
        }
    }

    /// Watchdog: `silent_us` of silence since the last frame. Ticks the engine at the
    /// extrapolated time (its own staleness rules apply) and returns its decisions followed by
    /// a watchdog NO-GO naming `reason_code`. All records are marked as watchdog records.
    pub fn on_silence(
        &mut self,
        reason_code: u8,
        silent_us: u64,
        tick_engine: bool,
    ) -> Vec<DecisionRecord> {
        let now_us = self.last_receive_us.unwrap_or(0).saturating_add(silent_us);
        let mut out = Vec::new();
        self.scratch.clear();
        if tick_engine && self.session_flight.is_some() {
            self.engine.tick(now_us, &mut self.scratch);
            // Later frames of a resumed publisher with earlier times start a new session.
            self.last_receive_us = Some(now_us);
        }
        let mut base = DecisionRecord::empty();
        base.time_us = now_us;
        base.flight_id = self.session_flight.unwrap_or(0);
        base.frame_index = u32::MAX;
        base.source = 1;
        for d in &self.scratch {
            let mut rec = base;
            fill(&mut rec, d);
            out.push(rec);
        }
        let mut rec = base;
        rec.verdict = 0;
        rec.event = event_code::WATCHDOG;
        rec.reason = reason_code;
        out.push(rec);
        out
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
    /// On silence, also tick the engine at the extrapolated time so its own staleness rules
    /// apply (default true). Replay turns it off: its decisions then depend on frames only.
    pub tick_engine_on_silence: bool,
}

impl Default for SupervisorOptions {
    fn default() -> Self {
        Self {
            stale_ms: 100,
            spin_us: 20_000,
            idle_sleep_us: 200,
            liveness_check_ms: 50,
            tick_engine_on_silence: true,
        }
    }
}

/// What a supervisor run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SupervisorStats {
    /// Frames processed.
    pub frames: u64,
    /// Engine counters (CRC-valid frames, bad CRC, garbage bytes, decisions).
    pub engine: EngineCounters,
    /// Sessions (flights) started.
    pub sessions: u64,
    /// Records published (frame and watchdog).
    pub records: u64,
    /// Watchdog stale events.
    pub stale_events: u64,
    /// Dead nodes detected and cleaned up while the telemetry was silent.
    pub dead_nodes_cleaned: u64,
    /// Frames the subscriber lost to buffer overflow (gaps in the frame index).
    pub lost_frames: u64,
}

/// One supervisor process: the funnel it serves, the firmware's configuration, the loop's
/// settings and where its statistics go.
#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorRun {
    /// Isolation prefix (else $PERCH_SITL_PREFIX).
    pub service_prefix: Option<String>,
    /// Funnel artifact (binary or JSON).
    pub funnel: PathBuf,
    /// The firmware's configuration.
    pub firmware: perch_firmware::SupervisorConfig,
    /// The loop's settings.
    pub options: SupervisorOptions,
    /// Write the run's statistics here on exit (JSON).
    pub stats: Option<PathBuf>,
}

/// The supervisor process: loads the funnel, hosts the firmware on it until SIGINT/SIGTERM,
/// then reports its statistics. A funnel or configuration the firmware refuses is an error
/// before anything is served.
pub fn serve(s: &SupervisorRun) -> Result<(), SupervisorError> {
    let prefix = transport::checked_prefix(s.service_prefix.as_deref())?;
    let loaded = file::load(&s.funnel)?;
    let artifact = loaded.sealed_binary().map_err(FileError::Encode)?;
    let engine = FirmwareEngine::new(s.firmware, &artifact).map_err(SupervisorError::Input)?;
    report_signer(&s.funnel, &s.firmware, &artifact);
    let node = format!("perch_supervisor_{}", std::process::id());
    let t = Transport::open(&node, prefix.as_deref())?;
    let mut core = SupervisorCore::new(engine);
    eprintln!(
        "supervisor: serving {} (funnel {})",
        transport::service_name(prefix.as_deref(), transport::TELEMETRY_SERVICE),
        s.funnel.display()
    );
    let stats = run(&t, &mut core, s.options)?;
    let text = report::pretty_json(&stats)?;
    if let Some(p) = &s.stats {
        report::write_atomic(p, &text)?;
    }
    eprintln!(
        "supervisor: stopped: {}",
        String::from_utf8_lossy(&text).replace('\n', " ")
    );
    Ok(())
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

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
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
    let mut send_error: Option<TransportError> = None;
    let stale = Duration::from_millis(options.stale_ms);
    let spin = Duration::from_micros(options.spin_us);
    let liveness = Duration::from_millis(options.liveness_check_ms);
    loop {
        let mut got = false;
        while let Some(frame) = transport::receive_frame(subscriber)? {
            got = true;
            if let Some((f, i)) = last_index
                && f == frame.flight_id
                && frame.frame_index > i.saturating_add(1)
            {
                stats.lost_frames += u64::from(frame.frame_index - i - 1);
            }
            last_index = Some((frame.flight_id, frame.frame_index));
            core.on_frame(&frame, |rec| {
                if send_error.is_none() {
                    match transport::publish_decision(publisher, rec) {
                        Ok(()) => stats.records += 1,
                        Err(e) => send_error = Some(e),
                    }
                }
            });
            if let Some(e) = send_error.take() {
                return Err(e);
            }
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
            for rec in core.on_silence(
                reason::WATCHDOG_STALE,
                micros(idle),
                options.tick_engine_on_silence,
            ) {
                transport::publish_decision(publisher, rec)?;
                stats.records += 1;
            }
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
                    stats.dead_nodes_cleaned += cleaned;
                    let silent = idle_for.map_or(0, micros);
                    for rec in core.on_silence(
                        reason::WATCHDOG_PUBLISHER_DEAD,
                        silent,
                        options.tick_engine_on_silence,
                    ) {
                        transport::publish_decision(publisher, rec)?;
                        stats.records += 1;
                    }
                    eprintln!("supervisor: NO-GO: a peer died; cleaned up {cleaned} dead node(s)");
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
    stats.engine = core.engine().counters();
    Ok(stats)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A test engine with a visible rule, to exercise the host (never used outside tests):
    /// a frame starting with 1 is a GO contact verdict, 2 an early go-around, anything else
    /// no decision; 250 as the second byte is an out-of-range reason.
    #[derive(Debug, Default)]
    pub(crate) struct RuleEngine {
        pub resets: u32,
        pub seen: Vec<(usize, u64)>,
        pub latched: Option<EngineDecision>,
    }

    impl DecisionEngine for RuleEngine {
        fn reset(&mut self) {
            self.resets += 1;
            self.seen.clear();
            self.latched = None;
        }
        fn process(&mut self, frame: &[u8], now_us: u64, out: &mut Vec<EngineDecision>) {
            self.seen.push((frame.len(), now_us));
            let d = |event, verdict, reason| EngineDecision {
                event,
                verdict,
                reason,
                state: Some([1.0, 2.0, 0.1, 0.2]),
                funnel_values: [0.5, 0.6, 1.0, 0.3],
            };
            match frame.first() {
                Some(1) => {
                    let v = d(DecisionEvent::ContactVerdict, Verdict::Go, 0);
                    self.latched = Some(v);
                    out.push(v);
                }
                Some(2) => out.push(d(DecisionEvent::EarlyGoAround, Verdict::NoGo, 2)),
                _ => {}
            }
        }
        fn tick(&mut self, _now_us: u64, out: &mut Vec<EngineDecision>) {
            out.push(EngineDecision {
                event: DecisionEvent::EarlyGoAround,
                verdict: Verdict::NoGo,
                reason: 3,
                state: None,
                funnel_values: [f64::NAN; 4],
            });
        }
        fn standing(&self) -> Option<EngineDecision> {
            self.latched
        }
        fn counters(&self) -> EngineCounters {
            EngineCounters::default()
        }
    }

    fn frame(flight: u32, index: u32, t: u64, bytes: &[u8]) -> TelemetryFrame {
        TelemetryFrame::new(t, flight, index, bytes).unwrap()
    }

    fn records<E: DecisionEngine>(
        core: &mut SupervisorCore<E>,
        f: &TelemetryFrame,
    ) -> Vec<DecisionRecord> {
        let mut v = Vec::new();
        core.on_frame(f, |r| v.push(r));
        v
    }

    #[test]
    fn sessions_follow_flight_ids_and_time_jumps() {
        let mut core = SupervisorCore::new(RuleEngine::default());
        let t0 = 1_000_000_000;
        records(&mut core, &frame(0, 0, t0, &[0]));
        records(&mut core, &frame(0, 1, t0 + 5_000, &[0]));
        assert_eq!(core.sessions(), 1);
        records(&mut core, &frame(1, 0, t0 + 10_000, &[0])); // new flight
        assert_eq!(core.sessions(), 2);
        records(&mut core, &frame(1, 1, t0 + 5_000, &[0])); // time went backwards: restart
        assert_eq!(core.sessions(), 3);
        records(
            &mut core,
            &frame(1, 2, t0 + 5_000 + SESSION_GAP_US + 1, &[0]),
        ); // long gap
        assert_eq!(core.sessions(), 4);
        records(
            &mut core,
            &frame(1, 3, t0 + 5_000 + 2 * SESSION_GAP_US, &[0]),
        ); // within
        assert_eq!(core.sessions(), 4);
        assert_eq!(core.engine().resets, 4);
    }

    #[test]
    fn every_frame_ends_with_one_last_record_carrying_the_frame() {
        let mut core = SupervisorCore::new(RuleEngine::default());
        let mut f = frame(4, 9, 77, &[0, 9]);
        f.published_mono_ns = 123;
        let r = records(&mut core, &f);
        assert_eq!(r.len(), 1);
        let status = r[0];
        assert_eq!(
            (status.verdict(), status.event(), status.frame_last),
            (Verdict::NoGo, DecisionEvent::Status, 1)
        );
        assert_eq!(reason::name(status.reason), "no-decision");
        assert_eq!(
            (
                status.time_us,
                status.frame_published_mono_ns,
                status.flight_id,
                status.frame_index
            ),
            (77, 123, 4, 9)
        );

        let r = records(&mut core, &frame(4, 10, 78, &[2]));
        assert_eq!(r.len(), 1);
        assert_eq!(
            (r[0].event(), r[0].verdict(), r[0].frame_last, r[0].reason),
            (DecisionEvent::EarlyGoAround, Verdict::NoGo, 1, 2)
        );
        assert_eq!(
            (r[0].state_valid, r[0].q_a_rad, r[0].v_upper),
            (1, 1.0, 0.6)
        );

        let r = records(&mut core, &frame(4, 11, 79, &[1]));
        assert_eq!(
            (r[0].event(), r[0].verdict()),
            (DecisionEvent::ContactVerdict, Verdict::Go)
        );
        // the latched GO shows in later status records
        let r = records(&mut core, &frame(4, 12, 80, &[0]));
        assert_eq!(
            (r[0].event(), r[0].verdict(), reason::name(r[0].reason)),
            (DecisionEvent::Status, Verdict::Go, "inside-funnel")
        );
        assert_eq!(core.engine().seen, vec![(2, 77), (1, 78), (1, 79), (1, 80)]);
    }

    #[test]
    fn silence_ticks_the_engine_and_adds_a_watchdog_no_go() {
        let mut core = SupervisorCore::new(RuleEngine::default());
        records(&mut core, &frame(4, 0, 1_000, &[0]));
        assert_eq!(core.on_silence(reason::WATCHDOG_STALE, 100, false).len(), 1);
        let w = core.on_silence(reason::WATCHDOG_STALE, 400, true);
        assert_eq!(w.len(), 2);
        assert!(
            w.iter()
                .all(|r| r.source == 1 && r.verdict() == Verdict::NoGo && r.time_us == 1_400)
        );
        assert_eq!(w[0].event(), DecisionEvent::EarlyGoAround);
        assert_eq!(
            (w[1].event(), reason::name(w[1].reason)),
            (DecisionEvent::Watchdog, "stale")
        );
        // a resumed stream with an earlier time starts a new session
        records(&mut core, &frame(4, 1, 1_200, &[0]));
        assert_eq!(core.sessions(), 2);
    }
}
