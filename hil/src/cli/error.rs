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

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use crate::campaign::ScoringError;
    use crate::children::ChildError;
    use crate::link::LinkError;
    use crate::report::ReportError;
    use crate::tlog::TlogError;

    /// The exit status `cli::main` gives (130 standing for either signal).
    fn status(e: impl Into<CliError>) -> u8 {
        let e = e.into();
        if e.is_interrupt() {
            130
        } else if e.is_input() {
            2
        } else {
            1
        }
    }

    #[test]
    fn every_room_s_errors_keep_their_exit_status_through_the_composition() {
        let bad_prefix = || TransportError::BadPrefix("a/b".into());
        let no_records = || TlogError::NoRecords {
            path: PathBuf::from("x.tlog"),
            len: 0,
            first: "empty".into(),
        };
        // bad input: 2
        assert_eq!(status(CliError::Input("--n".into())), 2);
        assert_eq!(status(bad_prefix()), 2);
        assert_eq!(status(ReplayError::Transport(bad_prefix())), 2);
        assert_eq!(status(ReplayError::Tlog(no_records())), 2);
        assert_eq!(status(CampaignError::Scoring(ScoringError::EmptyFunnel)), 2);
        assert_eq!(
            status(CampaignError::Aircraft(AircraftError::Input("x".into()))),
            2
        );
        assert_eq!(
            status(CampaignError::Mav(MavError::Input("--gcs".into()))),
            2
        );
        assert_eq!(
            status(DomainError::PrefixBusy {
                prefix: "p".into(),
                pid: "1".into(),
                lock: "l".into(),
            }),
            2
        );
        assert_eq!(status(SensorError::Input("--sensors".into())), 2);
        assert_eq!(
            status(SupervisorError::Report(ReportError::Input("x".into()))),
            2
        );
        assert_eq!(status(RecordError::Input("--idle-exit-s".into())), 2);
        // interrupted: 130 (143 for SIGTERM)
        assert_eq!(status(AircraftError::Link(LinkError::Interrupted)), 130);
        assert_eq!(
            status(CampaignError::Aircraft(AircraftError::Interrupted)),
            130
        );
        assert_eq!(status(CampaignError::Child(ChildError::Interrupted)), 130);
        assert_eq!(status(ReplayError::Link(LinkError::Interrupted)), 130);
        assert_eq!(status(RecordError::Interrupted), 130);
        // failures: 1 (a link's failure is never bad input, its transport's neither)
        assert_eq!(
            status(ReplayError::Link(LinkError::Transport(bad_prefix()))),
            1
        );
        assert_eq!(
            status(ReplayError::Tlog(TlogError::Io {
                path: PathBuf::from("x.tlog"),
                source: std::io::Error::other("eio"),
            })),
            1
        );
        assert_eq!(
            status(ReplayError::NoDecision {
                sessions: 1,
                records: 2
            }),
            1
        );
        assert_eq!(status(CampaignError::Soundness(vec![3])), 1);
        assert_eq!(
            status(CampaignError::Child(ChildError::Failed("x".into()))),
            1
        );
        assert_eq!(status(RecordError::LostFrames(3)), 1);
        assert_eq!(status(AircraftError::WorkerPanicked), 1);
    }

    #[test]
    fn messages_pass_through_the_composition_unchanged() {
        assert_eq!(
            CliError::from(CampaignError::Soundness(vec![3, 5])).to_string(),
            "SOUNDNESS VIOLATION: GO on truly failing touchdowns, flights [3, 5]"
        );
        assert_eq!(
            CliError::from(RecordError::LostFrames(4)).to_string(),
            "4 frames were lost in transport; the log is incomplete"
        );
        assert_eq!(
            CliError::from(CampaignError::Aircraft(AircraftError::Link(
                LinkError::Mavlink("udpin:x: refused".into())
            )))
            .to_string(),
            "MAVLink link: udpin:x: refused"
        );
    }
}
