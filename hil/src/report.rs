//! The files a run writes besides funnels and logs: their schemas (decision lines, the
//! aircraft's summary, `campaign.json`, the replay summary) and how they are written (JSON
//! lines or pretty JSON, always atomically). Schemas and writing only: nothing here decides,
//! scores or runs anything.

use std::path::{Path, PathBuf};

use perch_shared::funnel::file;
use perch_shared::model::RAD_PER_DEG;

use crate::aircraft::ApproachConfig;
use crate::campaign::{LatencySummary, Score, Window};
use crate::error::{RunError, io_err};
use crate::reason;
use crate::telemetry::Faults;
use crate::wire::{DecisionEvent, DecisionRecord, DecisionSource, Verdict};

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
pub fn jsonl<T: serde::Serialize>(items: impl IntoIterator<Item = T>) -> Result<Vec<u8>, RunError> {
    let mut out = Vec::new();
    for item in items {
        serde_json::to_writer(&mut out, &item).map_err(|e| RunError::Input(e.to_string()))?;
        out.push(b'\n');
    }
    Ok(out)
}

/// Reads a JSON-lines file (blank lines skipped).
pub fn read_jsonl<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, RunError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| RunError::Input(format!("{} line {}: {e}", path.display(), i + 1)))
        })
        .collect()
}

/// A value as pretty-printed JSON.
pub fn pretty_json<T: serde::Serialize>(value: &T) -> Result<Vec<u8>, RunError> {
    serde_json::to_vec_pretty(value).map_err(|e| RunError::Input(e.to_string()))
}

/// Writes `bytes` to `path` atomically (creating its directory).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    file::write_atomic(path, bytes).map_err(io_err(path))
}

/// Refuses an output file that is a directory or whose directory cannot be written, before
/// any work (a probe file is created and removed beside it).
pub fn check_writable_file(flag: &str, path: &Path) -> Result<(), RunError> {
    let bad = |why: String| RunError::Input(format!("{flag} {}: {why}", path.display()));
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
}
