//! Recording: the `perch-sitl record` loop, which subscribes to the telemetry of any run and
//! writes every frame with its injected receive time into a `.tlog` (see [`crate::tlog`] for
//! the format), and every decision of the supervisor as the standard MAVLink frames of
//! [`crate::decision_frames`] at its decision time. It only listens: it never publishes and
//! never changes a frame, and it never replaces an existing log with an empty one (a run that
//! received nothing leaves the file as it was).

use std::path::Path;
use std::time::{Duration, Instant};

use crate::decision_frames::frames_of;
use crate::error::{Exit, FileIoError, io_err};
use crate::report::{ReportError, is_decision};
use crate::tlog::{TlogError, TlogWriter};
use crate::transport::{self, Transport, TransportError};

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// File I/O.
    #[error(transparent)]
    Io(#[from] FileIoError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The log.
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// The output file.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// Interrupted before any frame was received (the file is left as it was).
    #[error("interrupted")]
    Interrupted,
    /// Frames were lost in transport (the log is written, and incomplete).
    #[error("{0} frames were lost in transport; the log is incomplete")]
    LostFrames(u64),
}

impl Exit for RecordError {
    fn is_input(&self) -> bool {
        match self {
            RecordError::Input(_) => true,
            RecordError::Transport(e) => e.is_input(),
            RecordError::Tlog(e) => e.is_input(),
            RecordError::Report(e) => e.is_input(),
            RecordError::Io(_) | RecordError::Interrupted | RecordError::LostFrames(_) => false,
        }
    }

    fn is_interrupt(&self) -> bool {
        matches!(self, RecordError::Interrupted)
    }
}

/// Records every telemetry frame into `out` until SIGINT/SIGTERM, or until `idle_exit_s`
/// without frames once recording started; frames lost in transport are an error after the log
/// is written.
pub fn record(
    service_prefix: Option<&str>,
    out: &Path,
    idle_exit_s: Option<f64>,
) -> Result<(), RecordError> {
    let prefix = transport::checked_prefix(service_prefix)?;
    if let Some(s) = idle_exit_s
        && !(s.is_finite() && s > 0.0 && s < 1e9)
    {
        return Err(RecordError::Input(format!(
            "--idle-exit-s {s}: must be a positive number of seconds"
        )));
    }
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    }
    crate::report::check_writable_file("--out", out)?;
    let node = format!("perch_recorder_{}", std::process::id());
    let t = Transport::open(&node, prefix.as_deref())?;
    let sub = t.telemetry_subscriber()?;
    // Decisions too, as the standard MAVLink frames a ground station shows (decision_frames).
    let decisions = t.decision_subscriber()?;
    let mut decision_sequence = 0u8;
    let mut decision_count = 0u64;
    let mut w = TlogWriter::create(out)?;
    let mut last: Option<(u32, u32)> = None;
    let mut lost = 0u64;
    let mut last_frame_at: Option<Instant> = None;
    let idle_exit = idle_exit_s.map(Duration::from_secs_f64);
    loop {
        let mut got = false;
        while let Some(f) = transport::receive_frame(&sub)? {
            got = true;
            if let Some((fl, i)) = last
                && fl == f.flight_id
                && f.frame_index > i.saturating_add(1)
            {
                lost += u64::from(f.frame_index - i - 1);
            }
            last = Some((f.flight_id, f.frame_index));
            w.write(f.receive_time_us, f.frame_bytes())?;
        }
        while let Some(d) = transport::receive_decision(&decisions)? {
            if is_decision(&d) {
                got = true;
                decision_count += 1;
                for frame in frames_of(&d, &mut decision_sequence) {
                    w.write(d.time_us, &frame)?;
                }
            }
        }
        if got {
            last_frame_at = Some(Instant::now());
            continue;
        }
        if let (Some(limit), Some(at)) = (idle_exit, last_frame_at)
            && at.elapsed() >= limit
        {
            break;
        }
        if !t.cycle(Duration::from_micros(200)) {
            // final drain: frames delivered before the signal are in our buffer
            while let Some(f) = transport::receive_frame(&sub)? {
                w.write(f.receive_time_us, f.frame_bytes())?;
            }
            while let Some(d) = transport::receive_decision(&decisions)? {
                if is_decision(&d) {
                    decision_count += 1;
                    for frame in frames_of(&d, &mut decision_sequence) {
                        w.write(d.time_us, &frame)?;
                    }
                }
            }
            break;
        }
    }
    if w.records() == 0 {
        w.abandon();
        eprintln!(
            "record: no frame received; {} left as it was",
            out.display()
        );
        return Err(RecordError::Interrupted);
    }
    let n = w.finish()?;
    eprintln!(
        "record: wrote {n} records to {} ({decision_count} decisions among them; {lost} frames lost in transport)",
        out.display()
    );
    if lost > 0 {
        return Err(RecordError::LostFrames(lost));
    }
    Ok(())
}
