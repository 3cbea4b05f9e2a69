//! Service-prefix domains: one run per prefix, and removing what dead runs left behind.
//!
//! A campaign or a replay owns the iceoryx2 domain of its prefix (the services `P/perch/v1/…`
//! and every file `iox2_P_…`). [`own`] takes an exclusive [`RunLock`] named after the prefix,
//! in the temporary directory (never in `/dev/shm`), before any process starts: a second run
//! with the same explicit `--service-prefix` is refused at once, naming the holder's PID. A
//! generated prefix is locked the same way, so [`clean`] can tell a live run from a dead one;
//! when the run ends its domain's last file and its lock file are removed.
//!
//! [`clean`] (`perch-sitl clean`) finds every prefix with iceoryx2 files, removes the resources
//! of its dead nodes (iceoryx2's own dead-node cleanup) and then, when no node of it is alive
//! and no run holds its lock, the domain's management segment and the lock file. Every process
//! that opens a domain also cleans its dead nodes first ([`crate::transport::Transport::open`]).
//!
//! This module never removes anything of a domain with a live node or a held lock, and nothing
//! but iceoryx2 files of prefixed domains and its own lock files.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use perch_shared::output_set::{LockError, RunLock};

use crate::error::Exit;
use crate::transport::{self, TransportError};

/// A prefix that cannot be owned, or a domain that cannot be cleaned.
#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// The service prefix is held by another run.
    #[error(
        "--service-prefix {prefix}: another perch-sitl run (PID {pid}) uses this prefix (lock {lock})"
    )]
    PrefixBusy {
        /// The prefix.
        prefix: String,
        /// The holder's PID as it wrote it.
        pid: String,
        /// The lock file.
        lock: String,
    },
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

impl Exit for DomainError {
    fn is_input(&self) -> bool {
        match self {
            DomainError::Input(_) | DomainError::PrefixBusy { .. } => true,
            DomainError::Transport(e) => e.is_input(),
        }
    }
}

/// The lock file of a prefix.
pub fn lock_path(prefix: &str) -> PathBuf {
    std::env::temp_dir().join(format!("perch-sitl-{prefix}{LOCK_SUFFIX}"))
}

const LOCK_PREFIX: &str = "perch-sitl-";
const LOCK_SUFFIX: &str = ".prefix.lock";

/// Takes the lock of `prefix` (refused at once, naming the holder, if another run holds it).
pub fn lock_prefix(prefix: &str) -> Result<RunLock, DomainError> {
    transport::validate_prefix(prefix)?;
    RunLock::take(&lock_path(prefix)).map_err(|e| match e {
        LockError::Busy { path, pid } => DomainError::PrefixBusy {
            prefix: prefix.to_owned(),
            pid,
            lock: path.display().to_string(),
        },
        other => DomainError::Input(format!("--service-prefix {prefix}: {other}")),
    })
}

/// Runs `f` under `prefix`, or, without one, under a [`transport::generated_prefix`] tagged
/// `tag`, holding the prefix's lock throughout. A generated prefix's leftovers and lock file
/// are removed afterwards however `f` ended.
pub fn own<T, E: From<DomainError>>(
    prefix: Option<String>,
    tag: &str,
    f: impl FnOnce(&str) -> Result<T, E>,
) -> Result<T, E> {
    let (prefix, generated) = match prefix {
        Some(p) => (p, false),
        None => (transport::generated_prefix(tag), true),
    };
    let lock = lock_prefix(&prefix)?;
    let result = f(&prefix);
    if generated {
        if transport::remove_domain_leftovers(&prefix).is_ok() {
            lock.remove();
        }
    } else {
        drop(lock);
    }
    result
}

/// What [`clean`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanReport {
    /// Prefixes whose domain was removed entirely (a dead run's).
    pub removed: Vec<String>,
    /// Prefixes left alone: a node is alive or a run holds the lock.
    pub live: Vec<String>,
    /// Dead nodes whose resources were removed.
    pub dead_nodes: usize,
}

/// The prefix of an iceoryx2 file name `iox2_<P>_<rest>`, where `<rest>` starts with a 40-digit
/// hex hash followed by `_` or `.`, or with decimal digits followed by `.` or `/` (node files):
/// the shortest such `P` (prefixes may contain `_`). None for other files and the unprefixed
/// default domain (whose files start with the hash; a 40-digit hex prefix is taken for one).
pub fn prefix_of_file(name: &str) -> Option<String> {
    let body = name.strip_prefix("iox2_")?;
    for (i, _) in body.match_indices('_') {
        let (p, rest) = (&body[..i], &body[i + 1..]);
        let hashed = rest.len() > 40
            && rest.as_bytes()[..40].iter().all(u8::is_ascii_hexdigit)
            && matches!(rest.as_bytes()[40], b'_' | b'.');
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        let numbered = digits > 0 && matches!(rest.as_bytes().get(digits), Some(b'.'));
        let named = rest.starts_with("node.");
        // a 40-digit hash first is the unprefixed default domain's file, not a prefix
        let is_hash = p.len() == 40 && p.bytes().all(|b| b.is_ascii_hexdigit());
        if (hashed || numbered || named) && !is_hash && transport::validate_prefix(p).is_ok() {
            return Some(p.to_owned());
        }
    }
    None
}

/// Every prefix with a file in the given directories (missing ones are skipped).
fn prefixes_in(dirs: &[PathBuf]) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for dir in dirs {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in entries.flatten() {
            if let Some(p) = prefix_of_file(&e.file_name().to_string_lossy()) {
                out.insert(p);
            }
        }
    }
    out
}

/// Directories where iceoryx2 keeps the files of a domain.
fn iceoryx2_dirs() -> Result<Vec<PathBuf>, TransportError> {
    let config = transport::config_for(None)?;
    let text = |p: &dyn core::fmt::Display| PathBuf::from(p.to_string());
    Ok(vec![
        PathBuf::from("/dev/shm"),
        text(&config.global.node_dir()),
        text(&config.global.service_dir()),
    ])
}

/// Removes everything of dead runs (see the module documentation); nothing of live ones.
pub fn clean() -> Result<CleanReport, DomainError> {
    let mut prefixes = prefixes_in(&iceoryx2_dirs()?);
    // lock files of runs that left no iceoryx2 file
    if let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(p) = name
                .strip_prefix(LOCK_PREFIX)
                .and_then(|n| n.strip_suffix(LOCK_SUFFIX))
                && transport::validate_prefix(p).is_ok()
            {
                prefixes.insert(p.to_owned());
            }
        }
    }
    clean_prefixes(prefixes)
}

/// [`clean`] for the domains of `prefixes` only.
pub fn clean_prefixes(
    prefixes: impl IntoIterator<Item = String>,
) -> Result<CleanReport, DomainError> {
    let mut report = CleanReport::default();
    for prefix in prefixes {
        let lock = match RunLock::take(&lock_path(&prefix)) {
            Ok(lock) => lock,
            Err(_) => {
                report.live.push(prefix);
                continue;
            }
        };
        let nodes = transport::clean_dead_nodes_of(Some(&prefix))?;
        report.dead_nodes += nodes.cleaned;
        if nodes.alive > 0 || nodes.failed > 0 {
            report.live.push(prefix);
            drop(lock);
            continue;
        }
        transport::remove_domain_leftovers(&prefix)?;
        lock.remove();
        report.removed.push(prefix);
    }
    Ok(report)
}

/// True when any file of `prefix`'s domain is in `dir`.
pub fn has_files_in(dir: &Path, prefix: &str) -> bool {
    std::fs::read_dir(dir).is_ok_and(|entries| {
        entries
            .flatten()
            .any(|e| prefix_of_file(&e.file_name().to_string_lossy()).as_deref() == Some(prefix))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefixes_are_read_from_iceoryx2_file_names() {
        let hash = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        assert_eq!(
            prefix_of_file(&format!("iox2_hh_probe_{hash}_node.0_10_0.global_mgmt")).as_deref(),
            Some("hh_probe")
        );
        assert_eq!(
            prefix_of_file("iox2_run_12_420661648969964506327074.node_monitor").as_deref(),
            Some("run_12")
        );
        assert_eq!(prefix_of_file(&format!("iox2_{hash}_1.data")), None);
        assert_eq!(prefix_of_file("thesis.tex"), None);
    }

    #[test]
    fn a_dead_runs_domain_is_cleaned_and_a_live_one_is_kept() {
        let dead = transport::generated_prefix("cleandead");
        let live = transport::generated_prefix("cleanlive");
        // a dead run: its lock is free and its last node has gone
        drop(transport::Transport::open("clean_dead", Some(&dead)).unwrap());
        drop(lock_prefix(&dead).unwrap());
        let held = lock_prefix(&live).unwrap();
        let t = transport::Transport::open("clean_live", Some(&live)).unwrap();
        let report = clean_prefixes([dead.clone(), live.clone()]).unwrap();
        assert!(report.removed.contains(&dead), "{report:?}");
        assert!(report.live.contains(&live), "{report:?}");
        assert!(!has_files_in(Path::new("/dev/shm"), &dead));
        assert!(!lock_path(&dead).exists());
        assert!(has_files_in(Path::new("/dev/shm"), &live));
        drop(t);
        drop(held);
        assert!(
            clean_prefixes([live.clone()])
                .unwrap()
                .removed
                .contains(&live)
        );
        assert!(!has_files_in(Path::new("/dev/shm"), &live));
    }
}
