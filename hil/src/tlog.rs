//! `.tlog` telemetry logs, as pymavlink (`mavutil` with `logfile=`) and QGroundControl write them:
//! each record is an 8-byte big-endian timestamp in µs since the Unix epoch, then one raw
//! MAVLink frame (v1 `0xFE` or v2 `0xFD`, signed or not), nothing else: no file header, no
//! record length. A record's length therefore comes from the frame's own header.
//!
//! Reading never stops at the first bad record and never panics: a truncated tail or a run of
//! garbage becomes one [`TlogRecordError`] naming the byte offset and what was wrong, the reader
//! resynchronises on the next record whose frame checks out (start byte, length and CRC of a
//! known message), and every good record is kept. A frame with a bad CRC inside a well-formed
//! record is kept as it is: it is what was on the link, and the supervisor must see it to count
//! and drop it, exactly as in the live run.
//!
//! Writing goes to a temporary file beside the target and is renamed into place on `finish`, so a
//! reader never sees a half-written log under the final name; an abandoned log
//! ([`TlogWriter::abandon`]) leaves the target as it was.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mavlink::Message;
use mavlink::consts::{CHECKSUM_SIZE, STX_SIZE};
use mavlink::dialects::common::MavMessage;

use crate::error::Exit;
use crate::wire::MAX_FRAME_BYTES;

/// Bytes of the timestamp before each frame.
pub const TIMESTAMP_BYTES: usize = 8;
/// MAVLink 1 start byte.
pub const STX_V1: u8 = mavlink::MAV_STX;
/// MAVLink 2 start byte.
pub const STX_V2: u8 = mavlink::MAV_STX_V2;
/// A record whose CRC does not check is still accepted as a record (not as garbage) when its
/// timestamp is within this distance of the previous good record: logs are chronological, and
/// garbage that happens to start with a start byte almost never has a nearby timestamp.
pub const MAX_RECORD_GAP_US: u64 = 24 * 3600 * 1_000_000;
/// Without a previous record, a timestamp counts as plausible between 1990 and 2200.
pub const PLAUSIBLE_EPOCH_US: core::ops::Range<u64> = 631_152_000_000_000..7_258_118_400_000_000;

/// One record of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlogRecord {
    /// µs since the Unix epoch (as written; not checked for monotonicity).
    pub timestamp_us: u64,
    /// The raw frame.
    pub frame: Vec<u8>,
    /// Byte offset of the record in the file.
    pub offset: usize,
}

/// What was wrong with a stretch of a log.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TlogRecordError {
    /// The file ends inside a record.
    #[error("truncated record at byte {offset}: needs {needed} bytes, only {available} left")]
    Truncated {
        /// Offset of the record.
        offset: usize,
        /// Bytes the record needs.
        needed: usize,
        /// Bytes left in the file.
        available: usize,
    },
    /// Bytes that are not a record, up to the next good one (or the end).
    #[error(
        "garbage at bytes {offset}..{resync_at}: {reason}; skipped {} bytes and resynchronised",
        resync_at - offset
    )]
    Garbage {
        /// Offset where the bad data starts.
        offset: usize,
        /// Offset of the next good record (or the file length).
        resync_at: usize,
        /// Why the first bad record was rejected.
        reason: String,
    },
}

/// The result of reading a log: the good records and one error per bad stretch.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TlogContents {
    /// Good records, in file order.
    pub records: Vec<TlogRecord>,
    /// Bad stretches, in file order.
    pub errors: Vec<TlogRecordError>,
}

/// Errors opening or writing a log.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    /// I/O on the file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A frame too long for a record.
    #[error("frame of {0} bytes exceeds the MAVLink maximum of {MAX_FRAME_BYTES}")]
    FrameTooLong(usize),
    /// Nothing in the file is a record.
    #[error("{path}: no valid tlog record in {len} bytes ({first})")]
    NoRecords {
        /// The file.
        path: PathBuf,
        /// Its length.
        len: usize,
        /// The first problem found.
        first: String,
    },
}

/// Frame length implied by the header at `bytes[0..]`, or why there is none.
fn frame_len(bytes: &[u8]) -> Result<usize, String> {
    let stx = *bytes.first().ok_or("no frame after the timestamp")?;
    let len = usize::from(*bytes.get(1).ok_or("frame header cut short")?);
    match stx {
        STX_V1 => Ok(STX_SIZE + mavlink::consts::v1::HEADER_SIZE + len + CHECKSUM_SIZE),
        STX_V2 => {
            let flags = *bytes.get(2).ok_or("frame header cut short")?;
            let unknown = flags & !mavlink::consts::v2::SUPPORTED_IFLAGS;
            if unknown != 0 {
                return Err(format!(
                    "unknown MAVLink 2 incompatibility flags {flags:#04x}"
                ));
            }
            let header = if flags & mavlink::consts::v2::IFLAG_SYSID32 != 0 {
                mavlink::consts::v2::MAX_HEADER_SIZE
            } else {
                mavlink::consts::v2::MIN_HEADER_SIZE
            };
            let signature = if flags & mavlink::consts::v2::IFLAG_SIGNED != 0 {
                mavlink::consts::v2::SIGNATURE_SIZE
            } else {
                0
            };
            Ok(STX_SIZE + header + len + CHECKSUM_SIZE + signature)
        }
        other => Err(format!(
            "byte {other:#04x} is not a MAVLink start byte (0xFE or 0xFD)"
        )),
    }
}

/// True when `frame` (exactly one whole frame) carries a known message with a valid CRC.
pub fn frame_crc_ok(frame: &[u8]) -> bool {
    let Some(&stx) = frame.first() else {
        return false;
    };
    let (msgid, crc_start, crc_end) = match stx {
        STX_V1 => {
            let Some(&id) = frame.get(5) else {
                return false;
            };
            (
                u32::from(id),
                STX_SIZE,
                frame.len().saturating_sub(CHECKSUM_SIZE),
            )
        }
        STX_V2 => {
            let Some(flags) = frame.get(2) else {
                return false;
            };
            let sysid32 = flags & mavlink::consts::v2::IFLAG_SYSID32 != 0;
            let id_at = if sysid32 { 10 } else { 7 };
            let Some(id) = frame.get(id_at..id_at + 3) else {
                return false;
            };
            let msgid = u32::from_le_bytes([id[0], id[1], id[2], 0]);
            let sig = if flags & mavlink::consts::v2::IFLAG_SIGNED != 0 {
                mavlink::consts::v2::SIGNATURE_SIZE
            } else {
                0
            };
            (
                msgid,
                STX_SIZE,
                frame.len().saturating_sub(CHECKSUM_SIZE + sig),
            )
        }
        _ => return false,
    };
    if MavMessage::default_message_from_id(msgid).is_none() {
        return false;
    }
    let (Some(body), Some(crc)) = (
        frame.get(crc_start..crc_end),
        frame.get(crc_end..crc_end + 2),
    ) else {
        return false;
    };
    let expected = mavlink::calculate_crc(body, MavMessage::extra_crc(msgid));
    expected == u16::from_le_bytes([crc[0], crc[1]])
}

/// Tries to read one record at `offset`. `prev_ts` is the timestamp of the last good record.
fn record_at(
    bytes: &[u8],
    offset: usize,
    prev_ts: Option<u64>,
) -> Result<TlogRecord, TlogRecordError> {
    let available = bytes.len() - offset;
    let truncated = |needed| TlogRecordError::Truncated {
        offset,
        needed,
        available,
    };
    let garbage = |reason: String| TlogRecordError::Garbage {
        offset,
        resync_at: bytes.len(),
        reason,
    };
    let Some(ts) = bytes.get(offset..offset + TIMESTAMP_BYTES) else {
        return Err(truncated(TIMESTAMP_BYTES + 1));
    };
    let mut ts_bytes = [0u8; 8];
    ts_bytes.copy_from_slice(ts);
    let timestamp_us = u64::from_be_bytes(ts_bytes);
    let rest = &bytes[offset + TIMESTAMP_BYTES..];
    let len = match frame_len(rest) {
        Ok(len) => len,
        Err(_) if rest.is_empty() => return Err(truncated(TIMESTAMP_BYTES + 1)),
        Err(_) if rest.len() < 3 && matches!(rest[0], STX_V1 | STX_V2) => {
            return Err(truncated(TIMESTAMP_BYTES + 3));
        }
        Err(reason) => return Err(garbage(reason)),
    };
    let Some(frame) = rest.get(..len) else {
        return Err(truncated(TIMESTAMP_BYTES + len));
    };
    let crc_ok = frame_crc_ok(frame);
    let ts_plausible = match prev_ts {
        Some(prev) => timestamp_us.abs_diff(prev) <= MAX_RECORD_GAP_US,
        None => PLAUSIBLE_EPOCH_US.contains(&timestamp_us),
    };
    if !crc_ok && !ts_plausible {
        return Err(garbage(format!(
            "frame fails its CRC and timestamp {timestamp_us} µs is implausible"
        )));
    }
    Ok(TlogRecord {
        timestamp_us,
        frame: frame.to_vec(),
        offset,
    })
}

/// Bytes a reader keeps ahead of its position, so that any record (timestamp and the longest
/// frame, with room to spare) fits: below that only the end of the file may cut a record short.
const LOOKAHEAD_BYTES: usize = TIMESTAMP_BYTES + MAX_FRAME_BYTES + 16;
/// How much a reader reads from its source at a time.
const READ_CHUNK_BYTES: usize = 64 * 1024;

/// One item of a log, in file order: a good record or a bad stretch.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TlogItem {
    /// A good record.
    Record(TlogRecord),
    /// A bad stretch (skipped).
    Bad(TlogRecordError),
}

/// Reads a log from any byte source as a stream of [`TlogItem`]s, holding only a small window
/// of it (a read chunk plus one record), so memory does not grow with the log. The one log
/// parser: [`parse`] and [`read_file`] are built on it.
#[derive(Debug)]
pub struct TlogReader<R> {
    src: R,
    buf: Vec<u8>,
    /// Index in `buf` of the next unread byte.
    pos: usize,
    /// File offset of `buf[0]`.
    base: usize,
    eof: bool,
    prev_ts: Option<u64>,
}

impl<R: std::io::Read> TlogReader<R> {
    /// A reader at the start of `src`.
    pub fn new(src: R) -> Self {
        Self {
            src,
            buf: Vec::with_capacity(READ_CHUNK_BYTES + LOOKAHEAD_BYTES),
            pos: 0,
            base: 0,
            eof: false,
            prev_ts: None,
        }
    }

    /// Makes at least [`LOOKAHEAD_BYTES`] available from `pos`, or everything up to the end.
    fn fill(&mut self) -> std::io::Result<()> {
        if self.buf.len() - self.pos >= LOOKAHEAD_BYTES || self.eof {
            return Ok(());
        }
        self.buf.drain(..self.pos);
        self.base += self.pos;
        self.pos = 0;
        while self.buf.len() < LOOKAHEAD_BYTES && !self.eof {
            let old = self.buf.len();
            self.buf.resize(old + READ_CHUNK_BYTES, 0);
            let got = self.src.read(&mut self.buf[old..]);
            match got {
                Ok(0) => {
                    self.buf.truncate(old);
                    self.eof = true;
                }
                Ok(n) => self.buf.truncate(old + n),
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => self.buf.truncate(old),
                Err(e) => {
                    self.buf.truncate(old);
                    return Err(e);
                }
            }
        }
        Ok(())
    }

    /// Moves past the current position to the next offset where a record with a valid CRC
    /// starts; its file offset, or None at the end (then the position is the end).
    fn resync(&mut self) -> std::io::Result<Option<usize>> {
        loop {
            self.pos += 1;
            self.fill()?;
            if self.pos >= self.buf.len() {
                self.pos = self.buf.len();
                return Ok(None);
            }
            if record_at(&self.buf[self.pos..], 0, self.prev_ts)
                .is_ok_and(|r| frame_crc_ok(&r.frame))
            {
                return Ok(Some(self.base + self.pos));
            }
        }
    }

    /// The next item, None at the end of the log.
    pub fn next_item(&mut self) -> std::io::Result<Option<TlogItem>> {
        self.fill()?;
        if self.pos >= self.buf.len() {
            return Ok(None);
        }
        let offset = self.base + self.pos;
        match record_at(&self.buf[self.pos..], 0, self.prev_ts) {
            Ok(mut rec) => {
                self.pos += TIMESTAMP_BYTES + rec.frame.len();
                self.prev_ts = Some(rec.timestamp_us);
                rec.offset = offset;
                Ok(Some(TlogItem::Record(rec)))
            }
            Err(TlogRecordError::Garbage { reason, .. }) => {
                let resync_at = match self.resync()? {
                    Some(at) => at,
                    None => self.base + self.buf.len(),
                };
                Ok(Some(TlogItem::Bad(TlogRecordError::Garbage {
                    offset,
                    resync_at,
                    reason,
                })))
            }
            Err(TlogRecordError::Truncated { needed, .. }) => {
                // Only the end of the file cuts a record short (the window holds a whole one),
                // so everything left is buffered.
                let truncated = TlogRecordError::Truncated {
                    offset,
                    needed,
                    available: self.buf.len() - self.pos,
                };
                // A cut-short record may still hide good records behind it if it was garbage
                // that only looked like a long frame: look for one before giving up.
                Ok(Some(TlogItem::Bad(match self.resync()? {
                    Some(at) => TlogRecordError::Garbage {
                        offset,
                        resync_at: at,
                        reason: truncated.to_string(),
                    },
                    None => truncated,
                })))
            }
        }
    }
}

/// Reads all records of a log held in memory.
pub fn parse(bytes: &[u8]) -> TlogContents {
    let mut out = TlogContents::default();
    let mut reader = TlogReader::new(bytes);
    // reading from memory cannot fail
    while let Ok(Some(item)) = reader.next_item() {
        match item {
            TlogItem::Record(r) => out.records.push(r),
            TlogItem::Bad(e) => out.errors.push(e),
        }
    }
    out
}

/// Opens a log for streaming ([`TlogReader`]).
pub fn open(path: &Path) -> Result<TlogReader<std::io::BufReader<File>>, TlogError> {
    let file = File::open(path).map_err(|source| TlogError::Io {
        path: path.to_owned(),
        source,
    })?;
    Ok(TlogReader::new(std::io::BufReader::with_capacity(
        READ_CHUNK_BYTES,
        file,
    )))
}

/// Reads a log file. A file with no good record at all is an error; otherwise the good records
/// and the list of bad stretches come back.
pub fn read_file(path: &Path) -> Result<TlogContents, TlogError> {
    let bytes = std::fs::read(path).map_err(|source| TlogError::Io {
        path: path.to_owned(),
        source,
    })?;
    let contents = parse(&bytes);
    if contents.records.is_empty() {
        let first = contents
            .errors
            .first()
            .map_or_else(|| "empty file".to_owned(), ToString::to_string);
        return Err(TlogError::NoRecords {
            path: path.to_owned(),
            len: bytes.len(),
            first,
        });
    }
    Ok(contents)
}

/// Appends one record to `out`.
pub fn encode_record(out: &mut Vec<u8>, timestamp_us: u64, frame: &[u8]) -> Result<(), TlogError> {
    if frame.len() > MAX_FRAME_BYTES {
        return Err(TlogError::FrameTooLong(frame.len()));
    }
    out.extend_from_slice(&timestamp_us.to_be_bytes());
    out.extend_from_slice(frame);
    Ok(())
}

/// Writes a log atomically: records go to `<name>.partial` beside the target, renamed on
/// [`TlogWriter::finish`]. Dropping without `finish` leaves the partial file for inspection.
#[derive(Debug)]
pub struct TlogWriter {
    path: PathBuf,
    tmp: PathBuf,
    out: BufWriter<File>,
    records: u64,
}

impl TlogWriter {
    /// Starts a log at `path`.
    pub fn create(path: &Path) -> Result<Self, TlogError> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".partial");
        let tmp = PathBuf::from(tmp);
        let file = File::create(&tmp).map_err(|source| TlogError::Io {
            path: tmp.clone(),
            source,
        })?;
        Ok(Self {
            path: path.to_owned(),
            tmp,
            out: BufWriter::new(file),
            records: 0,
        })
    }

    /// Appends one record.
    pub fn write(&mut self, timestamp_us: u64, frame: &[u8]) -> Result<(), TlogError> {
        if frame.len() > MAX_FRAME_BYTES {
            return Err(TlogError::FrameTooLong(frame.len()));
        }
        let written = self
            .out
            .write_all(&timestamp_us.to_be_bytes())
            .and_then(|()| self.out.write_all(frame));
        written.map_err(|source| TlogError::Io {
            path: self.tmp.clone(),
            source,
        })?;
        self.records += 1;
        Ok(())
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Gives the log up: the partial file is removed and the target is left as it was.
    pub fn abandon(self) {
        let Self { tmp, out, .. } = self;
        drop(out);
        let _ = std::fs::remove_file(&tmp);
    }

    /// Flushes, syncs and renames the log into place; returns the record count.
    pub fn finish(self) -> Result<u64, TlogError> {
        let Self {
            path,
            tmp,
            out,
            records,
        } = self;
        let file = out.into_inner().map_err(|e| TlogError::Io {
            path: tmp.clone(),
            source: e.into_error(),
        })?;
        file.sync_all().map_err(|source| TlogError::Io {
            path: tmp.clone(),
            source,
        })?;
        std::fs::rename(&tmp, &path).map_err(|source| TlogError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(records)
    }
}

impl Exit for TlogError {
    /// A log without a record is the user's input; a log that cannot be read is not.
    fn is_input(&self) -> bool {
        matches!(self, TlogError::NoRecords { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};
    use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader};

    const T0: u64 = 1_765_000_000_000_000;

    fn v2_heartbeat(seq: u8) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        raw.serialize_message(header, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        raw.raw_bytes().to_vec()
    }

    fn v1_heartbeat(seq: u8) -> Vec<u8> {
        let mut raw = MAVLinkV1MessageRaw::new();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        raw.serialize_message(header, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        raw.raw_bytes().to_vec()
    }

    fn log(frames: &[Vec<u8>]) -> Vec<u8> {
        let mut out = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            encode_record(&mut out, T0 + i as u64 * 10_000, f).unwrap();
        }
        out
    }

    #[test]
    fn layout_is_big_endian_timestamp_then_frame() {
        let f = v2_heartbeat(0);
        let mut out = Vec::new();
        encode_record(&mut out, 0x0102_0304_0506_0708, &f).unwrap();
        assert_eq!(&out[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(&out[8..], &f[..]);
        assert!(frame_crc_ok(&f));
    }

    #[test]
    fn reads_back_v1_and_v2_records() {
        let frames = vec![v2_heartbeat(0), v1_heartbeat(1), v2_heartbeat(2)];
        let c = parse(&log(&frames));
        assert!(c.errors.is_empty(), "{:?}", c.errors);
        assert_eq!(c.records.len(), 3);
        for (i, r) in c.records.iter().enumerate() {
            assert_eq!(r.frame, frames[i]);
            assert_eq!(r.timestamp_us, T0 + i as u64 * 10_000);
        }
    }

    #[test]
    fn truncated_tail_keeps_good_records_and_names_the_offset() {
        let bytes = log(&[v2_heartbeat(0), v2_heartbeat(1), v2_heartbeat(2)]);
        let rec = bytes.len() / 3;
        for cut in [1, 5, 8, 9, 10, rec - 1] {
            let c = parse(&bytes[..2 * rec + cut]);
            assert_eq!(c.records.len(), 2, "cut {cut}");
            assert_eq!(c.errors.len(), 1, "cut {cut}: {:?}", c.errors);
            match &c.errors[0] {
                TlogRecordError::Truncated { offset, .. } => assert_eq!(*offset, 2 * rec),
                other => panic!("cut {cut}: {other:?}"),
            }
        }
    }

    #[test]
    fn garbage_in_the_middle_is_skipped_and_reported() {
        let good = log(&[v2_heartbeat(0), v2_heartbeat(1)]);
        let tail = log(&[v2_heartbeat(2), v2_heartbeat(3)]);
        let mut bytes = good.clone();
        bytes.extend_from_slice(&[0x00, 0x13, 0x37, 0xFD, 0x42, 0x99, 0xAA, 0x55, 0x01]);
        let garbage_at = good.len();
        bytes.extend_from_slice(&tail);
        let c = parse(&bytes);
        assert_eq!(c.records.len(), 4, "{:?}", c.errors);
        assert_eq!(c.errors.len(), 1);
        match &c.errors[0] {
            TlogRecordError::Garbage {
                offset, resync_at, ..
            } => {
                assert_eq!(*offset, garbage_at);
                assert_eq!(*resync_at, garbage_at + 9);
            }
            other => panic!("{other:?}"),
        }
        let msg = c.errors[0].to_string();
        assert!(msg.contains("skipped 9 bytes"), "{msg}");
    }

    #[test]
    fn bad_crc_inside_a_well_formed_record_is_kept() {
        let mut f = v2_heartbeat(0);
        let n = f.len();
        f[n - 3] ^= 0x40; // a payload bit error
        assert!(!frame_crc_ok(&f));
        let c = parse(&log(&[v2_heartbeat(0), f.clone(), v2_heartbeat(2)]));
        assert!(c.errors.is_empty(), "{:?}", c.errors);
        assert_eq!(c.records[1].frame, f);
    }

    #[test]
    fn pure_garbage_is_an_error_not_a_panic() {
        let c = parse(b"this is not a tlog at all, just text\n");
        assert!(c.records.is_empty());
        assert_eq!(c.errors.len(), 1);
        let c = parse(&[]);
        assert!(c.records.is_empty() && c.errors.is_empty());
        // every prefix of a valid log parses without panicking
        let bytes = log(&[v2_heartbeat(0), v1_heartbeat(1)]);
        for n in 0..bytes.len() {
            let _ = parse(&bytes[..n]);
        }
    }

    #[test]
    fn writer_is_atomic_and_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.tlog");
        let mut w = TlogWriter::create(&path).unwrap();
        w.write(T0, &v2_heartbeat(0)).unwrap();
        w.write(T0 + 1, &v1_heartbeat(1)).unwrap();
        assert!(!path.exists(), "final name must not exist before finish");
        assert_eq!(w.finish().unwrap(), 2);
        let c = read_file(&path).unwrap();
        assert_eq!(c.records.len(), 2);
        assert!(matches!(
            TlogWriter::create(&path)
                .unwrap()
                .write(0, &[0; MAX_FRAME_BYTES + 1]),
            Err(TlogError::FrameTooLong(_))
        ));
        std::fs::write(&path, b"garbage").unwrap();
        assert!(matches!(read_file(&path), Err(TlogError::NoRecords { .. })));
    }
}
