//! The MAVLink frames the link layer itself reads and writes around the firmware's decisions:
//! splitting received bytes into CRC-valid frames, the supervisor's HEARTBEAT (component 191,
//! MAV_TYPE_ONBOARD_CONTROLLER), TIMESYNC answers, MAV_CMD_SET_MESSAGE_INTERVAL requests, link
//! STATUSTEXTs, and the simulation clock a SITL aircraft sends (`SYSTEM_TIME` from
//! [`SIM_CLOCK_COMPONENT_ID`]).
//!
//! Never decides anything: decision frames are `crate::decision_frames`' (the firmware's
//! encoding).

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavSeverity,
    MavState, MavType, STATUSTEXT_DATA, SYSTEM_TIME_DATA, TIMESYNC_DATA,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MessageData};
use perch_firmware::FrameDecoder;

/// Component id of the SITL aircraft's simulation clock (`SYSTEM_TIME` before every frame,
/// `TIMESYNC` after it): MAV_COMP_ID_USER1. Its own component keeps the telemetry's sequence
/// numbers (component 1) free of gaps.
pub const SIM_CLOCK_COMPONENT_ID: u8 = 25;
/// `SYSTEM_TIME`'s message id.
pub const SYSTEM_TIME_ID: u32 = SYSTEM_TIME_DATA::ID;
/// `TIMESYNC`'s message id.
pub const TIMESYNC_ID: u32 = TIMESYNC_DATA::ID;
/// `HEARTBEAT`'s message id.
pub const HEARTBEAT_ID: u32 = HEARTBEAT_DATA::ID;

/// One CRC-valid frame, copied out of the decoder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnedFrame {
    /// Sequence number.
    pub sequence: u8,
    /// Sender system.
    pub system_id: u8,
    /// Sender component.
    pub component_id: u8,
    /// Message id.
    pub message_id: u32,
    /// The whole frame as received.
    pub bytes: Vec<u8>,
}

impl OwnedFrame {
    /// The message, parsed with the common dialect (`None` if it does not parse).
    pub fn parse(&self) -> Option<MavMessage> {
        let payload_len = usize::from(*self.bytes.get(1)?);
        let payload = self.bytes.get(10..10 + payload_len)?;
        <MavMessage as mavlink::Message>::parse(
            mavlink::MavlinkVersion::V2,
            self.message_id,
            payload,
        )
        .ok()
    }
}

/// How long a byte stream (TCP, serial) may be silent with a frame candidate still incomplete
/// before the candidate is given up ([`Splitter::flush_stalled`]). A frame is sent in one go,
/// so a real one is not silent in its middle for this long: a USB serial adapter delivers at
/// least every 16 ms (an FTDI chip's default latency timer), and 280 bytes (the longest
/// frame) take 3 ms at 921,600 baud.
pub const STREAM_STALL: std::time::Duration = std::time::Duration::from_millis(50);

/// Splits a byte stream into CRC-valid MAVLink v2 frames (the firmware's decoder, so garbage
/// and bad CRCs are dropped and counted exactly as on the aircraft).
#[derive(Debug, Clone, Default)]
pub struct Splitter {
    decoder: FrameDecoder,
    /// Bytes of datagrams that ended inside a frame candidate, and first bytes of stalled
    /// stream candidates, dropped.
    cut_bytes: u64,
    /// Counters of decoders replaced by [`Splitter::push_datagram`] and
    /// [`Splitter::flush_stalled`].
    carried: perch_firmware::DecoderCounters,
    /// The bytes the decoder holds (always the stream's last `decoder.buffered()` bytes), so
    /// a stalled candidate can be rescanned.
    pending: Vec<u8>,
}

fn add(
    a: perch_firmware::DecoderCounters,
    b: perch_firmware::DecoderCounters,
) -> perch_firmware::DecoderCounters {
    perch_firmware::DecoderCounters {
        frames_ok: a.frames_ok.saturating_add(b.frames_ok),
        bad_crc: a.bad_crc.saturating_add(b.bad_crc),
        unknown_id: a.unknown_id.saturating_add(b.unknown_id),
        unsupported_flags: a.unsupported_flags.saturating_add(b.unsupported_flags),
        garbage_bytes: a.garbage_bytes.saturating_add(b.garbage_bytes),
    }
}

impl Splitter {
    /// Appends the frames of one datagram to `out`. MAVLink never spans datagrams, so what is
    /// left of an unfinished candidate at the end is dropped (and counted): a garbage datagram
    /// cannot swallow the start of the next, real one.
    pub fn push_datagram(&mut self, bytes: &[u8], out: &mut Vec<OwnedFrame>) {
        self.push(bytes, out);
        let left = self.decoder.buffered();
        if left > 0 {
            self.cut_bytes += left as u64;
            self.flush_partial();
        }
    }

    /// Drops an unfinished candidate, keeping the counters.
    fn flush_partial(&mut self) {
        let kept = self.decoder.counters();
        self.decoder = FrameDecoder::new();
        self.carried = add(self.carried, kept);
        self.pending.clear();
    }

    /// True when the decoder holds the start of a frame candidate.
    pub fn has_pending(&self) -> bool {
        self.decoder.buffered() > 0
    }

    /// A stream that has been silent for [`STREAM_STALL`] with a candidate still incomplete:
    /// the candidate was no frame (a corrupted length, a stray `0xFD`) and would hold the real
    /// frames behind it until enough further bytes arrive — forever on a lockstep link, where
    /// the peer waits for the answer to the frames it holds. Its first byte is dropped and the
    /// rest rescanned, as the decoder does with a candidate whose CRC fails, until nothing is
    /// held; the frames found are appended to `out`.
    pub fn flush_stalled(&mut self, out: &mut Vec<OwnedFrame>) {
        while self.has_pending() {
            let held = std::mem::take(&mut self.pending);
            self.flush_partial();
            self.cut_bytes += 1;
            self.push(held.get(1..).unwrap_or(&[]), out);
        }
    }

    /// Bytes of datagrams that ended inside a frame candidate.
    pub fn cut_bytes(&self) -> u64 {
        self.cut_bytes
    }

    /// Appends the frames completed by `bytes` (a stream: TCP, serial) to `out`.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<OwnedFrame>) {
        self.decoder.push(bytes, |f| {
            out.push(OwnedFrame {
                sequence: f.sequence,
                system_id: f.system_id,
                component_id: f.component_id,
                message_id: f.message_id,
                bytes: f.bytes.to_vec(),
            });
        });
        // The decoder only ever consumes from the front: what it holds is the stream's tail.
        let keep = self.decoder.buffered();
        if let Some(tail) = bytes.len().checked_sub(keep).and_then(|at| bytes.get(at..)) {
            self.pending.clear();
            self.pending.extend_from_slice(tail);
        } else {
            self.pending.extend_from_slice(bytes);
            let cut = self.pending.len().saturating_sub(keep);
            self.pending.drain(..cut);
        }
    }

    /// What the decoder dropped so far.
    pub fn counters(&self) -> perch_firmware::DecoderCounters {
        add(self.carried, self.decoder.counters())
    }
}

/// Serialises `msg` as one MAVLink v2 frame from `(system, component)`, advancing `sequence`.
pub fn frame<D: MessageData>(system: u8, component: u8, sequence: &mut u8, msg: &D) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message_data(
        MavHeader {
            system_id: u32::from(system),
            component_id: component,
            sequence: *sequence,
        },
        msg,
    );
    *sequence = sequence.wrapping_add(1);
    raw.raw_bytes().to_vec()
}

/// The supervisor's HEARTBEAT: an onboard controller, no autopilot of its own.
pub fn supervisor_heartbeat() -> HEARTBEAT_DATA {
    HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    }
}

/// True for a HEARTBEAT of an autopilot (a vehicle's flight controller, not a ground station,
/// an onboard computer or a component without an autopilot).
pub fn is_autopilot(hb: &HEARTBEAT_DATA) -> bool {
    hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
        && !matches!(
            hb.mavtype,
            MavType::MAV_TYPE_GCS | MavType::MAV_TYPE_ONBOARD_CONTROLLER
        )
}

/// `COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL`: send `message_id` every `interval_us`.
pub fn set_message_interval(
    target_system: u8,
    target_component: u8,
    message_id: u32,
    interval_us: u32,
) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        param1: message_id as f32,
        param2: interval_us as f32,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system,
        target_component,
        confirmation: 0,
    }
}

/// A STATUSTEXT of at most 50 bytes (longer text is cut at a character boundary).
pub fn status_text(severity: MavSeverity, text: &str) -> STATUSTEXT_DATA {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    STATUSTEXT_DATA {
        severity,
        text: mavlink::types::CharArray::from(&text[..end]),
    }
}

/// The simulation clock before a frame: `SYSTEM_TIME` with the frame's receive time.
pub fn sim_clock(receive_time_us: u64) -> SYSTEM_TIME_DATA {
    SYSTEM_TIME_DATA {
        time_unix_usec: receive_time_us,
        time_boot_ms: 0,
    }
}

/// A TIMESYNC request (`tc1 = 0`) carrying `ts1_ns`.
pub fn timesync_request(ts1_ns: i64) -> TIMESYNC_DATA {
    TIMESYNC_DATA {
        tc1: 0,
        ts1: ts1_ns,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_split_back_and_parse() {
        let mut seq = 250u8;
        let mut bytes = frame(1, 191, &mut seq, &supervisor_heartbeat());
        bytes.extend_from_slice(b"garbage");
        bytes.extend(frame(1, 25, &mut seq, &sim_clock(1234)));
        assert_eq!(seq, 252);
        let mut s = Splitter::default();
        let mut out = Vec::new();
        s.push(&bytes, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(
            (out[0].component_id, out[0].message_id),
            (191, HEARTBEAT_ID)
        );
        let Some(MavMessage::SYSTEM_TIME(t)) = out[1].parse() else {
            panic!("{:?}", out[1])
        };
        assert_eq!(t.time_unix_usec, 1234);
        assert!(s.counters().garbage_bytes >= 7);
        // A datagram that ends inside a frame does not swallow the next one.
        let mut seq = 0u8;
        let hb = frame(1, 1, &mut seq, &supervisor_heartbeat());
        out.clear();
        s.push_datagram(&[0xFD, 0x09, 0x00], &mut out);
        s.push_datagram(&hb, &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!(s.cut_bytes(), 3);
        assert!(s.counters().frames_ok >= 3);
        // On a stream, a corrupted frame whose length runs past the bytes that follow holds
        // them until the stream is seen stalled; then the real frames behind it come out.
        let mut s = Splitter::default();
        let mut stream = vec![0xFD, 0xF0, 0x00, 0x00, 0x07, 0x01, 0x01, 0x1E, 0x00, 0x00];
        stream.extend(frame(1, 25, &mut seq, &sim_clock(99)));
        stream.extend_from_slice(&[0x13, 0xFD, 0x20, 0x00]); // a stray candidate, 32 bytes long
        stream.extend(frame(1, 25, &mut seq, &timesync_request(7)));
        out.clear();
        s.push(&stream[..17], &mut out);
        s.push(&stream[17..], &mut out);
        assert!(out.is_empty() && s.has_pending(), "{out:?}");
        s.flush_stalled(&mut out);
        assert!(!s.has_pending());
        let ids: Vec<u32> = out.iter().map(|f| f.message_id).collect();
        assert_eq!(ids, [SYSTEM_TIME_ID, TIMESYNC_ID], "{out:?}");
        assert_eq!(s.cut_bytes(), 2); // the two candidates' first bytes
        // Nothing held: nothing to flush, and a frame after it is found as ever.
        s.flush_stalled(&mut out);
        s.push(&hb, &mut out);
        assert_eq!(out.len(), 3);
        assert!(!is_autopilot(&supervisor_heartbeat()));
        let long = "x".repeat(80);
        assert_eq!(
            status_text(MavSeverity::MAV_SEVERITY_INFO, &long)
                .text
                .to_str()
                .unwrap()
                .len(),
            50
        );
    }
}
