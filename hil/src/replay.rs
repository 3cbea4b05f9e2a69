//! Replay: a `.tlog` through a fresh supervisor process, lockstep (`--fast`) or paced at a
//! multiple of real time, and the decisions it gives as JSON lines. Flights are assigned by the
//! supervisor's own session rule ([`supervisor::starts_session_after`]), so a replay of a live
//! run's log decides as the live run did. A damaged log is not fatal: every good record is
//! replayed. The supervisor started here is always terminated before a replay returns.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use perch_shared::funnel::file;

use crate::aircraft::Link;
use crate::campaign::children::{ChildGuard, path_arg, with_prefix};
use crate::campaign::latency_summary;
use crate::decision_frames;
use crate::error::{RunError, io_err};
use crate::link::{DEFAULT_ANSWER_TIMEOUT_MS, LockstepLink, PacedLink, check_speed};
use crate::report::{self, DecisionLine, ReplaySummary, check_writable_file, is_decision};
use crate::supervisor::{self, SESSION_GAP_US};
use crate::tlog::{self, TlogContents, TlogRecord};
use crate::transport::{self, Transport};
use crate::wire::{DecisionRecord, TelemetryFrame, Verdict};

/// One replay: the log, the funnel, the pace, and where the decisions go.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayRun {
    /// Isolation prefix (else $PERCH_SITL_PREFIX, else a generated one, cleaned up after).
    pub service_prefix: Option<String>,
    /// The .tlog to replay.
    pub tlog: PathBuf,
    /// Funnel artifact (binary or JSON).
    pub funnel: PathBuf,
    /// Replay at this multiple of real time (default 1) unless `fast`.
    pub speed: Option<f64>,
    /// Replay as fast as the supervisor answers (lockstep).
    pub fast: bool,
    /// Write the decisions here (JSON lines); default: stdout.
    pub decisions: Option<PathBuf>,
    /// The firmware options as `supervisor` flags.
    pub firmware_flags: Vec<String>,
    /// Write a summary here (JSON).
    pub summary: Option<PathBuf>,
    /// Write the decisions recorded in the log (its decision frames) here (JSON lines).
    pub recorded_decisions: Option<PathBuf>,
    /// Replay the log this many times in a row (decisions are written once, from the first).
    pub repeat: u32,
}

/// Assigns flight ids and frame indices to log records by the supervisor's session rule: the
/// first record opens flight 0, and every record that starts a session opens the next flight.
pub fn replay_frames(records: &[TlogRecord]) -> Result<Vec<TelemetryFrame>, RunError> {
    let mut out: Vec<TelemetryFrame> = Vec::with_capacity(records.len());
    for r in records {
        let mut f = TelemetryFrame::new(r.timestamp_us, 0, 0, &r.frame)
            .map_err(|e| RunError::Input(format!("record at byte {}: {e}", r.offset)))?;
        if let Some(previous) = out.last() {
            f.flight_id = previous.flight_id;
            f.frame_index = previous.frame_index + 1;
            let current = Some((previous.flight_id, previous.receive_time_us));
            if supervisor::starts_session_after(current, &f) {
                f.flight_id += 1;
                f.frame_index = 0;
            }
        }
        out.push(f);
    }
    Ok(out)
}

/// Checks every argument of a replay before any work: the pace, the repeat count, the funnel,
/// and that every output can be written.
fn check(r: &ReplayRun) -> Result<(), RunError> {
    if !r.fast {
        check_speed(r.speed.unwrap_or(1.0)).map_err(RunError::Input)?;
        if r.repeat != 1 {
            return Err(RunError::Input("--repeat needs --fast".into()));
        }
    }
    if r.repeat == 0 {
        return Err(RunError::Input("--repeat must be at least 1".into()));
    }
    if !r.tlog.is_file() {
        return Err(RunError::Input(format!(
            "{}: not a readable file",
            r.tlog.display()
        )));
    }
    file::load(&r.funnel)?;
    for (flag, path) in [
        ("--decisions", &r.decisions),
        ("--summary", &r.summary),
        ("--recorded-decisions", &r.recorded_decisions),
    ] {
        if let Some(p) = path {
            check_writable_file(flag, p)?;
        }
    }
    Ok(())
}

/// Replays a log and writes its decisions (and summary).
pub fn run(r: &ReplayRun) -> Result<(), RunError> {
    check(r)?;
    let mut contents = tlog::read_file(&r.tlog)?;
    for e in &contents.errors {
        eprintln!("replay: {}: {e}", r.tlog.display());
    }
    // Recorded decisions are read back, not replayed: the supervisor never saw them live.
    let (decision_records, telemetry): (Vec<TlogRecord>, Vec<TlogRecord>) = contents
        .records
        .drain(..)
        .partition(|rec| decision_frames::is_decision_frame(&rec.frame));
    contents.records = telemetry;
    let recorded = decision_frames::read_back(
        &decision_records
            .into_iter()
            .map(|rec| (rec.timestamp_us, rec.frame))
            .collect::<Vec<_>>(),
    );
    if let Some(p) = &r.recorded_decisions {
        report::write_atomic(p, &report::jsonl(recorded.iter())?)?;
    }
    if !recorded.is_empty() {
        eprintln!(
            "replay: {} decisions recorded in the log ({} GO)",
            recorded.len(),
            recorded.iter().filter(|d| d.verdict_value == 1).count()
        );
    }
    let frames = replay_frames(&contents.records)?;
    let prefix = transport::checked_prefix(r.service_prefix.as_deref())?;
    crate::domain::own(prefix, "replay", |prefix| {
        replay_in(r, prefix, &contents, &frames)
    })
}

fn replay_in(
    r: &ReplayRun,
    prefix: &str,
    contents: &TlogContents,
    frames: &[TelemetryFrame],
) -> Result<(), RunError> {
    let mut sup_args = vec![
        "supervisor".into(),
        "--funnel".into(),
        path_arg(&r.funnel),
        "--no-watchdog-tick".into(),
    ];
    sup_args.extend(r.firmware_flags.iter().cloned());
    let mut supervisor =
        ChildGuard::spawn("supervisor", &with_prefix(sup_args, prefix), Stdio::null())?;
    let node = format!("perch_replay_{}", std::process::id());
    let t = Transport::open(&node, Some(prefix))?;
    let mut records: Vec<DecisionRecord> = Vec::new();
    let answered = Duration::from_millis(DEFAULT_ANSWER_TIMEOUT_MS);
    let mut latencies: Vec<u64> = Vec::new();
    let mut measure = |recs: &[DecisionRecord]| {
        if let Some(last) = recs
            .iter()
            .find(|r| r.frame_last == 1 && r.frame_published_mono_ns > 0)
        {
            latencies.push(
                transport::monotonic_ns_or_zero().saturating_sub(last.frame_published_mono_ns),
            );
        }
    };
    let started = Instant::now();
    let mut published = 0u64;
    match (r.fast, r.speed) {
        (true, _) => {
            let mut link = LockstepLink::connect(&t, 1, Duration::from_secs(10), answered)?;
            // Later passes are shifted in time and flight id, so each is a fresh session.
            let span_us = frames.iter().map(|f| f.receive_time_us).max().unwrap_or(0)
                - frames.iter().map(|f| f.receive_time_us).min().unwrap_or(0);
            let pass_shift_us = span_us + 2 * SESSION_GAP_US;
            let pass_flights = frames.last().map_or(1, |l| l.flight_id + 1);
            for pass in 0..r.repeat {
                for f in frames {
                    let mut f = *f;
                    f.receive_time_us += u64::from(pass) * pass_shift_us;
                    f.flight_id += pass * pass_flights;
                    let answer = link.send(f)?;
                    measure(&answer);
                    published += 1;
                    if pass == 0 {
                        records.extend(answer);
                    }
                }
            }
        }
        (false, speed) => {
            let speed = speed.unwrap_or(1.0);
            // Make sure the supervisor is listening before pacing starts.
            LockstepLink::connect(&t, 1, Duration::from_secs(10), answered)?;
            let mut link = PacedLink::new(&t, speed)?;
            for f in frames {
                let answer = link.send(*f)?;
                measure(&answer);
                published += 1;
                records.extend(answer);
            }
            records.extend(link.linger(Duration::from_millis(500))?);
        }
    }
    let wall = started.elapsed().as_secs_f64();
    supervisor.terminate();
    let lines: Vec<DecisionLine> = records
        .iter()
        .filter(|d| is_decision(d))
        .map(DecisionLine::from_record)
        .collect();
    let bytes = report::jsonl(lines.iter())?;
    match &r.decisions {
        Some(p) => report::write_atomic(p, &bytes)?,
        None => std::io::stdout()
            .write_all(&bytes)
            .map_err(io_err(Path::new("<stdout>")))?,
    }
    let go = lines.iter().filter(|l| l.verdict == Verdict::Go).count();
    let summary = ReplaySummary {
        records: frames.len() as u64,
        bad_stretches: contents.errors.len() as u64,
        sessions: frames.last().map_or(0, |f| u64::from(f.flight_id) + 1),
        decisions: lines.len() as u64,
        go: go as u64,
        latency: latency_summary(&mut latencies),
        frames_per_second: if wall > 0.0 {
            published as f64 / wall
        } else {
            0.0
        },
    };
    if let Some(p) = &r.summary {
        report::write_atomic(p, &report::pretty_json(&summary)?)?;
    }
    eprintln!(
        "replay: {} records ({} bad stretches skipped), {} sessions, {} decisions ({} GO); frame-to-decision latency p50 {:.1} us p99 {:.1} us max {:.1} us over {} frames; {:.0} frames/s",
        summary.records,
        summary.bad_stretches,
        summary.sessions,
        summary.decisions,
        summary.go,
        summary.latency.p50_us,
        summary.latency.p99_us,
        summary.latency.max_us,
        summary.latency.samples,
        summary.frames_per_second
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_sessions_follow_the_supervisor_rule() {
        let rec = |t: u64| TlogRecord {
            timestamp_us: t,
            frame: vec![0xFD],
            offset: 0,
        };
        let frames = replay_frames(&[
            rec(0),
            rec(5),
            rec(5 + SESSION_GAP_US + 1),
            rec(10 + SESSION_GAP_US),
            rec(1),
        ])
        .unwrap();
        let ids: Vec<(u32, u32)> = frames
            .iter()
            .map(|f| (f.flight_id, f.frame_index))
            .collect();
        assert_eq!(ids, vec![(0, 0), (0, 1), (1, 0), (1, 1), (2, 0)]);
    }
}
