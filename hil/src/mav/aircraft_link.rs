//! The simulated aircraft on a live MAVLink link (`perch-sitl aircraft --mavlink URL`): a
//! lockstep [`Link`] that sends each telemetry frame as a datagram, between the simulation
//! clock (`SYSTEM_TIME` with the frame's receive time, before it) and a `TIMESYNC` request
//! (after it), both from [`SIM_CLOCK_COMPONENT_ID`], and waits for the TIMESYNC answer. The
//! supervisor handles a link's frames in order, so the decision messages that arrive before
//! that answer are the answer to this frame — also through a router such as MAVProxy.
//!
//! Decisions are read back from the firmware's messages (`crate::decision_frames::read_back`):
//! verdict, reason, event (a `MAV_CMD_DO_GO_AROUND` marks an early go-around) and sup V (as
//! f32, what NAMED_VALUE_FLOAT carries). The judged box is not on the link, so these records
//! carry none. This module never decides anything and never reads a decision out of anything
//! but frames from the decision component.

use std::time::{Duration, Instant};

use mavlink::dialects::common::MavMessage;

use super::frames::{
    self, OwnedFrame, SIM_CLOCK_COMPONENT_ID, STREAM_STALL, Splitter, TIMESYNC_ID,
};
use super::socket::{MAX_DATAGRAM_BYTES, MavSocket};
use crate::decision_frames::{DECISION_COMPONENT_ID, RecordedDecision, read_back};
use crate::link::{Link, LinkError};
use crate::reason;
use crate::transport;
use crate::wire::{DecisionRecord, TelemetryFrame, event_code};
use perch_firmware::decision::STATUS_PREFIX;

/// Interval between connection probes while waiting for the supervisor.
const PROBE_PERIOD: Duration = Duration::from_millis(100);
/// `ts1` of a connection probe (no frame has this receive time).
const PROBE_TS1_NS: i64 = 1;

/// The aircraft's lockstep MAVLink link.
#[derive(Debug)]
pub struct MavlinkLink {
    socket: MavSocket,
    splitter: Splitter,
    system_id: u8,
    clock_seq: u8,
    answer_timeout: Duration,
    buf: Vec<u8>,
    frames: Vec<OwnedFrame>,
    decision_frames: Vec<(u64, Vec<u8>)>,
    /// When bytes last arrived (a stream's stall, [`STREAM_STALL`]).
    last_bytes: Instant,
    /// Watchdog NO-GOs received (not answers to any frame).
    pub watchdog: u64,
}

fn link_err(e: &std::io::Error) -> LinkError {
    LinkError::Mavlink(e.to_string())
}

impl MavlinkLink {
    /// A link on `socket` for telemetry of `system_id`; waits up to `connect_timeout` for the
    /// supervisor to answer a TIMESYNC probe.
    pub fn connect(
        socket: MavSocket,
        system_id: u8,
        connect_timeout: Duration,
        answer_timeout: Duration,
    ) -> Result<Self, LinkError> {
        let mut link = Self {
            socket,
            splitter: Splitter::default(),
            system_id,
            clock_seq: 0,
            answer_timeout,
            buf: vec![0u8; MAX_DATAGRAM_BYTES],
            frames: Vec::new(),
            decision_frames: Vec::new(),
            last_bytes: Instant::now(),
            watchdog: 0,
        };
        let start = Instant::now();
        loop {
            link.send_clock_msg(&frames::timesync_request(PROBE_TS1_NS))?;
            let probe_until = Instant::now() + PROBE_PERIOD;
            while Instant::now() < probe_until {
                if transport::shutdown_requested() {
                    return Err(LinkError::Interrupted);
                }
                if link.poll(PROBE_TS1_NS, Duration::from_millis(10))? {
                    link.decision_frames.clear();
                    return Ok(link);
                }
            }
            if start.elapsed() > connect_timeout {
                return Err(LinkError::NoPeer {
                    waited_ms: u64::try_from(connect_timeout.as_millis()).unwrap_or(u64::MAX),
                    subscribers: 0,
                    wanted: 1,
                });
            }
        }
    }

    fn send_clock_msg<D: mavlink::MessageData>(&mut self, msg: &D) -> Result<(), LinkError> {
        let bytes = frames::frame(
            self.system_id,
            SIM_CLOCK_COMPONENT_ID,
            &mut self.clock_seq,
            msg,
        );
        self.socket.send(&bytes).map_err(|e| link_err(&e))
    }

    /// Reads for up to `wait`; collects decision frames; true once the TIMESYNC answer with
    /// `ts1` arrived.
    fn poll(&mut self, ts1: i64, wait: Duration) -> Result<bool, LinkError> {
        let n = self
            .socket
            .recv(&mut self.buf, wait)
            .map_err(|e| link_err(&e))?;
        self.frames.clear();
        if n == 0 {
            // A stream stalled on a candidate that is no frame: rescan what it holds.
            if self.socket.is_datagram()
                || !self.splitter.has_pending()
                || self.last_bytes.elapsed() < STREAM_STALL
            {
                return Ok(false);
            }
            self.splitter.flush_stalled(&mut self.frames);
        } else {
            self.last_bytes = Instant::now();
            let bytes = self.buf.get(..n).unwrap_or(&[]);
            if self.socket.is_datagram() {
                self.splitter.push_datagram(bytes, &mut self.frames);
            } else {
                self.splitter.push(bytes, &mut self.frames);
            }
        }
        let mut answered = false;
        for f in &self.frames {
            if f.component_id != DECISION_COMPONENT_ID {
                continue;
            }
            if f.message_id == TIMESYNC_ID {
                if let Some(MavMessage::TIMESYNC(t)) = f.parse()
                    && t.tc1 != 0
                    && t.ts1 == ts1
                {
                    answered = true;
                }
                continue;
            }
            self.decision_frames.push((0, f.bytes.clone()));
        }
        Ok(answered)
    }

    /// The records of the decisions read so far, for `frame`.
    fn records_for(&mut self, frame: &TelemetryFrame) -> Vec<DecisionRecord> {
        let decisions = read_back(&self.decision_frames);
        self.decision_frames.clear();
        let mut out = Vec::with_capacity(decisions.len() + 1);
        for d in decisions {
            match record_of(&d, frame) {
                Some(rec) => out.push(rec),
                None if d.text.starts_with(STATUS_PREFIX) => self.watchdog += 1,
                None => {}
            }
        }
        let mut last = DecisionRecord::empty();
        last.time_us = frame.receive_time_us;
        last.frame_published_mono_ns = frame.published_mono_ns;
        last.flight_id = frame.flight_id;
        last.frame_index = frame.frame_index;
        last.event = event_code::STATUS;
        last.reason = reason::NO_DECISION;
        last.frame_last = 1;
        out.push(last);
        out
    }
}

/// A firmware decision read back from the link as the record of `frame`; `None` for a
/// watchdog NO-GO (a reason code the firmware never gives) and for a STATUSTEXT that is no
/// decision's (`"PERCH GO …"` with PERCH_VRD +1, `"PERCH NOGO …"` with a negative one).
fn record_of(d: &RecordedDecision, frame: &TelemetryFrame) -> Option<DecisionRecord> {
    let word = if d.verdict_value == 1 { "GO " } else { "NOGO " };
    if !d
        .text
        .strip_prefix(STATUS_PREFIX)
        .is_some_and(|t| t.starts_with(word))
    {
        return None; // not a decision's STATUSTEXT
    }
    let go = d.verdict_value == 1;
    let code = if go {
        0
    } else {
        d.verdict_value.checked_neg()?
    };
    let code = u8::try_from(code).ok()?;
    if code >= reason::WATCHDOG_BASE {
        return None;
    }
    let mut rec = DecisionRecord::empty();
    rec.time_us = frame.receive_time_us;
    rec.flight_id = frame.flight_id;
    rec.frame_index = frame.frame_index;
    rec.verdict = u8::from(go);
    rec.reason = code;
    rec.event = if d.go_around {
        event_code::EARLY_GO_AROUND
    } else {
        event_code::CONTACT_VERDICT
    };
    rec.v_upper = f64::from(d.v_upper);
    Some(rec)
}

impl Link for MavlinkLink {
    fn send(&mut self, mut frame: TelemetryFrame) -> Result<Vec<DecisionRecord>, LinkError> {
        let ts1 = i64::try_from(frame.receive_time_us)
            .unwrap_or(i64::MAX)
            .saturating_mul(1000);
        self.send_clock_msg(&frames::sim_clock(frame.receive_time_us))?;
        frame.published_mono_ns = transport::monotonic_ns_or_zero();
        self.socket
            .send(frame.frame_bytes())
            .map_err(|e| link_err(&e))?;
        self.send_clock_msg(&frames::timesync_request(ts1))?;
        let start = Instant::now();
        loop {
            if self.poll(ts1, Duration::from_millis(20))? {
                return Ok(self.records_for(&frame));
            }
            if transport::shutdown_requested() {
                return Err(LinkError::Interrupted);
            }
            if start.elapsed() > self.answer_timeout {
                return Err(LinkError::Timeout {
                    flight_id: frame.flight_id,
                    frame_index: frame.frame_index,
                    timeout_ms: u64::try_from(self.answer_timeout.as_millis()).unwrap_or(u64::MAX),
                });
            }
        }
    }
}
