//! MAVLink v2 frame boundary detection over bytes that arrive in arbitrary chunks.
//!
//! A pure decoder over one fixed buffer of [`BUFFER_LEN`] bytes (one maximum-size frame): it
//! finds the `0xFD` marker, waits for the announced length, checks the CRC-16/MCRF4XX with the
//! message's CRC_EXTRA from the `mavlink` common dialect, and hands out each valid frame. A
//! rejected candidate (bad CRC, unknown message id, unsupported incompatibility flags) is
//! retried from its second byte, so a real frame hidden behind garbage or a corrupted frame is
//! never lost. Everything it drops is counted ([`DecoderCounters`]).
//!
//! Why not the crate's `MavlinkReader`: it pulls from a blocking `Read`, and its frame
//! decoder (private to the crate) drops bad-CRC and unknown candidates without counting them.
//! The `mavlink` crate is still what defines the frames here: CRC-16 (`calculate_crc`),
//! CRC_EXTRA per message id (`MavMessage::extra_crc`), payload parsing (`MessageData::deser`,
//! [`RawFrame::parse`]) and, in tests, the writer that produced the frames.
//!
//! It never allocates, never panics and never blocks: with an incomplete frame it keeps the
//! bytes and returns. MAVLink v1 (`0xFE`) frames are not part of the telemetry contract and
//! are skipped as garbage.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkVersion, Message, consts};

/// MAVLink v2 start-of-frame marker.
pub const STX_V2: u8 = mavlink::MAV_STX_V2;
/// Marker + 9 header bytes (no 32-bit system id).
const HEADER_LEN: usize = consts::STX_SIZE + consts::v2::MIN_HEADER_SIZE;
/// CRC-16 length.
const CHECKSUM_LEN: usize = consts::CHECKSUM_SIZE;
/// Signature length of a signed frame.
const SIGNATURE_LEN: usize = consts::v2::SIGNATURE_SIZE;
/// Incompatibility flag: the frame is signed.
const IFLAG_SIGNED: u8 = consts::v2::IFLAG_SIGNED;
/// Decoder buffer: the largest standard v2 frame (marker, header, 255 payload, CRC, signature;
/// 280 bytes).
pub const BUFFER_LEN: usize = HEADER_LEN + consts::MAX_PAYLOAD_LEN + CHECKSUM_LEN + SIGNATURE_LEN;

/// What the decoder saw and dropped, since boot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DecoderCounters {
    /// Frames with a valid CRC and a known message id.
    pub frames_ok: u32,
    /// Candidates of a known message id whose CRC did not match (dropped).
    pub bad_crc: u32,
    /// Candidates whose message id is not in the common dialect (dropped; their CRC cannot be
    /// checked, so they are treated like garbage and rescanned).
    pub unknown_id: u32,
    /// Candidates with incompatibility flags this decoder does not support (dropped).
    pub unsupported_flags: u32,
    /// Bytes discarded while looking for a frame marker.
    pub garbage_bytes: u32,
}

/// One CRC-valid MAVLink v2 frame, borrowed from the decoder buffer.
#[derive(Debug, Clone, Copy)]
pub struct RawFrame<'a> {
    /// Sequence number.
    pub sequence: u8,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// Message id.
    pub message_id: u32,
    /// Payload (possibly truncated by MAVLink 2 trailing-zero truncation).
    pub payload: &'a [u8],
    /// The whole frame as received.
    pub bytes: &'a [u8],
}

impl RawFrame<'_> {
    /// Parse the payload with the common dialect.
    pub fn parse(&self) -> Result<MavMessage, mavlink::error::ParserError> {
        MavMessage::parse(MavlinkVersion::V2, self.message_id, self.payload)
    }
}

/// Result of examining the buffer front.
enum Scan {
    /// Need more bytes.
    Incomplete,
    /// A valid frame of this length sits at the front.
    Frame(usize),
    /// The front byte does not start a valid frame; drop it and rescan.
    Reject,
}

/// Incremental MAVLink v2 frame decoder (see module docs).
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; BUFFER_LEN],
    len: usize,
    counters: DecoderCounters,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; BUFFER_LEN],
            len: 0,
            counters: DecoderCounters {
                frames_ok: 0,
                bad_crc: 0,
                unknown_id: 0,
                unsupported_flags: 0,
                garbage_bytes: 0,
            },
        }
    }

    /// Counters since construction.
    pub fn counters(&self) -> DecoderCounters {
        self.counters
    }

    /// Bytes buffered (an incomplete frame).
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// Feed `bytes`; `on_frame` is called for every valid frame, in order.
    pub fn push(&mut self, mut bytes: &[u8], mut on_frame: impl FnMut(RawFrame<'_>)) {
        loop {
            // Fill the buffer as far as it goes.
            let space = BUFFER_LEN.saturating_sub(self.len);
            let take = space.min(bytes.len());
            if let (Some(dst), Some(src)) = (
                self.buf.get_mut(self.len..self.len + take),
                bytes.get(..take),
            ) {
                dst.copy_from_slice(src);
                self.len += take;
            }
            bytes = bytes.get(take..).unwrap_or(&[]);
            self.drain(&mut on_frame);
            if bytes.is_empty() {
                return;
            }
        }
    }

    /// Extract every complete frame at the buffer front.
    fn drain(&mut self, on_frame: &mut impl FnMut(RawFrame<'_>)) {
        loop {
            // Discard everything before the next marker.
            let data = self.buf.get(..self.len).unwrap_or(&[]);
            let skip = data.iter().position(|b| *b == STX_V2).unwrap_or(data.len());
            if skip > 0 {
                self.counters.garbage_bytes =
                    self.counters.garbage_bytes.saturating_add(skip as u32);
                self.consume(skip);
            }
            if self.len == 0 {
                return;
            }
            match self.scan() {
                Scan::Incomplete => return,
                Scan::Reject => self.consume(1),
                Scan::Frame(n) => {
                    self.counters.frames_ok = self.counters.frames_ok.saturating_add(1);
                    if let Some(frame) = self.frame(n) {
                        on_frame(frame);
                    }
                    self.consume(n);
                }
            }
        }
    }

    fn byte(&self, i: usize) -> u8 {
        self.buf.get(i).copied().unwrap_or(0)
    }

    fn message_id(&self) -> u32 {
        u32::from_le_bytes([self.byte(7), self.byte(8), self.byte(9), 0])
    }

    /// Examine the candidate frame at the buffer front (which starts with the marker).
    fn scan(&mut self) -> Scan {
        if self.len < 3 {
            return Scan::Incomplete;
        }
        let payload_len = usize::from(self.byte(1));
        let flags = self.byte(2);
        if flags & !IFLAG_SIGNED != 0 {
            self.counters.unsupported_flags = self.counters.unsupported_flags.saturating_add(1);
            return Scan::Reject;
        }
        let signature = if flags & IFLAG_SIGNED != 0 {
            SIGNATURE_LEN
        } else {
            0
        };
        let crc_at = HEADER_LEN + payload_len;
        let frame_len = crc_at + CHECKSUM_LEN + signature;
        if self.len < frame_len {
            return Scan::Incomplete;
        }
        let id = self.message_id();
        let extra = MavMessage::extra_crc(id);
        let stored = u16::from_le_bytes([self.byte(crc_at), self.byte(crc_at + 1)]);
        let computed = mavlink::calculate_crc(self.buf.get(1..crc_at).unwrap_or(&[]), extra);
        if stored == computed && is_known(id) {
            return Scan::Frame(frame_len);
        }
        if is_known(id) {
            self.counters.bad_crc = self.counters.bad_crc.saturating_add(1);
        } else {
            self.counters.unknown_id = self.counters.unknown_id.saturating_add(1);
        }
        Scan::Reject
    }

    fn frame(&self, n: usize) -> Option<RawFrame<'_>> {
        let payload_len = usize::from(self.byte(1));
        Some(RawFrame {
            sequence: self.byte(4),
            system_id: self.byte(5),
            component_id: self.byte(6),
            message_id: self.message_id(),
            payload: self.buf.get(HEADER_LEN..HEADER_LEN + payload_len)?,
            bytes: self.buf.get(..n)?,
        })
    }

    /// Drop `n` bytes from the front.
    fn consume(&mut self, n: usize) {
        let n = n.min(self.len);
        self.buf.copy_within(n..self.len, 0);
        self.len -= n;
    }
}

/// Whether `id` is a message of the common dialect: the generated `extra_crc` returns 0 for
/// unknown ids. (A dialect message whose CRC_EXTRA happened to be 0 would be counted as
/// unknown and dropped; none of the five messages the supervisor uses is such a message,
/// tested.) Deliberately not `default_message_from_id`, which links every message type.
fn is_known(id: u32) -> bool {
    MavMessage::extra_crc(id) != 0
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::test_frames::*;
    use std::vec::Vec;

    fn decode_all(d: &mut FrameDecoder, bytes: &[u8]) -> Vec<(u32, Vec<u8>)> {
        let mut out = Vec::new();
        d.push(bytes, |f| out.push((f.message_id, f.bytes.to_vec())));
        out
    }

    #[test]
    fn golden_heartbeat_frame_decodes_and_reencodes() {
        // A HEARTBEAT from system 1, component 1, sequence 0: MAV_TYPE_FIXED_WING (1),
        // MAV_AUTOPILOT_PX4 (12), base_mode 0x81, custom_mode 0, MAV_STATE_ACTIVE (4),
        // mavlink_version 3. Bytes computed independently (CRC-16/MCRF4XX with CRC_EXTRA 50).
        let golden = GOLDEN_HEARTBEAT;
        let mut d = FrameDecoder::new();
        let frames = decode_all(&mut d, golden);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].0, 0);
        let mut got = None;
        d.push(golden, |f| got = Some(f.parse()));
        let Some(Ok(MavMessage::HEARTBEAT(hb))) = got else {
            panic!("{got:?}")
        };
        assert_eq!(
            hb.mavtype,
            mavlink::dialects::common::MavType::MAV_TYPE_FIXED_WING
        );
        assert_eq!(
            hb.system_status,
            mavlink::dialects::common::MavState::MAV_STATE_ACTIVE
        );
        assert_eq!(hb.mavlink_version, 3);
        // Re-encode with the crate's writer: byte-identical.
        let re = frame_bytes(0, &MavMessage::HEARTBEAT(hb));
        assert_eq!(re.as_slice(), golden);
    }

    #[test]
    fn golden_telemetry_frames_decode_and_reencode() {
        use mavlink::dialects::common::*;
        let mut d = FrameDecoder::new();
        let mut msgs = Vec::new();
        let mut stream = GOLDEN_ATTITUDE.to_vec();
        stream.extend_from_slice(GOLDEN_LOCAL_POSITION);
        stream.extend_from_slice(GOLDEN_ON_GROUND);
        d.push(&stream, |f| msgs.push((f.sequence, f.parse().unwrap())));
        assert_eq!(msgs.len(), 3);
        let (seq, MavMessage::ATTITUDE_QUATERNION(a)) = &msgs[0] else {
            panic!("{:?}", msgs[0])
        };
        assert_eq!(*seq, 7);
        assert_eq!(
            (a.time_boot_ms, a.q1, a.q2, a.q3, a.q4),
            (123_456, 0.75, 0.0, 0.625, -0.25)
        );
        assert_eq!((a.rollspeed, a.pitchspeed, a.yawspeed), (0.125, -1.5, 0.5));
        let (_, MavMessage::LOCAL_POSITION_NED(p)) = &msgs[1] else {
            panic!()
        };
        assert_eq!(
            (p.x, p.y, p.z, p.vx, p.vy, p.vz),
            (1.5, -2.0, -10.0, 5.0, 0.25, 0.0)
        );
        let (_, MavMessage::EXTENDED_SYS_STATE(e)) = &msgs[2] else {
            panic!()
        };
        assert_eq!(e.landed_state, MavLandedState::MAV_LANDED_STATE_ON_GROUND);
        // Re-encoded with the crate's writer: byte-identical (including v2 zero truncation).
        assert_eq!(frame_bytes(7, &msgs[0].1), GOLDEN_ATTITUDE);
        assert_eq!(frame_bytes(8, &msgs[1].1), GOLDEN_LOCAL_POSITION);
        assert_eq!(frame_bytes(9, &msgs[2].1), GOLDEN_ON_GROUND);
    }

    #[test]
    fn same_stream_in_every_chunk_size() {
        let stream = sample_stream();
        let mut reference = FrameDecoder::new();
        let expected = decode_all(&mut reference, &stream);
        assert_eq!(expected.len(), 6);
        for chunk in 1..=stream.len() {
            let mut d = FrameDecoder::new();
            let mut got = Vec::new();
            for c in stream.chunks(chunk) {
                got.extend(decode_all(&mut d, c));
            }
            assert_eq!(got, expected, "chunk size {chunk}");
            assert_eq!(d.counters(), reference.counters(), "chunk size {chunk}");
        }
    }

    #[test]
    fn recovers_after_corrupted_crc_and_garbage() {
        let good = frame_bytes(1, &attitude_msg(0.0, 1.0));
        let mut bad = good.clone();
        let last = bad.len() - 1;
        bad[last] ^= 0x55;
        let mut stream = Vec::new();
        stream.extend_from_slice(&[0x00, 0xFD, 0x13, 0xFE, 0x42]); // garbage incl. fake markers
        stream.extend_from_slice(&bad);
        stream.extend_from_slice(&good);
        let mut d = FrameDecoder::new();
        let frames = decode_all(&mut d, &stream);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].1, good);
        let c = d.counters();
        assert_eq!(c.frames_ok, 1);
        assert!(c.bad_crc >= 1, "{c:?}");
        assert!(c.garbage_bytes >= 4, "{c:?}");
    }

    #[test]
    fn unknown_message_is_dropped_and_next_frame_kept() {
        let mut unknown = frame_bytes(2, &attitude_msg(0.0, 1.0));
        // Message id 0x00ABCD is not in the common dialect.
        unknown[7] = 0xCD;
        unknown[8] = 0xAB;
        unknown[9] = 0x00;
        let good = frame_bytes(3, &attitude_msg(0.0, 1.0));
        let mut stream = unknown.clone();
        stream.extend_from_slice(&good);
        let mut d = FrameDecoder::new();
        let frames = decode_all(&mut d, &stream);
        assert_eq!(frames.len(), 1);
        assert_eq!(d.counters().unknown_id, 1);
    }

    #[test]
    fn signed_and_unsupported_flags() {
        let mut f = frame_bytes(4, &attitude_msg(0.0, 1.0));
        f[2] = 0x02; // SYSID32 (not standard MAVLink): unsupported
        let good = frame_bytes(5, &attitude_msg(0.0, 1.0));
        let mut stream = f;
        stream.extend_from_slice(&good);
        let mut d = FrameDecoder::new();
        assert_eq!(decode_all(&mut d, &stream).len(), 1);
        assert_eq!(d.counters().unsupported_flags, 1);
    }

    #[test]
    fn used_messages_are_known() {
        use mavlink::MessageData;
        use mavlink::dialects::common::*;
        for id in [
            HEARTBEAT_DATA::ID,
            ATTITUDE_QUATERNION_DATA::ID,
            EXTENDED_SYS_STATE_DATA::ID,
            DISTANCE_SENSOR_DATA::ID,
            LOCAL_POSITION_NED_DATA::ID,
            COMMAND_LONG_DATA::ID,
            NAMED_VALUE_INT_DATA::ID,
        ] {
            assert!(is_known(id), "{id}");
        }
        assert!(!is_known(0x00AB_CDEF & 0x00FF_FFFF));
    }

    #[test]
    fn long_garbage_never_overflows() {
        let mut d = FrameDecoder::new();
        let garbage: Vec<u8> = (0..5000u32)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        let _ = decode_all(&mut d, &garbage);
        assert!(d.buffered() <= BUFFER_LEN);
        let good = frame_bytes(9, &attitude_msg(0.0, 1.0));
        // A valid frame after garbage is found (possibly after a pending fake candidate
        // consumes some bytes; feed it twice to be sure the second is found intact).
        let mut stream = good.clone();
        stream.extend_from_slice(&good);
        let frames = decode_all(&mut d, &stream);
        assert!(!frames.is_empty());
        assert_eq!(frames.last().unwrap().1, good);
    }
}
