//! What a `.tlog` holds, counted in one streaming pass before a replay starts: the figures
//! that decide whether replaying it can decide anything at all.
//!
//! A replay must never succeed silently on a log it cannot judge. [`LogCensus::refusal`] names
//! why a log is refused, with the counts: no attitude frame the supervisor can use (MAVLink v1
//! frames, CRC failures and frames of foreign systems are counted separately), or timestamps
//! that do not advance (more than [`MAX_EQUAL_TIMESTAMPS`] telemetry records in a row with one
//! timestamp: the supervisor's sessions and its estimator both need time to pass, and a log
//! whose 20 flights all carry one timestamp would be judged as one). Such logs are refused,
//! not split: splitting by the landed state would guess at flight boundaries the timestamps
//! should give. This module only counts; it never changes a record.

use mavlink::MessageData;
use mavlink::dialects::common::ATTITUDE_QUATERNION_DATA;

use crate::decision_frames;
use crate::tlog::{STX_V1, STX_V2, TlogItem, TlogRecord, frame_crc_ok};

/// Telemetry records in a row with one timestamp beyond which a log is refused. The aircraft
/// sends at most 4 frames per telemetry tick, and a ground station's log groups a burst of a
/// few; 64 in a row is no telemetry of a moving aircraft.
pub const MAX_EQUAL_TIMESTAMPS: u64 = 64;

/// Counts over one log.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogCensus {
    /// Good records (telemetry and recorded decisions).
    pub records: u64,
    /// Bad stretches skipped.
    pub bad_stretches: u64,
    /// Recorded decision frames (the supervisor's component; read back, not replayed).
    pub decision_frames: u64,
    /// Telemetry records: every good record that is not a recorded decision.
    pub telemetry: u64,
    /// MAVLink v1 frames (not part of the telemetry contract: the supervisor skips them).
    pub v1_frames: u64,
    /// MAVLink v2 frames whose CRC fails (or whose message is unknown).
    pub crc_failures: u64,
    /// CRC-valid v2 frames of a system other than the attitude's sender.
    pub foreign_system: u64,
    /// CRC-valid v2 frames of the attitude's sender.
    pub decodable: u64,
    /// ATTITUDE_QUATERNION frames among them.
    pub attitude: u64,
    /// The longest run of telemetry records with one timestamp, and the file offset where it
    /// starts.
    pub longest_equal_run: (u64, usize),
    /// Smallest and largest telemetry timestamp (µs).
    pub span_us: Option<(u64, u64)>,
    /// The system id of the first attitude frame (the telemetry's sender).
    system: Option<u8>,
    run: (u64, u64, usize),
}

/// System id and message id of a v2 frame (unsigned 8-bit system ids only, as sent).
fn v2_ids(frame: &[u8]) -> Option<(u8, u32)> {
    let flags = *frame.get(2)?;
    if flags & mavlink::consts::v2::IFLAG_SYSID32 != 0 {
        return None;
    }
    let system = *frame.get(5)?;
    let id = frame.get(7..10)?;
    Some((system, u32::from_le_bytes([id[0], id[1], id[2], 0])))
}

impl LogCensus {
    /// Counts one item of the log (in file order).
    pub fn count(&mut self, item: &TlogItem) {
        match item {
            TlogItem::Bad(_) => self.bad_stretches += 1,
            TlogItem::Record(r) => self.count_record(r),
        }
    }

    fn count_record(&mut self, r: &TlogRecord) {
        self.records += 1;
        if decision_frames::is_decision_frame(&r.frame) {
            self.decision_frames += 1;
            return;
        }
        self.telemetry += 1;
        let (n, t, at) = self.run;
        self.run = if n > 0 && t == r.timestamp_us {
            (n + 1, t, at)
        } else {
            (1, r.timestamp_us, r.offset)
        };
        if self.run.0 > self.longest_equal_run.0 {
            self.longest_equal_run = (self.run.0, self.run.2);
        }
        self.span_us = Some(match self.span_us {
            None => (r.timestamp_us, r.timestamp_us),
            Some((lo, hi)) => (lo.min(r.timestamp_us), hi.max(r.timestamp_us)),
        });
        match r.frame.first() {
            Some(&STX_V1) => self.v1_frames += 1,
            Some(&STX_V2) if !frame_crc_ok(&r.frame) => self.crc_failures += 1,
            Some(&STX_V2) => {
                let Some((system, message)) = v2_ids(&r.frame) else {
                    self.foreign_system += 1;
                    return;
                };
                let attitude = message == ATTITUDE_QUATERNION_DATA::ID;
                if self.system.is_none() && attitude {
                    self.system = Some(system);
                }
                if self.system.is_some_and(|s| s != system) {
                    self.foreign_system += 1;
                    return;
                }
                self.decodable += 1;
                if attitude {
                    self.attitude += 1;
                }
            }
            _ => self.crc_failures += 1,
        }
    }

    /// Why a replay of this log cannot decide anything, or None when it can.
    pub fn refusal(&self) -> Option<String> {
        let counts = format!(
            "{} records: {} telemetry, {} MAVLink v1 frames, {} CRC failures, {} of foreign systems, {} decodable of which {} attitude; {} bad stretches, {} recorded decision frames",
            self.records,
            self.telemetry,
            self.v1_frames,
            self.crc_failures,
            self.foreign_system,
            self.decodable,
            self.attitude,
            self.bad_stretches,
            self.decision_frames
        );
        if self.attitude == 0 {
            return Some(format!(
                "no attitude frame (MAVLink v2 ATTITUDE_QUATERNION with a valid CRC) to decide on: {counts}"
            ));
        }
        let (run, at) = self.longest_equal_run;
        if run > MAX_EQUAL_TIMESTAMPS {
            return Some(format!(
                "timestamps do not advance: {run} telemetry records in a row from byte {at} carry one timestamp (at most {MAX_EQUAL_TIMESTAMPS} accepted); sessions and the estimator need time to pass: {counts}"
            ));
        }
        None
    }
}
