//! `perch-sitl mirror`: shows a run's telemetry and decisions to a ground station on a MAVLink
//! link (the work is `crate::mav::mirror`).

use clap::Args;

use super::Common;
use super::error::CliError;

/// `perch-sitl mirror`.
#[derive(Debug, Clone, Args)]
pub struct MirrorArgs {
    /// Common options (the run's service prefix).
    #[command(flatten)]
    pub common: Common,
    /// The ground station's link, e.g. udpout:127.0.0.1:14550 (QGroundControl's port).
    #[arg(long, value_name = "URL")]
    pub gcs: String,
}

/// Runs `perch-sitl mirror`.
pub fn run(m: &MirrorArgs) -> Result<(), CliError> {
    Ok(crate::mav::mirror::mirror(
        m.common.service_prefix.as_deref(),
        &m.gcs,
    )?)
}
