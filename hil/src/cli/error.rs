//! The one error of the `perch-sitl` command line: each room's own error, composed, and its
//! exit status ([`crate::error::Exit`]: 130 or 143 when interrupted, 2 for bad input, 1
//! otherwise). The top floor: nothing below `cli` imports it.

use perch_shared::funnel::file::FileError;

use crate::aircraft::AircraftError;
use crate::campaign::CampaignError;
use crate::domain::DomainError;
use crate::error::Exit;
use crate::funnel_io::FunnelIoError;
use crate::mav::error::MavError;
use crate::record::RecordError;
use crate::replay::ReplayError;
use crate::sensors::SensorError;
use crate::supervisor::SupervisorError;
use crate::transport::TransportError;

/// Why a `perch-sitl` subcommand ended without doing its job.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad arguments.
    #[error("{0}")]
    Input(String),
    /// A funnel file.
    #[error(transparent)]
    Funnel(#[from] FunnelIoError),
    /// The sensor model file.
    #[error(transparent)]
    Sensors(#[from] SensorError),
    /// Transport.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// `perch-sitl aircraft`.
    #[error(transparent)]
    Aircraft(#[from] AircraftError),
    /// `perch-sitl supervisor`.
    #[error(transparent)]
    Supervisor(#[from] SupervisorError),
    /// `perch-sitl supervisor --mavlink`, `perch-sitl mirror`.
    #[error(transparent)]
    Mav(#[from] MavError),
    /// `perch-sitl campaign`.
    #[error(transparent)]
    Campaign(#[from] CampaignError),
    /// `perch-sitl record`.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// `perch-sitl replay`.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// `perch-sitl clean`.
    #[error(transparent)]
    Domain(#[from] DomainError),
}

impl From<FileError> for CliError {
    fn from(e: FileError) -> Self {
        CliError::Funnel(e.into())
    }
}

impl CliError {
    /// The room's error as the trait object the exit status is read from.
    fn inner(&self) -> Option<&dyn Exit> {
        Some(match self {
            CliError::Input(_) => return None,
            CliError::Funnel(e) => e,
            CliError::Sensors(e) => e,
            CliError::Transport(e) => e,
            CliError::Aircraft(e) => e,
            CliError::Supervisor(e) => e,
            CliError::Mav(e) => e,
            CliError::Campaign(e) => e,
            CliError::Record(e) => e,
            CliError::Replay(e) => e,
            CliError::Domain(e) => e,
        })
    }
}

impl Exit for CliError {
    fn is_input(&self) -> bool {
        self.inner().is_none_or(Exit::is_input)
    }

    fn is_interrupt(&self) -> bool {
        self.inner().is_some_and(Exit::is_interrupt)
    }
}
