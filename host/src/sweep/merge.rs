//! `perch sweep merge`: shard directories of one sweep into one `sweep.csv`, `sweep.jsonl`
//! and picture.
//!
//! Refuses, with a message naming the directories and designs: directories of different
//! sweeps, a design in two directories (overlapping shards), and designs in none (a missing
//! or unfinished shard). Never writes a partial merge.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use perch_shared::output_set::{OutputError, OutputSet};

use super::rows::{Row, RowsError, SWEEP_FILES, SpecRecord, SweepDir, load_checked_journal};
use super::spec::{Shard, SweepSpec};

/// Why a merge was refused.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// Nothing to merge.
    #[error("sweep merge: give at least one shard directory")]
    NoInput,
    /// A directory without a sweep.
    #[error("{0} holds no sweep (no sweep-spec.json)")]
    NotASweep(PathBuf),
    /// Directories of different sweeps.
    #[error("{a} and {b} are shards of different sweeps (their sweep-spec.json differ)")]
    DifferentSweeps {
        /// One directory.
        a: PathBuf,
        /// Another.
        b: PathBuf,
    },
    /// A design in two directories.
    #[error("overlapping shards: design {design} is in both {a} and {b}")]
    Overlap {
        /// The design.
        design: usize,
        /// One directory.
        a: PathBuf,
        /// Another.
        b: PathBuf,
    },
    /// Designs in no directory.
    #[error(
        "missing designs: {missing} of {total} designs are in none of the directories given (first: {first}); missing shards: {shards}"
    )]
    Missing {
        /// How many.
        missing: usize,
        /// Of how many.
        total: usize,
        /// The first few, comma-separated.
        first: String,
        /// The shards they belong to (`I/N`, comma-separated), or `none (unfinished shards)`.
        shards: String,
    },
    /// `--out` holds another sweep than the merged one.
    #[error(
        "--out {0} holds a different sweep (its sweep-spec.json is not the merged sweep's): refusing to replace it; use another --out or remove it"
    )]
    OutHoldsOtherSweep(PathBuf),
    /// `--out` is unusable (a file, a directory of other files) or held by another run.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Reading or writing.
    #[error(transparent)]
    Rows(#[from] RowsError),
    /// The picture.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
}

impl MergeError {
    /// True for errors of the user's input (exit status 2); false for failed I/O and drawing.
    pub fn is_input(&self) -> bool {
        match self {
            MergeError::Rows(e) => e.is_input(),
            MergeError::Output(e) => e.is_input(),
            MergeError::Plot(_) => false,
            _ => true,
        }
    }
}

/// Merges the shard directories `dirs` into `out`; returns the spec and the merged rows.
/// `out` is an output set of the sweep's files (`shared::output_set`): locked and checked
/// before anything is read, published whole, and never a replacement of another sweep.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<(SweepSpec, Vec<Row>), MergeError> {
    let first = dirs.first().ok_or(MergeError::NoInput)?;
    let set = OutputSet::prepare_with_optional(out, &[], SWEEP_FILES)?;
    let mut spec: Option<(SweepSpec, String)> = None;
    let mut shards: Vec<Shard> = Vec::new();
    let mut rows: BTreeMap<usize, (Row, &PathBuf)> = BTreeMap::new();
    for d in dirs {
        let record: SpecRecord = SweepDir::new(d)
            .read_spec()?
            .ok_or_else(|| MergeError::NotASweep(d.clone()))?;
        // The same spec computed with other settings (another build's `fast`) is another
        // sweep too.
        match &spec {
            Some((s, settings)) if *s != record.spec || *settings != record.settings => {
                return Err(MergeError::DifferentSweeps {
                    a: first.clone(),
                    b: d.clone(),
                });
            }
            _ => spec = Some((record.spec.clone(), record.settings.clone())),
        }
        shards.push(record.shard);
        let journal = SweepDir::new(d).journal();
        for row in load_checked_journal(&journal, false, &record.spec, record.shard)? {
            if let Some((_, other)) = rows.get(&row.design) {
                return Err(MergeError::Overlap {
                    design: row.design,
                    a: (*other).clone(),
                    b: d.clone(),
                });
            }
            rows.insert(row.design, (row, d));
        }
    }
    let (spec, settings) = spec.ok_or(MergeError::NoInput)?;
    let total = spec.len();
    let missing: Vec<usize> = (0..total).filter(|i| !rows.contains_key(i)).collect();
    if !missing.is_empty() {
        let first: Vec<String> = missing.iter().take(8).map(ToString::to_string).collect();
        // The shards (of the count the directories used) no directory was.
        let count = shards.first().map_or(1, |s| s.count);
        let absent: Vec<String> = (0..count)
            .filter(|i| !shards.iter().any(|s| s.index == *i && s.count == count))
            .filter(|i| missing.iter().any(|m| m % count == *i))
            .map(|i| format!("{i}/{count}"))
            .collect();
        return Err(MergeError::Missing {
            missing: missing.len(),
            total,
            first: first.join(", "),
            shards: if absent.is_empty() {
                "none (unfinished shards)".into()
            } else {
                absent.join(", ")
            },
        });
    }
    let rows: Vec<Row> = rows.into_values().map(|(r, _)| r).collect();
    let record = SpecRecord {
        spec: spec.clone(),
        shard: Shard::ALL,
        settings,
    };
    // A merge again into its own output is the same sweep; any other sweep there is kept.
    if let Some(existing) = SweepDir::new(out).read_spec()?
        && existing != record
    {
        return Err(MergeError::OutHoldsOtherSweep(out.to_path_buf()));
    }
    let dir = SweepDir::new(set.staging());
    let json = serde_json::to_vec_pretty(&record).map_err(|e| RowsError::Io {
        path: dir.spec_path(),
        message: e.to_string(),
    })?;
    perch_shared::funnel::file::write_atomic(&dir.spec_path(), &json).map_err(|e| {
        RowsError::Io {
            path: dir.spec_path(),
            message: e.to_string(),
        }
    })?;
    dir.write_tables(&spec.keys(), &rows)?;
    super::plot::write_sweep_picture(&spec, &rows, set.staging())?;
    set.publish()?;
    Ok((spec, rows))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::spec::{Plan, Resolution, parse_axis};

    /// Two shards of the same spec whose rows came from different settings (another build's
    /// `fast`) are not merged: the settings fingerprint is part of a sweep's identity.
    #[test]
    fn shards_computed_with_other_settings_are_not_merged() {
        let root = tempfile::tempdir().unwrap();
        let spec = SweepSpec {
            base: perch_shared::model::Airframe::nominal(),
            plan: Plan::Grid(vec![parse_axis("mass_kg=0.3:0.4:2").unwrap()]),
            resolution: Resolution::Fast,
            basin: true,
        };
        let dirs: Vec<PathBuf> = [
            ("a", 0, "fast-0000000000000001"),
            ("b", 1, "fast-0000000000000002"),
        ]
        .iter()
        .map(|(name, index, settings)| {
            let d = root.path().join(name);
            let record = SpecRecord {
                spec: spec.clone(),
                shard: Shard {
                    index: *index,
                    count: 2,
                },
                settings: (*settings).into(),
            };
            SweepDir::new(&d).open(&record).unwrap();
            d
        })
        .collect();
        let out = root.path().join("merged");
        assert!(matches!(
            merge(&dirs, &out),
            Err(MergeError::DifferentSweeps { .. })
        ));
        assert!(!out.join("sweep.csv").exists());
    }
}
