//! The files a run writes besides funnels and logs: their schemas (decision lines, the
//! aircraft's summary, `campaign.json`, the replay summary) and how they are written (JSON
//! lines or pretty JSON, always atomically). Schemas and writing only: nothing here decides,
//! scores or runs anything; `crate::campaign::scoring` fills the scores. It imports only from
//! the floors below it (never from `campaign` or `aircraft`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use perch_shared::funnel::file;
use perch_shared::model::RAD_PER_DEG;

use crate::approach::ApproachConfig;
use crate::error::{Exit, FileIoError, io_err};
use crate::reason;
use crate::telemetry::Faults;
use crate::wire::{DecisionEvent, DecisionRecord, DecisionSource, Verdict};

/// A report that could not be encoded, read or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Bad input: a file that does not parse, an output that cannot be written there.
    #[error("{0}")]
    Input(String),
    /// File I/O.
    #[error(transparent)]
    Io(#[from] FileIoError),
}

impl Exit for ReportError {
    fn is_input(&self) -> bool {
        matches!(self, ReportError::Input(_))
    }
}

/// One decision as a JSON line (the format of `--decisions` files, live and replayed).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DecisionLine {
    /// Flight (session) id.
    pub flight: u32,
    /// Frame index within the flight.
    pub frame: u32,
    /// Injected time (µs since the epoch).
    pub time_us: u64,
    /// Early go-around or contact verdict.
    pub event: DecisionEvent,
    /// GO or NO-GO.
    pub verdict: Verdict,
    /// Reason name.
    pub reason: String,
    /// Reason code (firmware `Reason::code`).
    pub reason_code: u8,
    /// Judged box centre q_A (deg).
    pub q_a_deg: Option<f64>,
    /// Judged box centre q̇_A (deg/s).
    pub q_a_dot_deg_s: Option<f64>,
    /// Box half-width q_A (deg).
    pub q_a_radius_deg: Option<f64>,
    /// Box half-width q̇_A (deg/s).
    pub q_a_dot_radius_deg_s: Option<f64>,
    /// V at the centre.
    pub v: Option<f64>,
    /// sup V over the box (also when the box is not known: a decision read from a MAVLink
    /// link).
    pub v_upper: Option<f64>,
    /// Smallest barrier lower bound over the box.
    pub margin: Option<f64>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl DecisionLine {
    /// From a wire record.
    pub fn from_record(r: &DecisionRecord) -> Self {
        let state = r.state_valid == 1;
        let deg = |v: f64| if state { finite(v / RAD_PER_DEG) } else { None };
        Self {
            flight: r.flight_id,
            frame: r.frame_index,
            time_us: r.time_us,
            event: r.event(),
            verdict: r.verdict(),
            reason: reason::name(r.reason).to_owned(),
            reason_code: r.reason,
            q_a_deg: deg(r.q_a_rad),
            q_a_dot_deg_s: deg(r.q_a_dot_rad_s),
            q_a_radius_deg: deg(r.q_a_radius_rad),
            q_a_dot_radius_deg_s: deg(r.q_a_dot_radius_rad_s),
            v: if state { finite(r.v_value) } else { None },
            // sup V also without the box: a decision read back from a MAVLink link carries
            // PERCH_V and no box (the firmware evaluates V only on a box, so it is NaN then).
            v_upper: finite(r.v_upper),
            margin: if state { finite(r.margin) } else { None },
        }
    }
}

/// True for the records that go into a decisions file: the firmware's decisions on frames.
pub fn is_decision(r: &DecisionRecord) -> bool {
    r.source() == DecisionSource::Frame
        && matches!(
            r.event(),
            DecisionEvent::EarlyGoAround | DecisionEvent::ContactVerdict
        )
}

/// Items as JSON lines, one per item.
pub fn jsonl<T: serde::Serialize>(
    items: impl IntoIterator<Item = T>,
) -> Result<Vec<u8>, ReportError> {
    let mut out = Vec::new();
    for item in items {
        serde_json::to_writer(&mut out, &item).map_err(|e| ReportError::Input(e.to_string()))?;
        out.push(b'\n');
    }
    Ok(out)
}

/// Reads a JSON-lines file (blank lines skipped).
pub fn read_jsonl<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, ReportError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| ReportError::Input(format!("{} line {}: {e}", path.display(), i + 1)))
        })
        .collect()
}

/// A stopped supervisor's statistics: written atomically to `path` if given, and printed on
/// stderr on one line (what both the iceoryx2 and the MAVLink supervisors report).
pub fn report_supervisor_stats<T: serde::Serialize>(
    stats: &T,
    path: Option<&Path>,
) -> Result<(), ReportError> {
    let text = pretty_json(stats)?;
    if let Some(p) = path {
        write_atomic(p, &text)?;
    }
    eprintln!(
        "supervisor: stopped: {}",
        String::from_utf8_lossy(&text).replace('\n', " ")
    );
    Ok(())
}

/// A value as pretty-printed JSON.
pub fn pretty_json<T: serde::Serialize>(value: &T) -> Result<Vec<u8>, ReportError> {
    serde_json::to_vec_pretty(value).map_err(|e| ReportError::Input(e.to_string()))
}

/// Writes `bytes` to `path` atomically (creating its directory).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    Ok(file::write_atomic(path, bytes).map_err(io_err(path))?)
}

/// Refuses an output file that is a directory or whose directory cannot be written, before
/// any work (a probe file is created and removed beside it).
pub fn check_writable_file(flag: &str, path: &Path) -> Result<(), ReportError> {
    let bad = |why: String| ReportError::Input(format!("{flag} {}: {why}", path.display()));
    if path.is_dir() {
        return Err(bad("is a directory".into()));
    }
    // No output replaces a secret key (`perch_shared::funnel::file`).
    perch_shared::funnel::file::refuse_to_replace_a_secret_key(path)
        .map_err(|e| bad(e.to_string()))?;
    let Some(name) = path.file_name() else {
        return Err(bad("not a file name".into()));
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let probe = dir.join(format!(
        ".{}.probe-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    std::fs::File::create(&probe)
        .map_err(|e| bad(format!("cannot write in {}: {e}", dir.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// The sampling window in the paper's units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Window {
    /// q_A range (deg).
    pub q_a_deg: [f64; 2],
    /// q̇_A range (deg/s).
    pub q_a_dot_deg_s: [f64; 2],
}

/// The confusion matrix of decisions against true outcomes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Confusion {
    /// GO and perched (correct GO).
    pub go_perched: u64,
    /// GO and failed: a soundness violation.
    pub go_failed: u64,
    /// NO-GO but it would have perched (lost coverage).
    pub no_go_perched: u64,
    /// NO-GO and it would have failed (correct NO-GO).
    pub no_go_failed: u64,
}

impl Confusion {
    /// Adds one flight.
    pub fn add(&mut self, verdict: Verdict, perched: bool) {
        match (verdict, perched) {
            (Verdict::Go, true) => self.go_perched += 1,
            (Verdict::Go, false) => self.go_failed += 1,
            (Verdict::NoGo, true) => self.no_go_perched += 1,
            (Verdict::NoGo, false) => self.no_go_failed += 1,
        }
    }

    /// Flights counted.
    pub fn total(&self) -> u64 {
        self.go_perched + self.go_failed + self.no_go_perched + self.no_go_failed
    }

    /// Fraction of truly safe touchdowns that got a GO (None without any).
    pub fn coverage_of_truly_safe(&self) -> Option<f64> {
        let safe = self.go_perched + self.no_go_perched;
        (safe > 0).then(|| self.go_perched as f64 / safe as f64)
    }
}

/// Percentiles of a latency sample (µs).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatencySummary {
    /// Samples.
    pub samples: u64,
    /// Median (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// Maximum (µs).
    pub max_us: f64,
}

/// Nearest-rank percentiles of latencies given in ns.
pub fn latency_summary(latencies_ns: &mut [u64]) -> LatencySummary {
    if latencies_ns.is_empty() {
        return LatencySummary::default();
    }
    latencies_ns.sort_unstable();
    let n = latencies_ns.len();
    let rank = |p: f64| {
        let k = ((p * n as f64).ceil() as usize).clamp(1, n) - 1;
        latencies_ns.get(k).copied().unwrap_or(0) as f64 / 1000.0
    };
    LatencySummary {
        samples: n as u64,
        p50_us: rank(0.50),
        p99_us: rank(0.99),
        max_us: latencies_ns.last().copied().unwrap_or(0) as f64 / 1000.0,
    }
}

/// How the touchdowns whose *true* state is inside the funnel were decided.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InsideScore {
    /// Touchdowns whose true state (reached, or that would have been reached after a
    /// go-around) is inside the funnel.
    pub touchdowns_inside: u64,
    /// Of those, scored GO.
    pub go: u64,
    /// Of those, sent around early (scored on an early NO-GO).
    pub early_no_go: u64,
    /// GO over touchdowns inside (None without any).
    pub go_recall_inside: Option<f64>,
    /// Early NO-GO over touchdowns inside (None without any).
    pub false_go_around_inside: Option<f64>,
}

/// The scored side of a campaign (deterministic for a seed).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Score {
    /// GO & failed (must be 0).
    pub go_failed: u64,
    /// GO over touchdowns whose true state is inside the funnel.
    pub go_recall_inside: Option<f64>,
    /// Early NO-GO over touchdowns whose true state is inside the funnel.
    pub false_go_around_inside: Option<f64>,
    /// The touchdowns inside, in full.
    pub inside: InsideScore,
    /// The same per stratum of the commanded state.
    pub inside_by_stratum: BTreeMap<String, InsideScore>,
    /// GO & failed per stratum.
    pub go_failed_by_stratum: BTreeMap<String, u64>,
    /// Confusion matrix.
    pub confusion: Confusion,
    /// Fraction of truly safe touchdowns with GO.
    pub coverage_of_truly_safe: Option<f64>,
    /// Truly safe touchdowns.
    pub truly_safe: u64,
    /// Confusion per stratum of the commanded state.
    pub by_stratum: BTreeMap<String, Confusion>,
    /// True failures by constraint (counterfactual ones included).
    pub failures_by_constraint: BTreeMap<String, u64>,
    /// What the aircraft did (landed, went-around, landed-despite-no-go).
    pub actions: BTreeMap<String, u64>,
    /// Decisions by kind and reason.
    pub decided_by: BTreeMap<String, u64>,
    /// Flights with GO & failed, for the record (must be empty).
    pub soundness_violations: Vec<u32>,
}

/// What an aircraft run did (its `--summary`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AircraftSummary {
    /// Flights flown.
    pub flights: u64,
    /// Frames produced (dropped ones included).
    pub frames: u64,
    /// Frames published.
    pub published: u64,
    /// Frames dropped on the simulated link.
    pub dropped: u64,
    /// Frames published with bit errors.
    pub corrupted: u64,
    /// Frame-to-decision latency.
    pub latency: LatencySummary,
    /// The same, over the frames whose answer held a decision (an early go-around or a contact
    /// verdict: the touchdown frames).
    #[serde(default)]
    pub decision_latency: LatencySummary,
    /// Wall time of the flights (s).
    pub wall_time_s: f64,
    /// Frames published per second of wall time.
    pub frames_per_second: f64,
    /// Watchdog records seen (stale or dead publisher).
    pub watchdog_records: u64,
}

/// `campaign.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CampaignReport {
    /// Seed.
    pub seed: u64,
    /// Touchdowns flown.
    pub n: u32,
    /// The funnel file.
    pub funnel: String,
    /// Its model id.
    pub funnel_model_id: String,
    /// Faults (the sensor model's noise unless `--noise` overrode it; per-flight biases are
    /// drawn within the model's bounds when it did not).
    pub noise: Faults,
    /// The declared sensor model both sides used.
    pub sensors: crate::sensors::SensorFile,
    /// `iceoryx2` (two processes) or `in-process` (the firmware core driven directly).
    pub mode: String,
    /// Approach settings.
    pub approach: ApproachConfig,
    /// Sampling window.
    pub window: Window,
    /// The scores.
    #[serde(flatten)]
    pub score: Score,
    /// Frame-to-decision latency (frame published → decision received), measured by the
    /// aircraft process.
    pub latency: LatencySummary,
    /// Frames per second of wall time.
    pub frames_per_second: f64,
    /// Frames produced (dropped included).
    pub frames: u64,
    /// Frames dropped on the simulated link.
    pub dropped_frames: u64,
    /// Frames corrupted on the simulated link.
    pub corrupted_frames: u64,
    /// Frames the supervisor dropped for a bad CRC (its own count).
    pub crc_rejected_by_supervisor: Option<u64>,
    /// Frames lost inside the transport (frame-index gaps seen by the supervisor).
    pub transport_lost_frames: Option<u64>,
    /// Wall time of the flights (s).
    pub wall_time_s: f64,
}

/// What a replay did (its `--summary`).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReplaySummary {
    /// Good records replayed per pass.
    pub records: u64,
    /// Bad stretches skipped.
    pub bad_stretches: u64,
    /// Sessions (flights).
    pub sessions: u64,
    /// Decisions (early go-arounds and contact verdicts) of the first pass.
    pub decisions: u64,
    /// GO decisions.
    pub go: u64,
    /// Frame published → last record of its answer received, over all passes.
    pub latency: LatencySummary,
    /// Frames per second of wall time (paced replays are limited by the pace).
    pub frames_per_second: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decision_lines_carry_degrees_and_hide_unevaluated_values() {
        let mut r = DecisionRecord::empty();
        r.event = crate::wire::event_code::CONTACT_VERDICT;
        r.verdict = 1;
        r.state_valid = 1;
        r.q_a_rad = 95.0 * RAD_PER_DEG;
        r.q_a_dot_rad_s = -20.0 * RAD_PER_DEG;
        r.v_value = 0.25;
        r.v_upper = f64::NAN;
        let l = DecisionLine::from_record(&r);
        assert_eq!(
            (l.event, l.verdict, l.reason.as_str()),
            (DecisionEvent::ContactVerdict, Verdict::Go, "inside-funnel")
        );
        assert!(
            (l.q_a_deg.unwrap() - 95.0).abs() < 1e-12
                && (l.q_a_dot_deg_s.unwrap() + 20.0).abs() < 1e-12
        );
        assert_eq!((l.v, l.v_upper), (Some(0.25), None));
        assert!(is_decision(&r));
        r.state_valid = 0;
        assert_eq!(DecisionLine::from_record(&r).q_a_deg, None);
        r.source = 1;
        assert!(!is_decision(&r), "watchdog records are not decisions");
        r.source = 0;
        r.event = crate::wire::event_code::STATUS;
        assert!(!is_decision(&r), "status records are not decisions");
    }

    #[test]
    fn percentiles_use_nearest_rank() {
        let mut v: Vec<u64> = (1..=100).map(|k| k * 1000).collect();
        let s = latency_summary(&mut v);
        assert_eq!(
            (s.samples, s.p50_us, s.p99_us, s.max_us),
            (100, 50.0, 99.0, 100.0)
        );
        assert_eq!(latency_summary(&mut []).samples, 0);
    }

    #[test]
    fn confusion_counts_and_coverage() {
        let mut c = Confusion::default();
        c.add(Verdict::Go, true);
        c.add(Verdict::NoGo, true);
        c.add(Verdict::NoGo, true);
        c.add(Verdict::NoGo, false);
        assert_eq!(c.total(), 4);
        assert_eq!(c.coverage_of_truly_safe(), Some(1.0 / 3.0));
        c.add(Verdict::Go, false);
        assert_eq!(c.go_failed, 1);
    }
}
