//! `perch-sitl record`: records the telemetry of any run as a .tlog (the work is
//! `crate::record`).

use std::path::PathBuf;

use clap::Args;

use super::Common;
use super::error::CliError;

/// `perch-sitl record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Common options.
    #[command(flatten)]
    pub common: Common,
    /// The .tlog to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this long without frames once recording started (s); default: only on signal.
    #[arg(long)]
    pub idle_exit_s: Option<f64>,
}

/// Runs `perch-sitl record`.
pub fn run(r: &RecordArgs) -> Result<(), CliError> {
    Ok(crate::record::record(
        r.common.service_prefix.as_deref(),
        &r.out,
        r.idle_exit_s,
    )?)
}
