//! A sweep's rows and its files: the row schema, the journal (`sweep.jsonl`, appended one
//! whole line at a time and flushed to disk), and the sorted `sweep.csv` and `sweep.jsonl`
//! written through the workspace's one atomic writer.
//!
//! The journal is what makes a sweep resumable: every finished design is one line, written
//! by one `write` on a file opened for appending and then `fsync`ed, so a killed sweep leaves
//! whole lines and at most one torn last line, which [`load_journal`] drops. The CSV is
//! always rewritten whole from the rows, in design order, so it is byte-identical for the same
//! spec apart from the timing columns (the last four).
//!
//! Never writes a row it has not fully formatted; never reorders or rewrites a journal line.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use perch_shared::coords::Coordinates;
use perch_shared::funnel::file::write_atomic;
use serde::{Deserialize, Serialize};

use super::spec::{Shard, SweepSpec};

/// The phase a design failed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The true ROA.
    Truth,
    /// The certified funnel (barriers, Taylor model, SOS, validation, artifact).
    Funnel,
    /// The proof of the funnel.
    Proof,
}

impl Phase {
    fn name(self) -> &'static str {
        match self {
            Phase::Truth => "truth",
            Phase::Funnel => "funnel",
            Phase::Proof => "proof",
        }
    }
}

/// Whether a design's funnel was proved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Proof {
    /// No proof step ran (the truth or the funnel failed first, or only the truth was run).
    NotRun,
    /// Proved.
    Yes,
    /// The proof step refused the funnel.
    No,
}

impl Proof {
    fn name(self) -> &'static str {
        match self {
            Proof::NotRun => "not_run",
            Proof::Yes => "yes",
            Proof::No => "no",
        }
    }
}

/// What a design's proved funnel F is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FunnelKind {
    /// A sublevel set of Algorithm 2's V cut by the polynomial barriers.
    Polynomial,
    /// The quadratic core of the linearisation (no polynomial funnel fitted or was proved).
    QuadraticCore,
}

impl FunnelKind {
    /// Its name in `sweep.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Polynomial => "polynomial",
            Self::QuadraticCore => "quadratic-core",
        }
    }
}

/// Wall-clock time of one design per phase (s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct RowTimes {
    /// The true ROA.
    pub truth_s: f64,
    /// The funnel after the truth.
    pub funnel_s: f64,
    /// The proof.
    pub proof_s: f64,
    /// The whole design.
    pub total_s: f64,
}

/// One design's result: one line of `sweep.jsonl`, one row of `sweep.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The design's index in the plan.
    pub design: usize,
    /// The varied keys' values (in their units).
    pub params: BTreeMap<String, f64>,
    /// Area of the true ROA (deg²/s), if the truth succeeded.
    pub true_area_deg2_s: Option<f64>,
    /// Area of the certified set F ∪ basin (deg²/s), if a funnel was certified (F alone
    /// when the sweep builds no basin).
    pub certified_area_deg2_s: Option<f64>,
    /// Area of the proved funnel F alone (deg²/s), if one was certified.
    pub funnel_area_deg2_s: Option<f64>,
    /// What F is: the polynomial funnel, or the quadratic core where none fitted.
    pub funnel_kind: Option<FunnelKind>,
    /// Certified over true area.
    pub coverage: Option<f64>,
    /// The coordinates the funnel was certified in.
    pub coordinates: Option<Coordinates>,
    /// The proof.
    pub proved: Proof,
    /// Where it failed, if it did.
    pub failed_in: Option<Phase>,
    /// Why (the error's message), if it failed.
    pub reason: Option<String>,
    /// Time per phase.
    pub times: RowTimes,
}

/// The files of a sweep's directory (`perch sweep`, `perch sweep merge`).
pub const SWEEP_FILES: &[&str] = &[
    "sweep.csv",
    "sweep.jsonl",
    "sweep-spec.json",
    "sweep.png",
    "sweep.svg",
];

/// The subdirectories a sweep's directory may hold (`--keep-funnels`).
pub const SWEEP_DIRS: &[&str] = &["funnels"];

/// Number of trailing timing columns of `sweep.csv` (the only ones that differ between runs).
pub const TIMING_COLUMNS: usize = 4;

/// The CSV header for these keys.
pub fn csv_header(keys: &[String]) -> String {
    let mut h = String::from("design");
    for k in keys {
        let _ = write!(h, ",{k}");
    }
    h.push_str(
        ",true_area_deg2_s,certified_area_deg2_s,funnel_area_deg2_s,coverage,coordinates,funnel_kind,proved,failed_in,reason,truth_s,funnel_s,proof_s,total_s\n",
    );
    h
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// A reason as one CSV field: no separator, quote or line break, so the columns stay
/// splittable on commas.
fn csv_field(text: &str) -> String {
    text.chars()
        .map(|c| match c {
            ',' => ';',
            '"' => '\'',
            '\n' | '\r' => ' ',
            c => c,
        })
        .collect()
}

/// One CSV line (with its newline) of `row`, for `keys`.
pub fn csv_line(keys: &[String], row: &Row) -> String {
    let mut l = row.design.to_string();
    for k in keys {
        let _ = write!(l, ",{}", opt(row.params.get(k).copied()));
    }
    let coords = match row.coordinates {
        Some(Coordinates::Pitch) => "pitch",
        Some(Coordinates::LegAngle) => "leg",
        None => "",
    };
    let t = &row.times;
    let _ = writeln!(
        l,
        ",{},{},{},{},{coords},{},{},{},{},{:.3},{:.3},{:.3},{:.3}",
        opt(row.true_area_deg2_s),
        opt(row.certified_area_deg2_s),
        opt(row.funnel_area_deg2_s),
        opt(row.coverage),
        row.funnel_kind.map(FunnelKind::name).unwrap_or_default(),
        row.proved.name(),
        row.failed_in.map(Phase::name).unwrap_or_default(),
        csv_field(row.reason.as_deref().unwrap_or_default()),
        t.truth_s,
        t.funnel_s,
        t.proof_s,
        t.total_s,
    );
    l
}

/// The whole CSV of `rows` (sorted by design).
pub fn csv(keys: &[String], rows: &[Row]) -> String {
    let mut text = csv_header(keys);
    for r in rows {
        text.push_str(&csv_line(keys, r));
    }
    text
}

/// A sweep's files in one directory.
#[derive(Debug, Clone)]
pub struct SweepDir {
    /// The directory.
    pub dir: PathBuf,
}

/// What `sweep-spec.json` holds: the spec and the shard whose rows are beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpecRecord {
    /// The sweep.
    pub spec: SweepSpec,
    /// Which of its designs this directory holds.
    pub shard: Shard,
    /// The pipeline settings the spec's resolution stood for when the rows were computed
    /// ([`super::run::settings_fingerprint`]): a journal written by a build whose `fast`
    /// meant other settings is another sweep, not one to resume or merge with. Empty in
    /// records written before it was kept (which then match no current build).
    #[serde(default)]
    pub settings: String,
}

/// Why a sweep directory could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RowsError {
    /// An I/O error on a file.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What happened.
        message: String,
    },
    /// A journal line that is not a row of this sweep's shard: a design outside the spec or
    /// the shard, a second row for a design, or values that are not the design's.
    #[error(
        "{path} line {line}: {reason}: the journal is not this sweep's; remove it or use another --out"
    )]
    BadRow {
        /// The journal.
        path: PathBuf,
        /// The line (1-based).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The directory holds another sweep (or another shard).
    #[error(
        "{dir} holds a different sweep (its sweep-spec.json differs from this command's): use another --out or remove it"
    )]
    OtherSweep {
        /// The directory.
        dir: PathBuf,
    },
}

impl RowsError {
    /// True for errors of the user's input (exit status 2): another sweep's directory, a
    /// journal that is not this sweep's.
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            RowsError::OtherSweep { .. } | RowsError::BadRow { .. }
        )
    }
}

fn io(path: &Path, e: impl ToString) -> RowsError {
    RowsError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl SweepDir {
    /// The sweep in `dir`.
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
        }
    }

    /// The journal.
    pub fn journal(&self) -> PathBuf {
        self.dir.join("sweep.jsonl")
    }

    /// The spec record.
    pub fn spec_path(&self) -> PathBuf {
        self.dir.join("sweep-spec.json")
    }

    /// The spec record, if the directory has one.
    pub fn read_spec(&self) -> Result<Option<SpecRecord>, RowsError> {
        let path = self.spec_path();
        match perch_shared::input::read_bounded(
            &path,
            perch_shared::input::TEXT_MAX_BYTES,
            "sweep spec record",
        ) {
            Ok(bytes) => serde_json::from_slice(&bytes)
                .map(Some)
                .map_err(|e| io(&path, format!("not a sweep spec record: {e}"))),
            Err(perch_shared::input::InputError::Io { source, .. })
                if source.kind() == std::io::ErrorKind::NotFound =>
            {
                Ok(None)
            }
            Err(e) => Err(io(&path, e)),
        }
    }

    /// Opens the directory for `record`: a new one gets its spec record; an existing one must
    /// hold the same record. Returns the rows already done (empty for a new sweep).
    pub fn open(&self, record: &SpecRecord) -> Result<Vec<Row>, RowsError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| io(&self.dir, e))?;
        match self.read_spec()? {
            Some(existing) if &existing == record => {
                load_checked_journal(&self.journal(), true, &record.spec, record.shard)
            }
            Some(_) => Err(RowsError::OtherSweep {
                dir: self.dir.clone(),
            }),
            None => {
                let json =
                    serde_json::to_vec_pretty(record).map_err(|e| io(&self.spec_path(), e))?;
                write_atomic(&self.spec_path(), &json).map_err(|e| io(&self.spec_path(), e))?;
                // A journal without its spec record is not this sweep's: start afresh.
                let _ = std::fs::remove_file(self.journal());
                Ok(Vec::new())
            }
        }
    }

    /// Writes the sorted CSV and JSON lines of `rows` (which must be sorted by design).
    pub fn write_tables(&self, keys: &[String], rows: &[Row]) -> Result<(), RowsError> {
        let csv_path = self.dir.join("sweep.csv");
        write_atomic(&csv_path, csv(keys, rows).as_bytes()).map_err(|e| io(&csv_path, e))?;
        let mut jsonl = Vec::new();
        for r in rows {
            jsonl.extend(json_line(r).map_err(|e| io(&self.journal(), e))?);
        }
        write_atomic(&self.journal(), &jsonl).map_err(|e| io(&self.journal(), e))
    }
}

fn json_line(row: &Row) -> Result<Vec<u8>, serde_json::Error> {
    let mut line = serde_json::to_vec(row)?;
    line.push(b'\n');
    Ok(line)
}

/// The open journal: appends whole lines, each flushed to disk before the next.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: std::fs::File,
}

impl Journal {
    /// Opens `dir`'s journal for appending.
    pub fn open(dir: &SweepDir) -> Result<Self, RowsError> {
        let path = dir.journal();
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| io(&path, e))?;
        Ok(Self { path, file })
    }

    /// Appends one row as one line, in one write, and flushes it to disk.
    pub fn append(&mut self, row: &Row) -> Result<(), RowsError> {
        let line = json_line(row).map_err(|e| io(&self.path, e))?;
        self.file.write_all(&line).map_err(|e| io(&self.path, e))?;
        self.file.sync_data().map_err(|e| io(&self.path, e))
    }
}

/// The rows of a journal, in file order. A last line without its newline is what a kill
/// during a write leaves: with `repair` it is cut off the file (the design runs again),
/// without it is ignored. Any other line that does not parse is an error.
pub fn load_journal(path: &Path, repair: bool) -> Result<Vec<Row>, RowsError> {
    Ok(load_numbered(path, repair)?
        .into_iter()
        .map(|(_, r)| r)
        .collect())
}

/// [`load_journal`], every row checked to be one of `shard`'s designs of `spec`, once, with
/// that design's values: a row for design 99 of a 4-design sweep, a second row for a design
/// (duplicated or conflicting) or a row whose values are not its design's is refused
/// ([`RowsError::BadRow`], naming the line), never resumed or merged.
pub fn load_checked_journal(
    path: &Path,
    repair: bool,
    spec: &SweepSpec,
    shard: Shard,
) -> Result<Vec<Row>, RowsError> {
    let rows = load_numbered(path, repair)?;
    check_rows(&rows, path, spec, shard)?;
    Ok(rows.into_iter().map(|(_, r)| r).collect())
}

/// Checks numbered journal rows against `shard` of `spec` (see [`load_checked_journal`]).
pub fn check_rows(
    rows: &[(usize, Row)],
    path: &Path,
    spec: &SweepSpec,
    shard: Shard,
) -> Result<(), RowsError> {
    let keys = spec.keys();
    let total = spec.len();
    let designs = if rows.is_empty() {
        Vec::new()
    } else {
        spec.designs()
            .map_err(|e| io(path, format!("the sweep's spec: {e}")))?
    };
    let mut seen = std::collections::BTreeSet::new();
    for (line, row) in rows {
        let bad = |reason: String| RowsError::BadRow {
            path: path.to_path_buf(),
            line: *line,
            reason,
        };
        let d = row.design;
        if d >= total {
            return Err(bad(format!(
                "design {d} is not in the sweep ({total} designs)"
            )));
        }
        if !shard.contains(d) {
            return Err(bad(format!(
                "design {d} is not shard {}/{}'s",
                shard.index, shard.count
            )));
        }
        if !seen.insert(d) {
            return Err(bad(format!("a second row for design {d}")));
        }
        let expected: BTreeMap<String, f64> = keys
            .iter()
            .cloned()
            .zip(designs[d].values.iter().copied())
            .collect();
        let same = row.params.len() == expected.len()
            && expected.iter().all(|(k, v)| {
                row.params
                    .get(k)
                    .is_some_and(|r| r.to_bits() == v.to_bits())
            });
        if !same {
            return Err(bad(format!(
                "design {d}'s values are not the spec's ({})",
                super::spec::describe(&keys, &designs[d].values)
            )));
        }
    }
    Ok(())
}

/// The rows of a journal with their line numbers (1-based); see [`load_journal`].
fn load_numbered(path: &Path, repair: bool) -> Result<Vec<(usize, Row)>, RowsError> {
    let bytes = match perch_shared::input::read_bounded(
        path,
        perch_shared::input::TABLE_MAX_BYTES,
        "sweep journal",
    ) {
        Ok(b) => b,
        Err(perch_shared::input::InputError::Io { source, .. })
            if source.kind() == std::io::ErrorKind::NotFound =>
        {
            return Ok(Vec::new());
        }
        Err(e) => return Err(io(path, e)),
    };
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
    if whole < bytes.len() && repair {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io(path, e))?;
        f.set_len(whole as u64).map_err(|e| io(path, e))?;
        f.sync_all().map_err(|e| io(path, e))?;
    }
    parse_journal(&bytes[..whole], path)
}

/// The rows of a journal's whole lines (`bytes` as read, up to its last newline), with their
/// line numbers (1-based); `path` names the journal in errors. Blank lines are skipped; any
/// other line that is not a row is an error naming it. Never panics, whatever the bytes.
pub fn parse_journal(bytes: &[u8], path: &Path) -> Result<Vec<(usize, Row)>, RowsError> {
    let text = std::str::from_utf8(bytes).map_err(|e| io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            serde_json::from_str(l)
                .map(|r| (n + 1, r))
                .map_err(|e| io(path, format!("line {}: {e}", n + 1)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(design: usize) -> Row {
        Row {
            design,
            params: BTreeMap::from([("mass_kg".to_string(), 0.4)]),
            true_area_deg2_s: Some(1153.1),
            certified_area_deg2_s: None,
            funnel_area_deg2_s: None,
            funnel_kind: None,
            coverage: None,
            coordinates: None,
            proved: Proof::NotRun,
            failed_in: Some(Phase::Funnel),
            reason: Some("no certified iterate, \"really\"\nsecond line".into()),
            times: RowTimes::default(),
        }
    }

    #[test]
    fn csv_rows_keep_their_columns_whatever_the_reason_says() {
        let keys = vec!["mass_kg".to_string()];
        let text = csv(&keys, &[row(0), row(1)]);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let n = lines[0].split(',').count();
        assert!(lines.iter().all(|l| l.split(',').count() == n), "{text}");
        assert!(lines[1].starts_with(
            "0,0.4,1153.1,,,,,,not_run,funnel,no certified iterate; 'really' second line,"
        ));
    }

    #[test]
    fn a_torn_last_line_is_dropped_and_cut_off() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sweep.jsonl");
        let mut bytes = json_line(&row(3)).unwrap();
        let second = json_line(&row(4)).unwrap();
        bytes.extend(&second[..second.len() / 2]);
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(load_journal(&path, false).unwrap(), vec![row(3)]);
        assert_eq!(load_journal(&path, true).unwrap(), vec![row(3)]);
        assert_eq!(std::fs::read(&path).unwrap(), json_line(&row(3)).unwrap());
        // A broken line in the middle is not a torn tail.
        std::fs::write(&path, b"{\"design\":\n{}\n").unwrap();
        assert!(
            load_journal(&path, true)
                .unwrap_err()
                .to_string()
                .contains("line 1")
        );
    }

    /// The same spec and shard written with other pipeline settings (another build's `fast`,
    /// or a record from before the settings were kept) is another sweep: never resumed.
    #[test]
    fn a_record_with_other_settings_is_another_sweep() {
        use super::super::spec::{Plan, Resolution, parse_axis};
        let dir = tempfile::tempdir().unwrap();
        let sweep = SweepDir::new(dir.path());
        let spec = SweepSpec {
            base: perch_shared::model::Airframe::nominal(),
            plan: Plan::Grid(vec![parse_axis("mass_kg=0.3:0.4:2").unwrap()]),
            resolution: Resolution::Fast,
            basin: true,
        };
        let record = |settings: &str| SpecRecord {
            spec: spec.clone(),
            shard: Shard::ALL,
            settings: settings.into(),
        };
        assert!(
            sweep
                .open(&record("fast-0011223344556677"))
                .unwrap()
                .is_empty()
        );
        assert!(sweep.open(&record("fast-0011223344556677")).is_ok());
        for other in ["fast-8899aabbccddeeff", ""] {
            assert!(matches!(
                sweep.open(&record(other)),
                Err(RowsError::OtherSweep { .. })
            ));
        }
        // A record written before the field existed reads as empty settings.
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(sweep.spec_path()).unwrap()).unwrap();
        json.as_object_mut().unwrap().remove("settings");
        std::fs::write(sweep.spec_path(), serde_json::to_vec(&json).unwrap()).unwrap();
        assert_eq!(sweep.read_spec().unwrap().unwrap().settings, "");
    }
}
