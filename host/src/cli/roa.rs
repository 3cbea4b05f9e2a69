//! `perch roa SYSTEM.json`: region of attraction of a polynomial system.

use super::CliError;

/// Arguments of `perch roa`.
#[derive(Debug, clap::Args)]
pub struct RoaArgs {
    /// The system, as JSON.
    pub system: std::path::PathBuf,
}

/// Runs `perch roa`.
pub fn run(_args: &RoaArgs) -> Result<(), CliError> {
    Err(CliError::Failed("perch roa is not built yet".into()))
}
