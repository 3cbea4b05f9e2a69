//! The error that ends a `perch-sitl` run: a subcommand, or one of the processes a campaign or
//! a replay starts. Every room that runs something returns it and the command line reports it
//! once (exit status 130 when interrupted, 2 for bad input, 1 otherwise). Nothing here panics
//! or exits.

use std::path::Path;

use perch_shared::funnel::file::FileError;
use perch_shared::output_set::OutputError;

use crate::aircraft::LinkError;
use crate::campaign::CampaignError;
use crate::funnel_io::FunnelIoError;
use crate::plot::PlotError;
use crate::tlog::TlogError;
use crate::transport::TransportError;

/// Why a run ended without doing its job.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// The output directory is unusable, held by another run, or could not be published.
    #[error(transparent)]
    Output(#[from] OutputError),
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
    /// Link.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Logs.
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// Funnel files.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// Campaign.
    #[error(transparent)]
    Campaign(#[from] CampaignError),
    /// Plot.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// File I/O.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
    /// A child process failed.
    #[error("{0}")]
    Child(String),
    /// Interrupted by a signal.
    #[error("interrupted")]
    Interrupted,
    /// A replay ran through its log and the supervisor made no decision (outputs written).
    #[error(
        "the replay made no decision: {sessions} sessions of {records} records reached no GO or NO-GO (is the log's funnel or trust what it was recorded with?)"
    )]
    NoDecision {
        /// Sessions replayed.
        sessions: u64,
        /// Telemetry records replayed.
        records: u64,
    },
    /// A campaign found GO on touchdowns that truly failed (outputs are written).
    #[error("SOUNDNESS VIOLATION: GO on truly failing touchdowns, flights {0:?}")]
    Soundness(Vec<u32>),
}

impl RunError {
    /// True for errors of the user's input (exit status 2): bad arguments, an unusable or busy
    /// output or prefix, a funnel or log that cannot be used.
    pub fn is_input(&self) -> bool {
        match self {
            RunError::Input(_)
            | RunError::PrefixBusy { .. }
            | RunError::Funnel(_)
            | RunError::Tlog(TlogError::NoRecords { .. })
            | RunError::Transport(TransportError::BadPrefix(_))
            | RunError::Campaign(_) => true,
            RunError::Output(e) => e.is_input(),
            _ => false,
        }
    }

    /// True when the run ended on SIGINT/SIGTERM rather than on a failure.
    pub fn is_interrupt(&self) -> bool {
        matches!(
            self,
            RunError::Interrupted | RunError::Link(LinkError::Interrupted)
        )
    }
}

impl From<FileError> for RunError {
    fn from(e: FileError) -> Self {
        RunError::Funnel(e.into())
    }
}

/// Names `path` in an I/O error.
pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        path: path.display().to_string(),
        source,
    }
}
