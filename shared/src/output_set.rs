//! Output sets (feature `std`): the files one command writes into one directory (`perch
//! funnel`, `perch truth`, `perch sign`, `perch sweep merge`, `perch optimize`, `perch-sitl
//! campaign`), published whole or not at all, by one run at
//! a time; and the exclusive [`RunLock`] behind it, also used for other resources one run owns
//! (a `perch-sitl` service prefix).
//!
//! [`OutputSet::prepare`] runs before any work. It refuses an `--out` that is a file, that
//! holds anything but files of this set, or whose parent is not writable; takes an exclusive
//! lock (`flock`) on `.<name>.lock` beside the directory, holding the run's PID, so a second
//! run into the same directory is refused at once with the holder's PID; recovers from an
//! interrupted publication (see below); and creates the staging directory `.<name>.new`
//! beside the output, where every file of the set is written.
//!
//! [`OutputSet::publish`] swaps the staging directory with the output directory in one
//! atomic `renameat2(RENAME_EXCHANGE)`, then removes the previous set (now in the staging
//! name). Where the file system cannot exchange, it renames the output to `.<name>.old`, the
//! staging directory to the output, and removes the backup. Recovery rule, under the lock,
//! at every start: a `.<name>.old` with no output beside it is renamed back (an interrupt
//! between the two renames); any other `.<name>.old` or `.<name>.new` is a leftover and is
//! removed. So a failure, an interrupt or a full disk leaves the previous set in place, and
//! the next run removes whatever a SIGKILL left.
//!
//! [`LockedDir`] is the same rule for a directory written in place (a resumable sweep): the
//! lock and the refusal of foreign files, without the staging directory.
//!
//! Dropping an unpublished set removes its staging directory. This module never removes a
//! directory that holds anything but files of its set, and never writes into the output
//! directory itself.

extern crate std;

use std::format;
use std::fs::{File, OpenOptions};
use std::io::{Read as _, Seek as _, Write as _};
use std::path::{Path, PathBuf};
use std::string::{String, ToString};

use rustix::fs::{CWD, FlockOperation, RenameFlags, flock, renameat_with};

/// Why an output set could not be prepared or published.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The output path is unusable (a file, a foreign directory, no name): bad input.
    #[error("--out {path}: {reason}")]
    Unusable {
        /// The output path.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Another run holds the directory's lock: bad input, refused at once.
    #[error("--out {path}: another perch run (PID {pid}) is writing this directory (lock {lock})")]
    Busy {
        /// The output path.
        path: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The holder's PID as it wrote it ("unknown" if unreadable).
        pid: String,
    },
    /// Creating, writing or renaming failed.
    #[error("{what} {path}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The path involved.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl OutputError {
    /// True for errors of the user's input (exit status 2), false for failed I/O.
    pub fn is_input(&self) -> bool {
        !matches!(self, OutputError::Io { .. })
    }
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> OutputError + 'a {
    move |source| OutputError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// Environment variable of the failure-injection test hook: a file name of the set that is
/// made unwritable in the staging directory (a directory is put in its place), so writing it
/// fails with a real I/O error. For tests only.
pub const TEST_UNWRITABLE_ENV: &str = "PERCH_TEST_UNWRITABLE";

/// A locked output directory being written (see the module documentation).
#[derive(Debug)]
pub struct OutputSet {
    out: PathBuf,
    staging: PathBuf,
    backup: PathBuf,
    names: &'static [&'static str],
    optional: &'static [&'static str],
    published: bool,
    /// Held for the set's lifetime.
    _lock: RunLock,
}

impl OutputSet {
    /// Validates `out`, takes its lock, recovers, and creates the staging directory; before
    /// any work. `names` are the files of the set (an existing `out` may hold only these).
    pub fn prepare(out: &Path, names: &'static [&'static str]) -> Result<OutputSet, OutputError> {
        Self::prepare_with_optional(out, names, &[])
    }

    /// [`OutputSet::prepare`] for a set whose files `optional` may be missing (a run that skips
    /// its picture): an existing `out` may hold them, and a published set has them only if
    /// this run wrote them.
    pub fn prepare_with_optional(
        out: &Path,
        names: &'static [&'static str],
        optional: &'static [&'static str],
    ) -> Result<OutputSet, OutputError> {
        let unusable = |reason: String| OutputError::Unusable {
            path: out.to_path_buf(),
            reason,
        };
        let Some(name) = out.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            return Err(unusable("not a directory name".into()));
        };
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        check_out(out, names, optional).map_err(unusable)?;
        std::fs::create_dir_all(&parent).map_err(|e| {
            unusable(format!(
                "cannot create its parent {}: {e}",
                parent.display()
            ))
        })?;
        let lock_path = parent.join(format!(".{name}.lock"));
        let lock = take_lock(out, &lock_path)?;
        let set = OutputSet {
            out: out.to_path_buf(),
            staging: parent.join(format!(".{name}.new")),
            backup: parent.join(format!(".{name}.old")),
            names,
            optional,
            published: false,
            _lock: lock,
        };
        set.recover()?;
        // recovery may have restored the output: check it again
        check_out(out, names, optional).map_err(unusable)?;
        std::fs::create_dir(&set.staging).map_err(|e| {
            unusable(format!(
                "cannot write beside it ({}): {e}",
                set.staging.display()
            ))
        })?;
        Ok(set)
    }

    /// The recovery rule (module documentation); the lock is held.
    fn recover(&self) -> Result<(), OutputError> {
        if self.backup.exists() {
            if self.out.exists() {
                remove_set(&self.backup, self.names, self.optional)?;
            } else {
                std::fs::rename(&self.backup, &self.out)
                    .map_err(io("cannot restore", &self.backup))?;
            }
        }
        if self.staging.exists() {
            remove_set(&self.staging, self.names, self.optional)?;
        }
        Ok(())
    }

    /// Where file `name` of the set is written (in the staging directory).
    pub fn path(&self, name: &str) -> PathBuf {
        let path = self.staging.join(name);
        if std::env::var_os(TEST_UNWRITABLE_ENV).is_some_and(|v| v == name) {
            let _ = std::fs::create_dir_all(path.join("unwritable"));
        }
        path
    }

    /// The output directory the set is published to.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// The staging directory every file of the set is written into (for writers that take a
    /// directory; [`OutputSet::path`] names one file in it).
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// Publishes the staged set: every file of it must be there.
    pub fn publish(mut self) -> Result<(), OutputError> {
        for name in self.names {
            let p = self.staging.join(name);
            if !p.is_file() {
                return Err(OutputError::Io {
                    what: "the set is incomplete: missing",
                    path: p,
                    source: std::io::Error::from(std::io::ErrorKind::NotFound),
                });
            }
        }
        if !self.out.exists() {
            std::fs::rename(&self.staging, &self.out).map_err(io("cannot publish", &self.out))?;
        } else {
            match renameat_with(CWD, &self.staging, CWD, &self.out, RenameFlags::EXCHANGE) {
                Ok(()) => {}
                Err(e) if e == rustix::io::Errno::INVAL || e == rustix::io::Errno::NOSYS => {
                    std::fs::rename(&self.out, &self.backup)
                        .map_err(io("cannot move aside", &self.out))?;
                    std::fs::rename(&self.staging, &self.out)
                        .map_err(io("cannot publish", &self.out))?;
                    self.published = true;
                    remove_set(&self.backup, self.names, self.optional)?;
                }
                Err(e) => return Err(io("cannot publish", &self.out)(e.into())),
            }
        }
        self.published = true;
        if let Some(parent) = self.out.parent()
            && let Ok(d) = File::open(if parent.as_os_str().is_empty() {
                Path::new(".")
            } else {
                parent
            })
        {
            let _ = d.sync_all();
        }
        // the previous set, now under the staging name
        if self.staging.exists() {
            remove_set(&self.staging, self.names, self.optional)?;
        }
        Ok(())
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.published {
            let _ = remove_set(&self.staging, self.names, self.optional);
        }
    }
}

/// `out` is absent, or a directory holding only files named in `names` or `optional`.
fn check_out(out: &Path, names: &[&str], optional: &[&str]) -> Result<(), String> {
    check_out_with_dirs(out, names, optional, &[])
}

/// [`check_out`], where `dirs` name subdirectories `out` may also hold.
fn check_out_with_dirs(
    out: &Path,
    names: &[&str],
    optional: &[&str],
    dirs: &[&str],
) -> Result<(), String> {
    let meta = match std::fs::symlink_metadata(out) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(format!("cannot be used: {e}")),
    };
    if !meta.is_dir() {
        return Err("exists and is not a directory".into());
    }
    let entries = std::fs::read_dir(out).map_err(|e| e.to_string())?;
    for entry in entries {
        let entry = entry.map_err(|e| e.to_string())?;
        let name = entry.file_name();
        let text = name.to_string_lossy();
        // an earlier version's atomic-write temporary of one of the files is ours too
        let ours = names
            .iter()
            .chain(optional)
            .any(|n| name == **n || text.starts_with(&format!(".{n}.tmp-")));
        let our_dir = dirs.iter().any(|d| name == **d);
        let kind_ok = if our_dir {
            entry.file_type().is_ok_and(|t| t.is_dir())
        } else {
            entry.file_type().is_ok_and(|t| t.is_file())
        };
        if !(ours || our_dir) || !kind_ok {
            return Err(format!(
                "holds {:?}, which is not one of its output files ({}); refusing to replace it",
                name,
                names.join(", ")
            ));
        }
    }
    Ok(())
}

/// Removes a directory of set files (and the hook's unwritable stand-ins); refuses anything
/// else, so a stray name never costs a user's files.
fn remove_set(dir: &Path, names: &[&str], optional: &[&str]) -> Result<(), OutputError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io("cannot read", dir)(e)),
    };
    for entry in entries {
        let entry = entry.map_err(io("cannot read", dir))?;
        let name = entry.file_name();
        let path = entry.path();
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        let ours = names.iter().chain(optional).any(|n| name == **n);
        let temporary = name.to_string_lossy().starts_with('.');
        // `ours` as a directory: the test hook's stand-in for an unwritable file
        if is_dir && ours {
            std::fs::remove_dir_all(&path).map_err(io("cannot remove", &path))?;
        } else if !is_dir && (ours || temporary) {
            std::fs::remove_file(&path).map_err(io("cannot remove", &path))?;
        } else {
            return Err(OutputError::Io {
                what: "refusing to remove a directory holding",
                path,
                source: std::io::Error::from(std::io::ErrorKind::DirectoryNotEmpty),
            });
        }
    }
    std::fs::remove_dir(dir).map_err(io("cannot remove", dir))
}

/// An output directory one run writes in place (a resumable sweep: its journal grows line by
/// line and must survive a kill), under the same rules as an [`OutputSet`] but for the
/// publication: refused if it is a file or holds anything but its files (`names`) and
/// subdirectories (`dirs`); locked by `.<name>.lock` beside it for the value's lifetime, so
/// a second run into it is refused at once with the holder's PID. Each file in it is
/// replaced whole (the workspace's atomic writer) or appended one whole line at a time.
#[derive(Debug)]
pub struct LockedDir {
    out: PathBuf,
    /// Held for the value's lifetime.
    _lock: RunLock,
}

impl LockedDir {
    /// Validates `out`, takes its lock and creates it; before any work.
    pub fn take(
        out: &Path,
        names: &'static [&'static str],
        dirs: &'static [&'static str],
    ) -> Result<LockedDir, OutputError> {
        let unusable = |reason: String| OutputError::Unusable {
            path: out.to_path_buf(),
            reason,
        };
        let Some(name) = out.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            return Err(unusable("not a directory name".into()));
        };
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        check_out_with_dirs(out, names, &[], dirs).map_err(unusable)?;
        std::fs::create_dir_all(&parent).map_err(|e| {
            unusable(format!(
                "cannot create its parent {}: {e}",
                parent.display()
            ))
        })?;
        let lock = take_lock(out, &parent.join(format!(".{name}.lock")))?;
        // checked again under the lock: another run may have written it meanwhile
        check_out_with_dirs(out, names, &[], dirs).map_err(unusable)?;
        std::fs::create_dir_all(out).map_err(io("cannot create", out))?;
        Ok(LockedDir {
            out: out.to_path_buf(),
            _lock: lock,
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.out
    }
}

/// Why a [`RunLock`] could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// The lock file cannot be created or opened.
    #[error("cannot create the lock {path}: {source}")]
    Create {
        /// The lock file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Another process holds it.
    #[error("held by PID {pid} (lock {path})")]
    Busy {
        /// The lock file.
        path: PathBuf,
        /// The holder's PID as it wrote it ("unknown" if unreadable).
        pid: String,
    },
    /// Locking or writing the PID failed.
    #[error("cannot lock {path}: {source}")]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
}

/// An exclusive lock this process holds: a lock file, `flock`ed without waiting for as long as
/// the value lives, holding the holder's PID so a refused run can name it. The file itself
/// stays (removing it would race with a process that just opened it), except through
/// [`RunLock::remove`] for a lock file no other process can know of.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    /// Held open for the lock's lifetime (the lock goes with the descriptor).
    _file: File,
}

impl RunLock {
    /// Takes the lock at `path` without waiting and writes this PID into it.
    pub fn take(path: &Path) -> Result<RunLock, LockError> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(|source| LockError::Create {
                path: path.to_path_buf(),
                source,
            })?;
        let failed = |source: std::io::Error| LockError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Err(e) = flock(&file, FlockOperation::NonBlockingLockExclusive) {
            if e == rustix::io::Errno::WOULDBLOCK {
                // The holder writes its PID right after locking: give it a moment to.
                let mut pid = String::new();
                for _ in 0..50 {
                    pid.clear();
                    let _ = file.rewind();
                    let _ = file.read_to_string(&mut pid);
                    if pid.ends_with('\n') {
                        break;
                    }
                    std::thread::sleep(core::time::Duration::from_millis(2));
                }
                let pid = pid.trim();
                return Err(LockError::Busy {
                    path: path.to_path_buf(),
                    pid: if pid.is_empty() { "unknown" } else { pid }.to_string(),
                });
            }
            return Err(failed(e.into()));
        }
        let written = (|| {
            file.set_len(0)?;
            file.rewind()?;
            writeln!(file, "{}", std::process::id())?;
            file.sync_all()
        })();
        written.map_err(failed)?;
        Ok(RunLock {
            path: path.to_path_buf(),
            _file: file,
        })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Removes the lock file, then releases the lock. Only for a lock file whose name no other
    /// run can choose (a generated one), or one found unheld: a process that opened the old
    /// file just before the removal would lock a file nobody else sees.
    pub fn remove(self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Takes the output's lock at `lock_path` (see [`RunLock`]).
fn take_lock(out: &Path, lock_path: &Path) -> Result<RunLock, OutputError> {
    RunLock::take(lock_path).map_err(|e| match e {
        LockError::Create { path, source } => OutputError::Unusable {
            path: out.to_path_buf(),
            reason: format!("cannot create the lock {}: {source}", path.display()),
        },
        LockError::Busy { path, pid } => OutputError::Busy {
            path: out.to_path_buf(),
            lock: path,
            pid,
        },
        LockError::Io { path, source } => io("cannot lock", &path)(source),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    const NAMES: &[&str] = &["a.txt", "b.txt"];

    fn stage(set: &OutputSet, text: &str) {
        for n in NAMES {
            std::fs::write(set.path(n), text).unwrap();
        }
    }

    fn listing(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn publishes_whole_sets_and_keeps_the_old_one_on_failure() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        let set = OutputSet::prepare(&out, NAMES).unwrap();
        stage(&set, "one");
        set.publish().unwrap();
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "one");
        // an incomplete set is refused and the old one stays
        let set = OutputSet::prepare(&out, NAMES).unwrap();
        std::fs::write(set.path("a.txt"), "two").unwrap();
        assert!(set.publish().is_err());
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "one");
        // a dropped set leaves nothing but the lock
        let set = OutputSet::prepare(&out, NAMES).unwrap();
        stage(&set, "three");
        drop(set);
        assert_eq!(listing(tmp.path()), [".out.lock", "out"]);
        let set = OutputSet::prepare(&out, NAMES).unwrap();
        stage(&set, "four");
        set.publish().unwrap();
        assert_eq!(std::fs::read_to_string(out.join("b.txt")).unwrap(), "four");
        assert_eq!(listing(tmp.path()), [".out.lock", "out"]);
        assert_eq!(listing(&out), NAMES);
    }

    #[test]
    fn refuses_files_foreign_directories_and_a_second_holder() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("file");
        std::fs::write(&file, "x").unwrap();
        let e = OutputSet::prepare(&file, NAMES).unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("not a directory"),
            "{e}"
        );
        let foreign = tmp.path().join("home");
        std::fs::create_dir(&foreign).unwrap();
        std::fs::write(foreign.join("thesis.tex"), "x").unwrap();
        let e = OutputSet::prepare(&foreign, NAMES).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("thesis.tex"), "{e}");
        assert!(foreign.join("thesis.tex").exists());
        let out = tmp.path().join("out");
        let held = OutputSet::prepare(&out, NAMES).unwrap();
        let e = OutputSet::prepare(&out, NAMES).unwrap_err();
        let msg = e.to_string();
        assert!(
            e.is_input() && msg.contains(&format!("PID {}", std::process::id())),
            "{msg}"
        );
        drop(held);
        assert!(OutputSet::prepare(&out, NAMES).is_ok());
    }

    #[test]
    fn recovers_an_interrupted_publication() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        // interrupted between "out → backup" and "staging → out": the backup comes back
        let backup = tmp.path().join(".out.old");
        std::fs::create_dir(&backup).unwrap();
        std::fs::write(backup.join("a.txt"), "old").unwrap();
        std::fs::write(backup.join("b.txt"), "old").unwrap();
        let staging = tmp.path().join(".out.new");
        std::fs::create_dir(&staging).unwrap();
        std::fs::write(staging.join("a.txt"), "half").unwrap();
        std::fs::write(staging.join(".a.txt.tmp-1"), "half").unwrap();
        let set = OutputSet::prepare(&out, NAMES).unwrap();
        drop(set);
        assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "old");
        assert_eq!(listing(tmp.path()), [".out.lock", "out"]);
    }

    #[test]
    fn a_locked_dir_refuses_foreign_files_and_a_second_holder_and_keeps_its_own_dirs() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("sweep");
        let held = LockedDir::take(&out, NAMES, &["funnels"]).unwrap();
        assert!(out.is_dir());
        std::fs::create_dir(out.join("funnels")).unwrap();
        std::fs::write(out.join("a.txt"), "x").unwrap();
        let e = LockedDir::take(&out, NAMES, &["funnels"]).unwrap_err();
        assert!(matches!(e, OutputError::Busy { .. }), "{e}");
        drop(held);
        assert_eq!(
            LockedDir::take(&out, NAMES, &["funnels"]).unwrap().path(),
            out
        );
        // a subdirectory not named, or a file named like a directory, is foreign
        let e = LockedDir::take(&out, NAMES, &[]).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("funnels"), "{e}");
        std::fs::write(out.join("thesis.tex"), "x").unwrap();
        let e = LockedDir::take(&out, NAMES, &["funnels"]).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("thesis.tex"), "{e}");
    }

    #[test]
    fn a_run_lock_names_its_holder_and_is_free_again_after_it() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("p.lock");
        let held = RunLock::take(&path).unwrap();
        match RunLock::take(&path) {
            Err(LockError::Busy { pid, .. }) => assert_eq!(pid, std::process::id().to_string()),
            other => panic!("{other:?}"),
        }
        drop(held);
        let again = RunLock::take(&path).unwrap();
        assert_eq!(again.path(), path);
        again.remove();
        assert!(!path.exists());
    }
}
