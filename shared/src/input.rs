//! Input files (feature `std`): the one reader of every file a perch command takes as input
//! (funnel artifacts, keys, sensor files, sweep specs, airframe files, journals, CSVs).
//!
//! Every input is opened without blocking (`O_NONBLOCK`, so a FIFO with no writer cannot hold
//! the process in `open()`), must be a regular file (a FIFO, a device such as `/dev/zero`, a
//! socket or a directory is refused at once: it could block or never end), and is read up to
//! a size bound the caller names for its kind of file: a file larger than the bound is
//! refused before it is read (`/dev/zero` and a sparse 1 GB file alike), never read whole.
//! Reading a regular file never blocks, so a signal ends a command at its next check.
//!
//! This module never writes, never follows a name twice (the checks are on the open
//! descriptor) and never reads past the bound it was given.

extern crate std;

use std::fs::File;
use std::io::Read as _;
use std::os::unix::fs::{FileTypeExt as _, OpenOptionsExt as _};
use std::path::{Path, PathBuf};
use std::string::String;
use std::vec::Vec;

/// Bound of a funnel artifact file (bytes). A binary artifact is at most a few KiB
/// (`funnel::MAX_ENCODED_LEN` and its seal) and its pretty-printed JSON about 6 KiB (the
/// nominal funnel's); 1 MiB leaves room for the schema to grow and refuses anything of
/// another order.
pub const ARTIFACT_MAX_BYTES: u64 = 1 << 20;
/// Bound of a key file (bytes): one line of a prefix and 64 hex digits.
pub const KEY_MAX_BYTES: u64 = 4 << 10;
/// Bound of a small text input (bytes): a sensor file, an airframe or sweep TOML, a
/// `sweep-spec.json`, a polynomial system.
pub const TEXT_MAX_BYTES: u64 = 16 << 20;
/// Bound of a table-like input read whole (bytes): a sweep journal, a JSON-lines report.
pub const TABLE_MAX_BYTES: u64 = 1 << 30;

/// Why an input file was refused.
#[derive(Debug, thiserror::Error)]
pub enum InputError {
    /// Opening or reading failed.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Not a regular file.
    #[error(
        "{path}: is a {kind}, not a regular file: give a file (a FIFO or device could block or never end)"
    )]
    NotAFile {
        /// The file.
        path: PathBuf,
        /// What it is.
        kind: &'static str,
    },
    /// Larger than the bound of its kind.
    #[error("{path}: larger than {limit_bytes} bytes, the most a {what} can be")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The bound.
        limit_bytes: u64,
        /// The kind of file, for the message.
        what: &'static str,
    },
    /// Not UTF-8 text.
    #[error("{path}: not UTF-8 text")]
    NotText {
        /// The file.
        path: PathBuf,
    },
}

impl InputError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            InputError::Io { path, .. }
            | InputError::NotAFile { path, .. }
            | InputError::TooLarge { path, .. }
            | InputError::NotText { path } => path,
        }
    }
}

/// Opens `path` for reading without blocking and checks that it is a regular file.
pub fn open_file(path: &Path) -> Result<File, InputError> {
    let io = |source| InputError::Io {
        path: path.to_path_buf(),
        source,
    };
    // The flag's bits fit an i32 (it is 0o4000 on Linux).
    let nonblock = i32::try_from(rustix::fs::OFlags::NONBLOCK.bits()).unwrap_or(0);
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(nonblock)
        .open(path)
        .map_err(io)?;
    let t = file.metadata().map_err(io)?.file_type();
    let kind = if t.is_file() {
        return Ok(file);
    } else if t.is_dir() {
        "directory"
    } else if t.is_fifo() {
        "FIFO"
    } else if t.is_char_device() {
        "character device"
    } else if t.is_block_device() {
        "block device"
    } else if t.is_socket() {
        "socket"
    } else {
        "special file"
    };
    Err(InputError::NotAFile {
        path: path.to_path_buf(),
        kind,
    })
}

/// Reads the regular file `path` whole, refusing it if it holds more than `limit_bytes`
/// bytes; `what` names the kind of file in that refusal.
pub fn read_bounded(
    path: &Path,
    limit_bytes: u64,
    what: &'static str,
) -> Result<Vec<u8>, InputError> {
    let file = open_file(path)?;
    let io = |source| InputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let too_large = || InputError::TooLarge {
        path: path.to_path_buf(),
        limit_bytes,
        what,
    };
    let len = file.metadata().map_err(io)?.len();
    if len > limit_bytes {
        return Err(too_large());
    }
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    // One byte past the bound tells a file that grew while being read.
    file.take(limit_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit_bytes {
        return Err(too_large());
    }
    Ok(bytes)
}

/// [`read_bounded`] for UTF-8 text.
pub fn read_text_bounded(
    path: &Path,
    limit_bytes: u64,
    what: &'static str,
) -> Result<String, InputError> {
    String::from_utf8(read_bounded(path, limit_bytes, what)?).map_err(|_| InputError::NotText {
        path: path.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::ToString as _;

    #[test]
    fn regular_files_are_read_and_everything_else_refused_without_blocking() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.txt");
        std::fs::write(&f, "hello").unwrap();
        assert_eq!(read_text_bounded(&f, 5, "test file").unwrap(), "hello");
        let e = read_bounded(&f, 4, "test file").unwrap_err();
        assert!(matches!(e, InputError::TooLarge { .. }), "{e}");
        assert!(e.to_string().contains("the most a test file can be"), "{e}");
        // A sparse file far beyond the bound is refused by its size, not read.
        let sparse = dir.path().join("sparse");
        File::create(&sparse).unwrap().set_len(1 << 40).unwrap();
        assert!(matches!(
            read_bounded(&sparse, KEY_MAX_BYTES, "key"),
            Err(InputError::TooLarge { .. })
        ));
        for (p, kind) in [
            (Path::new("/dev/zero"), "character device"),
            (dir.path(), "directory"),
        ] {
            match read_bounded(p, KEY_MAX_BYTES, "key") {
                Err(InputError::NotAFile { kind: k, .. }) => assert_eq!(k, kind),
                other => panic!("{p:?}: {other:?}"),
            }
        }
        // A FIFO without a writer: refused at once (a blocking open would hang here).
        let fifo = dir.path().join("fifo");
        let made = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(made.success());
        let started = std::time::Instant::now();
        assert!(matches!(
            read_bounded(&fifo, KEY_MAX_BYTES, "key"),
            Err(InputError::NotAFile { kind: "FIFO", .. })
        ));
        assert!(started.elapsed() < core::time::Duration::from_secs(1));
        assert!(matches!(
            read_bounded(&dir.path().join("missing"), 1, "x"),
            Err(InputError::Io { .. })
        ));
    }
}
