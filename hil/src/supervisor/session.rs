//! The pure host of a decision engine: session boundaries (the one rule, for live runs and
//! replays) and one decision record per frame, plus the watchdog's records on silence. No
//! transport and no clock: time is the frames' receive time.

use super::engine::{DecisionEngine, EngineDecision};
use crate::reason;
use crate::wire::{DecisionEvent, DecisionRecord, TelemetryFrame, Verdict, event_code};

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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::supervisor::engine::EngineCounters;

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
