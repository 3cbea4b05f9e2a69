//! The error of a campaign run: each room it drives returns its own, wrapped here, and
//! [`Exit`] says which are bad input (exit status 2) or an interruption.

use perch_shared::funnel::file::FileError;
use perch_shared::output_set::OutputError;

use super::scoring::ScoringError;
use crate::aircraft::AircraftError;
use crate::children::ChildError;
use crate::domain::DomainError;
use crate::error::{Exit, FileIoError};
use crate::funnel_io::FunnelIoError;
use crate::mav::error::MavError;
use crate::plot::PlotError;
use crate::report::ReportError;
use crate::transport::TransportError;

/// Why a campaign ended without its outputs, or with a soundness violation.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// Bad input.
    #[error("{0}")]
    Input(String),
    /// The commands could not be chosen (the funnel or the window).
    #[error(transparent)]
    Scoring(#[from] ScoringError),
    /// The funnel file.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// The output directory is unusable, held by another run, or could not be published.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The service prefix.
    #[error(transparent)]
    Domain(#[from] DomainError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// A `--gcs` link.
    #[error(transparent)]
    Mav(#[from] MavError),
    /// The in-process aircraft.
    #[error(transparent)]
    Aircraft(#[from] AircraftError),
    /// A child process.
    #[error(transparent)]
    Child(#[from] ChildError),
    /// File I/O.
    #[error(transparent)]
    Io(#[from] FileIoError),
    /// An output file.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// The picture.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Interrupted by a signal.
    #[error("interrupted")]
    Interrupted,
    /// The campaign found GO on touchdowns that truly failed (outputs are written).
    #[error("SOUNDNESS VIOLATION: GO on truly failing touchdowns, flights {0:?}")]
    Soundness(Vec<u32>),
}

impl From<FileError> for CampaignError {
    fn from(e: FileError) -> Self {
        CampaignError::Funnel(e.into())
    }
}

impl Exit for CampaignError {
    fn is_input(&self) -> bool {
        match self {
            CampaignError::Input(_) | CampaignError::Scoring(_) | CampaignError::Funnel(_) => true,
            CampaignError::Output(e) => Exit::is_input(e),
            CampaignError::Domain(e) => e.is_input(),
            CampaignError::Transport(e) => e.is_input(),
            CampaignError::Mav(e) => e.is_input(),
            CampaignError::Aircraft(e) => e.is_input(),
            CampaignError::Child(e) => e.is_input(),
            CampaignError::Io(e) => e.is_input(),
            CampaignError::Report(e) => e.is_input(),
            CampaignError::Plot(e) => e.is_input(),
            CampaignError::Interrupted | CampaignError::Soundness(_) => false,
        }
    }

    fn is_interrupt(&self) -> bool {
        match self {
            CampaignError::Interrupted => true,
            CampaignError::Aircraft(e) => e.is_interrupt(),
            CampaignError::Child(e) => e.is_interrupt(),
            CampaignError::Mav(e) => e.is_interrupt(),
            _ => false,
        }
    }
}
