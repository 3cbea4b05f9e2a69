//! The error of the live MAVLink room: a link that cannot be opened (bad input), a link that
//! failed, and what serving the supervisor on a link needs below it (the funnel, the
//! transport, its statistics file). Only errors of the floors below `mav`.

use perch_shared::funnel::file::FileError;

use crate::error::Exit;
use crate::funnel_io::FunnelIoError;
use crate::link::LinkError;
use crate::report::ReportError;
use crate::transport::TransportError;

/// Why a MAVLink run ended without doing its job.
#[derive(Debug, thiserror::Error)]
pub enum MavError {
    /// Bad input: a bad connection string, a port in use, a refused connection, a funnel the
    /// firmware refuses.
    #[error("{0}")]
    Input(String),
    /// The link failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The funnel file.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A statistics file.
    #[error(transparent)]
    Report(#[from] ReportError),
}

impl From<FileError> for MavError {
    fn from(e: FileError) -> Self {
        MavError::Funnel(e.into())
    }
}

impl Exit for MavError {
    fn is_input(&self) -> bool {
        match self {
            MavError::Input(_) | MavError::Funnel(_) => true,
            MavError::Link(e) => e.is_input(),
            MavError::Transport(e) => e.is_input(),
            MavError::Report(e) => e.is_input(),
        }
    }

    fn is_interrupt(&self) -> bool {
        matches!(self, MavError::Link(e) if e.is_interrupt())
    }
}
