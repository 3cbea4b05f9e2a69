//! The parts of errors that every room shares, and the one rule for how an error ends the
//! process. A leaf: it imports nothing from this crate.
//!
//! Each room returns its own error (`TransportError`, `TlogError`, `LinkError`,
//! `ReportError`, `SupervisorError`, `AircraftError`, `CampaignError`, `ReplayError`, …),
//! wrapping only the errors of the floors below it; the command line composes them
//! (`crate::cli::CliError`) and turns one into an exit status through [`Exit`]: 130 (SIGINT)
//! or 143 (SIGTERM) when interrupted, 2 for bad input, 1 otherwise. Nothing here panics or
//! exits.

use std::path::Path;

use perch_shared::output_set::OutputError;

/// An I/O error on a file, naming it.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct FileIoError {
    /// The file.
    pub path: String,
    /// The error.
    pub source: std::io::Error,
}

/// Names `path` in an I/O error.
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> FileIoError + '_ {
    move |source| FileIoError {
        path: path.display().to_string(),
        source,
    }
}

/// How an error ends a `perch-sitl` process.
pub trait Exit {
    /// True for errors of the user's input (exit status 2): bad arguments, an unusable or busy
    /// output or prefix, a funnel or log that cannot be used.
    fn is_input(&self) -> bool;
    /// True when the run ended on SIGINT/SIGTERM rather than on a failure.
    fn is_interrupt(&self) -> bool {
        false
    }
}

impl Exit for FileIoError {
    fn is_input(&self) -> bool {
        false
    }
}

impl Exit for OutputError {
    fn is_input(&self) -> bool {
        OutputError::is_input(self)
    }
}
