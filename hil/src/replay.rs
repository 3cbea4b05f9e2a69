//! Replay: a `.tlog` through a fresh supervisor process, lockstep (`--fast`) or paced at a
//! multiple of real time, and the decisions it gives as JSON lines. Flights are assigned by the
//! supervisor's own session rule ([`supervisor::starts_session_after`]), so a replay of a live
//! run's log decides as the live run did. A damaged log is not fatal: every good record is
//! replayed. The supervisor started here is always terminated before a replay returns.
//!
//! The log is streamed, never held: a first pass counts it ([`LogCensus`]; a log on which no
//! decision is possible is refused with the counts, exit status 2) and reads back its recorded
//! decisions, and each replay pass reads it again record by record. Memory is bounded by the
//! decisions kept (a few per flight) and a fixed reservoir of latency samples, not by the log.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use perch_shared::funnel::file::{self, FileError};

use crate::children::{ChildError, ChildGuard, path_arg, with_prefix};
use crate::decision_frames;
use crate::domain::DomainError;
use crate::error::{Exit, FileIoError, io_err};
use crate::funnel_io::FunnelIoError;
use crate::link::{
    DEFAULT_ANSWER_TIMEOUT_MS, Link, LinkError, LockstepLink, PacedLink, check_speed,
};
use crate::log_census::LogCensus;
use crate::mav::error::MavError;
use crate::report::{
    self, DecisionLine, LatencySummary, ReplaySummary, ReportError, check_writable_file,
    is_decision, latency_summary,
};
use crate::supervisor::{self, SESSION_GAP_US};
use crate::tlog::{self, TlogError, TlogItem, TlogReader, TlogRecord};
use crate::transport::{self, Transport, TransportError};
use crate::wire::{DecisionRecord, TelemetryFrame, Verdict};

/// Why a replay ended without its decisions, or made none.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// The log.
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// The funnel file.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// The service prefix.
    #[error(transparent)]
    Domain(#[from] DomainError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// The link to the supervisor.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A `--gcs` link.
    #[error(transparent)]
    Mav(#[from] MavError),
    /// A child process.
    #[error(transparent)]
    Child(#[from] ChildError),
    /// File I/O.
    #[error(transparent)]
    Io(#[from] FileIoError),
    /// An output file.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The replay ran through its log and the supervisor made no decision (outputs written).
    #[error(
        "the replay made no decision: {sessions} sessions of {records} records reached no GO or NO-GO (is the log's funnel or trust what it was recorded with?)"
    )]
    NoDecision {
        /// Sessions replayed.
        sessions: u64,
        /// Telemetry records replayed.
        records: u64,
    },
}

impl From<FileError> for ReplayError {
    fn from(e: FileError) -> Self {
        ReplayError::Funnel(e.into())
    }
}

impl Exit for ReplayError {
    fn is_input(&self) -> bool {
        match self {
            ReplayError::Input(_) | ReplayError::Funnel(_) => true,
            ReplayError::Tlog(e) => e.is_input(),
            ReplayError::Domain(e) => e.is_input(),
            ReplayError::Transport(e) => e.is_input(),
            ReplayError::Link(e) => e.is_input(),
            ReplayError::Mav(e) => e.is_input(),
            ReplayError::Child(e) => e.is_input(),
            ReplayError::Io(e) => e.is_input(),
            ReplayError::Report(e) => e.is_input(),
            ReplayError::NoDecision { .. } => false,
        }
    }

    fn is_interrupt(&self) -> bool {
        match self {
            ReplayError::Link(e) => e.is_interrupt(),
            ReplayError::Child(e) => e.is_interrupt(),
            ReplayError::Mav(e) => e.is_interrupt(),
            _ => false,
        }
    }
}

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
    /// Mirror the replayed telemetry and the decisions to a ground station on this MAVLink
    /// link.
    pub gcs: Option<String>,
}

/// Assigns flight ids and frame indices to log records by the supervisor's session rule: the
/// first record opens flight 0, and every record that starts a session opens the next flight.
#[derive(Debug, Clone, Copy, Default)]
pub struct SessionAssigner {
    /// The previous frame's flight id, frame index and receive time.
    last: Option<(u32, u32, u64)>,
}

impl SessionAssigner {
    /// The telemetry frame of the next record.
    pub fn assign(&mut self, r: &TlogRecord) -> Result<TelemetryFrame, ReplayError> {
        let mut f = TelemetryFrame::new(r.timestamp_us, 0, 0, &r.frame)
            .map_err(|e| ReplayError::Input(format!("record at byte {}: {e}", r.offset)))?;
        if let Some((flight_id, frame_index, receive_time_us)) = self.last {
            f.flight_id = flight_id;
            f.frame_index = frame_index + 1;
            if supervisor::starts_session_after(Some((flight_id, receive_time_us)), &f) {
                f.flight_id += 1;
                f.frame_index = 0;
            }
        }
        self.last = Some((f.flight_id, f.frame_index, f.receive_time_us));
        Ok(f)
    }

    /// Sessions assigned so far.
    pub fn sessions(&self) -> u32 {
        self.last.map_or(0, |(f, _, _)| f + 1)
    }
}

/// [`SessionAssigner`] over a list of records.
pub fn replay_frames(records: &[TlogRecord]) -> Result<Vec<TelemetryFrame>, ReplayError> {
    let mut sessions = SessionAssigner::default();
    records.iter().map(|r| sessions.assign(r)).collect()
}

/// Checks every argument of a replay before any work: the pace, the repeat count, the funnel,
/// and that every output can be written.
fn check(r: &ReplayRun) -> Result<(), ReplayError> {
    if let Some(url) = &r.gcs {
        // Opened and closed here, so a bad string or a port in use exits 2 before any work.
        drop(crate::mav::open_link(url).map_err(|e| ReplayError::Input(format!("--gcs {e}")))?);
    }
    if !r.fast {
        check_speed(r.speed.unwrap_or(1.0)).map_err(ReplayError::Input)?;
        if r.repeat != 1 {
            return Err(ReplayError::Input("--repeat needs --fast".into()));
        }
    }
    if r.repeat == 0 {
        return Err(ReplayError::Input("--repeat must be at least 1".into()));
    }
    if !r.tlog.is_file() {
        return Err(ReplayError::Input(format!(
            "{}: not a readable file",
            r.tlog.display()
        )));
    }
    // The funnel is validated before anything starts; the supervisor judges its signature.
    let loaded = file::load(&r.funnel)?;
    eprintln!(
        "replay: funnel {}: {}",
        r.funnel.display(),
        loaded.envelope()
    );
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

/// The next item of a log being read from `path`.
fn next_item(
    reader: &mut TlogReader<std::io::BufReader<std::fs::File>>,
    path: &Path,
) -> Result<Option<TlogItem>, ReplayError> {
    reader.next_item().map_err(|source| {
        ReplayError::Tlog(TlogError::Io {
            path: path.to_owned(),
            source,
        })
    })
}

/// Replays a log and writes its decisions (and summary).
pub fn run(r: &ReplayRun) -> Result<(), ReplayError> {
    check(r)?;
    // First pass: count the log and read back its recorded decisions.
    let mut census = LogCensus::default();
    let mut first_error: Option<String> = None;
    // Recorded decisions are read back, not replayed: the supervisor never saw them live.
    let mut decision_records: Vec<(u64, Vec<u8>)> = Vec::new();
    let mut reader = tlog::open(&r.tlog)?;
    while let Some(item) = next_item(&mut reader, &r.tlog)? {
        match &item {
            TlogItem::Bad(e) => {
                eprintln!("replay: {}: {e}", r.tlog.display());
                first_error.get_or_insert_with(|| e.to_string());
            }
            TlogItem::Record(rec) if decision_frames::is_decision_frame(&rec.frame) => {
                decision_records.push((rec.timestamp_us, rec.frame.clone()));
            }
            TlogItem::Record(_) => {}
        }
        census.count(&item);
    }
    if census.records == 0 {
        return Err(TlogError::NoRecords {
            path: r.tlog.clone(),
            len: std::fs::metadata(&r.tlog).map_or(0, |m| m.len() as usize),
            first: first_error.unwrap_or_else(|| "empty file".to_owned()),
        }
        .into());
    }
    if let Some(why) = census.refusal() {
        return Err(ReplayError::Input(format!(
            "{}: refused: {why}",
            r.tlog.display()
        )));
    }
    let recorded = decision_frames::read_back(&decision_records);
    drop(decision_records);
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
    let prefix = transport::checked_prefix(r.service_prefix.as_deref())?;
    crate::domain::own(prefix, "replay", |prefix| replay_in(r, prefix, &census))
}

/// Latency samples kept at most: beyond, a uniform reservoir of them (Algorithm R), so the
/// percentiles are estimates from 2²⁰ samples and memory stays fixed; the maximum is exact.
const LATENCY_RESERVOIR: usize = 1 << 20;

/// Frame-to-decision latencies: all of them up to [`LATENCY_RESERVOIR`], then a reservoir.
#[derive(Debug)]
struct Latencies {
    kept: Vec<u64>,
    seen: u64,
    max: u64,
    rng: rand_chacha::ChaCha8Rng,
}

impl Latencies {
    fn new() -> Self {
        use rand::SeedableRng as _;
        Self {
            kept: Vec::new(),
            seen: 0,
            max: 0,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(0),
        }
    }

    fn push(&mut self, ns: u64) {
        use rand::RngExt as _;
        self.seen += 1;
        self.max = self.max.max(ns);
        if self.kept.len() < LATENCY_RESERVOIR {
            self.kept.push(ns);
        } else {
            let k = self.rng.random_range(0..self.seen);
            if let Some(slot) = usize::try_from(k).ok().and_then(|k| self.kept.get_mut(k)) {
                *slot = ns;
            }
        }
    }

    fn summary(mut self) -> LatencySummary {
        let mut s = latency_summary(&mut self.kept);
        s.samples = self.seen;
        s.max_us = self.max as f64 / 1000.0;
        s
    }
}

/// Streams the telemetry records of the log at `path` into `send` (every pass reads it again).
fn for_each_frame(
    path: &Path,
    mut send: impl FnMut(TelemetryFrame) -> Result<(), ReplayError>,
) -> Result<u32, ReplayError> {
    let mut reader = tlog::open(path)?;
    let mut sessions = SessionAssigner::default();
    while let Some(item) = next_item(&mut reader, path)? {
        if let TlogItem::Record(rec) = item
            && !decision_frames::is_decision_frame(&rec.frame)
        {
            send(sessions.assign(&rec)?)?;
        }
    }
    Ok(sessions.sessions())
}

/// Writes the decision lines to `path`, or to stdout without one.
fn write_decisions(path: Option<&Path>, lines: &[DecisionLine]) -> Result<(), ReplayError> {
    let bytes = report::jsonl(lines.iter())?;
    match path {
        Some(p) => report::write_atomic(p, &bytes)?,
        None => std::io::stdout()
            .write_all(&bytes)
            .map_err(io_err(Path::new("<stdout>")))?,
    }
    Ok(())
}

/// The supervisor a replay starts under `prefix`: the funnel and the firmware flags of the
/// run, no watchdog tick (a replay's silences are the log's, not the supervisor's).
fn spawn_supervisor(r: &ReplayRun, prefix: &str) -> Result<ChildGuard, ReplayError> {
    let mut sup_args = vec![
        "supervisor".into(),
        "--funnel".into(),
        path_arg(&r.funnel),
        "--no-watchdog-tick".into(),
    ];
    sup_args.extend(r.firmware_flags.iter().cloned());
    Ok(ChildGuard::spawn(
        "supervisor",
        &with_prefix(sup_args, prefix),
        Stdio::null(),
    )?)
}

/// What the passes over the log gave: the decisions of the first pass, the latencies of all,
/// the frames published and the sessions of one pass.
#[derive(Debug)]
struct Passes {
    lines: Vec<DecisionLine>,
    latencies: Latencies,
    published: u64,
    sessions: u32,
}

impl Passes {
    /// Files one frame's answer: its decisions (when `keep`), and its latency.
    fn answer(&mut self, recs: &[DecisionRecord], keep: bool) {
        if let Some(last) = recs
            .iter()
            .find(|r| r.frame_last == 1 && r.frame_published_mono_ns > 0)
        {
            self.latencies.push(
                transport::monotonic_ns_or_zero().saturating_sub(last.frame_published_mono_ns),
            );
        }
        self.published += 1;
        if keep {
            self.keep(recs);
        }
    }

    /// Keeps the decisions among `recs` (a status record per frame would grow with the log).
    fn keep(&mut self, recs: &[DecisionRecord]) {
        self.lines.extend(
            recs.iter()
                .filter(|d| is_decision(d))
                .map(DecisionLine::from_record),
        );
    }
}

/// Replays the log through the supervisor listening on `t`: `--repeat` lockstep passes with
/// `--fast` (later passes shifted in time and flight id, so each is a fresh session), else one
/// paced pass.
fn replay_passes(
    r: &ReplayRun,
    t: &Transport,
    subscribers: usize,
    census: &LogCensus,
) -> Result<Passes, ReplayError> {
    let answered = Duration::from_millis(DEFAULT_ANSWER_TIMEOUT_MS);
    let mut passes = Passes {
        lines: Vec::new(),
        latencies: Latencies::new(),
        published: 0,
        sessions: 0,
    };
    match (r.fast, r.speed) {
        (true, _) => {
            let mut link =
                LockstepLink::connect(t, subscribers, Duration::from_secs(10), answered)?;
            let span_us = census.span_us.map_or(0, |(lo, hi)| hi - lo);
            let pass_shift_us = span_us + 2 * SESSION_GAP_US;
            let mut pass_flights = 1;
            for pass in 0..r.repeat {
                let n = for_each_frame(&r.tlog, |mut f| {
                    f.receive_time_us += u64::from(pass) * pass_shift_us;
                    f.flight_id += pass * pass_flights;
                    let answer = link.send(f)?;
                    passes.answer(&answer, pass == 0);
                    Ok(())
                })?;
                if pass == 0 {
                    pass_flights = n.max(1);
                    passes.sessions = n;
                }
            }
        }
        (false, speed) => {
            let speed = speed.unwrap_or(1.0);
            // Make sure the supervisor is listening before pacing starts.
            LockstepLink::connect(t, subscribers, Duration::from_secs(10), answered)?;
            let mut link = PacedLink::new(t, speed)?;
            passes.sessions = for_each_frame(&r.tlog, |f| {
                let answer = link.send(f)?;
                passes.answer(&answer, true);
                Ok(())
            })?;
            passes.keep(&link.linger(Duration::from_millis(500))?);
        }
    }
    Ok(passes)
}

fn replay_in(r: &ReplayRun, prefix: &str, census: &LogCensus) -> Result<(), ReplayError> {
    let mut supervisor = spawn_supervisor(r, prefix)?;
    let mut mirror = crate::children::spawn_mirror(r.gcs.as_deref(), prefix)?;
    let subscribers = 1 + usize::from(mirror.is_some());
    let node = format!("perch_replay_{}", std::process::id());
    let t = Transport::open(&node, Some(prefix))?;
    let started = Instant::now();
    let passes = replay_passes(r, &t, subscribers, census)?;
    let wall = started.elapsed().as_secs_f64();
    supervisor.terminate();
    let _ = mirror.as_mut().map(ChildGuard::terminate);
    let Passes {
        lines,
        latencies,
        published,
        sessions,
    } = passes;
    write_decisions(r.decisions.as_deref(), &lines)?;
    let go = lines.iter().filter(|l| l.verdict == Verdict::Go).count();
    let summary = ReplaySummary {
        records: census.telemetry,
        bad_stretches: census.bad_stretches,
        sessions: u64::from(sessions),
        decisions: lines.len() as u64,
        go: go as u64,
        latency: latencies.summary(),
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
    if summary.decisions == 0 {
        return Err(ReplayError::NoDecision {
            sessions: summary.sessions,
            records: summary.records,
        });
    }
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
